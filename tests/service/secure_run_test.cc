// The learner and actors with transport security and the stop grace period, in process
// (RunLearner, RunActor) and with the binaries (COTRAIN_BIN): TLS + token trains to the budget;
// an actor with the wrong token or the wrong CA ends with its documented exit code and a clear
// message instead of retrying forever; a non-loopback plaintext learner is refused without
// --insecure and starts with it; no binary takes a token on the command line; an actor arriving
// while the learner is stopping is told the run finished and exits 0.
#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <future>
#include <thread>

#include "actor/client/actor_client.h"
#include "common/config/config.h"
#include "cotrain/v1/learner.grpc.pb.h"
#include "learner/server/learner_run.h"
#include "proto/wire/protocol.h"
#include "proto/wire/security.h"
#include "tests/service/test_certs.h"
#include "tests/testing/configs.h"
#include "tests/testing/process.h"

extern char** environ;

namespace cotrain {
namespace {

namespace fs = std::filesystem;
namespace v1 = cotrain::v1;
using Clock = std::chrono::steady_clock;
using cotrain::testing::Certs;
using cotrain::testing::OtherCerts;
using cotrain::testing::Slurp;
using cotrain::testing::TempDir;

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

Config TinyConfig(long long steps) { return testing::TinyServiceConfig(steps); }

wire::ServerSecurity Security() {
  wire::SecurityFlags f;
  f.listen = "127.0.0.1:0";
  f.tls_cert_file = Certs().cert().string();
  f.tls_key_file = Certs().key().string();
  f.token_file = Certs().token_file().string();
  Result<wire::ServerSecurity> s = wire::LoadServerSecurity(f);
  EXPECT_TRUE(s.ok()) << s.status().message();
  return s.ok() ? *s : wire::ServerSecurity{};
}

// A learner in a thread; Start() returns its port.
struct LearnerThread {
  server::LearnerOptions o;
  server::LearnerSummary summary;
  int rc = -1;
  std::thread thread;
  std::promise<int> port;

  int Start() {
    o.on_listening = [this](int p) { port.set_value(p); };
    thread = std::thread([this] { rc = server::RunLearner(o, &summary); });
    return port.get_future().get();
  }
  void Join() {
    if (thread.joinable()) thread.join();
  }
  ~LearnerThread() { Join(); }
};

actor::ActorOptions ActorTo(int port, const std::atomic<bool>* stop) {
  actor::ActorOptions a;
  a.learner = "127.0.0.1:" + std::to_string(port);
  a.envs = 16;
  a.give_up_s = 30;
  a.stop = stop;
  return a;
}

TEST(SecureRunTest, TlsAndTokenTrainToTheBudget) {
  const fs::path dir = TempDir("tlsrun");
  LearnerThread l;
  l.o.config = TinyConfig(2048);
  l.o.run_dir = dir.string();
  l.o.quiet = true;
  l.o.security = Security();
  const int port = l.Start();
  std::atomic<bool> stop{false};
  actor::ActorOptions a = ActorTo(port, &stop);
  a.tls_ca_pem = Certs().ca_pem;
  a.tls_server_name = "learner.test";  // one of the certificate's names (make_certs.sh --hosts)
  a.token = Certs().token;
  actor::ActorStats stats;
  const int actor_rc = actor::RunActor(a, &stats);
  l.Join();
  EXPECT_EQ(l.rc, 0);
  EXPECT_EQ(actor_rc, actor::kExitOk);
  EXPECT_TRUE(l.summary.budget_reached);
  EXPECT_TRUE(l.summary.exported);
  EXPECT_EQ(l.summary.calls_unauthenticated, 0);
  EXPECT_GT(stats.fragments_sent, 0);
  EXPECT_GE(stats.weight_updates, 2);
  fs::remove_all(dir);
}

// A learner that trains nothing (no good actor ever comes) and is stopped by the test.
class BadActorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir("badactor");
    l_.o.config = TinyConfig(1000000);
    l_.o.run_dir = dir_.string();
    l_.o.quiet = true;
    l_.o.security = Security();
    l_.o.stop = &learner_stop_;
    port_ = l_.Start();
  }
  void TearDown() override {
    learner_stop_ = true;
    l_.Join();
    EXPECT_EQ(l_.rc, 0);
    EXPECT_EQ(l_.summary.fragments_queued, 0);  // nothing reached the queue
    EXPECT_EQ(l_.summary.iterations, 0);
    fs::remove_all(dir_);
  }
  fs::path dir_;
  std::atomic<bool> learner_stop_{false};
  LearnerThread l_;
  int port_ = 0;
};

TEST_F(BadActorTest, WrongTokenIsFatalForTheActor) {
  std::atomic<bool> stop{false};
  actor::ActorOptions a = ActorTo(port_, &stop);
  a.tls_ca_pem = Certs().ca_pem;
  a.token = OtherCerts().token;
  actor::ActorStats stats;
  EXPECT_EQ(actor::RunActor(a, &stats), actor::kExitUnauthenticated);
  EXPECT_EQ(stats.sessions, 0);
  a.token.clear();  // no token at all
  EXPECT_EQ(actor::RunActor(a, &stats), actor::kExitUnauthenticated);
  learner_stop_ = true;
  l_.Join();
  EXPECT_EQ(l_.summary.calls_unauthenticated, 2);
}

TEST_F(BadActorTest, WrongCaOrNameIsFatalForTheActor) {
  std::atomic<bool> stop{false};
  actor::ActorOptions a = ActorTo(port_, &stop);
  a.tls_ca_pem = OtherCerts().ca_pem;  // does not sign the learner's certificate
  a.token = Certs().token;
  EXPECT_EQ(actor::RunActor(a), actor::kExitTlsFailed);
  a.tls_ca_pem = Certs().ca_pem;
  a.tls_server_name = "not-the-learner.test";  // not among the certificate's names
  EXPECT_EQ(actor::RunActor(a), actor::kExitTlsFailed);
}

// ---- the stop grace period ----

TEST(GraceTest, AnActorArrivingWhileTheLearnerStopsIsToldToStopAndExitsZero) {
  const fs::path dir = TempDir("grace");
  std::atomic<bool> learner_stop{false};
  LearnerThread l;
  l.o.config = TinyConfig(1000000);
  l.o.run_dir = dir.string();
  l.o.quiet = true;
  l.o.stop = &learner_stop;
  l.o.stop_grace_s = 120;  // long: the test ends the grace by stopping every actor it registered
  const int port = l.Start();
  auto stub = v1::Learner::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  auto hello = [&](v1::HelloReply* r) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::HelloRequest req;
    req.set_protocol_version(wire::kProtocolVersion);
    req.set_num_envs(16);
    return stub->Hello(&ctx, req, r);
  };
  // An actor whose Hello is answered before the stop and whose Session opens after it: the race
  // of docs/service.md that made actors exit 3.
  v1::HelloReply early;
  ASSERT_TRUE(hello(&early).ok());
  ASSERT_FALSE(early.actor_id().empty());
  learner_stop = true;
  // Wait until the learner is stopping: it sends Stop before it writes its final checkpoint.
  testproc::WaitUntil([&] { return fs::exists(dir / "checkpoints"); }, 60);
  ASSERT_TRUE(fs::exists(dir / "checkpoints"));
  v1::HelloReply r;
  ASSERT_TRUE(hello(&r).ok());
  EXPECT_EQ(r.finished_reason(), "learner interrupted");
  EXPECT_TRUE(r.actor_id().empty());
  // A real actor arriving now exits 0 without a session.
  std::atomic<bool> stop{false};
  actor::ActorStats stats;
  EXPECT_EQ(actor::RunActor(ActorTo(port, &stop), &stats), actor::kExitOk);
  EXPECT_EQ(stats.sessions, 0);
  // The early actor's Session gets Stop first; when it closes, the learner ends its grace.
  {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    ctx.AddMetadata(wire::kActorIdMetadataKey, early.actor_id());
    auto stream = stub->Session(&ctx);
    v1::LearnerMessage in;
    ASSERT_TRUE(stream->Read(&in));
    EXPECT_TRUE(in.has_stop()) << in.DebugString();
    stream->WritesDone();
    while (stream->Read(&in)) {
    }
    EXPECT_TRUE(stream->Finish().ok());
  }
  l.Join();  // well before stop_grace_s: every registered actor was stopped
  EXPECT_EQ(l.rc, 0);
  EXPECT_GE(l.summary.hellos_after_stop, 2);
  fs::remove_all(dir);
}

// ---- the binaries ----

using testproc::Bin;
using testproc::Spawn;
using testproc::WaitFor;

TEST(SecureBinaryTest, NoTokenOnTheCommandLine) {
  const fs::path dir = TempDir("cli");
  pid_t p =
      Spawn({Bin("cotrain-actor"), "--learner", "127.0.0.1:1", "--token", "0123456789abcdef0123"},
            dir / "actor.log");
  EXPECT_EQ(WaitFor(p, 30), 2);
  EXPECT_TRUE(Contains(Slurp(dir / "actor.log"), "--token is not accepted"))
      << Slurp(dir / "actor.log");
  p = Spawn({Bin("cotrain-learner"), "--run-dir", (dir / "run").string(), "--token",
             "0123456789abcdef0123"},
            dir / "learner.log");
  EXPECT_EQ(WaitFor(p, 30), 2);
  EXPECT_TRUE(Contains(Slurp(dir / "learner.log"), "--token is not accepted"))
      << Slurp(dir / "learner.log");
  EXPECT_FALSE(fs::exists(dir / "run"));
  // --help lists the security flags.
  p = Spawn({Bin("cotrain-actor"), "--help"}, dir / "help.log");
  EXPECT_EQ(WaitFor(p, 30), 0);
  for (const char* f :
       {"--tls-ca", "--tls-server-name", "--token-file", "COTRAIN_TOKEN", "Exit codes"})
    EXPECT_TRUE(Contains(Slurp(dir / "help.log"), f)) << f;
  p = Spawn({Bin("cotrain-learner"), "--help"}, dir / "help2.log");
  EXPECT_EQ(WaitFor(p, 30), 0);
  for (const char* f : {"--tls-cert", "--tls-key", "--token-file", "--insecure", "--health-addr"})
    EXPECT_TRUE(Contains(Slurp(dir / "help2.log"), f)) << f;
  fs::remove_all(dir);
}

TEST(SecureBinaryTest, NonLoopbackPlaintextNeedsInsecure) {
  const fs::path dir = TempDir("insecure");
  pid_t p =
      Spawn({Bin("cotrain-learner"), "--listen", "0.0.0.0:0", "--run-dir", (dir / "run").string()},
            dir / "refused.log");
  EXPECT_EQ(WaitFor(p, 30), 2);
  const std::string refused = Slurp(dir / "refused.log");
  EXPECT_TRUE(Contains(refused, "refusing to listen on non-loopback address '0.0.0.0:0'"))
      << refused;
  // A token alone (from COTRAIN_TOKEN) is not enough either.
  p = Spawn({Bin("cotrain-learner"), "--listen", "0.0.0.0:0", "--run-dir", (dir / "run").string()},
            dir / "token_only.log", {"COTRAIN_TOKEN=" + Certs().token});
  EXPECT_EQ(WaitFor(p, 30), 2);
  EXPECT_TRUE(Contains(Slurp(dir / "token_only.log"), "without TLS"))
      << Slurp(dir / "token_only.log");
  // With --insecure it serves; SIGTERM ends it with 0.
  p = Spawn({Bin("cotrain-learner"), "--listen", "0.0.0.0:0", "--insecure", "--run-dir",
             (dir / "run").string()},
            dir / "insecure.log");
  ASSERT_GT(p, 0);
  testproc::WaitUntil([&] { return Contains(Slurp(dir / "insecure.log"), "listening on"); }, 60);
  const std::string log = Slurp(dir / "insecure.log");
  EXPECT_TRUE(Contains(log, "listening on 0.0.0.0:0")) << log;
  EXPECT_TRUE(Contains(log, "--insecure")) << log;
  kill(p, SIGTERM);
  EXPECT_EQ(WaitFor(p, 60), 0) << Slurp(dir / "insecure.log");
  // TLS and token (from files) on a non-loopback address: no --insecure needed.
  p = Spawn({Bin("cotrain-learner"), "--listen", "0.0.0.0:0", "--run-dir", (dir / "run2").string(),
             "--tls-cert", Certs().cert().string(), "--tls-key", Certs().key().string(),
             "--token-file", Certs().token_file().string()},
            dir / "secure.log");
  testproc::WaitUntil([&] { return Contains(Slurp(dir / "secure.log"), "listening on"); }, 60);
  EXPECT_TRUE(Contains(Slurp(dir / "secure.log"), "TLS, token required"))
      << Slurp(dir / "secure.log");
  kill(p, SIGTERM);
  EXPECT_EQ(WaitFor(p, 60), 0) << Slurp(dir / "secure.log");
  // An unreadable certificate is named.
  p = Spawn({Bin("cotrain-learner"), "--run-dir", (dir / "run3").string(), "--tls-cert",
             (dir / "missing.pem").string(), "--tls-key", Certs().key().string()},
            dir / "missing.log");
  EXPECT_EQ(WaitFor(p, 30), 2);
  EXPECT_TRUE(Contains(Slurp(dir / "missing.log"), "missing.pem")) << Slurp(dir / "missing.log");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cotrain
