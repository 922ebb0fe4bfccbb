// Sampler: fragment shapes and contents consistent with the environment, weights, determinism.
#include "actor/sampler.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/nn/weights.h"
#include "learner/co_trainer.h"

namespace cotrain {
namespace {

Config ShortEpisodes() {
  Config cfg;
  cfg.env.t_max = 40.0;  // 20 steps: truncations inside a fragment
  cfg.train.fragment_length = 50;
  return cfg;
}

TEST(Sampler, FragmentShapesAndContentsMatchTheEnv) {
  const Config cfg = ShortEpisodes();
  const int E = 5;
  Sampler s(cfg, E, 7);
  Fragment f;
  s.Sample(&f);
  const int L = cfg.train.fragment_length;
  EXPECT_EQ(f.env_steps(), L * E);
  int truncations = 0;
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentFragment& af = f.agents[a];
    const int d = ObsDim(static_cast<AgentId>(a));
    EXPECT_EQ(af.agent, static_cast<AgentId>(a));
    EXPECT_EQ(af.num_envs, E);
    EXPECT_EQ(af.length, L);
    EXPECT_EQ(af.obs_dim, d);
    EXPECT_EQ(af.obs.size(), size_t(L * E * d));
    EXPECT_EQ(af.actions.size(), size_t(L * E));
    EXPECT_EQ(af.logp.size(), size_t(L * E));
    EXPECT_EQ(af.last_obs.size(), size_t(E * d));
    int n_trunc = 0;
    for (int i = 0; i < L * E; ++i) {
      n_trunc += af.truncated[i] && !af.terminated[i];
      // Behaviour log-prob of the stored (unclipped) action under the stored Gaussian.
      const double z = (af.actions[i] - af.mean[i]) * std::exp(-af.log_std[i]);
      EXPECT_NEAR(af.logp[i], -0.5 * z * z - af.log_std[i] - 0.9189385332, 1e-4);
    }
    EXPECT_EQ(af.truncated_obs.size(), size_t(n_trunc * d));
    if (a == 0) truncations = n_trunc;
    for (float x : af.obs) EXPECT_LE(std::abs(x), 1.0f);
  }
  EXPECT_GT(truncations, 0);
  // Rewards: r_T = -r_O; an episode ends every 20 steps at most.
  for (int i = 0; i < L * E; ++i) {
    EXPECT_FLOAT_EQ(f.agents[1].rewards[i], -f.agents[0].rewards[i]);
    EXPECT_EQ(f.agents[0].terminated[i], f.agents[1].terminated[i]);
  }
  EXPECT_GE(f.episodes.size(), size_t(2 * E));
  // Observations: row t+1 of a copy equals the env's observation after step t unless it ended;
  // last_obs is the env's current observation.
  for (int a = 0; a < kNumAgents; ++a) {
    const int d = ObsDim(static_cast<AgentId>(a));
    for (int k = 0; k < E * d; ++k) {
      EXPECT_EQ(f.agents[a].last_obs[k], s.env().obs(static_cast<AgentId>(a))[k]);
    }
  }
  // The first fragment's first observations are the env's reset observations.
  VectorEnv ref(cfg.env, E, 7);
  ref.Reset();
  for (int k = 0; k < E * kObserverObsDim; ++k)
    EXPECT_EQ(f.agents[0].obs[k], ref.obs(AgentId::kObserver)[k]);
  // Replaying the recorded actions in a fresh env reproduces rewards and observations.
  for (int t = 0; t < L; ++t) {
    for (int k = 0; k < E * kTargetObsDim; ++k) {
      ASSERT_EQ(f.agents[1].obs[t * E * kTargetObsDim + k], ref.obs(AgentId::kTarget)[k]) << t;
    }
    ref.Step(&f.agents[0].actions[t * E], &f.agents[1].actions[t * E]);
    for (int e = 0; e < E; ++e) {
      ASSERT_EQ(f.agents[0].rewards[t * E + e], ref.reward(AgentId::kObserver)[e]);
      ASSERT_EQ(f.agents[0].truncated[t * E + e], ref.truncated()[e]);
    }
  }
}

TEST(Sampler, DeterministicAndVersioned) {
  const Config cfg = ShortEpisodes();
  Sampler a(cfg, 3, 9), b(cfg, 3, 9);
  CoTrainer trainer(cfg);
  PolicyWeights w = trainer.Weights();
  w.version = 42;
  ASSERT_TRUE(a.SetWeights(w).ok());
  ASSERT_TRUE(b.SetWeights(w).ok());
  EXPECT_EQ(a.policy_version(), 42);
  Fragment fa, fb;
  a.Sample(&fa);
  b.Sample(&fb);
  EXPECT_EQ(fa.policy_version, 42);
  EXPECT_EQ(fa.agents[0].actions, fb.agents[0].actions);
  EXPECT_EQ(fa.agents[1].obs, fb.agents[1].obs);
  // The sampler's batched inference equals the trainer's module.
  torch::NoGradGuard ng;
  const torch::Tensor obs = torch::from_blob(fa.agents[0].obs.data(), {3, kObserverObsDim}).clone();
  auto [mean, ls] = trainer.learner(AgentId::kObserver).model()->pi->forward(obs);
  for (int e = 0; e < 3; ++e) {
    EXPECT_NEAR(fa.agents[0].mean[e], mean[e][0].item<float>(), 1e-6);
    EXPECT_NEAR(fa.agents[0].log_std[e], ls[e][0].item<float>(), 1e-6);
  }
  // Buffers are reused: a second fragment keeps capacity.
  const float* p = fa.agents[0].obs.data();
  a.Sample(&fa);
  EXPECT_EQ(p, fa.agents[0].obs.data());
}

// Per-agent widths (model.target.hidden): the trainer's and the sampler's networks agree on
// each agent's shapes, and the sampler acts with the trainer's target network.
TEST(Sampler, PerAgentWidthsMatchTheTrainers) {
  Config cfg = ShortEpisodes();
  cfg.model.hidden = {12, 12};
  cfg.model.target.hidden = {5};
  CoTrainer trainer(cfg);
  EXPECT_EQ(trainer.learner(AgentId::kTarget).model()->pi->net->layers[0]->weight.size(0), 5);
  EXPECT_EQ(trainer.learner(AgentId::kObserver).model()->pi->net->layers[0]->weight.size(0), 12);
  Sampler s(cfg, 3, 2);
  ASSERT_TRUE(s.SetWeights(trainer.Weights()).ok());
  Fragment f;
  s.Sample(&f);
  torch::NoGradGuard ng;
  const torch::Tensor obs = torch::from_blob(f.agents[1].obs.data(), {3, kTargetObsDim}).clone();
  auto [mean, ls] = trainer.learner(AgentId::kTarget).model()->pi->forward(obs);
  for (int e = 0; e < 3; ++e) EXPECT_NEAR(f.agents[1].mean[e], mean[e][0].item<float>(), 1e-6);
  // A sampler built with the shared widths refuses the narrower target.
  Config shared = cfg;
  shared.model.target.hidden.clear();
  Sampler wrong(shared, 2, 1);
  EXPECT_FALSE(wrong.SetWeights(trainer.Weights()).ok());
}

TEST(Sampler, SetWeightsRejectsMismatch) {
  const Config cfg = ShortEpisodes();
  Sampler s(cfg, 2, 1);
  Config big = cfg;
  big.model.hidden = {8};
  CoTrainer other(big);
  const Status st = s.SetWeights(other.Weights());
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(s.policy_version(), 0);
  PolicyWeights empty;
  EXPECT_FALSE(s.SetWeights(empty).ok());
}

}  // namespace
}  // namespace cotrain
