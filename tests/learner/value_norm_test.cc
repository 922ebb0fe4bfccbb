// Value normalisation (PopArt): the statistics' move leaves the critic's outputs unchanged, and a
// critic fed value targets shaped like the target agent's (negative, mean ~-22, sd ~14) collapses
// to a constant without normalisation and learns with it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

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

// The regression's PPO settings: value targets = rewards (gamma = lambda = 0), no value clip in
// effect, no KL term.
Config RegressionConfig(bool normalise) {
  Config cfg;
  cfg.ppo.gamma = 0.0;
  cfg.ppo.lambda = 0.0;
  cfg.ppo.lr = 1e-3;
  cfg.ppo.num_sgd_iter = 4;
  cfg.ppo.sgd_minibatch_size = 512;
  cfg.ppo.train_batch_size = 4096;
  cfg.ppo.vf_clip_param = 1e4;
  cfg.ppo.kl_coeff = 0.0;
  cfg.ppo.value_normalization = normalise;
  return cfg;
}

// Explained variance of fresh regression targets by the critic after `batches` train batches, and
// the saturation of its hidden layers.
AgentTrainStats CriticAfterTraining(bool normalise, int batches) {
  const Config cfg = RegressionConfig(normalise);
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

// GAE with gamma and lambda > 0 on a normalised critic: the advantages must be computed from the
// critic's values in return units (ret_mean + ret_std * net), and the value targets given in its
// normalised units. Computed from normalised values instead, every advantage would be off by the
// scale of the statistics (here a standard deviation of ~15).
TEST(ValueNormalization, GaeDiscountsTheCriticsValuesInReturnUnits) {
  Config cfg = RegressionConfig(/*normalise=*/true);
  cfg.ppo.gamma = 0.99;
  cfg.ppo.lambda = 0.95;
  cfg.ppo.standardize_advantages = false;  // the packed advantages are GAE's own
  torch::manual_seed(5);
  AgentLearner learner(AgentId::kTarget, cfg);
  Rng data(11), shuffle(12);
  for (int b = 0; b < 5; ++b) {
    const AgentFragment f = RegressionFragment(data, 64, 64);
    learner.Train({&f}, cfg.ppo.lr, shuffle);
  }
  ValueNet& vf = learner.model()->vf;
  ASSERT_LT(vf->ret_mean_value(), -5.0);  // the statistics are far from (0, 1)
  AgentFragment fresh = RegressionFragment(data, 64, 64);
  const int envs = fresh.num_envs, len = fresh.length;
  for (int e = 0; e < envs; e += 7) fresh.terminated[static_cast<size_t>(30) * envs + e] = 1;
  for (size_t i = 0; i < fresh.last_obs.size(); ++i) fresh.last_obs[i] = fresh.obs[i];
  std::vector<double> v(static_cast<size_t>(envs) * len), v_last(envs);
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor obs = torch::from_blob(fresh.obs.data(), {envs * len, 4}, torch::kFloat);
    const torch::Tensor last = torch::from_blob(fresh.last_obs.data(), {envs, 4}, torch::kFloat);
    const torch::Tensor vo = vf->forward(obs).reshape({-1}).to(torch::kDouble).contiguous();
    const torch::Tensor vl = vf->forward(last).reshape({-1}).to(torch::kDouble).contiguous();
    std::copy(vo.data_ptr<double>(), vo.data_ptr<double>() + v.size(), v.begin());
    std::copy(vl.data_ptr<double>(), vl.data_ptr<double>() + envs, v_last.begin());
  }
  std::vector<double> adv(v.size());
  for (int e = 0; e < envs; ++e) {
    double a = 0.0;
    for (int t = len - 1; t >= 0; --t) {
      const size_t i = static_cast<size_t>(t) * envs + e;
      const bool end = fresh.terminated[i] != 0;
      const double next = end ? 0.0 : (t == len - 1 ? v_last[e] : v[i + envs]);
      const double delta = fresh.rewards[i] + cfg.ppo.gamma * next - v[i];
      a = delta + (end ? 0.0 : cfg.ppo.gamma * cfg.ppo.lambda * a);
      adv[i] = a;
    }
  }
  AgentTrainStats stats;
  const torch::Tensor packed = learner.PackBatch({&fresh}, &stats).to(torch::kDouble);
  const PackedColumns& c = learner.columns();
  const double mean = vf->ret_mean_value(), std = vf->ret_std.item<double>();
  double worst_adv = 0.0, worst_target = 0.0, scale = 0.0;
  for (size_t i = 0; i < adv.size(); ++i) {
    const double got = packed[static_cast<int64_t>(i)][c.advantage()].item<double>();
    const double target = packed[static_cast<int64_t>(i)][c.value_target()].item<double>();
    worst_adv = std::max(worst_adv, std::abs(got - adv[i]));
    worst_target = std::max(worst_target, std::abs(target - (adv[i] + v[i] - mean) / std));
    scale = std::max(scale, std::abs(adv[i]));
  }
  EXPECT_GT(scale, 10.0);
  EXPECT_LT(worst_adv, 1e-3 * scale) << "largest advantage " << scale;
  EXPECT_LT(worst_target, 1e-3) << "normalised value targets, statistics " << mean << ", " << std;
}

}  // namespace
}  // namespace cotrain
