// Learner ranks with the binaries: two cotrain-learner ranks (--world-size 2) with one
// cotrain-actor each train one run to its budget, rank 0 keeping the run's files; a rank killed
// with SIGKILL mid-run stops the other with an error naming it, and --resume on both ranks then
// finishes the run from rank 0's checkpoint.
#include <gtest/gtest.h>

#include "common/config/config.h"
#include "learner/gloo_group.h"
#include "tests/testing/configs.h"
#include "tests/testing/process.h"

namespace cotrain {
namespace {

using namespace testproc;  // NOLINT: test helpers

constexpr long long kBudget = 16384;  // 32 iterations of 512 env steps over both ranks

struct Ranks {
  fs::path dir;
  fs::path config;
  int rendezvous = 0;
  pid_t learner[2] = {-1, -1};
  pid_t actor[2] = {-1, -1};
  int port[2] = {0, 0};

  fs::path RunDir(int r) const { return r == 0 ? dir / "run" : dir / "run" / "rank-1"; }
  fs::path Log(int r) const { return dir / ("rank" + std::to_string(r) + ".log"); }
};

Ranks Prepare(const std::string& name, int checkpoint_every) {
  Ranks k;
  k.dir = TempDir("ranks_" + name);
  k.config = k.dir / "config.yaml";
  Config c = testing::TinyServiceConfig(kBudget);
  c.train.checkpoint_every = checkpoint_every;
  std::ofstream(k.config) << DumpConfig(c);
  k.rendezvous = FreeLoopbackPort();
  return k;
}

// Starts both ranks (and, the first time, one actor per rank on the port it reports; with
// `actor_of_rank_1` false none for rank 1).
void Start(Ranks* k, bool resume, int delay_ms, int group_timeout_s = 20,
           bool actor_of_rank_1 = true) {
  for (int r = 0; r < 2; ++r) {
    const fs::path port_file = k->dir / ("rank" + std::to_string(r) + ".port");
    fs::remove(port_file);
    std::vector<std::string> args = {Bin("cotrain-learner"),
                                     "--config",
                                     k->config.string(),
                                     "--listen",
                                     "127.0.0.1:" + std::to_string(k->port[r]),
                                     "--port-file",
                                     port_file.string(),
                                     "--run-dir",
                                     k->RunDir(r).string(),
                                     "--world-size",
                                     "2",
                                     "--rank",
                                     std::to_string(r),
                                     "--rendezvous",
                                     "127.0.0.1:" + std::to_string(k->rendezvous),
                                     "--group-timeout",
                                     std::to_string(group_timeout_s),
                                     "--threads",
                                     "1",
                                     "--debug-train-delay-ms",
                                     std::to_string(delay_ms)};
    if (resume) args.push_back("--resume");
    k->learner[r] = Spawn(args, k->Log(r));
    ASSERT_GT(k->learner[r], 0);
  }
  for (int r = 0; r < 2; ++r) {
    const fs::path port_file = k->dir / ("rank" + std::to_string(r) + ".port");
    const int port = LearnerPort(port_file, k->learner[r], 60);
    // Both logs: a rank that did not come up is often the other's doing.
    ASSERT_GT(port, 0) << Slurp(k->Log(r)) << "--- the other rank's log:\n" << Slurp(k->Log(1 - r));
    if (k->port[r] == 0) k->port[r] = port;
    // A running actor reconnects by itself; one whose rank stopped it (an error ends a learner's
    // sessions with Stop) is started again.
    if (k->actor[r] > 0 && Poll(k->actor[r]) == -1) continue;
    if (r == 1 && !actor_of_rank_1) continue;
    k->actor[r] = Spawn({Bin("cotrain-actor"), "--learner", "127.0.0.1:" + std::to_string(port),
                         "--envs", "16", "--seed", std::to_string(r + 1), "--give-up-after", "30"},
                        k->dir / ("actor" + std::to_string(r) + ".log"));
  }
}

long long LastEnvSteps(const fs::path& metrics, int* ranks_column_value) {
  const auto rows = ReadCsv(metrics);
  if (rows.size() < 2) return -1;
  const int steps = Column(rows[0], "env_steps"), ranks = Column(rows[0], "ranks");
  if (ranks_column_value) *ranks_column_value = ranks < 0 ? -1 : std::stoi(rows.back()[ranks]);
  return steps < 0 ? -1 : std::stoll(rows.back()[steps]);
}

TEST(LearnerRanksTest, TwoRanksTrainOneRunToTheBudgetAndRankZeroKeepsIt) {
  Ranks k = Prepare("budget", 100);
  ASSERT_NO_FATAL_FAILURE(Start(&k, false, 0));
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(WaitFor(k.learner[r], 180), 0) << Slurp(k.Log(r));
  }
  for (int r = 0; r < 2; ++r) EXPECT_EQ(WaitFor(k.actor[r], 60), 0);
  int ranks = 0;
  EXPECT_GE(LastEnvSteps(k.RunDir(0) / "metrics.csv", &ranks), kBudget);
  EXPECT_EQ(ranks, 2);
  EXPECT_TRUE(fs::exists(k.RunDir(0) / "checkpoints"));
  EXPECT_FALSE(fs::exists(k.RunDir(1) / "metrics.csv"));  // one run, kept by rank 0 alone
  EXPECT_FALSE(fs::exists(k.RunDir(1) / "checkpoints"));
  // Every rank marks the budget (docker/learner-entrypoint.sh makes DONE of it), naming itself.
  EXPECT_NE(Slurp(k.RunDir(0) / "BUDGET_REACHED").find("rank 0 of 2"), std::string::npos);
  EXPECT_NE(Slurp(k.RunDir(1) / "BUDGET_REACHED").find("rank 1 of 2"), std::string::npos);
  const std::string log0 = Slurp(k.Log(0)), log1 = Slurp(k.Log(1));
  EXPECT_NE(log0.find("learner rank 0 of 2: group connected"), std::string::npos) << log0;
  EXPECT_NE(log0.find("s in the group's collectives"), std::string::npos) << log0;
  EXPECT_NE(log1.find("learner rank 1 of 2: group connected"), std::string::npos) << log1;
  EXPECT_EQ(log0.find("differ from rank 0"), std::string::npos) << log0;
}

TEST(LearnerRanksTest, AKilledRankStopsTheOtherByNameAndResumeFinishesTheRun) {
  Ranks k = Prepare("kill", 2);
  ASSERT_NO_FATAL_FAILURE(Start(&k, false, 40));
  ASSERT_TRUE(WaitUntil(
      [&] {
        const auto rows = ReadCsv(k.RunDir(0) / "metrics.csv");
        return rows.size() >= 6 || Exited(k.learner[0]);
      },
      120))
      << Slurp(k.Log(0));
  ASSERT_FALSE(Exited(k.learner[0])) << Slurp(k.Log(0));
  kill(k.learner[1], SIGKILL);
  EXPECT_EQ(WaitFor(k.learner[1], 30), 128 + SIGKILL);
  const int rc0 = WaitFor(k.learner[0], 60);  // group timeout 20 s at the most
  const std::string log0 = Slurp(k.Log(0));
  EXPECT_EQ(rc0, 1) << log0;
  EXPECT_NE(log0.find("rank 1 has exited, crashed or not answered"), std::string::npos) << log0;
  EXPECT_NE(log0.find("--resume"), std::string::npos) << log0;
  const long long before = LastEnvSteps(k.RunDir(0) / "metrics.csv", nullptr);
  ASSERT_GT(before, 0);
  ASSERT_LT(before, kBudget);
  for (int r = 0; r < 2; ++r) EXPECT_FALSE(fs::exists(k.RunDir(r) / "BUDGET_REACHED")) << r;

  k.rendezvous = FreeLoopbackPort();  // the dead group's port may linger in TIME_WAIT
  ASSERT_NO_FATAL_FAILURE(Start(&k, true, 0));
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(WaitFor(k.learner[r], 180), 0) << Slurp(k.Log(r));
  }
  for (int r = 0; r < 2; ++r) EXPECT_EQ(WaitFor(k.actor[r], 60), 0);
  const std::string resumed = Slurp(k.Log(0));
  EXPECT_NE(resumed.find("resumed from "), std::string::npos) << resumed;
  EXPECT_GE(LastEnvSteps(k.RunDir(0) / "metrics.csv", nullptr), kBudget);
  for (int r = 0; r < 2; ++r) EXPECT_TRUE(fs::exists(k.RunDir(r) / "BUDGET_REACHED")) << r;
}

// A rank without actors would hold the group up in every update: after 3/4 of --group-timeout
// it stops, naming the cause, and the other rank stops too with an error (not exit 0, not a hang).
// The timeout is also the ranks' start-up window (every rank must start within it of the
// others): 12 s, not less, so that a rank slowed by a loaded machine still meets the group.
TEST(LearnerRanksTest, ARankWithoutActorsStopsTheGroupWithAnErrorNamingTheCause) {
  Ranks k = Prepare("no_actors", 100);
  ASSERT_NO_FATAL_FAILURE(Start(&k, false, 0, /*group_timeout_s=*/12, /*actor_of_rank_1=*/false));
  const int rc1 = WaitFor(k.learner[1], 60);
  const int rc0 = WaitFor(k.learner[0], 30);
  const std::string log0 = Slurp(k.Log(0)), log1 = Slurp(k.Log(1));
  EXPECT_EQ(rc1, 1) << log1;
  EXPECT_NE(log1.find("learner rank 1: no fragment from any actor for 9 s"), std::string::npos)
      << log1;
  EXPECT_NE(log1.find("every rank needs actors of its own"), std::string::npos) << log1;
  EXPECT_EQ(rc0, 1) << log0;
  EXPECT_NE(log0.find("another learner rank stopped on an error"), std::string::npos) << log0;
  EXPECT_EQ(WaitFor(k.actor[0], 60), 0);  // told to stop by rank 0
}

}  // namespace
}  // namespace cotrain
