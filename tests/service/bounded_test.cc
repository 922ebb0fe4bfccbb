// Bounded resources: a learner throttled with --debug-train-delay-ms and 8
// cotrain-actor processes that could sample ~100x faster than it trains. The learner's memory must
// plateau once its rollout queue is full, and the actors must wait (flow control) instead of
// sampling ahead: what they sent is what the learner took in, plus at most one unacknowledged
// fragment each still in flight at the stop.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <regex>

#include "common/config/config.h"
#include "tests/testing/process.h"

namespace cotrain {
namespace {

using namespace testproc;  // NOLINT: test helpers

constexpr int kActors = 8;
constexpr int kEnvs = 64;              // per actor; a fragment is 64 x 64 env steps (~0.4 MiB)
constexpr int kDelayMs = 300;          // learner sleep after every iteration
constexpr int kWindowIterations = 30;  // RSS sampled over this many iterations after the fill
constexpr long long kMaxGrowthKb = 48 * 1024;  // allowed RSS growth after the queue filled

Config BoundedConfig() {
  Config c;
  c.train.fragment_length = 64;
  c.train.total_steps = 100000000;  // stopped by SIGTERM
  c.train.checkpoint_every = 1000;
  c.train.num_threads = 1;
  c.ppo.train_batch_size = kEnvs * 64;  // one fragment per iteration
  c.ppo.sgd_minibatch_size = 1024;
  c.ppo.num_sgd_iter = 1;
  c.service.rollout_queue_fragments = 2;
  c.service.max_unacked_fragments = 1;
  return c;
}

long long Sum(const std::string& text, const std::regex& re) {
  long long total = 0;
  for (std::sregex_iterator it(text.begin(), text.end(), re), end; it != end; ++it)
    total += std::stoll((*it)[1].str());
  return total;
}

TEST(BoundedTest, SlowLearnerWithEightActorsKeepsMemoryFlat) {
  const fs::path dir = TempDir("bounded");
  const fs::path config = dir / "config.yaml";
  std::ofstream(config) << DumpConfig(BoundedConfig());
  const pid_t learner =
      Spawn({Bin("cotrain-learner"), "--config", config.string(), "--listen", "127.0.0.1:0",
             "--port-file", (dir / "port").string(), "--run-dir", (dir / "run").string(),
             "--debug-train-delay-ms", std::to_string(kDelayMs)},
            dir / "learner.log");
  ASSERT_GT(learner, 0);
  const int port = LearnerPort(dir / "port", learner, 60);
  ASSERT_GT(port, 0) << Slurp(dir / "learner.log");
  const std::string addr = "127.0.0.1:" + std::to_string(port);
  std::vector<pid_t> actors;
  for (int i = 0; i < kActors; ++i) {
    actors.push_back(
        Spawn({Bin("cotrain-actor"), "--learner", addr, "--envs", std::to_string(kEnvs), "--seed",
               std::to_string(i), "--give-up-after", "30"},
              dir / ("actor" + std::to_string(i) + ".log")));
    ASSERT_GT(actors.back(), 0);
  }

  // The queue is full once all actors are registered and an iteration reports a full queue.
  const auto queue_filled = [&] {
    if (Slurp(dir / "learner.log").find("registered as actor-" + std::to_string(kActors)) ==
        std::string::npos) {
      return false;
    }
    const auto rows = ReadCsv(dir / "run" / "metrics.csv");
    const int q = rows.empty() ? -1 : Column(rows[0], "queue");
    const int s = rows.empty() ? -1 : Column(rows[0], "sessions");
    return q >= 0 && s >= 0 && rows.size() >= 2 && rows.back().size() > static_cast<size_t>(q) &&
           std::stod(rows.back()[s]) >= kActors &&
           std::stod(rows.back()[q]) >= BoundedConfig().service.rollout_queue_fragments;
  };
  bool filled = false;
  WaitUntil([&] { return (filled = queue_filled()) || Poll(learner) != -1; }, 45);
  ASSERT_TRUE(filled) << Slurp(dir / "learner.log");
  const long long rss_at_fill = ProcStatusKb(learner, "VmRSS");
  ASSERT_GT(rss_at_fill, 0);
  long long peak = rss_at_fill;
  const size_t rows_at_fill = ReadCsv(dir / "run" / "metrics.csv").size();
  // A window of iterations, not of seconds: on a busy machine it just takes longer (the bound is
  // a hang guard).
  EXPECT_TRUE(WaitUntil(
      [&] {
        peak = std::max(peak, ProcStatusKb(learner, "VmRSS"));
        return ReadCsv(dir / "run" / "metrics.csv").size() >= rows_at_fill + kWindowIterations;
      },
      300));
  const long long hwm = ProcStatusKb(learner, "VmHWM");
  const size_t rows_at_end = ReadCsv(dir / "run" / "metrics.csv").size();
  std::printf(
      "learner VmRSS when the queue filled %.1f MiB, peak over the next %d iterations %.1f MiB, "
      "VmHWM %.1f MiB; %zu iterations\n",
      rss_at_fill / 1024.0, kWindowIterations, peak / 1024.0, hwm / 1024.0, rows_at_end - 1);
  RecordProperty("rss_at_fill_kb", std::to_string(rss_at_fill));
  RecordProperty("rss_peak_kb", std::to_string(peak));
  RecordProperty("vm_hwm_kb", std::to_string(hwm));
  EXPECT_LE(peak - rss_at_fill, kMaxGrowthKb) << "learner memory grows with a full queue";

  ASSERT_EQ(kill(learner, SIGTERM), 0);
  EXPECT_EQ(WaitFor(learner, 30), 0) << Slurp(dir / "learner.log");
  std::string actor_logs;
  for (int i = 0; i < kActors; ++i) {
    EXPECT_EQ(WaitFor(actors[i], 30), 0) << Slurp(dir / ("actor" + std::to_string(i) + ".log"));
    actor_logs += Slurp(dir / ("actor" + std::to_string(i) + ".log"));
  }
  const std::string log = Slurp(dir / "learner.log");
  std::smatch m;
  ASSERT_TRUE(std::regex_search(log, m, std::regex(R"(received (\d+) fragments)"))) << log;
  const long long received = std::stoll(m[1].str());
  ASSERT_TRUE(std::regex_search(log, m, std::regex(R"((\d+) fragments discarded)"))) << log;
  const long long discarded = std::stoll(m[1].str());
  const long long sent = Sum(actor_logs, std::regex(R"(actor exits \d+: (\d+) fragments)"));
  std::printf(
      "actors sent %lld fragments, the learner took %lld off its queue and discarded %lld "
      "at the stop\n",
      sent, received, discarded);
  EXPECT_GT(received, 0);
  // Flow control: at most one unacknowledged fragment per actor was in flight at the stop.
  EXPECT_GE(sent, received + discarded);
  EXPECT_LE(sent - (received + discarded), kActors * BoundedConfig().service.max_unacked_fragments);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cotrain
