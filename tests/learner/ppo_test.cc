// PPO maths: GAE, clipped surrogate, KL term and coefficient rule, value clip, one update.
#include "learner/ppo.h"

#include <gtest/gtest.h>

#include <cmath>

#include "actor/sampler.h"

namespace cotrain {
namespace {

// E = 2 copies, L = 3 steps. Copy 0: no episode end (bootstrap from last_obs). Copy 1: step 1
// terminates, step 2 is truncated (bootstrap from its final observation).
TEST(Gae, HandComputedWithTruncationTerminationAndFragmentEnd) {
  AgentFragment f;
  f.num_envs = 2;
  f.length = 3;
  f.obs_dim = 1;
  f.rewards = {1.0f, 10.0f, 2.0f, 20.0f, 3.0f, 30.0f};  // (t, e)
  f.terminated = {0, 0, 0, 1, 0, 0};
  f.truncated = {0, 0, 0, 0, 0, 1};
  const float values[6] = {0.5f, 5.0f, 0.6f, 6.0f, 0.7f, 7.0f};
  const float trunc_values[1] = {9.0f};
  const float last_values[2] = {0.8f, 8.0f};
  const double g = 0.9, l = 0.8;
  float adv[6], vt[6];
  ComputeGae(f, values, trunc_values, last_values, g, l, adv, vt);
  // Copy 0.
  const double d02 = 3.0 + g * 0.8 - 0.7;
  const double d01 = 2.0 + g * 0.7 - 0.6;
  const double d00 = 1.0 + g * 0.6 - 0.5;
  const double a02 = d02, a01 = d01 + g * l * a02, a00 = d00 + g * l * a01;
  EXPECT_NEAR(adv[4], a02, 1e-5);
  EXPECT_NEAR(adv[2], a01, 1e-5);
  EXPECT_NEAR(adv[0], a00, 1e-5);
  EXPECT_NEAR(vt[0], a00 + 0.5, 1e-5);
  // Copy 1: t = 2 truncated -> V(final obs) = 9; t = 1 terminated -> no bootstrap, no chaining.
  const double a12 = 30.0 + g * 9.0 - 7.0;
  const double a11 = 20.0 - 6.0;
  const double a10 = (10.0 + g * 6.0 - 5.0) + g * l * a11;
  EXPECT_NEAR(adv[5], a12, 1e-5);
  EXPECT_NEAR(adv[3], a11, 1e-5);
  EXPECT_NEAR(adv[1], a10, 1e-5);
  EXPECT_NEAR(vt[3], a11 + 6.0, 1e-5);
}

TEST(Gae, LambdaOneIsDiscountedReturn) {
  AgentFragment f;
  f.num_envs = 1;
  f.length = 4;
  f.rewards = {1, 1, 1, 1};
  f.terminated = {0, 0, 0, 1};
  f.truncated = {0, 0, 0, 0};
  const float values[4] = {3, -2, 7, 0.5};
  const float last[1] = {100};
  float adv[4], vt[4];
  ComputeGae(f, values, nullptr, last, 0.5, 1.0, adv, vt);
  EXPECT_NEAR(vt[3], 1.0, 1e-6);
  EXPECT_NEAR(vt[2], 1.5, 1e-6);
  EXPECT_NEAR(vt[1], 1.75, 1e-6);
  EXPECT_NEAR(vt[0], 1.875, 1e-6);
}

struct LossCase {
  torch::Tensor act, old_logp, old_mean, old_ls, adv, vt, mean, ls, value;
};

LossCase MakeCase(double ratio0, double ratio1, double adv0, double adv1) {
  LossCase c;
  c.old_mean = torch::zeros({2, 1});
  c.old_ls = torch::zeros({2, 1});
  c.act = torch::full({2, 1}, 0.5f);
  c.mean = torch::zeros({2, 1}).requires_grad_(true);
  c.ls = torch::zeros({2, 1}).requires_grad_(true);
  // old_logp chosen so that ratio = exp(logp_new - old_logp) has the given values.
  const torch::Tensor lp = GaussianLogProb(c.act, c.old_mean, c.old_ls);
  c.old_logp = lp - torch::log(torch::tensor({ratio0, ratio1}, torch::kFloat32).reshape({2, 1}));
  c.adv = torch::tensor({adv0, adv1}, torch::kFloat32).reshape({2, 1});
  c.vt = torch::zeros({2, 1});
  c.value = torch::zeros({2, 1}).requires_grad_(true);
  return c;
}

TEST(PpoLoss, ClippedSurrogateHasZeroGradientWhereClipped) {
  PpoConfig ppo;
  ppo.clip_param = 0.2;
  // Sample 0: A > 0 and ratio 1.5 > 1.2: clipped. Sample 1: ratio 1.1 inside: not clipped.
  LossCase c = MakeCase(1.5, 1.1, 1.0, 1.0);
  PpoLossTerms t = PpoLoss(c.act, c.old_logp, c.old_mean, c.old_ls, c.adv, c.vt, c.mean, c.ls,
                           c.value, ppo, 0.0);
  (-t.surrogate).backward();
  EXPECT_EQ(c.mean.grad()[0][0].item<float>(), 0.0f);
  EXPECT_EQ(c.ls.grad()[0][0].item<float>(), 0.0f);
  EXPECT_NE(c.mean.grad()[1][0].item<float>(), 0.0f);
  // Negative advantage and ratio below 1 - clip: clipped too; above 1 + clip: not clipped.
  LossCase d = MakeCase(0.5, 1.5, -1.0, -1.0);
  t = PpoLoss(d.act, d.old_logp, d.old_mean, d.old_ls, d.adv, d.vt, d.mean, d.ls, d.value, ppo,
              0.0);
  (-t.surrogate).backward();
  EXPECT_EQ(d.mean.grad()[0][0].item<float>(), 0.0f);
  EXPECT_NE(d.mean.grad()[1][0].item<float>(), 0.0f);
  // Surrogate value: mean(min(r A, clip(r) A)).
  EXPECT_NEAR(t.surrogate.item<float>(), 0.5 * (-0.8 + -1.5), 1e-5);
}

TEST(PpoLoss, KlTermAndValueClip) {
  PpoConfig ppo;
  ppo.vf_clip_param = 4.0;
  ppo.vf_loss_coeff = 0.5;
  LossCase c = MakeCase(1.0, 1.0, 0.0, 0.0);
  c.old_mean = torch::tensor({0.3f, -0.2f}).reshape({2, 1});
  c.old_ls = torch::tensor({-0.1f, 0.2f}).reshape({2, 1});
  c.vt = torch::tensor({1.0f, 10.0f}).reshape({2, 1});  // errors 1 (kept) and 10 (clipped at 4)
  PpoLossTerms t = PpoLoss(c.act, c.old_logp, c.old_mean, c.old_ls, c.adv, c.vt, c.mean, c.ls,
                           c.value, ppo, 0.7);
  const torch::Tensor kl = GaussianKl(c.old_mean, c.old_ls, c.mean.detach(), c.ls.detach()).mean();
  EXPECT_NEAR(t.kl.item<float>(), kl.item<float>(), 1e-6);
  EXPECT_NEAR(t.vf_loss.item<float>(), 0.5 * (1.0 + 4.0), 1e-5);
  EXPECT_NEAR(t.total.item<float>(),
              0.5 * t.vf_loss.item<float>() - t.surrogate.item<float>() + 0.7 * kl.item<float>(),
              1e-5);
  t.total.backward();
  // The clipped value error passes no gradient: the critic stops learning from such samples.
  EXPECT_EQ(c.value.grad()[1][0].item<float>(), 0.0f);
  EXPECT_NE(c.value.grad()[0][0].item<float>(), 0.0f);
  // The KL gradient pulls the mean toward the behaviour mean.
  EXPECT_LT(c.mean.grad()[0][0].item<float>(), 0.0f);
}

TEST(PpoLoss, KlCoefficientRule) {
  EXPECT_DOUBLE_EQ(UpdateKlCoeff(0.2, 0.021, 0.01), 0.2 * 1.5);
  EXPECT_DOUBLE_EQ(UpdateKlCoeff(0.2, 0.0049, 0.01), 0.1);
  EXPECT_DOUBLE_EQ(UpdateKlCoeff(0.2, 0.01, 0.01), 0.2);
  EXPECT_DOUBLE_EQ(UpdateKlCoeff(0.2, 0.02, 0.01), 0.2);
  EXPECT_DOUBLE_EQ(UpdateKlCoeff(0.2, 0.005, 0.01), 0.2);
}

TEST(AgentLearner, TrainReportsStatsAndAppliesKlRule) {
  Config cfg;
  cfg.train.fragment_length = 32;
  cfg.ppo.num_sgd_iter = 2;
  cfg.ppo.sgd_minibatch_size = 256;
  Sampler sampler(cfg, 16, 1);
  Fragment frag;
  sampler.Sample(&frag);
  AgentLearner learner(AgentId::kObserver, cfg);
  const torch::Tensor before = learner.flat_params().clone();
  Rng rng(5);
  const double k0 = learner.kl_coeff();
  AgentTrainStats s = learner.Train({&frag.agents[0]}, cfg.ppo.lr, rng);
  EXPECT_TRUE(std::isfinite(s.policy_loss));
  EXPECT_GT(s.vf_loss, 0.0);
  EXPECT_GE(s.kl, 0.0);
  EXPECT_GT(s.grad_norm, 0.0);
  EXPECT_DOUBLE_EQ(s.kl_coeff, UpdateKlCoeff(k0, s.kl, cfg.ppo.kl_target));
  EXPECT_DOUBLE_EQ(learner.kl_coeff(), s.kl_coeff);
  EXPECT_FALSE(torch::equal(before, learner.flat_params()));
  // Parameters and gradients stay views of the flat buffers.
  for (auto& p : learner.model()->parameters()) {
    EXPECT_EQ(p.storage().data(), learner.flat_params().storage().data());
  }
}

// model.observer.policy_ignores: the ignored entries' first-layer weights are zero from the start
// and stay zero through training (fused and autograd gradients alike), so the policy's output does
// not depend on them; the other entries' weights learn.
TEST(AgentLearner, IgnoredObservationEntriesNeverReachThePolicy) {
  for (const bool fused : {true, false}) {
    SCOPED_TRACE(fused ? "fused" : "autograd");
    Config cfg;
    cfg.train.fragment_length = 32;
    cfg.ppo.num_sgd_iter = 2;
    cfg.ppo.sgd_minibatch_size = 256;
    cfg.ppo.fused_update = fused;
    cfg.model.central_critic = true;
    cfg.model.observer.policy_ignores = {0, 5};
    Sampler sampler(cfg, 16, 1);
    Fragment frag;
    sampler.Sample(&frag);
    AgentLearner learner(AgentId::kObserver, cfg);
    const torch::Tensor w = learner.model()->pi->net->layers.front()->weight;
    const torch::Tensor before = w.clone();
    Rng rng(5);
    learner.Train({&frag.agents[0]}, cfg.ppo.lr, rng, {&frag.agents[1]});
    EXPECT_EQ(w.select(1, 0).abs().max().item<float>(), 0.0f);
    EXPECT_EQ(w.select(1, 5).abs().max().item<float>(), 0.0f);
    EXPECT_FALSE(torch::equal(before.select(1, 1), w.select(1, 1)));  // the rest learns
    torch::NoGradGuard ng;
    torch::Tensor obs = torch::rand({4, kObserverObsDim});
    torch::Tensor other = obs.clone();
    other.select(1, 0).fill_(0.9f);
    other.select(1, 5).fill_(-0.7f);
    EXPECT_TRUE(torch::equal(learner.model()->pi->forward(obs).first,
                             learner.model()->pi->forward(other).first));
  }
}

// ppo.target.* (and ppo.observer.*) give one agent its own epochs, minibatch and rate, and leave
// the other agent on the shared values.
TEST(AgentLearner, PerAgentStepSizesOverrideTheSharedOnes) {
  Config cfg;
  cfg.train.fragment_length = 32;  // 16 copies: 512 samples per agent
  cfg.ppo.num_sgd_iter = 2;
  cfg.ppo.sgd_minibatch_size = 256;
  cfg.ppo.lr = 1e-3;
  cfg.ppo.target.num_sgd_iter = 3;
  cfg.ppo.target.sgd_minibatch_size = 128;
  cfg.ppo.target.lr = 4e-3;
  Sampler sampler(cfg, 16, 1);
  Fragment frag;
  sampler.Sample(&frag);
  AgentLearner observer(AgentId::kObserver, cfg);
  AgentLearner target(AgentId::kTarget, cfg);
  Rng r0(5), r1(6);
  observer.Train({&frag.agents[0]}, cfg.ppo.lr, r0);
  target.Train({&frag.agents[1]}, cfg.ppo.lr, r1);
  EXPECT_EQ(observer.adam().step, 2 * (512 / 256));  // shared: 2 epochs of 2 minibatches
  EXPECT_EQ(target.adam().step, 3 * (512 / 128));    // its own: 3 epochs of 4 minibatches

  // The rate: the schedule's value at ppo.lr is scaled to the agent's own lr. A target learner
  // whose shared lr is its own (4e-3) takes the same steps, to float rounding of the scaled lr.
  Config same = cfg;
  same.ppo.lr = 4e-3;
  same.ppo.target.lr = 0.0;
  const ScopedTorchSeed seed_a(cfg.seed);
  AgentLearner scaled(AgentId::kTarget, cfg);
  const ScopedTorchSeed seed_b(cfg.seed);
  AgentLearner direct(AgentId::kTarget, same);
  ASSERT_TRUE(torch::equal(scaled.flat_params(), direct.flat_params()));
  Rng ra(9), rb(9);
  scaled.Train({&frag.agents[1]}, 0.5 * cfg.ppo.lr, ra);  // half-way through an anneal
  direct.Train({&frag.agents[1]}, 0.5 * same.ppo.lr, rb);
  EXPECT_TRUE(torch::allclose(scaled.flat_params(), direct.flat_params(), 0.0, 1e-7));
}

// The flat Adam is torch::optim::Adam.
TEST(AgentLearner, FlatAdamMatchesTorchAdam) {
  Config cfg;
  cfg.train.fragment_length = 16;
  cfg.ppo.num_sgd_iter = 1;
  cfg.ppo.sgd_minibatch_size = 64;
  cfg.ppo.kl_coeff = 0.0;
  cfg.ppo.fused_update = false;  // the same gradient as the reference: only the optimizers differ
  Sampler sampler(cfg, 4, 2);
  Fragment frag;
  sampler.Sample(&frag);
  AgentLearner learner(AgentId::kTarget, cfg);
  // A copy of the model with the stock optimizer.
  ActorCritic ref(kTargetObsDim, kTargetObsDim, cfg.model);
  {
    torch::NoGradGuard ng;
    auto src = learner.model()->parameters();
    auto dst = ref->parameters();
    for (size_t i = 0; i < src.size(); ++i) dst[i].copy_(src[i]);
  }
  torch::optim::Adam opt(ref->parameters(),
                         torch::optim::AdamOptions(cfg.ppo.lr).eps(cfg.ppo.adam_eps));
  const torch::Tensor packed = learner.PackBatch({&frag.agents[1]}, nullptr);
  for (int step = 0; step < 3; ++step) {
    const torch::Tensor rows = packed.narrow(0, step * 16, 16);
    const double gnorm = learner.UpdateMinibatch(rows, cfg.ppo.lr, nullptr);
    const int d = kTargetObsDim;
    auto [mean, ls] = ref->pi->forward(rows.narrow(1, 0, d));
    PpoLossTerms t =
        PpoLoss(rows.narrow(1, d, 1), rows.narrow(1, d + 1, 1), rows.narrow(1, d + 2, 1),
                rows.narrow(1, d + 3, 1), rows.narrow(1, d + 4, 1), rows.narrow(1, d + 5, 1), mean,
                ls, ref->vf->net->forward(rows.narrow(1, 0, d)), cfg.ppo, 0.0);
    opt.zero_grad();
    t.total.backward();
    // The reported norm is the global norm of the gradient (before any clipping).
    double sq = 0.0;
    for (const auto& p : ref->parameters()) sq += p.grad().pow(2).sum().item<double>();
    EXPECT_NEAR(gnorm, std::sqrt(sq), 1e-5 * std::sqrt(sq)) << step;
    opt.step();
  }
  auto a = learner.model()->parameters();
  auto b = ref->parameters();
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_LT((a[i] - b[i]).abs().max().item<float>(), 1e-6) << i;
  }
}

// explained_var_latest is the explained variance over the rows whose other agent's step was
// trainable (a latest-vs-latest episode), leaving out those an opponent-pool member played.
TEST(AgentLearner, ExplainedVarianceOfLatestRowsLeavesOutPoolMembersEpisodes) {
  Config cfg;
  cfg.train.fragment_length = 32;
  cfg.ppo.value_normalization = false;  // the packed value targets in the critic's raw units
  cfg.model.central_critic = false;
  constexpr int kEnvs = 4;
  Sampler sampler(cfg, kEnvs, 3);
  Fragment frag;
  sampler.Sample(&frag);
  AgentLearner learner(AgentId::kTarget, cfg);
  const AgentFragment& mine = frag.agents[1];
  const size_t m = static_cast<size_t>(mine.length) * mine.num_envs;

  // Every step of the other agent trainable: the same rows, the same figure.
  AgentTrainStats all;
  learner.PackBatch({&mine}, &all, {&frag.agents[0]});
  ASSERT_TRUE(std::isfinite(all.explained_var));
  EXPECT_DOUBLE_EQ(all.explained_var_latest, all.explained_var);

  // Copies 0 and 1 play a pool member on the other side: only copies 2 and 3 count.
  AgentFragment member = frag.agents[0];
  member.trainable.assign(m, 1);
  for (size_t i = 0; i < m; ++i) member.trainable[i] = (i % kEnvs) >= 2;
  AgentTrainStats some;
  const torch::Tensor packed = learner.PackBatch({&mine}, &some, {&member});
  ASSERT_EQ(static_cast<size_t>(packed.size(0)), m);  // the target's own rows are all trained
  const PackedColumns& c = learner.columns();
  const torch::Tensor values =
      learner.model()->vf->forward(packed.narrow(1, 0, c.obs_dim)).reshape({-1});
  double n = 0, t = 0, t2 = 0, e = 0, e2 = 0;
  for (size_t i = 0; i < m; ++i) {
    if (i % kEnvs < 2) continue;
    const double vt = packed[static_cast<int64_t>(i)][c.value_target()].item<float>();
    const double err = vt - values[static_cast<int64_t>(i)].item<float>();
    n += 1;
    t += vt;
    t2 += vt * vt;
    e += err;
    e2 += err * err;
  }
  const double expected = 1.0 - (e2 / n - (e / n) * (e / n)) / (t2 / n - (t / n) * (t / n));
  EXPECT_NEAR(some.explained_var_latest, expected, 1e-6);
  EXPECT_DOUBLE_EQ(some.explained_var, all.explained_var);  // still over every row

  // No latest-vs-latest row: NaN, not a figure.
  member.trainable.assign(m, 0);
  AgentTrainStats none;
  learner.PackBatch({&mine}, &none, {&member});
  EXPECT_TRUE(std::isnan(none.explained_var_latest));
  EXPECT_DOUBLE_EQ(none.explained_var, all.explained_var);
}

// A central critic's input is both agents' observations of the same step, the observer's first,
// for every step, truncated final and last observation.
TEST(CentralCritic, PackedRowsHoldBothObservationsAndTheValuesUseThem) {
  Config cfg;
  cfg.env.t_max = 40.0;  // 20-step episodes: truncations inside the fragment
  cfg.train.fragment_length = 32;
  cfg.model.central_critic = true;
  Sampler sampler(cfg, 4, 5);
  Fragment frag;
  sampler.Sample(&frag);
  ASSERT_GT(frag.agents[1].truncated_obs.size(), 0u);
  for (AgentId id : {AgentId::kObserver, AgentId::kTarget}) {
    AgentLearner learner(id, cfg);
    const PackedColumns& c = learner.columns();
    EXPECT_EQ(c.critic_width(), kObserverObsDim + kTargetObsDim);
    EXPECT_EQ(learner.model()->vf->net->layers[0]->weight.size(1), 10);
    const int a = static_cast<int>(id);
    const torch::Tensor packed =
        learner.PackBatch({&frag.agents[a]}, nullptr, {&frag.agents[1 - a]});
    ASSERT_EQ(packed.size(1), c.count());
    ASSERT_EQ(packed.size(0), 4 * 32);
    const float* p = packed.data_ptr<float>();
    for (int64_t i = 0; i < packed.size(0); ++i) {
      const float* row = p + i * c.count();
      for (int k = 0; k < c.obs_dim; ++k) ASSERT_EQ(row[k], frag.agents[a].obs[i * c.obs_dim + k]);
      for (int k = 0; k < kObserverObsDim; ++k) {
        ASSERT_EQ(row[c.critic_begin() + k], frag.agents[0].obs[i * kObserverObsDim + k]);
      }
      for (int k = 0; k < kTargetObsDim; ++k) {
        ASSERT_EQ(row[c.critic_begin() + kObserverObsDim + k],
                  frag.agents[1].obs[i * kTargetObsDim + k]);
      }
      ASSERT_EQ(row[c.action()], frag.agents[a].actions[i]);
    }
    // The critic is trained through the same columns.
    Rng rng(1);
    const AgentTrainStats s =
        learner.Train({&frag.agents[a]}, cfg.ppo.lr, rng, {&frag.agents[1 - a]});
    EXPECT_TRUE(std::isfinite(s.vf_loss));
  }
}

}  // namespace
}  // namespace cotrain
