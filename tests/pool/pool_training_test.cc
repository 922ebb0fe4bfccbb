// The opponent pool wired into sampling and learning: steps an agent plays as a pool
// snapshot are masked out of its PPO loss and change nothing of its update; a Sampler plays a
// snapshot with the probability it is sent, masks and reports those episodes; CoTrainer scores,
// snapshots, checkpoints and restores the pool.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "actor/sampler.h"
#include "common/nn/checkpoint_files.h"
#include "common/nn/checkpoint_layout.h"
#include "learner/co_trainer.h"
#include "learner/metrics.h"
#include "learner/ppo.h"
#include "tests/testing/configs.h"

namespace cotrain {
namespace {

namespace fs = std::filesystem;

Config SmallConfig() {
  Config cfg = testing::SmallTrainingConfig(9, 32, 256);
  cfg.env.t_max = 40.0;  // 20-step episodes: several per fragment
  return cfg;
}

Config PoolConfigOn() {
  Config cfg = SmallConfig();
  cfg.pool.enabled = true;
  cfg.pool.snapshot_every = 1;
  cfg.pool.capacity = 2;
  cfg.pool.probability = 0.5;
  return cfg;
}

fs::path TempDir(const std::string& name) {
  fs::path p =
      fs::temp_directory_path() / ("cotrain_pool_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

// A policy whose mean is `mean` everywhere with a negligible spread: every weight 0, the output
// bias (mean, log_std) = (mean, -12).
std::vector<NamedTensor> ConstantPolicy(std::vector<NamedTensor> w, float mean) {
  for (NamedTensor& t : w) std::fill(t.data.begin(), t.data.end(), 0.0f);
  NamedTensor& out_bias = w.back();
  EXPECT_EQ(out_bias.data.size(), 2u) << out_bias.name;
  out_bias.data = {mean, -12.0f};
  return w;
}

TEST(PoolMask, MaskedStepsDoNotChangeTheUpdate) {
  const Config cfg = SmallConfig();
  Sampler sampler(cfg, 8, 3);
  Fragment f;
  sampler.Sample(&f);
  const int E = 8, L = cfg.train.fragment_length, d = ObsDim(AgentId::kObserver);
  AgentFragment masked = f.agents[0];
  masked.trainable.assign(static_cast<size_t>(L) * E, 1);
  for (int t = 0; t < L; ++t) {
    for (int e = 4; e < E; ++e) masked.trainable[t * E + e] = 0;  // copies 4..7: whole episodes
  }
  // The same fragment with garbage in every masked step.
  AgentFragment garbage = masked;
  for (int t = 0; t < L; ++t) {
    for (int e = 4; e < E; ++e) {
      const size_t i = static_cast<size_t>(t) * E + e;
      for (int k = 0; k < d; ++k) garbage.obs[i * d + k] += 100.0f;
      garbage.actions[i] = 5.0f;
      garbage.logp[i] = -30.0f;
      garbage.mean[i] = 2.0f;
      garbage.log_std[i] = 1.0f;
      garbage.rewards[i] = -50.0f;
    }
  }
  for (int e = 4; e < E; ++e) {
    for (int k = 0; k < d; ++k) garbage.last_obs[static_cast<size_t>(e) * d + k] = -7.0f;
  }
  const auto train = [&](const AgentFragment& frag, AgentTrainStats* stats) {
    torch::manual_seed(1);
    AgentLearner learner(AgentId::kObserver, cfg);
    Rng rng(5);
    *stats = learner.Train({&frag}, cfg.ppo.lr, rng);
    return learner.flat_params().clone();
  };
  AgentTrainStats s_masked, s_garbage, s_full;
  const torch::Tensor p_masked = train(masked, &s_masked);
  const torch::Tensor p_garbage = train(garbage, &s_garbage);
  const torch::Tensor p_full = train(f.agents[0], &s_full);
  EXPECT_TRUE(torch::allclose(p_masked, p_garbage, 1e-6, 1e-7))
      << "max difference " << (p_masked - p_garbage).abs().max().item<float>();
  EXPECT_DOUBLE_EQ(s_masked.policy_loss, s_garbage.policy_loss);
  EXPECT_DOUBLE_EQ(s_masked.vf_loss, s_garbage.vf_loss);
  // The mask does something: training on every step gives another update.
  EXPECT_FALSE(torch::allclose(p_masked, p_full, 1e-6, 1e-7));

  // Every step masked: no update at all.
  AgentFragment none = f.agents[0];
  none.trainable.assign(static_cast<size_t>(L) * E, 0);
  torch::manual_seed(1);
  AgentLearner idle(AgentId::kObserver, cfg);
  const torch::Tensor before = idle.flat_params().clone();
  Rng rng(5);
  const AgentTrainStats s = idle.Train({&none}, cfg.ppo.lr, rng);
  EXPECT_TRUE(torch::equal(before, idle.flat_params()));
  EXPECT_EQ(s.grad_norm, 0.0);
  EXPECT_DOUBLE_EQ(idle.kl_coeff(), cfg.ppo.kl_coeff);
}

TEST(PoolSampler, PlaysTheSnapshotMasksItsStepsAndReportsItsEpisodes) {
  Config cfg = PoolConfigOn();
  CoTrainer trainer(cfg);
  const int E = 6, L = cfg.train.fragment_length;
  Sampler sampler(cfg, E, 2);
  PolicyWeights w = trainer.Weights();
  ASSERT_TRUE(w.pool.empty());
  // One target snapshot played with probability 1 (acting 0.7 everywhere).
  w.pool.push_back({AgentId::kTarget, 4, 1.0, ConstantPolicy(w.agents[1], 0.7f)});
  ASSERT_TRUE(sampler.SetWeights(w).ok());
  EXPECT_EQ(sampler.num_snapshot_nets(), 1u);
  std::vector<bool> pooled(E, false);  // first episodes were drawn before the pool existed
  int64_t pooled_finished = 0, latest_finished = 0, reported_pool = 0, reported_latest = 0;
  for (int k = 0; k < 3; ++k) {
    Fragment f;
    sampler.Sample(&f);
    ASSERT_EQ(f.agents[0].trainable.size(), static_cast<size_t>(L) * E);
    ASSERT_EQ(f.agents[1].trainable.size(), static_cast<size_t>(L) * E);
    for (int t = 0; t < L; ++t) {
      for (int e = 0; e < E; ++e) {
        const size_t i = static_cast<size_t>(t) * E + e;
        EXPECT_EQ(f.agents[0].trainable[i], 1) << "the observer learns at t " << t << " e " << e;
        EXPECT_EQ(f.agents[1].trainable[i], pooled[e] ? 0 : 1) << "t " << t << " e " << e;
        if (pooled[e]) {
          EXPECT_NEAR(f.agents[1].actions[i], 0.7f, 1e-3) << "t " << t;
        }
        if (f.agents[0].terminated[i] || f.agents[0].truncated[i]) {
          (pooled[e] ? pooled_finished : latest_finished)++;
          pooled[e] = true;  // probability 1: every later episode plays the snapshot
        }
      }
    }
    reported_latest += static_cast<int64_t>(f.episodes.size());
    reported_pool += static_cast<int64_t>(f.pool_episodes.size());
    for (const PoolEpisode& pe : f.pool_episodes) {
      EXPECT_EQ(pe.learner, AgentId::kObserver);
      EXPECT_EQ(pe.snapshot_id, 4);
      EXPECT_GE(pe.stats.length, 1);
    }
  }
  EXPECT_EQ(reported_latest, latest_finished);
  EXPECT_EQ(reported_pool, pooled_finished);
  EXPECT_GT(pooled_finished, 0);

  // The pool drops the snapshot: copies finish their episodes with it, then it is released.
  w.pool.clear();
  ASSERT_TRUE(sampler.SetWeights(w).ok());
  EXPECT_EQ(sampler.num_snapshot_nets(), 1u) << "still in use";
  Fragment f;
  sampler.Sample(&f);  // 32 steps > one 20-step episode: every copy has drawn again
  for (int e = 0; e < E; ++e) EXPECT_TRUE(sampler.choice(e).both_latest) << e;
  ASSERT_TRUE(sampler.SetWeights(w).ok());
  EXPECT_EQ(sampler.num_snapshot_nets(), 0u);
}

TEST(PoolSampler, FixedMembersActAsTheirPolicyAreMaskedAndReported) {
  Config cfg = PoolConfigOn();
  cfg.pool.probability = 0.0;  // no snapshots: every pool episode plays the fixed member
  cfg.pool.fixed_targets = {"p"};
  cfg.pool.fixed_probability = 1.0;
  const int E = 6, L = cfg.train.fragment_length;
  Sampler sampler(cfg, E, 2);
  ASSERT_TRUE(sampler.init_status().ok()) << sampler.init_status().message();
  EXPECT_EQ(sampler.num_fixed(AgentId::kTarget), 1u);
  EXPECT_EQ(sampler.num_fixed(AgentId::kObserver), 0u);
  PControllerTarget p(cfg.baselines.k_target);
  std::vector<bool> fixed(E, false);  // the first episodes were drawn at construction
  int64_t fixed_finished = 0, reported = 0;
  for (int k = 0; k < 3; ++k) {
    Fragment f;
    sampler.Sample(&f);
    for (int t = 0; t < L; ++t) {
      for (int e = 0; e < E; ++e) {
        const size_t i = static_cast<size_t>(t) * E + e;
        EXPECT_EQ(f.agents[0].trainable[i], 1);
        EXPECT_EQ(f.agents[1].trainable[i], fixed[e] ? 0 : 1) << "t " << t << " e " << e;
        if (fixed[e]) {
          // The P-controller target's action from the bearing its observation holds.
          const float* o = &f.agents[1].obs[i * 4];
          const double bearing = std::atan2(o[2], o[3]);
          float expected = 0.0f;
          ActInput in;
          in.batch = 1;
          in.obs = o;
          in.true_bearing = &bearing;
          p.Act(in, &expected);
          EXPECT_NEAR(f.agents[1].actions[i], expected, 1e-4) << "t " << t << " e " << e;
          EXPECT_EQ(f.agents[1].log_std[i], 0.0f);
        }
        if (f.agents[0].terminated[i] || f.agents[0].truncated[i]) {
          if (fixed[e]) ++fixed_finished;
          fixed[e] = true;
        }
      }
    }
    for (const PoolEpisode& pe : f.pool_episodes) {
      EXPECT_EQ(pe.learner, AgentId::kObserver);
      EXPECT_EQ(pe.snapshot_id, -1);
      EXPECT_EQ(pe.fixed_member, 1);
      ++reported;
    }
  }
  EXPECT_GT(fixed_finished, 0);
  EXPECT_EQ(reported, fixed_finished);
}

TEST(PoolTrainer, FixedMemberEpisodesAreCountedPerMemberNotScoredAsSnapshots) {
  Config cfg = PoolConfigOn();
  cfg.pool.fixed_targets = {"random", "p"};
  cfg.pool.fixed_observers = {"p"};
  cfg.pool.fixed_probability = 0.5;
  Sampler sampler(cfg, 8, 4);
  ASSERT_TRUE(sampler.init_status().ok()) << sampler.init_status().message();
  CoTrainer trainer(cfg);
  ASSERT_TRUE(sampler.SetWeights(trainer.Weights()).ok());
  std::vector<Fragment> batch(3);
  for (auto& f : batch) sampler.Sample(&f);
  int64_t fixed_played[3] = {0, 0, 0};  // observer p, target random, target p
  for (const Fragment& f : batch) {
    for (const PoolEpisode& pe : f.pool_episodes) {
      ASSERT_GE(pe.fixed_member, 1);
      ++fixed_played[pe.learner == AgentId::kTarget ? 0 : pe.fixed_member];
    }
  }
  // Each agent trains on its own steps only: the rows it reports are its trainable steps.
  int64_t own[kNumAgents] = {0, 0}, steps = 0;
  for (const Fragment& f : batch) {
    const size_t m = static_cast<size_t>(f.agents[0].length) * f.agents[0].num_envs;
    steps += static_cast<int64_t>(m);
    for (int a = 0; a < kNumAgents; ++a) {
      for (size_t i = 0; i < m; ++i) own[a] += f.agents[a].Trainable(i) ? 1 : 0;
    }
  }
  const TrainReport r = trainer.Train(batch);
  for (int a = 0; a < kNumAgents; ++a) {
    EXPECT_EQ(r.agents[a].rows, own[a]) << AgentName(static_cast<AgentId>(a));
    EXPECT_LT(r.agents[a].rows, steps)
        << "fixed members played " << AgentName(static_cast<AgentId>(a));
    EXPECT_GT(r.agents[a].rows, 0);
  }
  ASSERT_EQ(r.fixed_members.size(), 3u);
  EXPECT_EQ(r.fixed_members[0].agent, AgentId::kObserver);
  EXPECT_EQ(r.fixed_members[1].agent, AgentId::kTarget);
  EXPECT_EQ(r.fixed_members[2].index, 1);
  int64_t total = 0;
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(r.fixed_members[i].episodes, fixed_played[i]) << i;
    total += fixed_played[i];
  }
  EXPECT_GT(total, 0);
  EXPECT_EQ(r.pool_episodes, total);
  EXPECT_EQ(trainer.pool().recorded_episodes(), 0) << "fixed members are not snapshots to score";
  MetricsRow row;
  AddPoolColumns(trainer.pool(), trainer.config(), r, &row);
  std::vector<std::string> names;
  for (const auto& [k, v] : row.extra) names.push_back(k);
  EXPECT_NE(std::find(names.begin(), names.end(), "vs_target_1_p_return"), names.end());
  EXPECT_NE(std::find(names.begin(), names.end(), "vs_observer_0_p_return"), names.end());
  const auto column = [&](const std::string& name) {
    for (const auto& [k, v] : row.extra) {
      if (k == name) return v;
    }
    ADD_FAILURE() << "no column " << name;
    return -1.0;
  };
  EXPECT_EQ(column("observer_rows"), static_cast<double>(own[0]));
  EXPECT_EQ(column("target_rows"), static_cast<double>(own[1]));
}

TEST(PoolConfig, FixedMembersNeedThePoolAProbabilityAndValidSpecs) {
  const auto load = [](const std::string& pool) {
    return LoadConfigFromString("pool:\n" + pool, "<test>");
  };
  EXPECT_TRUE(
      load("  enabled: true\n  fixed_targets: [random, p]\n  fixed_probability: 0.2\n").ok());
  const auto error = [&](const std::string& pool) {
    Result<Config> c = load(pool);
    return c.ok() ? std::string() : c.status().message();
  };
  EXPECT_NE(error("  fixed_targets: [p]\n  fixed_probability: 0.2\n").find("pool.enabled"),
            std::string::npos);
  EXPECT_NE(error("  enabled: true\n  fixed_targets: [p]\n").find("fixed_probability"),
            std::string::npos);
  EXPECT_NE(error("  enabled: true\n  fixed_probability: 0.2\n").find("fixed_probability"),
            std::string::npos);
  EXPECT_NE(error("  enabled: true\n  fixed_observers: [bogus]\n  fixed_probability: 0.2\n")
                .find("pool.fixed_observers[0]"),
            std::string::npos);
  EXPECT_NE(error("  enabled: true\n  fixed_targets: p\n  fixed_probability: 0.2\n")
                .find("a list of strings"),
            std::string::npos);
  EXPECT_NE(error("  enabled: true\n  fixed_observers: [p]\n  fixed_probability: 0.9\n"
                  "  fixed_target_share: 0.9\n")
                .find("pool.fixed_target_share"),
            std::string::npos);
  EXPECT_TRUE(load("  enabled: true\n  fixed_observers: [p]\n  fixed_targets: [random]\n"
                   "  fixed_probability: 0.9\n  fixed_target_share: 0.9\n")
                  .ok());
  EXPECT_NE(error("  enabled: true\n  fixed_observers: [p]\n  fixed_targets: [random]\n"
                  "  fixed_probability: 0.9\n  fixed_target_share: 1.5\n")
                .find("fixed_target_share"),
            std::string::npos);
}

// fixed_target_share decides which agent learns in a fixed-member episode. Finished episodes
// are counted, so each agent's count is also weighted by how long its episodes last; that weight
// cancels in the ratio of the odds at two shares (expected (0.9/0.1) / (0.1/0.9) = 81). (Each
// copy's first episode plays both latest policies: a choice is drawn when an episode ends.)
TEST(PoolSampler, FixedTargetShareSplitsTheFixedEpisodesBetweenTheAgents) {
  double odds[2] = {0.0, 0.0};
  const double shares[2] = {0.1, 0.9};
  for (int s = 0; s < 2; ++s) {
    Config cfg = PoolConfigOn();
    cfg.pool.fixed_targets = {"p"};
    cfg.pool.fixed_observers = {"p"};
    cfg.pool.fixed_probability = 1.0;
    cfg.pool.fixed_target_share = shares[s];
    Sampler sampler(cfg, 64, 11);
    ASSERT_TRUE(sampler.init_status().ok()) << sampler.init_status().message();
    CoTrainer trainer(cfg);
    ASSERT_TRUE(sampler.SetWeights(trainer.Weights()).ok());
    int64_t learner[kNumAgents] = {0, 0};
    for (int k = 0; k < 12; ++k) {
      Fragment f;
      sampler.Sample(&f);
      for (const PoolEpisode& pe : f.pool_episodes) ++learner[static_cast<int>(pe.learner)];
    }
    ASSERT_GT(learner[0], 0) << "share " << shares[s];
    ASSERT_GT(learner[1], 0) << "share " << shares[s];
    odds[s] = static_cast<double>(learner[1]) / static_cast<double>(learner[0]);
  }
  EXPECT_GT(odds[1] / odds[0], 20.0) << odds[0] << " " << odds[1];
}

TEST(PoolSampler, ChoicesFollowTheProbabilitiesSent) {
  Config cfg = PoolConfigOn();
  CoTrainer trainer(cfg);
  Sampler sampler(cfg, 64, 7);
  PolicyWeights w = trainer.Weights();
  w.pool.push_back({AgentId::kObserver, 0, 0.2, w.agents[0]});
  w.pool.push_back({AgentId::kTarget, 0, 0.3, w.agents[1]});
  ASSERT_TRUE(sampler.SetWeights(w).ok());
  int64_t n = 0, obs_snap = 0, tgt_snap = 0;
  for (int k = 0; k < 8; ++k) {
    Fragment f;
    sampler.Sample(&f);
    n += static_cast<int64_t>(f.episodes.size() + f.pool_episodes.size());
    for (const PoolEpisode& pe : f.pool_episodes) {
      (pe.learner == AgentId::kTarget ? obs_snap : tgt_snap)++;
    }
  }
  // Episodes that started before SetWeights (one per copy) are all "both latest".
  const double started = static_cast<double>(n - 64);
  ASSERT_GT(started, 300.0);
  for (const auto& [count, p] : {std::pair<int64_t, double>{obs_snap, 0.2}, {tgt_snap, 0.3}}) {
    const double sigma = std::sqrt(started * p * (1 - p));
    EXPECT_NEAR(static_cast<double>(count), started * p, 5 * sigma + 1) << "p " << p;
  }
}

TEST(PoolSampler, SetWeightsRefusesBadPools) {
  Config off = SmallConfig();
  CoTrainer trainer(off);
  PolicyWeights w = trainer.Weights();
  w.version = 3;
  Sampler plain(off, 2, 1);
  PolicyWeights with_pool = w;
  with_pool.pool.push_back({AgentId::kTarget, 0, 0.5, w.agents[1]});
  Status st = plain.SetWeights(with_pool);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("pool.enabled is false"), std::string::npos) << st.message();
  EXPECT_EQ(plain.policy_version(), 0);

  Config on = PoolConfigOn();
  Sampler s(on, 2, 1);
  PolicyWeights bad = w;
  bad.pool.push_back({AgentId::kTarget, 0, 1.5, w.agents[1]});
  st = s.SetWeights(bad);
  EXPECT_NE(st.message().find("probability in [0, 1]"), std::string::npos) << st.message();
  bad.pool = {{AgentId::kTarget, 0, 0.6, w.agents[1]}, {AgentId::kObserver, 0, 0.6, w.agents[0]}};
  st = s.SetWeights(bad);
  EXPECT_NE(st.message().find("sum to"), std::string::npos) << st.message();
  bad.pool = {{AgentId::kTarget, 1, 0.5, w.agents[0]}};  // the observer's shapes
  st = s.SetWeights(bad);
  EXPECT_NE(st.message().find("pool snapshot target-1"), std::string::npos) << st.message();
  EXPECT_EQ(s.policy_version(), 0);
  EXPECT_EQ(s.num_snapshot_nets(), 0u);
}

// A learner loop as train-local runs it, with the pool on.
void TrainIterations(CoTrainer* t, Sampler* s, int iterations) {
  std::vector<Fragment> batch(2);
  for (int i = 0; i < iterations; ++i) {
    ASSERT_TRUE(s->SetWeights(t->Weights()).ok());
    for (auto& f : batch) s->Sample(&f);
    t->Train(batch);
  }
}

TEST(PoolTrainer, SnapshotsAreScoredAndPublished) {
  const Config cfg = PoolConfigOn();
  CoTrainer trainer(cfg);
  Sampler sampler(cfg, 8, 4);
  TrainIterations(&trainer, &sampler, 6);
  const OpponentPool& pool = trainer.pool();
  EXPECT_EQ(pool.snapshots(AgentId::kObserver).size(), 2u);  // capacity
  EXPECT_EQ(pool.snapshots(AgentId::kTarget).back().iteration, 6);
  EXPECT_GT(pool.recorded_episodes(), 0);
  bool scored = false;
  for (int a = 0; a < kNumAgents; ++a) {
    for (const PoolSnapshot& s : pool.snapshots(static_cast<AgentId>(a))) {
      scored |= s.episodes > 0 && s.score != 0.5;
    }
  }
  EXPECT_TRUE(scored);
  const PolicyWeights w = trainer.Weights();
  ASSERT_EQ(w.pool.size(), 4u);
  double total = 0.0;
  for (const PoolEntry& e : w.pool) total += e.probability;
  EXPECT_NEAR(total, cfg.pool.probability, 1e-12);
  EXPECT_EQ(w.pool[0].weights.size(), w.agents[0].size());
}

TEST(PoolTrainer, PoolSurvivesCheckpointAndResumeAndDamageIsRefused) {
  const Config cfg = PoolConfigOn();
  const fs::path dir = TempDir("resume");
  CoTrainer trainer(cfg);
  Sampler sampler(cfg, 8, 4);
  TrainIterations(&trainer, &sampler, 4);
  ASSERT_TRUE(trainer.SaveCheckpoint(dir.string()).ok());
  Result<std::string> ckpt = LatestCheckpointDir(dir.string());
  ASSERT_TRUE(ckpt.ok());
  EXPECT_TRUE(fs::exists(fs::path(*ckpt) / "opponent_pool.bin"));

  CoTrainer resumed(cfg);
  const Status st = resumed.LoadCheckpoint(*ckpt);
  ASSERT_TRUE(st.ok()) << st.message();
  const OpponentPool& a = trainer.pool();
  const OpponentPool& b = resumed.pool();
  EXPECT_EQ(b.recorded_episodes(), a.recorded_episodes());
  for (int k = 0; k < kNumAgents; ++k) {
    const AgentId id = static_cast<AgentId>(k);
    ASSERT_EQ(a.snapshots(id).size(), b.snapshots(id).size());
    for (size_t i = 0; i < a.snapshots(id).size(); ++i) {
      EXPECT_EQ(a.snapshots(id)[i].id, b.snapshots(id)[i].id);
      EXPECT_DOUBLE_EQ(a.snapshots(id)[i].score, b.snapshots(id)[i].score);
      ASSERT_EQ(a.snapshots(id)[i].weights.size(), b.snapshots(id)[i].weights.size());
      for (size_t j = 0; j < a.snapshots(id)[i].weights.size(); ++j) {
        EXPECT_EQ(a.snapshots(id)[i].weights[j].data, b.snapshots(id)[i].weights[j].data);
      }
    }
  }
  // Training continues identically from the restored pool and samplers.
  Sampler s2(cfg, 8, 4);
  Sampler s1(cfg, 8, 4);
  TrainIterations(&trainer, &s1, 2);
  TrainIterations(&resumed, &s2, 2);
  const PolicyWeights wa = trainer.Weights(), wb = resumed.Weights();
  for (int k = 0; k < kNumAgents; ++k) {
    ASSERT_EQ(wa.agents[k].size(), wb.agents[k].size());
    for (size_t j = 0; j < wa.agents[k].size(); ++j) {
      EXPECT_EQ(wa.agents[k][j].data, wb.agents[k][j].data) << wa.agents[k][j].name;
    }
  }
  ASSERT_EQ(wa.pool.size(), wb.pool.size());
  for (size_t i = 0; i < wa.pool.size(); ++i) {
    EXPECT_EQ(wa.pool[i].id, wb.pool[i].id);
    EXPECT_DOUBLE_EQ(wa.pool[i].probability, wb.pool[i].probability);
    EXPECT_EQ(wa.pool[i].weights.back().data, wb.pool[i].weights.back().data);
  }

  // A damaged pool file fails the checkpoint's checksum: the trainer stays as it was.
  {
    std::fstream bin(fs::path(*ckpt) / "opponent_pool.bin",
                     std::ios::in | std::ios::out | std::ios::binary);
    bin.seekp(40);
    bin.put('\x7f');
  }
  CoTrainer fresh(cfg);
  const Status bad = fresh.LoadCheckpoint(*ckpt);
  EXPECT_EQ(bad.code(), StatusCode::kDataLoss) << bad.message();
  EXPECT_NE(bad.message().find("opponent_pool.bin"), std::string::npos) << bad.message();
  EXPECT_EQ(fresh.pool().snapshots(AgentId::kObserver).size(), 0u);
  EXPECT_EQ(fresh.version(), 0);

  // A checkpoint of a run without the pool resumes with an empty pool.
  Config off_cfg = cfg;
  off_cfg.pool.enabled = false;
  const fs::path off_dir = TempDir("off");
  CoTrainer off(off_cfg);
  Sampler s3(off_cfg, 8, 4);
  TrainIterations(&off, &s3, 1);
  ASSERT_TRUE(off.SaveCheckpoint(off_dir.string()).ok());
  CoTrainer on(cfg);
  ASSERT_TRUE(on.LoadCheckpoint(*LatestCheckpointDir(off_dir.string())).ok());
  EXPECT_EQ(on.pool().snapshots(AgentId::kObserver).size(), 0u);
  EXPECT_EQ(on.version(), 1);
  fs::remove_all(dir);
  fs::remove_all(off_dir);
}

}  // namespace
}  // namespace cotrain
