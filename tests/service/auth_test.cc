// The learner's transport security without a trainer (docs/service.md, "Security"): token and
// certificate loading, the non-loopback rule, the refused-call log limit, and the callback service
// over real TLS with certificates made at test time by scripts/make_certs.sh: the right token
// works, a missing or wrong one is UNAUTHENTICATED and queues nothing, health needs no token (and
// has its own plaintext port), and after Stop the service tells late actors the run finished.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <chrono>
#include <map>
#include <thread>

#include "cotrain/v1/learner.grpc.pb.h"
#include "health/health.grpc.pb.h"
#include "learner/server/log_limiter.h"
#include "learner/server/service.h"
#include "proto/wire/convert.h"
#include "proto/wire/protocol.h"
#include "proto/wire/security.h"
#include "tests/service/test_certs.h"
#include "tests/testing/configs.h"
#include "tests/testing/fragments.h"
#include "tests/testing/process.h"

namespace cotrain::server {
namespace {

namespace v1 = cotrain::v1;
namespace health = grpc::health::v1;
using cotrain::testing::Certs;
using cotrain::testing::OtherCerts;
using cotrain::testing::Slurp;
using cotrain::testing::TempDir;
using cotrain::testing::WriteFile;
using Clock = std::chrono::steady_clock;

bool Contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// ---- pure functions ----

TEST(ListenPolicyTest, LoopbackIsAlwaysAllowedOtherAddressesNeedTlsAndToken) {
  for (const char* ok : {"127.0.0.1:50051", "127.3.4.5:0", "localhost:1", "LOCALHOST:1", "[::1]:5",
                         "[::ffff:127.0.0.1]:5", "unix:/tmp/cotrain.sock"}) {
    EXPECT_TRUE(wire::CheckListenPolicy(ok, false, false, false).ok()) << ok;
  }
  for (const char* open : {"0.0.0.0:50051", "[::]:50051", ":50051", "10.1.2.3:1", "learner.test:1",
                           "128.0.0.1:1", "[::2]:1"}) {
    const Status none = wire::CheckListenPolicy(open, false, false, false);
    EXPECT_EQ(none.code(), StatusCode::kFailedPrecondition) << open;
    EXPECT_TRUE(Contains(none.message(), "refusing to listen on non-loopback")) << none.message();
    EXPECT_TRUE(Contains(none.message(), "--insecure")) << none.message();
    EXPECT_FALSE(wire::CheckListenPolicy(open, true, false, false).ok()) << open;  // TLS, no token
    EXPECT_FALSE(wire::CheckListenPolicy(open, false, true, false).ok()) << open;  // token, no TLS
    EXPECT_TRUE(wire::CheckListenPolicy(open, true, true, false).ok()) << open;    // both
    EXPECT_TRUE(wire::CheckListenPolicy(open, false, false, true).ok()) << open;   // --insecure
  }
  EXPECT_TRUE(
      Contains(wire::CheckListenPolicy("0.0.0.0:1", true, false, false).message(), "a token"));
  EXPECT_EQ(wire::CheckListenPolicy("no-port", false, false, true).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(wire::CheckListenPolicy("::1:5", false, false, true).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(wire::CheckListenPolicy("127.0.0.1:99999", false, false, true).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(wire::CheckListenPolicy("[::1]5", false, false, true).code(),
            StatusCode::kInvalidArgument);
}

TEST(TokenTest, FromFileOrEnvironmentTrimmedAndChecked) {
  const auto dir = TempDir("token");
  WriteFile(dir / "t", "  0123456789abcdef0123\n");
  chmod((dir / "t").c_str(), 0600);
  Result<std::string> t = wire::LoadToken((dir / "t").string(), "from-the-environment-0000");
  ASSERT_TRUE(t.ok()) << t.status().message();
  EXPECT_EQ(*t, "0123456789abcdef0123");  // the file wins over COTRAIN_TOKEN
  t = wire::LoadToken("", "from-the-environment-0000\n");
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(*t, "from-the-environment-0000");
  t = wire::LoadToken("", nullptr);
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(*t, "");  // no token at all

  t = wire::LoadToken((dir / "missing").string(), nullptr);
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(Contains(t.status().message(), (dir / "missing").string())) << t.status().message();
  WriteFile(dir / "short", "abc\n");
  t = wire::LoadToken((dir / "short").string(), nullptr);
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(Contains(t.status().message(), "at least 16")) << t.status().message();
  EXPECT_TRUE(Contains(t.status().message(), "short")) << t.status().message();
  t = wire::LoadToken("", "0123456789 abcdef0123");
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(Contains(t.status().message(), "COTRAIN_TOKEN")) << t.status().message();
  WriteFile(dir / "empty", "\n");
  EXPECT_FALSE(wire::LoadToken((dir / "empty").string(), nullptr).ok());
  std::filesystem::remove_all(dir);
}

TEST(TokenTest, ConstantTimeEqualsIsEquality) {
  EXPECT_TRUE(wire::ConstantTimeEquals("abcdef", "abcdef"));
  EXPECT_FALSE(wire::ConstantTimeEquals("abcdeg", "abcdef"));
  EXPECT_FALSE(wire::ConstantTimeEquals("abcde", "abcdef"));
  EXPECT_FALSE(wire::ConstantTimeEquals("abcdefg", "abcdef"));
  EXPECT_FALSE(wire::ConstantTimeEquals("", "abcdef"));
  EXPECT_FALSE(wire::ConstantTimeEquals(std::string_view("abc\0ef", 6), "abc"));
}

TEST(TokenTest, BearerMetadataIsWhatTheLearnerAccepts) {
  const std::string token = "0123456789abcdef-token";
  const auto [key, value] = wire::BearerMetadata(token);
  EXPECT_EQ(key, "authorization");
  EXPECT_EQ(value, "Bearer " + token);
  using wire::TokenCheck;
  EXPECT_EQ(wire::CheckBearerToken(value, token), TokenCheck::kAccepted);
  EXPECT_EQ(wire::CheckBearerToken("Bearer " + token + "x", token), TokenCheck::kWrong);
  EXPECT_EQ(wire::CheckBearerToken("Bearer ", token), TokenCheck::kWrong);
  EXPECT_EQ(wire::CheckBearerToken(std::nullopt, token), TokenCheck::kMissing);
  EXPECT_EQ(wire::CheckBearerToken(token, token), TokenCheck::kMissing);  // no "Bearer "
  EXPECT_EQ(wire::CheckBearerToken("bearer " + token, token), TokenCheck::kMissing);
  EXPECT_EQ(wire::CheckBearerToken("Bearer", token), TokenCheck::kMissing);
  // A learner without a token accepts every call, with or without metadata.
  EXPECT_EQ(wire::CheckBearerToken(std::nullopt, ""), TokenCheck::kAccepted);
  EXPECT_EQ(wire::CheckBearerToken("Bearer x", ""), TokenCheck::kAccepted);
  EXPECT_TRUE(Contains(wire::TokenRefusalMessage(TokenCheck::kWrong), "wrong token"));
  EXPECT_TRUE(Contains(wire::TokenRefusalMessage(TokenCheck::kMissing), "requires a token"));
}

TEST(TokenTest, ATokenOnTheCommandLineIsRefusedWithTheSafeWays) {
  EXPECT_TRUE(wire::RefuseTokenOnCommandLine(false).ok());
  const Status refused = wire::RefuseTokenOnCommandLine(true);
  EXPECT_EQ(refused.code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(refused.message(), "--token is not accepted")) << refused.message();
  EXPECT_TRUE(Contains(refused.message(), "--token-file")) << refused.message();
  EXPECT_TRUE(Contains(refused.message(), "COTRAIN_TOKEN")) << refused.message();
}

TEST(LogLimiterTest, AllowsABurstPerWindowAndCountsTheRest) {
  LogLimiter lim(3, std::chrono::seconds(60));
  const auto t0 = LogLimiter::Clock::time_point{} + std::chrono::hours(1);
  int64_t suppressed = -1;
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(lim.Allow(t0 + std::chrono::seconds(i), &suppressed));
  EXPECT_EQ(suppressed, 0);
  for (int i = 0; i < 1000; ++i)
    EXPECT_FALSE(lim.Allow(t0 + std::chrono::seconds(10), &suppressed));
  EXPECT_TRUE(lim.Allow(t0 + std::chrono::seconds(61), &suppressed));  // next window
  EXPECT_EQ(suppressed, 1000);
  EXPECT_TRUE(lim.Allow(t0 + std::chrono::seconds(62), &suppressed));
  EXPECT_EQ(suppressed, 0);
}

TEST(ServerSecurityTest, LoadsMadeCertificatesAndNamesBadFiles) {
  const auto& c = Certs();
  wire::SecurityFlags f;
  f.listen = "0.0.0.0:0";
  f.tls_cert_file = c.cert().string();
  f.tls_key_file = c.key().string();
  f.token_file = c.token_file().string();
  Result<wire::ServerSecurity> s = wire::LoadServerSecurity(f);
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_TRUE(s->tls());
  EXPECT_EQ(s->token, c.token);
  EXPECT_EQ(s->token.size(), 64u);  // 32 random bytes in hex

  const auto dir = TempDir("badpem");
  WriteFile(dir / "garbage.pem",
            "-----BEGIN CERTIFICATE-----\nnot base64 at all!\n-----END CERTIFICATE-----\n");
  WriteFile(dir / "text.pem", "hello\n");
  wire::SecurityFlags bad = f;
  bad.tls_cert_file = (dir / "garbage.pem").string();
  s = wire::LoadServerSecurity(bad);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.status().message(), "--tls-cert")) << s.status().message();
  EXPECT_TRUE(Contains(s.status().message(), "garbage.pem")) << s.status().message();
  bad.tls_cert_file = (dir / "text.pem").string();
  s = wire::LoadServerSecurity(bad);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.status().message(), "no PEM certificate")) << s.status().message();
  bad = f;
  bad.tls_key_file = (dir / "text.pem").string();
  s = wire::LoadServerSecurity(bad);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.status().message(), "--tls-key")) << s.status().message();
  EXPECT_TRUE(Contains(s.status().message(), "text.pem")) << s.status().message();
  bad = f;
  bad.tls_key_file = OtherCerts().key().string();  // a valid key of another certificate
  s = wire::LoadServerSecurity(bad);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.status().message(), "does not belong")) << s.status().message();
  bad = f;
  bad.tls_cert_file = (dir / "nope.pem").string();
  s = wire::LoadServerSecurity(bad);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.status().message(), "nope.pem")) << s.status().message();
  bad = f;
  bad.tls_key_file.clear();
  EXPECT_TRUE(Contains(wire::LoadServerSecurity(bad).status().message(), "without --tls-key"));
  // Non-loopback without the token: refused; with --insecure: accepted.
  bad = f;
  bad.token_file.clear();
  s = wire::LoadServerSecurity(bad);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.status().message(), "refusing to listen")) << s.status().message();
  bad.insecure = true;
  EXPECT_TRUE(wire::LoadServerSecurity(bad).ok());
  std::filesystem::remove_all(dir);
}

TEST(MakeCertsTest, IdempotentKeysAndTokenPrivate) {
  const auto dir = TempDir("makecerts");
  ASSERT_EQ(cotrain::testing::MakeCerts(dir, "--hosts a.test,b.test --ips 10.9.8.7"), 0)
      << Slurp(dir.string() + ".log");
  const std::string first_log = Slurp(dir.string() + ".log");
  EXPECT_TRUE(Contains(first_log, "wrote")) << first_log;
  std::map<std::string, std::string> before;
  for (const char* f : {"ca.pem", "ca.key", "server.pem", "server.key", "token"})
    before[f] = Slurp(dir / f);
  ASSERT_EQ(cotrain::testing::MakeCerts(dir, "--hosts a.test,b.test --ips 10.9.8.7"), 0);
  const std::string second_log = Slurp(dir.string() + ".log");
  EXPECT_FALSE(Contains(second_log, "wrote")) << second_log;
  for (const auto& [f, text] : before) EXPECT_EQ(Slurp(dir / f), text) << f;
  for (const char* f : {"ca.key", "server.key", "token"}) {
    struct stat st {};
    ASSERT_EQ(stat((dir / f).c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 0777, 0600u) << f;
  }
  // A new name: only the server certificate is made again, signed by the same CA.
  ASSERT_EQ(cotrain::testing::MakeCerts(dir, "--hosts c.test"), 0);
  EXPECT_NE(Slurp(dir / "server.pem"), before["server.pem"]);
  EXPECT_EQ(Slurp(dir / "ca.pem"), before["ca.pem"]);
  EXPECT_EQ(Slurp(dir / "token"), before["token"]);
  EXPECT_NE(cotrain::testing::MakeCerts(dir, "--ips 300.1.1.1"), 0);
  EXPECT_TRUE(Contains(Slurp(dir.string() + ".log"), "300.1.1.1"));
  std::filesystem::remove_all(dir);
  std::filesystem::remove(dir.string() + ".log");
}

// ---- the service over TLS with a token ----

Config SmallConfig() { return testing::EdgeConfig(); }

v1::RolloutFragment MakeMsg(const std::string& actor, int envs, int length, uint64_t seq) {
  const Fragment f = testing::UniformFragment(envs, length, 0);
  v1::RolloutFragment m;
  wire::ToProto(f, actor, seq, &m);
  return m;
}

class SecureServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto& c = Certs();
    ServiceOptions so;
    so.config = SmallConfig();
    so.run_id = "secure-run";
    so.queue_capacity = 4;
    so.token = c.token;
    service_ = std::make_unique<LearnerService>(so);
    PolicyWeights w;
    w.version = 0;
    w.agents[0].push_back({"w", {2}, {1.0f, 2.0f}});
    service_->PublishWeights(w);
    security_.tls_cert_pem = c.cert_pem;
    security_.tls_key_pem = c.key_pem;
    security_.token = c.token;
    server_ = StartServer(service_.get(), "127.0.0.1:0", 1, &port_, &security_);
    ASSERT_TRUE(server_);
    stub_ = v1::Learner::NewStub(TlsChannel(c.ca_pem));
  }
  void TearDown() override {
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
    server_->Wait();
  }

  std::shared_ptr<grpc::Channel> TlsChannel(const std::string& ca) {
    grpc::SslCredentialsOptions o;
    o.pem_root_certs = ca;
    return grpc::CreateChannel("127.0.0.1:" + std::to_string(port_), grpc::SslCredentials(o));
  }

  static void Deadline(grpc::ClientContext* ctx, int seconds = 10) {
    ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds));
  }

  // `auth`: the whole authorization metadata value, or nullptr for none.
  grpc::Status Hello(const char* auth, v1::HelloReply* reply) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    if (auth) ctx.AddMetadata("authorization", auth);
    v1::HelloRequest req;
    req.set_protocol_version(wire::kProtocolVersion);
    req.set_num_envs(4);
    req.set_actor_name("secure-test");
    return stub_->Hello(&ctx, req, reply);
  }

  // Opens a Session, sends `n` valid fragments of `actor`, closes; returns the final status.
  grpc::Status SendFragments(const char* auth, const std::string& actor, int n, bool* got_weights) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    if (auth) ctx.AddMetadata("authorization", auth);
    auto stream = stub_->Session(&ctx);
    for (int i = 0; i < n; ++i) {
      if (!stream->Write(MakeMsg(actor, 4, 8, static_cast<uint64_t>(i)))) break;
    }
    stream->WritesDone();
    v1::LearnerMessage in;
    while (stream->Read(&in)) {
      if (in.has_weights() && got_weights) *got_weights = true;
    }
    return stream->Finish();
  }

  std::string Bearer(const std::string& token) { return "Bearer " + token; }

  wire::ServerSecurity security_;
  std::unique_ptr<LearnerService> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::unique_ptr<v1::Learner::Stub> stub_;
};

TEST_F(SecureServiceTest, RightTokenOverTlsRegistersAndQueues) {
  const std::string auth = Bearer(Certs().token);
  v1::HelloReply r;
  const grpc::Status st = Hello(auth.c_str(), &r);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(r.run_id(), "secure-run");
  EXPECT_FALSE(r.actor_id().empty());
  EXPECT_TRUE(r.finished_reason().empty());
  bool got_weights = false;
  const grpc::Status s2 = SendFragments(auth.c_str(), r.actor_id(), 2, &got_weights);
  EXPECT_TRUE(s2.ok()) << s2.error_message();
  EXPECT_TRUE(got_weights);
  EXPECT_EQ(service_->counters().fragments_received.load(), 2);
  EXPECT_EQ(service_->QueueSize(), 2u);
  EXPECT_EQ(service_->counters().calls_unauthenticated.load(), 0);
}

TEST_F(SecureServiceTest, MissingOrWrongTokenIsUnauthenticatedAndQueuesNothing) {
  // An actor id that Hello handed out, so that only the token is wrong below.
  v1::HelloReply good;
  const std::string right = Bearer(Certs().token);
  ASSERT_TRUE(Hello(right.c_str(), &good).ok());
  std::string wrong_token = Certs().token;
  wrong_token.back() = wrong_token.back() == '0' ? '1' : '0';  // one character differs
  const std::string wrong = Bearer(wrong_token);
  const std::string no_prefix = Certs().token;  // the token without "Bearer "
  v1::HelloReply r;
  grpc::Status st = Hello(nullptr, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(Contains(st.error_message(), "requires a token")) << st.error_message();
  st = Hello(wrong.c_str(), &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(Contains(st.error_message(), "wrong token")) << st.error_message();
  EXPECT_EQ(Hello(no_prefix.c_str(), &r).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Hello("Bearer ", &r).error_code(), grpc::StatusCode::UNAUTHENTICATED);

  bool got_weights = false;
  st = SendFragments(nullptr, good.actor_id(), 3, &got_weights);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  st = SendFragments(wrong.c_str(), good.actor_id(), 3, &got_weights);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_FALSE(got_weights);  // not even the weights leave the learner
  EXPECT_EQ(service_->counters().calls_unauthenticated.load(), 6);
  EXPECT_EQ(service_->counters().fragments_received.load(), 0);
  EXPECT_EQ(service_->counters().fragments_refused.load(), 0);  // never read
  EXPECT_EQ(service_->QueueSize(), 0u);
  EXPECT_EQ(service_->counters().hellos.load(), 1);  // only the authorised one
}

TEST_F(SecureServiceTest, TheWrongCaCannotConnect) {
  auto stub = v1::Learner::NewStub(TlsChannel(OtherCerts().ca_pem));
  grpc::ClientContext ctx;
  Deadline(&ctx, 5);
  v1::HelloRequest req;
  req.set_protocol_version(wire::kProtocolVersion);
  req.set_num_envs(4);
  v1::HelloReply r;
  const grpc::Status st = stub->Hello(&ctx, req, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::UNAVAILABLE) << st.error_message();
  EXPECT_EQ(service_->counters().hellos.load(), 0);
  // A plaintext client gets nowhere either.
  auto plain = v1::Learner::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port_),
                                                        grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx2;
  Deadline(&ctx2, 5);
  EXPECT_FALSE(plain->Hello(&ctx2, req, &r).ok());
  EXPECT_EQ(service_->counters().hellos.load(), 0);
}

health::HealthCheckResponse::ServingStatus Check(const std::shared_ptr<grpc::Channel>& ch,
                                                 const std::string& service, grpc::Status* st) {
  auto stub = health::Health::NewStub(ch);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  health::HealthCheckRequest req;
  req.set_service(service);
  health::HealthCheckResponse resp;
  *st = stub->Check(&ctx, req, &resp);
  return resp.status();
}

TEST_F(SecureServiceTest, HealthNeedsNoTokenAndHasAPlaintextPort) {
  grpc::Status st;
  // Main port: TLS, but no token.
  EXPECT_EQ(Check(TlsChannel(Certs().ca_pem), "cotrain.v1.Learner", &st),
            health::HealthCheckResponse::SERVING);
  EXPECT_TRUE(st.ok()) << st.error_message();
  // Health-only port: plaintext.
  int hport = 0;
  auto hs = StartHealthServer("127.0.0.1:0", &hport);
  ASSERT_TRUE(hs);
  ASSERT_GT(hport, 0);
  auto plain =
      grpc::CreateChannel("127.0.0.1:" + std::to_string(hport), grpc::InsecureChannelCredentials());
  EXPECT_EQ(Check(plain, "", &st), health::HealthCheckResponse::SERVING);
  EXPECT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(Check(plain, "cotrain.v1.Learner", &st), health::HealthCheckResponse::SERVING);
  EXPECT_TRUE(st.ok()) << st.error_message();
  // ... and nothing else.
  auto stub = v1::Learner::NewStub(plain);
  grpc::ClientContext ctx;
  Deadline(&ctx, 5);
  v1::HelloRequest req;
  v1::HelloReply r;
  EXPECT_EQ(stub->Hello(&ctx, req, &r).error_code(), grpc::StatusCode::UNIMPLEMENTED);
  hs->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(100));
  hs->Wait();
  EXPECT_EQ(service_->counters().calls_unauthenticated.load(), 0);
}

// ---- after Stop: late actors are told the run finished ----

TEST_F(SecureServiceTest, AfterStopLateHellosAndSessionsAreToldTheRunFinished) {
  const std::string auth = Bearer(Certs().token);
  v1::HelloReply early;
  ASSERT_TRUE(Hello(auth.c_str(), &early).ok());  // registered, no session yet
  service_->BeginStop("step budget reached");
  EXPECT_FALSE(service_->AllActorsStopped());  // `early` has not been told yet

  v1::HelloReply late;
  const grpc::Status st = Hello(auth.c_str(), &late);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(late.finished_reason(), "step budget reached");
  EXPECT_TRUE(late.actor_id().empty());  // not registered
  EXPECT_EQ(service_->counters().hellos_after_stop.load(), 1);
  EXPECT_EQ(service_->counters().hellos.load(), 1);
  // A token is still needed after the stop.
  EXPECT_EQ(Hello(nullptr, &late).error_code(), grpc::StatusCode::UNAUTHENTICATED);

  // The early actor's Session opens now: Stop comes first, nothing it sends is queued.
  {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    ctx.AddMetadata("authorization", auth);
    ctx.AddMetadata(wire::kActorIdMetadataKey, early.actor_id());
    auto stream = stub_->Session(&ctx);
    v1::LearnerMessage in;
    ASSERT_TRUE(stream->Read(&in));
    EXPECT_TRUE(in.has_stop());
    EXPECT_EQ(in.stop().reason(), "step budget reached");
    EXPECT_FALSE(service_->AllActorsStopped());  // its session is still open
    stream->WritesDone();
    while (stream->Read(&in)) {
    }
    EXPECT_TRUE(stream->Finish().ok());
  }
  // Once the reactor is done, every registered actor has been stopped.
  testproc::WaitUntil([&] { return service_->AllActorsStopped(); }, 10);
  EXPECT_TRUE(service_->AllActorsStopped());
  EXPECT_EQ(service_->counters().fragments_received.load(), 0);
}

TEST_F(SecureServiceTest, AnActorWhoseSessionBrokeKeepsTheGraceOpen) {
  const std::string auth = Bearer(Certs().token);
  v1::HelloReply r;
  ASSERT_TRUE(Hello(auth.c_str(), &r).ok());
  {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    ctx.AddMetadata("authorization", auth);
    ctx.AddMetadata(wire::kActorIdMetadataKey, r.actor_id());
    auto stream = stub_->Session(&ctx);
    v1::LearnerMessage in;
    ASSERT_TRUE(stream->Read(&in));  // the weights
    ctx.TryCancel();                 // the actor goes away before the stop
    stream->Finish();
  }
  testproc::WaitUntil([&] { return service_->NumSessions() == 0; }, 10);
  ASSERT_EQ(service_->NumSessions(), 0u);
  service_->BeginStop("step budget reached");
  // It may come back through Hello: the learner must wait out its grace period.
  EXPECT_FALSE(service_->AllActorsStopped());
}

}  // namespace
}  // namespace cotrain::server
