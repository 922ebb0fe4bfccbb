#include "common/env/vector_env.h"

#include <gtest/gtest.h>

#include <vector>

namespace cotrain {
namespace {

// Copy i of a vector env behaves exactly like a lone TrackingEnv seeded seed + i, including its
// automatic resets, and final_obs holds the observation that ended each episode.
TEST(VectorEnv, CopiesMatchLoneEnvsAndKeepFinalObservations) {
  EnvConfig cfg;
  cfg.t_max = 60.0;  // 30 steps: many resets
  const int k = 5;
  const uint64_t seed = 40;
  VectorEnv venv(cfg, k, seed);
  venv.Reset();
  std::vector<TrackingEnv> lone;
  std::vector<std::vector<float>> lo(k, std::vector<float>(6)), lt(k, std::vector<float>(4));
  for (int i = 0; i < k; ++i) {
    lone.emplace_back(cfg, seed + i);
    lone[i].Reset(lo[i].data(), lt[i].data());
  }
  Rng rng(1);
  std::vector<float> ao(k), at(k);
  int finished = 0;
  for (int step = 0; step < 200; ++step) {
    for (int i = 0; i < k; ++i) {
      for (int d = 0; d < 6; ++d) ASSERT_EQ(venv.obs(AgentId::kObserver)[i * 6 + d], lo[i][d]);
      for (int d = 0; d < 4; ++d) ASSERT_EQ(venv.obs(AgentId::kTarget)[i * 4 + d], lt[i][d]);
      ASSERT_EQ(venv.true_bearing(AgentId::kObserver)[i], lone[i].true_bearing_to_target());
      ASSERT_EQ(venv.true_bearing(AgentId::kTarget)[i], lone[i].true_bearing_to_observer());
      ao[i] = static_cast<float>(rng.Uniform(-1, 1));
      at[i] = static_cast<float>(rng.Uniform(-1, 1));
    }
    venv.Step(ao.data(), at.data());
    size_t f = 0;
    for (int i = 0; i < k; ++i) {
      const StepResult r = lone[i].Step(ao[i], at[i], lo[i].data(), lt[i].data());
      EXPECT_EQ(venv.reward(AgentId::kObserver)[i], static_cast<float>(r.reward_observer));
      EXPECT_EQ(venv.reward(AgentId::kTarget)[i], static_cast<float>(r.reward_target));
      EXPECT_EQ(venv.terminated()[i], r.terminated);
      EXPECT_EQ(venv.truncated()[i], r.truncated);
      if (r.done()) {
        for (int d = 0; d < 6; ++d)
          EXPECT_EQ(venv.final_obs(AgentId::kObserver)[i * 6 + d], lo[i][d]);
        for (int d = 0; d < 4; ++d)
          EXPECT_EQ(venv.final_obs(AgentId::kTarget)[i * 4 + d], lt[i][d]);
        ASSERT_LT(f, venv.finished().size());
        const FinishedEpisode& fe = venv.finished()[f++];
        EXPECT_EQ(fe.env_index, i);
        EXPECT_EQ(fe.stats.observer_return, lone[i].episode_stats().observer_return);
        EXPECT_EQ(fe.stats.length, lone[i].episode_stats().length);
        EXPECT_EQ(fe.stats.ospa, lone[i].episode_stats().ospa);
        ++finished;
        lone[i].Reset(lo[i].data(), lt[i].data());
      }
    }
    EXPECT_EQ(f, venv.finished().size());
  }
  EXPECT_GE(finished, k * 6);
  EXPECT_EQ(venv.total_steps(), 200 * k);
}

// In per-episode seeding an episode's outcome does not depend on the number of copies.
TEST(VectorEnv, PerEpisodeSeedingIsIndependentOfCopyCount) {
  EnvConfig cfg;
  cfg.t_max = 40.0;
  auto run = [&](int k) {
    VectorEnv venv(cfg, k, 7, EpisodeSeeding::kPerEpisode);
    venv.Reset();
    std::vector<double> returns(12, -1.0);
    std::vector<float> ao(k, 0.2f), at(k, -0.4f);
    int got = 0;
    while (got < 12) {
      venv.Step(ao.data(), at.data());
      for (const auto& f : venv.finished()) {
        if (f.episode_id < 12) {
          returns[f.episode_id] = f.stats.observer_return;
          ++got;
        }
      }
    }
    return returns;
  };
  EXPECT_EQ(run(1), run(5));
  EXPECT_EQ(run(3), run(12));
}

}  // namespace
}  // namespace cotrain
