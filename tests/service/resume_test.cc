// Learner crash and resume with the binaries: cotrain-learner is killed with
// SIGKILL mid-run and restarted with --resume while the same two cotrain-actor processes keep
// running; they reconnect by themselves, every counter continues and the run ends at the budget.
// Then the newest checkpoints are damaged (a truncated file, a missing COMPLETE marker) and a
// second resume skips them; a run dir without a loadable checkpoint is a clear error.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "common/config/config.h"
#include "tests/testing/configs.h"
#include "tests/testing/process.h"

namespace cotrain {
namespace {

using namespace testproc;  // NOLINT: test helpers

constexpr long long kBudget = 12288;  // 24 iterations of 512 env steps
constexpr int kCheckpointEvery = 2;   // iterations
constexpr int kDelayMs = 40;          // --debug-train-delay-ms: the kill lands mid-run

Config ResumeConfig() {
  Config c = testing::TinyServiceConfig(kBudget);
  c.train.checkpoint_every = kCheckpointEvery;
  return c;
}

struct RunFiles {
  fs::path dir;
  fs::path run;
  fs::path config;
  int port = 0;
};

RunFiles PrepareRun(const std::string& name) {
  RunFiles r;
  r.dir = TempDir("resume_" + name);
  r.run = r.dir / "run";
  r.config = r.dir / "config.yaml";
  std::ofstream(r.config) << DumpConfig(ResumeConfig());
  return r;
}

// The first learner of a run picks its port (--listen 127.0.0.1:0, read back from --port-file);
// later learners of the run listen on that same port, where the running actors keep retrying.
// Training starts once `wait_for_actors` actors have registered.
pid_t StartLearner(RunFiles* r, long long steps, bool resume, const std::string& log,
                   int delay_ms = kDelayMs, int wait_for_actors = 0) {
  const fs::path port_file = r->dir / (log + ".port");
  std::vector<std::string> args = {Bin("cotrain-learner"),
                                   "--config",
                                   r->config.string(),
                                   "--listen",
                                   "127.0.0.1:" + std::to_string(r->port),
                                   "--port-file",
                                   port_file.string(),
                                   "--run-dir",
                                   r->run.string(),
                                   "--steps",
                                   std::to_string(steps),
                                   "--debug-train-delay-ms",
                                   std::to_string(delay_ms),
                                   "--wait-for-actors",
                                   std::to_string(wait_for_actors)};
  if (resume) args.push_back("--resume");
  const pid_t pid = Spawn(args, r->dir / log);
  if (r->port == 0) r->port = std::max(0, LearnerPort(port_file, pid, 60));
  return pid;
}

pid_t StartActor(const RunFiles& r, int i) {
  return Spawn({Bin("cotrain-actor"), "--learner", "127.0.0.1:" + std::to_string(r.port), "--envs",
                "16", "--seed", std::to_string(i), "--give-up-after", "30"},
               r.dir / ("actor" + std::to_string(i) + ".log"));
}

fs::path Ckpt(const RunFiles& r, int iteration) {
  char name[32];
  std::snprintf(name, sizeof name, "ckpt-%08d", iteration);
  return r.run / "checkpoints" / name;
}

// Checks metrics.csv: one row per iteration 1..N in order, version == iteration, env_steps and
// elapsed_s increasing. Returns the rows (header first).
std::vector<std::vector<std::string>> CheckMetrics(const RunFiles& r) {
  const auto rows = ReadCsv(r.run / "metrics.csv");
  EXPECT_GE(rows.size(), 2u);
  if (rows.size() < 2) return rows;
  const int it = Column(rows[0], "iteration"), steps = Column(rows[0], "env_steps");
  const int version = Column(rows[0], "version"), elapsed = Column(rows[0], "elapsed_s");
  EXPECT_EQ(it, 0);
  EXPECT_GE(steps, 0);
  EXPECT_GE(version, 0);
  EXPECT_GE(elapsed, 0);
  for (size_t i = 1; i < rows.size(); ++i) {
    EXPECT_EQ(std::stoll(rows[i][it]), static_cast<long long>(i)) << "row " << i;
    EXPECT_EQ(std::stoll(rows[i][version]), static_cast<long long>(i)) << "row " << i;
    if (i > 1) {
      EXPECT_GT(std::stoll(rows[i][steps]), std::stoll(rows[i - 1][steps])) << "row " << i;
      EXPECT_GE(std::stod(rows[i][elapsed]), std::stod(rows[i - 1][elapsed])) << "row " << i;
    }
  }
  return rows;
}

nlohmann::json State(const fs::path& ckpt) {
  std::ifstream in(ckpt / "state.json");
  return nlohmann::json::parse(in);
}

// The iteration of the checkpoint a resumed learner names in "resumed from .../ckpt-N".
long long ResumedIteration(const std::string& log) {
  const size_t at = log.find("resumed from ");
  if (at == std::string::npos) return -1;
  const size_t c = log.find("ckpt-", at);
  return c == std::string::npos ? -1 : std::atoll(log.c_str() + c + 5);
}

TEST(ResumeTest, KillNineMidRunThenResumeWithTheSameActors) {
  RunFiles r = PrepareRun("kill9");
  const pid_t learner = StartLearner(&r, kBudget, false, "learner1.log");
  ASSERT_GT(learner, 0);
  ASSERT_GT(r.port, 0) << Slurp(r.dir / "learner1.log");
  const pid_t actors[2] = {StartActor(r, 1), StartActor(r, 2)};
  ASSERT_GT(actors[0], 0);
  ASSERT_GT(actors[1], 0);

  // Kill at about half the budget: once the checkpoint of iteration 10 (of 24) is complete.
  const fs::path half = Ckpt(r, 10) / "COMPLETE";
  WaitUntil([&] { return fs::exists(half) || Poll(learner) != -1; }, 40);
  ASSERT_TRUE(fs::exists(half)) << Slurp(r.dir / "learner1.log");
  // Some work after the checkpoint: the rows of iteration 11 and later are lost with the kill.
  EXPECT_TRUE(WaitUntil([&] { return ReadCsv(r.run / "metrics.csv").size() >= 12; }, 30));
  ASSERT_EQ(kill(learner, SIGKILL), 0);
  EXPECT_EQ(WaitFor(learner, 10), 128 + SIGKILL);
  const auto before = ReadCsv(r.run / "metrics.csv");
  ASSERT_GE(before.size(), 11u);
  const long long last_before = std::stoll(before.back()[0]);
  EXPECT_LT(last_before, kBudget / 512) << "the kill must land before the budget";

  // The actors stay up on their own while no learner is there: each notices the lost session
  // and keeps retrying.
  for (int i = 0; i < 2; ++i) {
    const fs::path log = r.dir / ("actor" + std::to_string(i + 1) + ".log");
    EXPECT_TRUE(
        WaitUntil([&] { return Slurp(log).find("not reachable") != std::string::npos; }, 30))
        << Slurp(log);
    EXPECT_EQ(Poll(actors[i]), -1) << Slurp(log);
  }

  // The resumed learner trains once both actors have registered with it again.
  const pid_t learner2 = StartLearner(&r, kBudget, true, "learner2.log", 0, /*wait_for_actors=*/2);
  ASSERT_GT(learner2, 0);
  EXPECT_EQ(WaitFor(learner2, 60), 0) << Slurp(r.dir / "learner2.log");
  for (int i = 0; i < 2; ++i) {
    const std::string log = r.dir / ("actor" + std::to_string(i + 1) + ".log");
    EXPECT_EQ(WaitFor(actors[i], 30), 0) << Slurp(log);  // the same processes, stopped by Stop
    const std::string text = Slurp(log);
    // It reached the second learner by itself: registered with it (one session per learner
    // process), or, if it came back only after the budget was reached, was told that the run has
    // finished (the stop grace period) and exited 0 all the same.
    EXPECT_TRUE(Count(text, "registered as") >= 2u ||
                text.find("the learner's run has finished") != std::string::npos)
        << text;
  }

  const std::string log2 = Slurp(r.dir / "learner2.log");
  EXPECT_NE(log2.find("step budget reached"), std::string::npos) << log2;
  const long long resumed = ResumedIteration(log2);
  EXPECT_GE(resumed, 10) << log2;
  EXPECT_LE(resumed, last_before);
  EXPECT_LE(last_before - resumed, kCheckpointEvery) << "at most one checkpoint interval lost";
  if (last_before > resumed) {
    EXPECT_NE(log2.find("removed " + std::to_string(last_before - resumed) + " metrics.csv rows"),
              std::string::npos)
        << log2;
  }

  const auto rows = CheckMetrics(r);  // appended after the resumed iteration, no gap, no repeat
  ASSERT_GE(rows.size(), 2u);
  const int steps_col = Column(rows[0], "env_steps");
  EXPECT_GE(std::stoll(rows.back()[steps_col]), kBudget);
  EXPECT_LT(std::stoll(rows.back()[steps_col]), kBudget + 512);  // ends at the same budget
  // The earlier process's rows up to the checkpoint are kept as they were.
  for (long long i = 1; i <= resumed; ++i) EXPECT_EQ(rows[i], before[i]) << "row " << i;

  // The final checkpoint carries the totals, the service counters included.
  const long long final_it = std::stoll(rows.back()[0]);
  const nlohmann::json st = State(Ckpt(r, static_cast<int>(final_it)));
  EXPECT_EQ(st["counters"]["iterations"].get<long long>(), final_it);
  EXPECT_GE(st["counters"]["env_steps"].get<long long>(), kBudget);
  EXPECT_EQ(st["version"].get<long long>(), final_it);
  ASSERT_TRUE(st.contains("extra")) << st.dump();
  const int dropped_col = Column(rows[0], "dropped_steps");
  ASSERT_GE(dropped_col, 0);
  EXPECT_EQ(st["extra"]["dropped_steps"].get<long long>(), std::stoll(rows.back()[dropped_col]));
  // At the budget nothing is left in a batch: every env step the learner took off its queue (in
  // the processes whose work the checkpoint holds) was trained or dropped for policy lag.
  EXPECT_EQ(
      st["extra"]["received_steps"].get<long long>(),
      st["counters"]["env_steps"].get<long long>() + st["extra"]["dropped_steps"].get<long long>())
      << st.dump();
  EXPECT_TRUE(fs::exists(r.run / "export" / "observer.pt"));
  EXPECT_TRUE(fs::exists(r.run / "export" / "target.pt"));
  const pid_t exporter = Spawn({Bin("cotrain"), "export", "--checkpoint", r.run.string(),
                                "--out-dir", (r.dir / "export2").string()},
                               r.dir / "export.log");
  EXPECT_EQ(WaitFor(exporter, 60), 0) << Slurp(r.dir / "export.log");
  EXPECT_TRUE(fs::exists(r.dir / "export2" / "observer.pt")) << Slurp(r.dir / "export.log");

  // Damage the two newest checkpoints: truncate a file of the newest (its marker records the
  // size) and remove the marker of the one before. A resume with a larger budget skips both with
  // a warning and continues from the third newest.
  const fs::path newest = Ckpt(r, static_cast<int>(final_it));
  const long long second_it = (final_it - 1) / kCheckpointEvery * kCheckpointEvery;
  const fs::path second = Ckpt(r, static_cast<int>(second_it));
  const long long third_it = second_it - kCheckpointEvery;
  ASSERT_TRUE(fs::exists(second / "COMPLETE"));
  fs::resize_file(newest / "observer_model.pt", fs::file_size(newest / "observer_model.pt") / 2);
  fs::remove(second / "COMPLETE");
  const pid_t a3 = StartActor(r, 3);
  const pid_t learner3 = StartLearner(&r, kBudget + 1024, true, "learner3.log", 0, 1);
  EXPECT_EQ(WaitFor(learner3, 60), 0) << Slurp(r.dir / "learner3.log");
  EXPECT_EQ(WaitFor(a3, 30), 0) << Slurp(r.dir / "actor3.log");
  const std::string log3 = Slurp(r.dir / "learner3.log");
  EXPECT_NE(log3.find(newest.string() + "': observer_model.pt has"), std::string::npos) << log3;
  EXPECT_NE(log3.find(second.string() + "' is partial"), std::string::npos) << log3;
  EXPECT_EQ(ResumedIteration(log3), third_it) << log3;
  const auto rows3 = CheckMetrics(r);
  EXPECT_GE(std::stoll(rows3.back()[steps_col]), kBudget + 1024);
  fs::remove_all(r.dir);
}

TEST(ResumeTest, NoLoadableCheckpointIsAClearError) {
  RunFiles r = PrepareRun("none");
  // An empty run dir.
  fs::create_directories(r.run);
  const pid_t l1 = StartLearner(&r, kBudget, true, "empty.log");
  EXPECT_EQ(WaitFor(l1, 60), 1) << Slurp(r.dir / "empty.log");
  const std::string empty = Slurp(r.dir / "empty.log");
  EXPECT_NE(empty.find("no checkpoint in"), std::string::npos) << empty;
  EXPECT_NE(empty.find("start without --resume"), std::string::npos) << empty;
  EXPECT_FALSE(fs::exists(r.run / "metrics.csv"));

  // Only a checkpoint whose files are garbage (its marker, of the old name-only form, passes the
  // completeness check; loading fails).
  const fs::path ck = Ckpt(r, 2);
  fs::create_directories(ck);
  for (const char* f : {"observer_model.pt", "observer_optim.pt", "target_model.pt",
                        "target_optim.pt", "state.json"}) {
    std::ofstream(ck / f) << "garbage";
  }
  std::ofstream(ck / "config.yaml") << DumpConfig(ResumeConfig());
  std::ofstream(ck / "COMPLETE") << "ckpt-00000002\n";
  const pid_t l2 = StartLearner(&r, kBudget, true, "corrupt.log");
  EXPECT_EQ(WaitFor(l2, 60), 1) << Slurp(r.dir / "corrupt.log");
  const std::string corrupt = Slurp(r.dir / "corrupt.log");
  EXPECT_NE(corrupt.find("no loadable checkpoint"), std::string::npos) << corrupt;
  EXPECT_NE(corrupt.find("skipping " + ck.string()), std::string::npos) << corrupt;
  fs::remove_all(r.dir);
}

}  // namespace
}  // namespace cotrain
