// Checkpoints: round trip, resume continues counters and determinism, partial saves, mismatches.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "actor/sampler.h"
#include "common/nn/checkpoint_files.h"
#include "common/nn/checkpoint_layout.h"
#include "common/nn/torch_policy.h"
#include "common/policy/policy.h"
#include "learner/co_trainer.h"
#include "tests/testing/configs.h"

namespace cotrain {
namespace {

namespace fs = std::filesystem;

Config SmallConfig() { return testing::SmallTrainingConfig(11, 16, 128); }

fs::path TempDir(const std::string& name) {
  fs::path p =
      fs::temp_directory_path() / ("cotrain_ckpt_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::vector<Fragment> SampleBatch(Sampler& s, int n) {
  std::vector<Fragment> b(n);
  for (auto& f : b) s.Sample(&f);
  return b;
}

void ExpectSameWeights(const PolicyWeights& a, const PolicyWeights& b) {
  EXPECT_EQ(a.version, b.version);
  for (int k = 0; k < kNumAgents; ++k) {
    ASSERT_EQ(a.agents[k].size(), b.agents[k].size());
    for (size_t i = 0; i < a.agents[k].size(); ++i) {
      EXPECT_EQ(a.agents[k][i].name, b.agents[k][i].name);
      EXPECT_EQ(a.agents[k][i].data, b.agents[k][i].data) << a.agents[k][i].name;
    }
  }
}

TEST(Checkpoint, RoundTripRestoresEverythingAndTrainingContinuesIdentically) {
  Config cfg = SmallConfig();
  cfg.ppo.value_normalization = true;  // the critics' statistics are part of the state
  const fs::path run = TempDir("roundtrip");
  Sampler sampler(cfg, 8, 3);
  CoTrainer a(cfg);
  a.Train(SampleBatch(sampler, 1));
  a.Train(SampleBatch(sampler, 1));
  ASSERT_TRUE(a.SaveCheckpoint(run.string()).ok());
  Result<std::string> latest = LatestCheckpointDir(run.string());
  ASSERT_TRUE(latest.ok()) << latest.status().message();
  EXPECT_EQ(fs::path(*latest).filename().string(), CheckpointDirName(2));

  Config other = cfg;
  other.seed = 999;  // different initialisation and streams: all must come from the checkpoint
  CoTrainer b(other);
  ASSERT_TRUE(b.LoadCheckpoint(*latest).ok());
  ExpectSameWeights(a.Weights(), b.Weights());
  EXPECT_EQ(b.version(), 2);
  EXPECT_EQ(b.counters().iterations, 2);
  EXPECT_EQ(b.counters().env_steps, a.counters().env_steps);
  EXPECT_EQ(b.counters().episodes, a.counters().episodes);
  for (int k = 0; k < kNumAgents; ++k) {
    const AgentId id = static_cast<AgentId>(k);
    EXPECT_EQ(a.learner(id).kl_coeff(), b.learner(id).kl_coeff());
    EXPECT_EQ(a.learner(id).adam().step, b.learner(id).adam().step);
    EXPECT_TRUE(torch::equal(a.learner(id).adam().exp_avg, b.learner(id).adam().exp_avg));
    EXPECT_TRUE(torch::equal(a.learner(id).adam().exp_avg_sq, b.learner(id).adam().exp_avg_sq));
    EXPECT_NE(a.learner(id).model()->vf->ret_std_value(), 1.0);
    EXPECT_EQ(a.learner(id).model()->vf->ret_mean_value(),
              b.learner(id).model()->vf->ret_mean_value());
    EXPECT_EQ(a.learner(id).model()->vf->ret_std_value(),
              b.learner(id).model()->vf->ret_std_value());
    const torch::Tensor obs = torch::rand({5, ObsDim(id)});
    EXPECT_TRUE(torch::equal(a.learner(id).model()->vf->forward(obs),
                             b.learner(id).model()->vf->forward(obs)));
  }
  // Same batch: identical update (optimizer state, KL coefficient and shuffling stream restored).
  const auto batch = SampleBatch(sampler, 1);
  a.Train(batch);
  b.Train(batch);
  ExpectSameWeights(a.Weights(), b.Weights());
  EXPECT_EQ(b.counters().iterations, 3);
  EXPECT_EQ(b.version(), 3);
  fs::remove_all(run);
}

// A save removes the temporary directories of saves that died half way (their process is gone, or
// is this one after a failed attempt) and leaves those of live processes alone.
TEST(Checkpoint, SaveRemovesTemporariesOfDeadSaves) {
  const fs::path run = TempDir("stale_tmp");
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);  // reaped: its pid names no process now
  const fs::path root = run / "checkpoints";
  const fs::path dead = root / (".tmp-ckpt-00000007-" + std::to_string(child));
  const fs::path mine = root / (".tmp-ckpt-00000005-" + std::to_string(::getpid()));
  const fs::path live = root / ".tmp-ckpt-00000006-1";  // pid 1 is always alive
  for (const fs::path& d : {dead, mine, live}) {
    fs::create_directories(d);
    std::ofstream(d / "observer_model.pt") << "partial";
  }
  CoTrainer a(SmallConfig());
  ASSERT_TRUE(a.SaveCheckpoint(run.string()).ok());
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_FALSE(fs::exists(mine));
  EXPECT_TRUE(fs::exists(live));
  EXPECT_TRUE(CheckCheckpointComplete((root / CheckpointDirName(0)).string()).ok());
  fs::remove_all(run);
}

// Retention keeps the newest N complete checkpoints and every K-th iteration's; a partial one is
// left for --resume to report.
TEST(Checkpoint, PruneKeepsTheNewestAndEveryKth) {
  const Config cfg = SmallConfig();
  const fs::path run = TempDir("prune");
  Sampler sampler(cfg, 8, 3);
  CoTrainer a(cfg);
  for (int i = 1; i <= 8; ++i) {
    a.Train(SampleBatch(sampler, 1));
    ASSERT_TRUE(a.SaveCheckpoint(run.string()).ok());
  }
  fs::create_directories(run / "checkpoints" / CheckpointDirName(9));  // partial: no marker
  const std::vector<std::string> deleted = PruneCheckpoints(run.string(), 3, 4);
  EXPECT_EQ(deleted.size(), 4u);  // 5, 3, 2, 1
  for (int i = 1; i <= 9; ++i) {
    const bool kept = i >= 6 || i == 4 || i == 9;
    EXPECT_EQ(fs::exists(run / "checkpoints" / CheckpointDirName(i)), kept) << i;
  }
  fs::remove_all(run);
}

// A save that fails half way (the writer is dropped before Commit, as SaveCheckpoint does on any
// error) leaves no temporary directory and the previous checkpoint as it was; a committed one
// appears whole.
TEST(Checkpoint, AnUncommittedWriterLeavesNothingBehind) {
  const fs::path run = TempDir("uncommitted");
  CoTrainer a(SmallConfig());
  ASSERT_TRUE(a.SaveCheckpoint(run.string()).ok());
  std::string tmp;
  {
    Result<CheckpointWriter> w = CheckpointWriter::Begin(run.string(), 7);
    ASSERT_TRUE(w.ok()) << w.status().message();
    tmp = w->dir();
    ASSERT_TRUE(w->WriteText("state.json", "{\"half\": ").ok());
    EXPECT_TRUE(fs::exists(tmp));
  }
  EXPECT_FALSE(fs::exists(tmp));
  EXPECT_FALSE(fs::exists(run / "checkpoints" / CheckpointDirName(7)));
  EXPECT_TRUE(CheckCheckpointComplete((run / "checkpoints" / CheckpointDirName(0)).string()).ok());
  fs::remove_all(run);
}

// Writes the files a checkpoint of `iteration` needs (their contents `text`: only the marker
// looks at them here) and commits them.
void CommitCheckpointOf(const fs::path& run, int64_t iteration, const std::string& text) {
  Result<CheckpointWriter> w = CheckpointWriter::Begin(run.string(), iteration);
  ASSERT_TRUE(w.ok()) << w.status().message();
  std::vector<std::string> files = {kCheckpointState, kCheckpointConfig};
  for (AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
    files.push_back(CheckpointModelFile(a));
    files.push_back(CheckpointOptimFile(a));
  }
  for (const std::string& f : files) ASSERT_TRUE(w->WriteText(f, text).ok()) << f;
  const Status st = w->Commit();
  ASSERT_TRUE(st.ok()) << st.message();
}

// Issue 35: a checkpoint of an iteration that is already there (a resumed run saving it again) is
// replaced whole. Commit swaps the two directories (or moves the old one aside) before it deletes
// the old one, so that no moment is without a complete checkpoint of that iteration; this checks
// the outcome: the new contents, complete, and nothing left beside it.
TEST(Checkpoint, CommitOverAnExistingCheckpointReplacesIt) {
  const fs::path run = TempDir("replace");
  const fs::path root = run / "checkpoints";
  for (const std::string text : {"first", "second"}) {
    ASSERT_NO_FATAL_FAILURE(CommitCheckpointOf(run, 3, text));
  }
  const fs::path ckpt = root / CheckpointDirName(3);
  EXPECT_TRUE(CheckCheckpointComplete(ckpt.string()).ok());
  std::ifstream in(ckpt / kCheckpointState);
  std::string got;
  in >> got;
  EXPECT_EQ(got, "second");
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(root)) names.push_back(e.path().filename().string());
  EXPECT_EQ(names, std::vector<std::string>{CheckpointDirName(3)});
  fs::remove_all(run);
}

const char* g_crash_at = "";
void CrashAt(const char* step) {
  if (std::strcmp(step, g_crash_at) == 0) ::_exit(0);
}

// Issue 35: a process killed at any step of replacing a checkpoint of the same iteration (with
// RENAME_EXCHANGE, and on the path of a filesystem without it) leaves a complete checkpoint of
// that iteration once the next start has cleaned up, the old contents or the new, and nothing
// beside it.
TEST(CheckpointDeathTest, AKillWhileReplacingACheckpointLosesNeitherCopy) {
  // The default ("fast") style: the child is a fork of this process at the statement and
  // touches only files, so that it shares the parent's run directory.
  struct Case {
    bool no_exchange;
    const char* step;
  };
  for (const Case c : {Case{false, "swapped"}, Case{true, "moved aside"}, Case{true, "renamed"}}) {
    SCOPED_TRACE(c.step);
    const fs::path run = TempDir("kill_commit");
    CommitCheckpointOf(run, 3, "first");
    EXPECT_EXIT(
        {
          g_crash_at = c.step;
          SetCommitHooksForTesting({&CrashAt, c.no_exchange});
          CommitCheckpointOf(run, 3, "second");
          std::exit(1);  // the step was never reached
        },
        ::testing::ExitedWithCode(0), "");
    // The next start: its clean-up, then the scan.
    int restored = 0;
    RemoveStaleCheckpointTemporaries(run.string(), &restored);
    EXPECT_EQ(restored, std::string(c.step) == "moved aside" ? 1 : 0);
    const fs::path ckpt = run / "checkpoints" / CheckpointDirName(3);
    EXPECT_TRUE(CheckCheckpointComplete(ckpt.string()).ok());
    std::ifstream in(ckpt / kCheckpointState);
    std::string got;
    in >> got;
    EXPECT_TRUE(got == "first" || got == "second") << got;
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(run / "checkpoints")) {
      names.push_back(e.path().filename().string());
    }
    EXPECT_EQ(names, std::vector<std::string>{CheckpointDirName(3)});
    fs::remove_all(run);
  }
}

TEST(Checkpoint, CrashDuringSaveLeavesPreviousLoadable) {
  const Config cfg = SmallConfig();
  const fs::path run = TempDir("crash");
  Sampler sampler(cfg, 8, 3);
  CoTrainer a(cfg);
  a.Train(SampleBatch(sampler, 1));
  ASSERT_TRUE(a.SaveCheckpoint(run.string()).ok());
  const PolicyWeights saved = a.Weights();
  a.Train(SampleBatch(sampler, 1));
  ASSERT_TRUE(a.SaveCheckpoint(run.string()).ok());
  // Simulate a crash while writing iteration 3: a directory with some files but no marker, and
  // a leftover temporary directory; then remove the marker of iteration 2 (crash before marker).
  const fs::path partial = run / "checkpoints" / CheckpointDirName(3);
  fs::create_directories(partial);
  fs::copy_file(run / "checkpoints" / CheckpointDirName(2) / "observer_model.pt",
                partial / "observer_model.pt");
  std::ofstream(partial / "state.json") << "{\"trunc";
  fs::create_directories(run / "checkpoints" / ".tmp-ckpt-00000004-1");
  fs::remove(run / "checkpoints" / CheckpointDirName(2) / kCheckpointMarker);

  Result<std::string> latest = LatestCheckpointDir(run.string());
  ASSERT_TRUE(latest.ok());
  EXPECT_EQ(fs::path(*latest).filename().string(), CheckpointDirName(1));
  CoTrainer b(cfg);
  const Status bad = b.LoadCheckpoint(partial.string());
  EXPECT_FALSE(bad.ok());
  EXPECT_EQ(bad.code(), StatusCode::kDataLoss);
  EXPECT_NE(bad.message().find("partial"), std::string::npos) << bad.message();
  ASSERT_TRUE(b.LoadCheckpoint(*latest).ok());
  ExpectSameWeights(saved, b.Weights());
  fs::remove_all(run);
}

TEST(Checkpoint, RejectsMismatchedModelAndCorruptFiles) {
  const Config cfg = SmallConfig();
  const fs::path run = TempDir("mismatch");
  CoTrainer a(cfg);
  ASSERT_TRUE(a.SaveCheckpoint(run.string()).ok());
  const std::string dir = *LatestCheckpointDir(run.string());
  Config bigger = cfg;
  bigger.model.hidden = {32, 32};
  CoTrainer b(bigger);
  const Status st = b.LoadCheckpoint(dir);
  EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition) << st.message();
  EXPECT_NE(st.message().find("different model config"), std::string::npos);
  // A truncated model file: DataLoss, trainer unchanged.
  const PolicyWeights before = b.Weights();
  { std::ofstream(fs::path(dir) / "target_model.pt", std::ios::trunc) << "garbage"; }
  CoTrainer c(cfg);
  const PolicyWeights c_before = c.Weights();
  const Status st2 = c.LoadCheckpoint(dir);
  EXPECT_EQ(st2.code(), StatusCode::kDataLoss) << st2.message();
  ExpectSameWeights(c_before, c.Weights());
  EXPECT_FALSE(LatestCheckpointDir((run / "none").string()).ok());
  fs::remove_all(run);
}

// A model file of the other agent (other input width) loads without complaint in torch::load; the
// checked loader must refuse it instead of letting the first forward abort.
TEST(Checkpoint, RejectsSwappedModelFilesAndOverflowingNames) {
  const Config cfg = SmallConfig();
  const fs::path run = TempDir("swapped");
  CoTrainer a(cfg);
  ASSERT_TRUE(a.SaveCheckpoint(run.string()).ok());
  const std::string dir = *LatestCheckpointDir(run.string());
  fs::copy_file(fs::path(dir) / "target_model.pt", fs::path(dir) / "observer_model.pt",
                fs::copy_options::overwrite_existing);
  // The marker's size and checksum would refuse the swapped file first; a name-only marker (older
  // builds) lets it reach the shape check.
  std::ofstream(fs::path(dir) / kCheckpointMarker, std::ios::trunc) << CheckpointDirName(0) << "\n";
  CoTrainer b(cfg);
  const Status st = b.LoadCheckpoint(dir);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss) << st.message();
  EXPECT_NE(st.message().find("shape"), std::string::npos) << st.message();
  auto policy = LoadCheckpointPolicy(dir, AgentId::kObserver);
  EXPECT_FALSE(policy.ok());
  // A directory name whose number overflows is skipped, not fatal.
  fs::create_directories(run / "checkpoints" / "ckpt-99999999999999999999999");
  Result<std::string> latest = LatestCheckpointDir(run.string());
  ASSERT_TRUE(latest.ok()) << latest.status().message();
  EXPECT_EQ(*latest, dir);
  fs::remove_all(run);
}

}  // namespace
}  // namespace cotrain
