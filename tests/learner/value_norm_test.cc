// Value normalisation (PopArt): the statistics' move leaves the critic's outputs unchanged, and a
// critic fed value targets shaped like the target agent's (negative, mean ~-22, sd ~14) collapses
// to a constant without normalisation and learns with it.
#include <gtest/gtest.h>

#include <cmath>

#include "common/util/rng.h"
#include "learner/ppo.h"

namespace cotrain {
namespace {

TEST(ValueNormalization, MovingTheStatisticsPreservesEveryOutput) {
  Config cfg;
  torch::manual_seed(3);
  ValueNet vf(4, cfg.model);
  const torch::Tensor x = torch::randn({50, 4});
  const torch::Tensor before = vf->forward(x).clone();
  vf->SetReturnStats(-28.0, 16.0);
  EXPECT_TRUE(torch::allclose(vf->forward(x), before, 1e-4, 1e-4));
  vf->SetReturnStats(3.5, 0.25);
  EXPECT_TRUE(torch::allclose(vf->forward(x), before, 1e-4, 1e-4));
  EXPECT_DOUBLE_EQ(vf->ret_mean_value(), 3.5);
  EXPECT_DOUBLE_EQ(vf->ret_std_value(), 0.25);
  // What the MLP itself learns is (V - mean) / std.
  EXPECT_TRUE(torch::allclose(vf->net->forward(x).squeeze(1), (before - 3.5) / 0.25, 1e-3, 1e-3));
}

// One fragment of the target agent (obs dim 4) whose value targets are exactly its rewards
// (gamma = 0), shaped like the target's discounted returns in a co-training run (measured on
// `cotrain rollout` traces: mean -22, sd 14): near the observer (d/d_max < 0.4) about -27 with a
// spread of ~11, far from it (where the episode soon ends at d_max) close to 0. Half of the
// observations are near, as in those traces; omega ~ N(-0.09, 0.1), the bearing uniform. About
// half of the variance can be explained from d/d_max.
AgentFragment RegressionFragment(Rng& rng, int envs, int length) {
  AgentFragment f;
  f.agent = AgentId::kTarget;
  f.num_envs = envs;
  f.length = length;
  f.obs_dim = 4;
  const size_t n = static_cast<size_t>(envs) * length;
  f.obs.resize(n * 4);
  f.rewards.resize(n);
  for (size_t i = 0; i < n; ++i) {
    float* o = &f.obs[i * 4];
    const double u = rng.Uniform();
    const double d = rng.Uniform() < 0.5 ? 0.3 * u : 0.3 + 0.7 * u;
    const double bearing = 2.0 * M_PI * rng.Uniform();
    o[0] = static_cast<float>(0.1 * rng.Normal() - 0.09);
    o[1] = static_cast<float>(d);
    o[2] = static_cast<float>(std::sin(bearing));
    o[3] = static_cast<float>(std::cos(bearing));
    const double far = 1.0 / (1.0 + std::exp(-15.0 * (d - 0.55)));
    f.rewards[i] =
        static_cast<float>(-27.0 * (1.0 - far) + (11.0 * (1.0 - far) + 1.0) * rng.Normal());
  }
  f.actions.assign(n, 0.0f);
  f.mean.assign(n, 0.0f);
  f.log_std.assign(n, 0.0f);
  f.logp.assign(n, static_cast<float>(-kHalfLog2Pi));
  f.terminated.assign(n, 0);
  f.truncated.assign(n, 0);
  f.last_obs.assign(static_cast<size_t>(envs) * 4, 0.0f);
  return f;
}

// Explained variance of fresh regression targets by the critic after `batches` train batches, and
// the saturation of its hidden layers.
AgentTrainStats CriticAfterTraining(bool normalise, int batches) {
  Config cfg;
  cfg.ppo.gamma = 0.0;  // value target = reward
  cfg.ppo.lambda = 0.0;
  cfg.ppo.lr = 1e-3;
  cfg.ppo.num_sgd_iter = 4;
  cfg.ppo.sgd_minibatch_size = 512;
  cfg.ppo.train_batch_size = 4096;
  cfg.ppo.vf_clip_param = 1e4;
  cfg.ppo.kl_coeff = 0.0;
  cfg.ppo.value_normalization = normalise;
  torch::manual_seed(5);
  AgentLearner learner(AgentId::kTarget, cfg);
  Rng data(11), shuffle(12);
  for (int b = 0; b < batches; ++b) {
    const AgentFragment f = RegressionFragment(data, 64, 64);
    learner.Train({&f}, cfg.ppo.lr, shuffle);
  }
  const AgentFragment fresh = RegressionFragment(data, 64, 64);
  AgentTrainStats stats;
  const torch::Tensor packed = learner.PackBatch({&fresh}, &stats);  // before any update on it
  learner.MeasureHealth(packed, &stats);
  return stats;
}

TEST(ValueNormalization, RawTargetsOfTheTargetsScaleSaturateTheCriticNormalisedOnesDoNot) {
  const AgentTrainStats raw = CriticAfterTraining(false, 30);
  const AgentTrainStats normalised = CriticAfterTraining(true, 30);
  std::printf(
      "after 30 batches: raw targets: explained variance %.3f, last hidden layer %.2f "
      "saturated; normalised: %.3f, %.2f\n",
      raw.explained_var, raw.vf_saturation.back(), normalised.explained_var,
      normalised.vf_saturation.back());
  EXPECT_LT(raw.explained_var, 0.05);
  EXPECT_GT(raw.vf_saturation.back(), 0.9);
  EXPECT_GT(normalised.explained_var, 0.35);
  EXPECT_LT(normalised.vf_saturation.back(), 0.2);
  // The statistics follow the targets (mean about -15 over near and far states).
  EXPECT_LT(normalised.value_mean, -8.0);
  EXPECT_GT(normalised.value_std, 8.0);
}

}  // namespace
}  // namespace cotrain
