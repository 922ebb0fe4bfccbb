// The learner with actors: in-process (two RunActor threads against RunLearner), and end to end
// with the cotrain-learner and cotrain-actor binaries (COTRAIN_BIN), including an actor killed
// with SIGKILL mid-run and a --resume.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <future>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "actor/client/actor_client.h"
#include "common/config/config.h"
#include "common/nn/checkpoint_layout.h"
#include "common/util/metrics_exporter.h"
#include "learner/gloo_group.h"
#include "learner/server/learner_run.h"
#include "tests/testing/configs.h"
#include "tests/testing/process.h"

namespace cotrain {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using testproc::Bin;
using testproc::Column;
using testproc::LearnerPort;
using testproc::ReadCsv;
using testproc::Slurp;
using testproc::Spawn;
using testproc::TempDir;
using testproc::WaitFor;
using testproc::WaitUntil;

Config TinyConfig(long long steps) { return testing::TinyServiceConfig(steps); }

// RunLearner(o) on its own thread: `port` once it listens, `rc` and `sum` after Join().
struct LearnerThread {
  explicit LearnerThread(server::LearnerOptions options) : o(std::move(options)) {
    o.on_listening = [this](int p) { listening.set_value(p); };
    thread = std::thread([this] { rc = server::RunLearner(o, &sum); });
    port = listening.get_future().get();
  }
  void Join() { thread.join(); }
  server::LearnerOptions o;
  std::promise<int> listening;
  server::LearnerSummary sum;
  int rc = -1;
  int port = 0;
  std::thread thread;
};

TEST(LearnerInProcessTest, TwoActorsTrainToTheBudgetAndTotalsAddUp) {
  const fs::path dir = TempDir("inproc");
  server::LearnerOptions o;
  o.config = TinyConfig(4096);
  o.run_dir = dir.string();
  o.quiet = true;
  LearnerThread learner(o);
  const int port = learner.port;
  const server::LearnerSummary& sum = learner.sum;  // read after Join()

  std::atomic<bool> stop_actors{false};
  actor::ActorStats stats[2];
  int actor_rc[2] = {-1, -1};
  std::vector<std::thread> actors;
  for (int i = 0; i < 2; ++i) {
    actors.emplace_back([&, i] {
      actor::ActorOptions a;
      a.learner = "127.0.0.1:" + std::to_string(port);
      a.envs = 16;
      a.seed = 100 * i;
      a.give_up_s = 5;
      a.stop = &stop_actors;
      actor_rc[i] = actor::RunActor(a, &stats[i]);
    });
  }
  learner.Join();
  for (auto& t : actors) t.join();

  EXPECT_EQ(learner.rc, 0);
  EXPECT_EQ(actor_rc[0], 0);  // stopped by the learner's Stop
  EXPECT_EQ(actor_rc[1], 0);
  EXPECT_TRUE(sum.budget_reached);
  EXPECT_TRUE(sum.exported);
  EXPECT_GE(sum.steps_trained, 4096);
  EXPECT_GE(sum.iterations, 8);
  EXPECT_EQ(sum.version, sum.iterations);  // one version per update, starting at 0
  // Every env step taken off the queue was trained, dropped for lag, or left over at the end.
  EXPECT_EQ(sum.steps_received, sum.steps_trained + sum.steps_dropped_lag + sum.steps_unused);
  EXPECT_EQ(sum.fragments_received,
            sum.fragments_trained + sum.fragments_dropped_lag + sum.fragments_unused);
  // What the edge queued was popped or discarded at the stop.
  EXPECT_EQ(sum.fragments_queued, sum.fragments_received + sum.fragments_discarded);
  // What the actors sent reached the queue, except what was still in flight at the stop.
  const int64_t sent = stats[0].fragments_sent + stats[1].fragments_sent;
  EXPECT_GE(sent, sum.fragments_queued);
  EXPECT_LE(sent - sum.fragments_queued, 40);
  EXPECT_EQ(sum.fragments_refused, 0);
  EXPECT_EQ(sum.sessions_ended_early, 0);
  // Both actors got newer weights than the initial ones.
  EXPECT_GE(stats[0].weight_updates, 2);
  EXPECT_GE(stats[1].weight_updates, 2);
  EXPECT_GT(stats[0].fragments_sent, 0);
  EXPECT_GT(stats[1].fragments_sent, 0);

  EXPECT_TRUE(fs::exists(dir / "export" / "observer.pt"));
  EXPECT_TRUE(fs::exists(dir / "export" / "target.pt"));
  const auto rows = ReadCsv(dir / "metrics.csv");
  ASSERT_EQ(static_cast<int64_t>(rows.size()), sum.iterations + 1);
  const int vcol = Column(rows[0], "version");
  ASSERT_GE(vcol, 0);
  for (size_t i = 2; i < rows.size(); ++i)
    EXPECT_GT(std::stoll(rows[i][vcol]), std::stoll(rows[i - 1][vcol]));  // versions increase
  fs::remove_all(dir);
}

// With the opponent pool on, snapshots travel to the actor with the weights, the actor
// plays them and sends the episodes back, and the learner scores them and reports the pool.
TEST(LearnerInProcessTest, OpponentPoolSnapshotsReachTheActorAndEpisodesComeBack) {
  const fs::path dir = TempDir("pool");
  server::LearnerOptions o;
  o.config = TinyConfig(8192);
  o.config.env.t_max = 40.0;  // 20-step episodes
  o.config.pool.enabled = true;
  o.config.pool.snapshot_every = 2;
  o.config.pool.capacity = 3;
  o.config.pool.probability = 0.5;
  o.run_dir = dir.string();
  o.quiet = true;
  LearnerThread learner(o);
  const int port = learner.port;
  const server::LearnerSummary& sum = learner.sum;  // read after Join()
  std::atomic<bool> stop_actor{false};
  actor::ActorStats stats;
  int actor_rc = -1;
  std::thread actor([&] {
    actor::ActorOptions a;
    a.learner = "127.0.0.1:" + std::to_string(port);
    a.envs = 16;
    a.seed = 3;
    a.give_up_s = 5;
    a.stop = &stop_actor;
    actor_rc = actor::RunActor(a, &stats);
  });
  learner.Join();
  actor.join();
  EXPECT_EQ(learner.rc, 0);
  EXPECT_EQ(actor_rc, 0);
  EXPECT_EQ(sum.fragments_refused, 0);
  const auto rows = ReadCsv(dir / "metrics.csv");
  ASSERT_GE(rows.size(), 17u);  // 16 iterations of 512 steps
  const int pe = Column(rows[0], "pool_episodes"), ps = Column(rows[0], "pool_snapshots");
  ASSERT_GE(pe, 0);
  ASSERT_GE(ps, 0);
  EXPECT_EQ(std::stod(rows.back()[ps]), 6.0);  // capacity 3 per agent, 8 snapshots taken
  EXPECT_GT(std::stod(rows.back()[pe]), 0.0);
  EXPECT_EQ(std::stod(rows[1][ps]), 0.0);  // none before iteration 2
  Result<std::string> ckpt = LatestCheckpointDir(dir.string());
  ASSERT_TRUE(ckpt.ok());
  EXPECT_TRUE(fs::exists(fs::path(*ckpt) / "opponent_pool.json"));
  fs::remove_all(dir);
}

TEST(LearnerOrderTest, HomeLeadsThenTheRestInTurn) {
  const std::vector<std::string> a = {"a:1", "b:2", "c:3"};
  EXPECT_EQ(actor::LearnerOrder(a, 0, "x"), a);
  EXPECT_EQ(actor::LearnerOrder(a, 2, "x"), (std::vector<std::string>{"c:3", "a:1", "b:2"}));
  EXPECT_EQ(actor::LearnerOrder(a, 4, "x"), (std::vector<std::string>{"b:2", "c:3", "a:1"}));
  EXPECT_TRUE(actor::LearnerOrder({}, -1, "x").empty());
  // By name: the same name always picks the same home, and 64 names reach every rank.
  EXPECT_EQ(actor::LearnerOrder(a, -1, "pod-7:1"), actor::LearnerOrder(a, -1, "pod-7:1"));
  std::set<std::string> homes;
  for (int i = 0; i < 64; ++i) {
    const std::vector<std::string> o = actor::LearnerOrder(a, -1, "actor-" + std::to_string(i));
    ASSERT_EQ(o.size(), 3u);
    EXPECT_EQ(std::set<std::string>(o.begin(), o.end()).size(), 3u);  // a rotation of all three
    homes.insert(o[0]);
  }
  EXPECT_EQ(homes.size(), 3u);
}

TEST(LearnerInProcessTest, AnActorWhoseHomeRankIsDownMovesToTheNextAddress) {
  const fs::path dir = TempDir("failover");
  server::LearnerOptions o;
  o.config = TinyConfig(2048);
  o.run_dir = dir.string();
  o.quiet = true;
  LearnerThread learner(o);
  actor::ActorOptions a;
  a.learner = "127.0.0.1:" + std::to_string(FreeLoopbackPort());  // nobody listens there
  a.other_learners = {"127.0.0.1:" + std::to_string(learner.port)};
  a.failover_s = 0.5;
  a.hello_deadline_s = 1;
  a.envs = 16;
  a.seed = 3;
  a.give_up_s = 60;  // the deadline: without the move the actor would give up (exit 3)
  actor::ActorStats stats;
  const auto t0 = Clock::now();
  const int rc = actor::RunActor(a, &stats);
  learner.Join();
  EXPECT_EQ(rc, 0) << "the actor did not reach the second address";
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 60);
  EXPECT_EQ(learner.rc, 0);
  EXPECT_TRUE(learner.sum.budget_reached);
  EXPECT_GE(stats.sessions, 1);
  EXPECT_GT(stats.steps_sent, 0);
}

// GET http://127.0.0.1:port/metrics; the body, or "" when the request failed.
std::string Scrape(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<uint16_t>(port));
  std::string response;
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0) {
    const std::string req = "GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n";
    if (send(fd, req.data(), req.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(req.size())) {
      char buf[4096];
      for (ssize_t n; (n = recv(fd, buf, sizeof(buf), 0)) > 0;) response.append(buf, n);
    }
  }
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  if (response.rfind("HTTP/1.1 200", 0) != 0 || body == std::string::npos) return "";
  return response.substr(body + 4);
}

// The value of the series `name_and_labels` (e.g. `x_total` or `x{agent="observer"}`) in an
// exposition; NaN when absent.
double Value(const std::string& text, const std::string& name_and_labels) {
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(name_and_labels + " ", 0) == 0) {
      return std::stod(line.substr(name_and_labels.size() + 1));
    }
  }
  return std::nan("");
}

TEST(LearnerInProcessTest, PrometheusMetricsOfTheLearnerAndTheActorFollowTheRun) {
  const fs::path dir = TempDir("metrics");
  std::atomic<bool> stop_learner{false};
  server::LearnerOptions o;
  o.config = TinyConfig(1 << 30);  // runs until stopped below
  o.run_dir = dir.string();
  o.quiet = true;
  o.stop = &stop_learner;
  o.metrics_addr = "127.0.0.1:0";
  std::promise<int> metrics_port;
  o.on_metrics_listening = [&](int p) { metrics_port.set_value(p); };
  LearnerThread learner(o);
  const int mport = metrics_port.get_future().get();
  // Scrapable before the first iteration: the info metric and the process metrics.
  const std::string early = Scrape(mport);
  std::string info;  // the line of cotrain_learner_info
  {
    std::istringstream in(early);
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("cotrain_learner_info{", 0) == 0) info = line;
    }
  }
  EXPECT_NE(info.find("rank=\"0\""), std::string::npos) << early;
  EXPECT_NE(info.find("world_size=\"1\""), std::string::npos) << info;
  EXPECT_NE(info.find(std::string("version=\"") + CotrainVersion() + "\""), std::string::npos)
      << info;
  EXPECT_EQ(info.substr(info.size() - 2), " 1") << info;
  EXPECT_GT(Value(early, "process_resident_memory_bytes"), 0) << early;
  auto actor_metrics = std::make_shared<prometheus::Registry>();
  std::atomic<bool> stop_actor{false};
  std::thread actor([&] {
    actor::ActorOptions a;
    a.learner = "127.0.0.1:" + std::to_string(learner.port);
    a.envs = 16;
    a.seed = 5;
    a.give_up_s = 30;
    a.stop = &stop_actor;
    a.metrics = actor_metrics.get();
    actor::RunActor(a);
  });
  // Scraped while training: the counters move between two scrapes.
  std::string first, later;
  const bool moved = WaitUntil(
      [&] {
        const std::string t = Scrape(mport);
        if (first.empty() && Value(t, "cotrain_learner_iterations_total") >= 1) first = t;
        if (!first.empty() && Value(t, "cotrain_learner_iterations_total") >=
                                  Value(first, "cotrain_learner_iterations_total") + 2) {
          later = t;
          return true;
        }
        return false;
      },
      120);
  stop_learner = true;
  learner.Join();
  stop_actor = true;
  actor.join();
  ASSERT_TRUE(moved) << "last scrape:\n" << Scrape(mport) << "\nfirst:\n" << first;
  EXPECT_EQ(learner.rc, 0);
  EXPECT_GT(Value(later, "cotrain_learner_env_steps_trained_total"),
            Value(first, "cotrain_learner_env_steps_trained_total"));
  // Read at scrape time from the service: what the actor sent covers what was trained on.
  EXPECT_GE(Value(later, "cotrain_learner_env_steps_received_total"),
            Value(later, "cotrain_learner_env_steps_trained_total"));
  EXPECT_EQ(Value(later, "cotrain_learner_sessions_opened_total"), 1);
  EXPECT_EQ(Value(later, "cotrain_learner_sessions"), 1);
  EXPECT_FALSE(std::isnan(Value(later, "cotrain_learner_queue_fragments")));
  EXPECT_GE(Value(later, "cotrain_learner_update_seconds_count"), 3);
  EXPECT_GT(Value(later, "cotrain_learner_update_seconds_sum"), 0);
  EXPECT_FALSE(std::isnan(Value(later, "cotrain_learner_dropped_fragments_total")));
  EXPECT_FALSE(std::isnan(Value(later, "cotrain_learner_batch_wait_seconds_count")));
  EXPECT_TRUE(std::isnan(Value(later, "cotrain_learner_allreduce_seconds_count")))
      << "one learner: no all-reduce";
  for (const char* agent : {"observer", "target"}) {
    const std::string l = std::string("{agent=\"") + agent + "\"}";
    EXPECT_FALSE(std::isnan(Value(later, "cotrain_learner_explained_variance" + l))) << agent;
    EXPECT_FALSE(std::isnan(Value(later, "cotrain_learner_kl" + l))) << agent;
  }
  EXPECT_EQ(Value(later, "cotrain_learner_episode_return{agent=\"observer\"}"),
            -Value(later, "cotrain_learner_episode_return{agent=\"target\"}"));
  EXPECT_GT(Value(later, "process_cpu_seconds_total"), 0);
  // The actor's: what it sent covers what the learner trained on; it ended disconnected.
  const std::string a = ExpositionText({actor_metrics});
  EXPECT_GE(Value(a, "cotrain_actor_env_steps_sent_total"),
            Value(later, "cotrain_learner_env_steps_trained_total"));
  EXPECT_GE(Value(a, "cotrain_actor_weight_updates_total"), 2);
  EXPECT_EQ(Value(a, "cotrain_actor_sessions_total"), 1);
  EXPECT_EQ(Value(a, "cotrain_actor_connected"), 0);
  EXPECT_EQ(Value(a, "cotrain_actor_sample_seconds_count"),
            Value(a, "cotrain_actor_fragments_sent_total"));
  EXPECT_GT(Value(a, "cotrain_actor_sample_seconds_sum"), 0);
  EXPECT_EQ(Value(a, "cotrain_actor_learner_in_use{address=\"127.0.0.1:" +
                         std::to_string(learner.port) + "\"}"),
            1);
}

TEST(LearnerInProcessTest, SyncModeTrainsOnlyOnCurrentVersionFragments) {
  const fs::path dir = TempDir("sync");
  server::LearnerOptions o;
  o.config = TinyConfig(2048);
  o.config.service.sync = true;
  o.run_dir = dir.string();
  o.quiet = true;
  LearnerThread learner(o);
  const int port = learner.port;
  const server::LearnerSummary& sum = learner.sum;  // read after Join()
  std::atomic<bool> stop_actors{false};
  std::vector<std::thread> actors;
  int actor_rc[2] = {-1, -1};
  for (int i = 0; i < 2; ++i) {
    actors.emplace_back([&, i] {
      actor::ActorOptions a;
      a.learner = "127.0.0.1:" + std::to_string(port);
      a.envs = 16;
      a.seed = 7 + i;
      a.give_up_s = 5;
      a.stop = &stop_actors;
      actor_rc[i] = actor::RunActor(a);
    });
  }
  learner.Join();
  for (auto& t : actors) t.join();
  EXPECT_EQ(learner.rc, 0);
  EXPECT_EQ(actor_rc[0], 0);
  EXPECT_EQ(actor_rc[1], 0);
  EXPECT_TRUE(sum.budget_reached);
  EXPECT_EQ(sum.version, sum.iterations);
  EXPECT_EQ(sum.steps_received, sum.steps_trained + sum.steps_dropped_lag + sum.steps_unused);
  const auto rows = ReadCsv(dir / "metrics.csv");
  ASSERT_GE(rows.size(), 2u);
  const int lag = Column(rows[0], "lag_max");
  ASSERT_GE(lag, 0);
  for (size_t i = 1; i < rows.size(); ++i) EXPECT_EQ(std::stod(rows[i][lag]), 0.0);  // on-policy
  fs::remove_all(dir);
}

// ---- end to end with the binaries ----

struct RunFiles {
  fs::path dir;
  int port = 0;  // set by StartLearner from the learner's --port-file
  fs::path config;
};

RunFiles PrepareRun(const std::string& name) {
  RunFiles r;
  r.dir = TempDir(name);
  r.config = r.dir / "config.yaml";
  std::ofstream(r.config) << DumpConfig(TinyConfig(4096));
  return r;
}

pid_t StartActor(const RunFiles& r, int i) {
  return Spawn({Bin("cotrain-actor"), "--learner", "127.0.0.1:" + std::to_string(r.port), "--envs",
                "16", "--seed", std::to_string(i), "--give-up-after", "20"},
               r.dir / ("actor" + std::to_string(i) + ".log"));
}

// Starts the learner on a port of its own choosing (--listen 127.0.0.1:0) and waits for its
// --port-file, so that parallel tests never race for a port; r->port is then set.
pid_t StartLearner(RunFiles* r, long long steps, bool resume, const std::string& log,
                   int wait_for_actors = 0, int delay_ms = 0) {
  const fs::path port_file = r->dir / (log + ".port");
  fs::remove(port_file);
  std::vector<std::string> args = {Bin("cotrain-learner"),
                                   "--config",
                                   r->config.string(),
                                   "--listen",
                                   "127.0.0.1:0",
                                   "--port-file",
                                   port_file.string(),
                                   "--run-dir",
                                   (r->dir / "run").string(),
                                   "--steps",
                                   std::to_string(steps),
                                   "--wait-for-actors",
                                   std::to_string(wait_for_actors)};
  if (resume) args.push_back("--resume");
  if (delay_ms > 0) {
    args.push_back("--debug-train-delay-ms");
    args.push_back(std::to_string(delay_ms));
  }
  const pid_t pid = Spawn(args, r->dir / log);
  r->port = LearnerPort(port_file, pid, 60);
  return pid;
}

// An exception that escapes every handler still ends the process with one error line and exit 1,
// not an abort with a stack trace.
TEST(EndToEndTest, AnEscapedExceptionIsAnErrorLineAndExitOne) {
  const fs::path dir = TempDir("throw");
  const pid_t l =
      Spawn({Bin("cotrain-learner"), "--run-dir", (dir / "run").string(), "--debug-throw"},
            dir / "learner.log");
  ASSERT_GT(l, 0);
  EXPECT_EQ(WaitFor(l, 60), 1) << Slurp(dir / "learner.log");
  EXPECT_NE(Slurp(dir / "learner.log").find("cotrain-learner: internal error: --debug-throw"),
            std::string::npos)
      << Slurp(dir / "learner.log");
  fs::remove_all(dir);
}

TEST(EndToEndTest, LearnerAndTwoActorBinariesThenResume) {
  RunFiles r = PrepareRun("e2e");
  // The budget starts once both actors have registered (--wait-for-actors 2): however fast the
  // 16 iterations run, both actors take part in the run and get its Stop.
  const pid_t l = StartLearner(&r, 8192, false, "learner.log", /*wait_for_actors=*/2);
  ASSERT_GT(l, 0);
  ASSERT_GT(r.port, 0) << Slurp(r.dir / "learner.log");
  const pid_t a0 = StartActor(r, 0), a1 = StartActor(r, 1);
  ASSERT_GT(a0, 0);
  ASSERT_GT(a1, 0);
  EXPECT_EQ(WaitFor(l, 60), 0) << Slurp(r.dir / "learner.log");
  // Both actors exit 0: on Stop, or, when one arrives while the learner is stopping, because
  // the learner's grace period tells it the run finished (docs/service.md).
  for (const pid_t a : {a0, a1}) {
    const int code = WaitFor(a, 35);
    EXPECT_EQ(code, 0) << "actor exit " << code << "\n"
                       << Slurp(r.dir / "actor0.log") << Slurp(r.dir / "actor1.log");
  }
  EXPECT_TRUE(fs::exists(r.dir / "run" / "export" / "observer.pt"));
  EXPECT_TRUE(fs::exists(r.dir / "run" / "export" / "target.pt"));
  auto rows = ReadCsv(r.dir / "run" / "metrics.csv");
  ASSERT_GE(rows.size(), 17u);  // header + 16 iterations of 512 steps
  const size_t first = rows.size() - 1;
  const std::string log = Slurp(r.dir / "learner.log");
  EXPECT_NE(log.find("step budget reached"), std::string::npos) << log;
  EXPECT_NE(log.find("it 1 |"), std::string::npos) << log;
  const std::string marker = Slurp(r.dir / "run" / "BUDGET_REACHED");
  EXPECT_NE(marker.find("rank 0 of 1, iteration 16, env_steps "), std::string::npos) << marker;

  // Resume with a larger budget: continues the iterations, appends to metrics.csv.
  const pid_t l2 = StartLearner(&r, 10240, true, "learner2.log", /*wait_for_actors=*/1);
  ASSERT_GT(r.port, 0) << Slurp(r.dir / "learner2.log");
  const pid_t a2 = StartActor(r, 2);
  EXPECT_EQ(WaitFor(l2, 60), 0) << Slurp(r.dir / "learner2.log");
  EXPECT_EQ(WaitFor(a2, 35), 0) << Slurp(r.dir / "actor2.log");
  const std::string log2 = Slurp(r.dir / "learner2.log");
  EXPECT_NE(log2.find("resumed from"), std::string::npos) << log2;
  rows = ReadCsv(r.dir / "run" / "metrics.csv");
  EXPECT_GE(rows.size(), first + 1 + 4);
  EXPECT_EQ(std::stoll(rows[first + 1][0]), std::stoll(rows[first][0]) + 1);  // iteration continues
  fs::remove_all(r.dir);
}

TEST(EndToEndTest, AnActorKilledMidRunDoesNotStopTraining) {
  RunFiles r = PrepareRun("kill");
  // 80 iterations of at least 50 ms (a deliberately slow learner): still training when the kill
  // lands, two iterations after both actors registered.
  const pid_t l = StartLearner(&r, 40960, false, "learner.log", /*wait_for_actors=*/2, 50);
  ASSERT_GT(r.port, 0) << Slurp(r.dir / "learner.log");
  const pid_t a0 = StartActor(r, 0), a1 = StartActor(r, 1);
  ASSERT_TRUE(WaitUntil(
      [&] {
        return ReadCsv(r.dir / "run" / "metrics.csv").size() >= 3 &&
               Slurp(r.dir / "learner.log").find("registered as actor-2") != std::string::npos;
      },
      60))
      << Slurp(r.dir / "learner.log");
  kill(a1, SIGKILL);
  EXPECT_EQ(WaitFor(a1, 5), 128 + SIGKILL);
  // Hang guards, not speed targets: the run takes ~5 s alone but >60 s at load average ~30.
  EXPECT_EQ(WaitFor(l, 240), 0) << Slurp(r.dir / "learner.log");
  EXPECT_EQ(WaitFor(a0, 30), 0) << Slurp(r.dir / "actor0.log");
  const std::string log = Slurp(r.dir / "learner.log");
  EXPECT_NE(log.find("1 actor sessions ended before the stop"), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(r.dir / "run" / "export" / "target.pt"));
  fs::remove_all(r.dir);
}

TEST(EndToEndTest, SigtermCheckpointsStopsActorsAndExitsZero) {
  RunFiles r = PrepareRun("term");
  const pid_t l = StartLearner(&r, 10000000, false, "learner.log");
  ASSERT_GT(r.port, 0) << Slurp(r.dir / "learner.log");
  const pid_t a0 = StartActor(r, 0);
  ASSERT_TRUE(WaitUntil([&] { return ReadCsv(r.dir / "run" / "metrics.csv").size() >= 2; }, 60))
      << Slurp(r.dir / "learner.log");
  kill(l, SIGTERM);
  EXPECT_EQ(WaitFor(l, 30), 0) << Slurp(r.dir / "learner.log");
  EXPECT_EQ(WaitFor(a0, 10), 0) << Slurp(r.dir / "actor0.log");
  EXPECT_TRUE(fs::exists(r.dir / "run" / "checkpoints"));
  EXPECT_FALSE(fs::exists(r.dir / "run" / "export"));
  EXPECT_FALSE(fs::exists(r.dir / "run" / "BUDGET_REACHED"));  // interrupted, not done
  fs::remove_all(r.dir);
}

// An actor with a token and no --tls-ca warns once for each learner address that is not loopback
// (by common/util/host_port.h's rule: localhost and [::1] are, a name beginning with "127." is
// not), and for no other.
TEST(ActorTokenWarning, NamesExactlyTheAddressesTheTokenLeavesTheHostFor) {
  const fs::path dir =
      fs::temp_directory_path() / ("cotrain_token_warning_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path token = dir / "token";
  std::ofstream(token) << "s3cret-token-for-the-test\n";
  fs::permissions(token, fs::perms::owner_read | fs::perms::owner_write);
  const fs::path log = dir / "actor.log";
  // Nothing listens on port 9 of these: the actor gives up (exit 3) after 0.2 s.
  const pid_t pid =
      testproc::Spawn({Bin("cotrain-actor"), "--learner",
                       "127.0.0.2:9,localhost:9,[::1]:9,192.0.2.1:9,127.example.invalid:9",
                       "--token-file", token.string(), "--give-up-after", "0.2", "--seed", "1"},
                      log);
  ASSERT_GT(pid, 0);
  EXPECT_EQ(testproc::WaitFor(pid, 60), 3) << testproc::Slurp(log);
  const std::string text = testproc::Slurp(log);
  EXPECT_EQ(testproc::Count(text, "in plaintext (no --tls-ca)"), 2u) << text;
  EXPECT_EQ(testproc::Count(text, "the token goes to 192.0.2.1:9 in plaintext"), 1u) << text;
  // A host name that merely begins with "127." is not loopback.
  EXPECT_EQ(testproc::Count(text, "the token goes to 127.example.invalid:9 in plaintext"), 1u)
      << text;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cotrain
