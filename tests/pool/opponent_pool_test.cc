// OpponentPool: snapshots every K iterations with eviction, the per-episode choice
// follows its configured probabilities (binomial tolerance, fixed seed), scores steer the
// weighting, and the pool survives Save + Load into a checkpoint directory.
#include "learner/opponent_pool.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include "common/config/config.h"

namespace cotrain {
namespace {

namespace fs = std::filesystem;

PolicyWeights FakeWeights(float v) {
  PolicyWeights w;
  for (int a = 0; a < kNumAgents; ++a) {
    w.agents[a].push_back({"net.0.weight", {2, 3}, {v, v + 1, v + 2, v + 3, v + 4, v + a}});
    w.agents[a].push_back({"net.0.bias", {2}, {-v, 0.5f}});
  }
  return w;
}

PoolConfig Enabled() {
  PoolConfig c;
  c.enabled = true;
  c.snapshot_every = 5;
  c.capacity = 3;
  c.probability = 0.4;
  c.priority_power = 2.0;
  return c;
}

TEST(OpponentPool, SnapshotsEveryKIterationsAndEvictsTheOldest) {
  OpponentPool pool(Enabled(), 1);
  for (int it = 1; it <= 22; ++it) pool.MaybeSnapshot(it, FakeWeights(static_cast<float>(it)));
  // Snapshots at 5, 10, 15, 20; capacity 3 keeps 10, 15, 20.
  ASSERT_EQ(pool.snapshots(AgentId::kTarget).size(), 3u);
  EXPECT_EQ(pool.snapshots(AgentId::kTarget).front().iteration, 10);
  EXPECT_EQ(pool.snapshots(AgentId::kTarget).back().iteration, 20);
  EXPECT_EQ(pool.snapshots(AgentId::kObserver).front().id, 1);
  EXPECT_EQ(pool.snapshots(AgentId::kObserver).back().weights[0].data[0], 20.0f);
  PoolConfig off = Enabled();
  off.enabled = false;
  OpponentPool disabled(off, 1);
  for (int it = 1; it <= 22; ++it) disabled.MaybeSnapshot(it, FakeWeights(1));
  EXPECT_TRUE(disabled.snapshots(AgentId::kTarget).empty());
  EXPECT_EQ(disabled.BothLatestProbability(), 1.0);
  EXPECT_TRUE(disabled.Choose().both_latest);
}

TEST(OpponentPool, ChoicesFollowTheConfiguredProbabilities) {
  OpponentPool pool(Enabled(), 12345);
  for (int it = 5; it <= 15; it += 5) pool.MaybeSnapshot(it, FakeWeights(1));
  // Scores against the target's snapshots 0, 1, 2: weights (1-s)^2 = 0.81, 0.25, 0.01.
  for (int k = 0; k < 200; ++k) {
    pool.Record(AgentId::kObserver, 0, 0.1);
    pool.Record(AgentId::kObserver, 1, 0.5);
    pool.Record(AgentId::kObserver, 2, 0.9);
  }
  EXPECT_NEAR(pool.snapshots(AgentId::kTarget)[0].score, 0.1, 1e-6);
  const double p_latest = pool.BothLatestProbability();
  EXPECT_DOUBLE_EQ(p_latest, 0.6);
  const std::vector<double> pt = pool.SnapshotProbabilities(AgentId::kTarget);
  const std::vector<double> po = pool.SnapshotProbabilities(AgentId::kObserver);
  const double sum_w = 0.81 + 0.25 + 0.01;
  EXPECT_NEAR(pt[0], 0.4 * 0.5 * 0.81 / sum_w, 1e-6);
  EXPECT_NEAR(pt[2], 0.4 * 0.5 * 0.01 / sum_w, 1e-6);
  EXPECT_NEAR(po[0], 0.4 * 0.5 / 3.0, 1e-12);  // untouched scores 0.5: uniform
  double total = p_latest;
  for (double x : pt) total += x;
  for (double x : po) total += x;
  EXPECT_NEAR(total, 1.0, 1e-12);

  constexpr int kN = 200000;
  int latest = 0;
  std::map<std::pair<int, int64_t>, int> counts;  // (opponent agent, snapshot id)
  for (int i = 0; i < kN; ++i) {
    const PoolChoice c = pool.Choose();
    if (c.both_latest) {
      ++latest;
      continue;
    }
    const int opponent = c.learner == AgentId::kObserver ? 1 : 0;
    ++counts[{opponent, c.snapshot_id}];
  }
  // Each count is binomial(kN, q): within 5 sigma (a false alarm ~1 in 1.7 million per check).
  auto expect_binomial = [&](int count, double q, const std::string& what) {
    const double sigma = std::sqrt(kN * q * (1 - q));
    EXPECT_NEAR(count, kN * q, 5 * sigma + 1e-9) << what << " q=" << q;
  };
  expect_binomial(latest, p_latest, "both latest");
  for (int k = 0; k < 3; ++k) {
    expect_binomial(counts[{1, k}], pt[k], "target snapshot " + std::to_string(k));
    expect_binomial(counts[{0, k}], po[k], "observer snapshot " + std::to_string(k));
  }
  EXPECT_EQ(pool.chosen_episodes(), kN);
  EXPECT_EQ(pool.pool_episodes(), kN - latest);

  // What the samplers receive: the same probabilities per snapshot, and DrawPoolChoice over them
  // (the actors' per-episode draw) follows them as Choose does.
  const std::vector<PoolEntry> entries = pool.Entries();
  ASSERT_EQ(entries.size(), 6u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(entries[k].agent, AgentId::kObserver);
    EXPECT_DOUBLE_EQ(entries[k].probability, po[k]);
    EXPECT_EQ(entries[3 + k].agent, AgentId::kTarget);
    EXPECT_EQ(entries[3 + k].id, k);
    EXPECT_DOUBLE_EQ(entries[3 + k].probability, pt[k]);
    EXPECT_EQ(entries[3 + k].weights.size(), 2u);
  }
  Rng rng(77);
  latest = 0;
  counts.clear();
  for (int i = 0; i < kN; ++i) {
    const PoolChoice c = DrawPoolChoice(entries, rng.Uniform());
    if (c.both_latest) {
      ++latest;
      continue;
    }
    ++counts[{c.learner == AgentId::kObserver ? 1 : 0, c.snapshot_id}];
  }
  expect_binomial(latest, p_latest, "drawn: both latest");
  for (int k = 0; k < 3; ++k) {
    expect_binomial(counts[{1, k}], pt[k], "drawn: target snapshot " + std::to_string(k));
    expect_binomial(counts[{0, k}], po[k], "drawn: observer snapshot " + std::to_string(k));
  }
  PoolConfig off = Enabled();
  off.enabled = false;
  EXPECT_TRUE(OpponentPool(off, 1).Entries().empty());
}

TEST(OpponentPool, SurvivesSaveAndLoad) {
  const fs::path dir = fs::temp_directory_path() / ("cotrain_pool_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  OpponentPool a(Enabled(), 7);
  for (int it = 1; it <= 20; ++it) a.MaybeSnapshot(it, FakeWeights(0.25f * it));
  a.Record(AgentId::kTarget, 2, 0.8);
  for (int i = 0; i < 17; ++i) a.Choose();
  ASSERT_TRUE(a.Save(dir.string()).ok());
  OpponentPool b(Enabled(), 999);
  ASSERT_TRUE(b.Load(dir.string()).ok());
  for (AgentId ag : {AgentId::kObserver, AgentId::kTarget}) {
    ASSERT_EQ(a.snapshots(ag).size(), b.snapshots(ag).size());
    for (size_t i = 0; i < a.snapshots(ag).size(); ++i) {
      const PoolSnapshot &x = a.snapshots(ag)[i], &y = b.snapshots(ag)[i];
      EXPECT_EQ(x.id, y.id);
      EXPECT_EQ(x.iteration, y.iteration);
      EXPECT_EQ(x.score, y.score);
      ASSERT_EQ(x.weights.size(), y.weights.size());
      for (size_t t = 0; t < x.weights.size(); ++t) {
        EXPECT_EQ(x.weights[t].name, y.weights[t].name);
        EXPECT_EQ(x.weights[t].shape, y.weights[t].shape);
        EXPECT_EQ(x.weights[t].data, y.weights[t].data);
      }
    }
  }
  EXPECT_EQ(a.chosen_episodes(), b.chosen_episodes());
  // The same stream continues: the next choices agree, and so do later snapshots' ids.
  for (int i = 0; i < 50; ++i) {
    const PoolChoice ca = a.Choose(), cb = b.Choose();
    EXPECT_EQ(ca.both_latest, cb.both_latest);
    EXPECT_EQ(ca.snapshot_id, cb.snapshot_id);
  }
  a.MaybeSnapshot(25, FakeWeights(9));
  b.MaybeSnapshot(25, FakeWeights(9));
  EXPECT_EQ(a.snapshots(AgentId::kTarget).back().id, b.snapshots(AgentId::kTarget).back().id);

  // A corrupt or truncated tensor file is an error and leaves the pool as it was.
  const fs::path bin = dir / "opponent_pool.bin";
  ASSERT_TRUE(fs::exists(bin));
  const auto size = fs::file_size(bin);
  fs::resize_file(bin, size - 9);
  OpponentPool c(Enabled(), 1);
  Status st = c.Load(dir.string());
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_NE(st.message().find("opponent_pool.bin' is corrupt"), std::string::npos) << st.message();
  EXPECT_TRUE(c.snapshots(AgentId::kObserver).empty());
  { std::ofstream(bin, std::ios::binary | std::ios::trunc) << "junk"; }
  st = c.Load(dir.string());
  EXPECT_NE(st.message().find("not an opponent pool snapshot"), std::string::npos) << st.message();
  EXPECT_TRUE(c.snapshots(AgentId::kObserver).empty());
  EXPECT_FALSE(OpponentPool(Enabled(), 1).Load((dir / "missing").string()).ok());
  fs::remove_all(dir);
}

// Issue 35: a failed save says why, with the OS's reason, and names the file.
TEST(OpponentPool, SaveErrorsCarryTheOsReason) {
  OpponentPool a(Enabled(), 7);
  for (int it = 1; it <= 20; ++it) a.MaybeSnapshot(it, FakeWeights(0.5f * it));
  ASSERT_FALSE(a.snapshots(AgentId::kTarget).empty());  // opponent_pool.bin is not empty
  const fs::path gone =
      fs::temp_directory_path() / ("cotrain_pool_gone_" + std::to_string(::getpid())) / "ckpt";
  fs::remove_all(gone.parent_path());
  const Status st = a.Save(gone.string());
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find((gone / "opponent_pool.bin").string()), std::string::npos)
      << st.message();
  EXPECT_NE(st.message().find("No such file or directory"), std::string::npos) << st.message();
  if (fs::exists("/dev/full")) {  // a device whose writes fail with ENOSPC
    fs::create_directories(gone);
    fs::create_symlink("/dev/full", gone / "opponent_pool.bin");
    const Status full = a.Save(gone.string());
    ASSERT_FALSE(full.ok());
    EXPECT_NE(full.message().find("No space left on device"), std::string::npos) << full.message();
    EXPECT_TRUE(fs::exists("/dev/full"));  // a device is never unlinked
    fs::remove_all(gone.parent_path());
  }
}

}  // namespace
}  // namespace cotrain

namespace cotrain {
namespace {

// The `pool` section of the config: defaults keep today's behaviour, values are checked where the
// file is loaded (key and value in the message), and the pool cannot be combined with a frozen
// agent.
TEST(PoolConfig, DefaultsOffKeysLoadAndBadValuesNameKeyAndValue) {
  const Config defaults;
  EXPECT_FALSE(defaults.pool.enabled);
  Result<Config> on = LoadConfigFromString(
      "pool:\n  enabled: true\n  snapshot_every: 4\n  capacity: 3\n  probability: 0.25\n");
  ASSERT_TRUE(on.ok()) << on.status().message();
  EXPECT_TRUE(on->pool.enabled);
  EXPECT_EQ(on->pool.snapshot_every, 4);
  EXPECT_EQ(on->pool.capacity, 3);
  EXPECT_DOUBLE_EQ(on->pool.probability, 0.25);
  Result<Config> round = LoadConfigFromString(DumpConfig(*on));
  ASSERT_TRUE(round.ok());
  EXPECT_EQ(round->pool.capacity, 3);
  for (const auto& [yaml, what] : std::vector<std::pair<std::string, std::string>>{
           {"pool:\n  probability: 1.5\n", "pool.probability"},
           {"pool:\n  capacity: 0\n", "pool.capacity"},
           {"pool:\n  snapshot_every: -2\n", "pool.snapshot_every"},
           {"pool:\n  bogus: 1\n", "bogus"},
           {"pool:\n  enabled: true\nfrozen:\n  observer: p\n", "frozen.observer = 'p'"}}) {
    Result<Config> r = LoadConfigFromString(yaml);
    ASSERT_FALSE(r.ok()) << yaml;
    EXPECT_NE(r.status().message().find(what), std::string::npos) << r.status().message();
  }
}

}  // namespace
}  // namespace cotrain
