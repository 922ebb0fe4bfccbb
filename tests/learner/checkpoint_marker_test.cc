// The COMPLETE marker's file sizes, the newest-first scan used by --resume, the extra counters
// saved with a checkpoint and the loader's model-size limit.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "common/nn/checkpoint_files.h"
#include "common/nn/checkpoint_layout.h"
#include "common/util/rng.h"
#include "learner/co_trainer.h"

namespace cotrain {
namespace {

namespace fs = std::filesystem;

Config TinyModelConfig() {
  Config cfg;
  cfg.model.hidden = {8};
  cfg.model.vf_hidden = {8};
  cfg.train.num_threads = 1;
  return cfg;
}

fs::path TempDir(const std::string& name) {
  fs::path p = fs::temp_directory_path() /
               ("cotrain_marker_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

TEST(CheckpointMarker, RecordsSizesAndDetectsTruncation) {
  const fs::path run = TempDir("sizes");
  CoTrainer t(TinyModelConfig());
  ASSERT_TRUE(t.SaveCheckpoint(run.string()).ok());
  const fs::path dir = run / "checkpoints" / CheckpointDirName(0);
  std::ifstream in(dir / kCheckpointMarker);
  std::string first, line;
  std::getline(in, first);
  EXPECT_EQ(first, CheckpointDirName(0));
  int lines = 0;
  while (std::getline(in, line)) {  // FILE SIZE HASH
    std::istringstream fields(line);
    std::string file, size, hash;
    fields >> file >> size >> hash;
    EXPECT_EQ(std::to_string(fs::file_size(dir / file)), size) << line;
    EXPECT_EQ(hash.size(), 16u) << line;
    ++lines;
  }
  EXPECT_EQ(lines, 6);  // state, config, 2 models, 2 optimizers
  EXPECT_TRUE(CheckCheckpointComplete(dir.string()).ok());

  fs::resize_file(dir / "target_optim.pt", fs::file_size(dir / "target_optim.pt") - 1);
  const Status st = CheckCheckpointComplete(dir.string());
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_NE(st.message().find("target_optim.pt has"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("truncated"), std::string::npos) << st.message();
  EXPECT_FALSE(LatestCheckpointDir(run.string()).ok());
  fs::remove_all(run);
}

TEST(CheckpointMarker, MalformedMarkersAreDataLossNotCrashes) {
  const fs::path run = TempDir("malformed");
  CoTrainer t(TinyModelConfig());
  ASSERT_TRUE(t.SaveCheckpoint(run.string()).ok());
  const fs::path dir = run / "checkpoints" / CheckpointDirName(0);
  for (const std::string& text :
       {std::string("x\nstate.json\n"), std::string("x\nstate.json -3\n"),
        std::string("x\n../../etc/passwd 10\n"), std::string("x\nnot_there.pt 5\n"),
        std::string("x\n 5\n"), std::string(5000, 'a')}) {
    std::ofstream(dir / kCheckpointMarker, std::ios::trunc) << text;
    const Status st = CheckCheckpointComplete(dir.string());
    EXPECT_EQ(st.code(), StatusCode::kDataLoss) << text.substr(0, 40);
    EXPECT_FALSE(st.message().empty());
  }
  // A name-only marker still counts as complete.
  std::ofstream(dir / kCheckpointMarker, std::ios::trunc) << CheckpointDirName(0) << "\n";
  EXPECT_TRUE(CheckCheckpointComplete(dir.string()).ok());
  fs::remove_all(run);
}

TEST(CheckpointMarker, ScanIsNewestFirstAndNamesWhatItSkips) {
  const fs::path run = TempDir("scan");
  CoTrainer t(TinyModelConfig());
  for (int i = 0; i < 3; ++i) {
    t.counters().iterations = i * 10;  // ckpt-0, ckpt-10, ckpt-20
    ASSERT_TRUE(t.SaveCheckpoint(run.string()).ok());
  }
  fs::remove(run / "checkpoints" / CheckpointDirName(20) / kCheckpointMarker);
  fs::create_directories(run / "checkpoints" / "ckpt-abc");
  const CheckpointScan scan = ScanCheckpoints(run.string());
  ASSERT_EQ(scan.complete.size(), 2u);
  EXPECT_EQ(fs::path(scan.complete[0]).filename().string(), CheckpointDirName(10));
  EXPECT_EQ(fs::path(scan.complete[1]).filename().string(), CheckpointDirName(0));
  ASSERT_EQ(scan.skipped.size(), 2u);
  std::string all = scan.skipped[0] + "\n" + scan.skipped[1];
  EXPECT_NE(all.find("ckpt-abc"), std::string::npos) << all;
  EXPECT_NE(all.find("partial"), std::string::npos) << all;
  EXPECT_TRUE(ScanCheckpoints((run / "none").string()).complete.empty());
  fs::remove_all(run);
}

TEST(CheckpointMarker, ExtraCountersRoundTripAndOldCheckpointsReadAsZero) {
  const fs::path run = TempDir("extra");
  CoTrainer t(TinyModelConfig());
  t.counters().env_steps = 4096;
  RunCounters extra;
  extra.dropped_steps = 77;
  extra.received_steps = 5000;
  extra.elapsed_ms = 1234;
  ASSERT_TRUE(t.SaveCheckpoint(run.string(), extra).ok());
  const std::string dir = *LatestCheckpointDir(run.string());
  CoTrainer u(TinyModelConfig());
  RunCounters got;
  got.episodes = 9;
  ASSERT_TRUE(u.LoadCheckpoint(dir, &got).ok());
  VisitRunCounters(got, [&](const char* key, int64_t value) {
    int64_t want = -1;
    VisitRunCounters(extra, [&](const char* k, int64_t v) {
      if (std::string(k) == key) want = v;
    });
    EXPECT_EQ(value, want) << key;
  });
  EXPECT_EQ(u.counters().env_steps, 4096);
  // The state.json of a checkpoint from before "extra" had every key: what it lacks reads as 0,
  // and a key of no RunCounters is ignored.
  {
    std::ifstream in(fs::path(dir) / kCheckpointState);
    std::string text((std::istreambuf_iterator<char>(in)), {});
    Result<CheckpointState> parsed = ParseCheckpointState(text);
    ASSERT_TRUE(parsed.ok()) << parsed.status().message();
    const size_t at = text.find("\"received_steps\": 5000");
    ASSERT_NE(at, std::string::npos) << text;
    text.replace(at, 22, "\"some_old_key\": 3");
    parsed = ParseCheckpointState(text);
    ASSERT_TRUE(parsed.ok()) << parsed.status().message();
    EXPECT_EQ(parsed->extra.received_steps, 0);
    EXPECT_EQ(parsed->extra.dropped_steps, 77);
    // A negative one is refused like a negative counter.
    const size_t d = text.find("\"dropped_steps\": 77");
    ASSERT_NE(d, std::string::npos) << text;
    text.replace(d, 19, "\"dropped_steps\": -77");
    parsed = ParseCheckpointState(text);
    ASSERT_FALSE(parsed.ok());
    EXPECT_NE(parsed.status().message().find("negative"), std::string::npos);
  }
  // A negative counter in state.json is refused (with a name-only marker: no size check).
  std::ifstream in(fs::path(dir) / kCheckpointState);
  std::string text((std::istreambuf_iterator<char>(in)), {});
  const size_t at = text.find("\"env_steps\": 4096");
  ASSERT_NE(at, std::string::npos) << text;
  text.replace(at, 17, "\"env_steps\": -4096");
  std::ofstream(fs::path(dir) / kCheckpointState, std::ios::trunc) << text;
  std::ofstream(fs::path(dir) / kCheckpointMarker, std::ios::trunc) << CheckpointDirName(0) << "\n";
  const Status st = u.LoadCheckpoint(dir, &got);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss) << st.message();
  EXPECT_NE(st.message().find("negative"), std::string::npos) << st.message();
  fs::remove_all(run);
}

TEST(CheckpointMarker, HugeModelConfigIsRefusedBeforeAllocating) {
  const fs::path run = TempDir("huge");
  CoTrainer t(TinyModelConfig());
  ASSERT_TRUE(t.SaveCheckpoint(run.string()).ok());
  const fs::path dir = run / "checkpoints" / CheckpointDirName(0);
  Config huge = TinyModelConfig();
  huge.model.hidden.assign(40, 4096);
  std::ofstream(dir / kCheckpointConfig, std::ios::trunc) << DumpConfig(huge);
  std::ofstream(dir / kCheckpointMarker, std::ios::trunc) << CheckpointDirName(0) << "\n";
  const Result<Config> cfg = LoadCheckpointConfig(dir.string());
  ASSERT_FALSE(cfg.ok());
  EXPECT_EQ(cfg.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(cfg.status().message().find("40 hidden layers"), std::string::npos)
      << cfg.status().message();
  fs::remove_all(run);
}

// The part of the checkpoint loader the libFuzzer target cannot reach (LibTorch does not build with
// clang here, tests/fuzz/fuzz_checkpoint.cc): damaged model and optimizer files. Deterministic
// mutations of each file (truncations, overwritten bytes, a zeroed block) must all be refused with
// DataLoss by the marker's size and checksum before torch::load sees them: with a name-only marker
// some of these same inputs crash LibTorch 1.13's TorchScript importer (SIGSEGV in
// ScriptTypeParser::parseClassConstant, found by this test), so they must never reach it.
TEST(CheckpointMarker, MutatedTorchFilesAreDataLossNotCrashes) {
  const fs::path run = TempDir("mutate");
  CoTrainer t(TinyModelConfig());
  ASSERT_TRUE(t.SaveCheckpoint(run.string()).ok());
  const fs::path dir = run / "checkpoints" / CheckpointDirName(0);
  CoTrainer u(TinyModelConfig());
  const PolicyWeights before = u.Weights();
  Rng rng(12345);
  int loads = 0, errors = 0;
  for (const AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
    for (const std::string& file : {CheckpointModelFile(a), CheckpointOptimFile(a)}) {
      std::ifstream in(dir / file, std::ios::binary);
      const std::string good((std::istreambuf_iterator<char>(in)), {});
      in.close();
      ASSERT_GT(good.size(), 64u);
      std::vector<std::string> variants;
      for (int k = 0; k < 12; ++k) variants.push_back(good.substr(0, good.size() * k / 12));
      for (int k = 0; k < 40; ++k) {
        std::string v = good;
        for (int j = 0; j < 1 + k % 4; ++j) {
          v[rng.NextU64() % v.size()] = static_cast<char>(rng.NextU64() & 0xff);
        }
        variants.push_back(v);
      }
      for (int k = 0; k < 4; ++k) {
        std::string v = good;
        const size_t at = rng.NextU64() % (v.size() - 32);
        std::fill(v.begin() + at, v.begin() + at + 32, '\0');
        variants.push_back(v);
      }
      for (const std::string& v : variants) {
        std::ofstream(dir / file, std::ios::binary | std::ios::trunc) << v;
        const Status st = u.LoadCheckpoint(dir.string());
        ++loads;
        if (v == good) continue;  // an overwrite with the same byte
        EXPECT_FALSE(st.ok()) << file << ": a damaged file passed the marker";
        if (!st.ok()) {
          ++errors;
          EXPECT_EQ(st.code(), StatusCode::kDataLoss) << st.message();
          EXPECT_NE(st.message().find(dir.string()), std::string::npos) << st.message();
          EXPECT_TRUE(st.message().find("checksum") != std::string::npos ||
                      st.message().find("bytes, the marker recorded") != std::string::npos)
              << st.message();
        }
      }
      std::ofstream(dir / file, std::ios::binary | std::ios::trunc) << good;
    }
  }
  EXPECT_EQ(loads, 4 * 56);
  EXPECT_GE(errors, 4 * 50);
  EXPECT_EQ(u.Weights().agents[0][0].data, before.agents[0][0].data);  // unchanged
  ASSERT_TRUE(u.LoadCheckpoint(dir.string()).ok());                    // the restored files load
  fs::remove_all(run);
}

}  // namespace
}  // namespace cotrain
