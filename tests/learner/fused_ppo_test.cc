// The hand-derived PPO gradient (learner/fused_ppo.h) against autograd's on the same rows: both
// agents, several network sizes, with and without the KL term, the entropy bonus, ratio clipping,
// the value clip, the log-std cap, a free log-std and normalised value targets.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "common/nn/fast_math.h"
#include "common/util/rng.h"
#include "learner/ppo.h"

namespace cotrain {
namespace {

struct Variant {
  std::string name;
  std::vector<int> hidden;
  double kl_coeff = 0.0;
  double entropy_coeff = 0.0;
  double vf_clip = 1e4;
  double log_std_max = 1e9;
  bool free_log_std = false;
  double target_scale = 1.0;  // value targets ~ N(0, scale): PopArt's units are ~1, raw ones ~30
  bool central_critic = false;
  bool learn_log_std = true;
};

// Rows as PackBatch lays them out, from the learner's own policy with a perturbed behaviour, so
// that ratios spread well beyond the clip range.
torch::Tensor MakeRows(AgentLearner& learner, int64_t batch, const Variant& v, uint64_t seed) {
  const PackedColumns& c = learner.columns();
  const int d = c.obs_dim;
  Rng rng(seed);
  torch::Tensor rows = torch::empty({batch, c.count()});
  float* r = rows.data_ptr<float>();
  for (int64_t i = 0; i < batch * c.count(); ++i)
    r[i] = static_cast<float>(2.0 * rng.Uniform() - 1.0);
  torch::NoGradGuard ng;
  const torch::Tensor obs = rows.narrow(1, 0, d).contiguous();
  auto [mean, log_std] = learner.model()->pi->forward(obs);
  mean = mean.contiguous();
  log_std = log_std.contiguous();
  for (int64_t i = 0; i < batch; ++i) {
    float* row = r + i * c.count();
    const double m = mean.data_ptr<float>()[i], ls = log_std.data_ptr<float>()[i];
    const double old_mean = m + 0.3 * rng.Normal(), old_ls = ls + 0.3 * rng.Normal();
    const double a = old_mean + std::exp(old_ls) * rng.Normal();
    const double z = (a - old_mean) * std::exp(-old_ls);
    row[c.action()] = static_cast<float>(a);
    row[c.logp()] = static_cast<float>(-0.5 * z * z - old_ls - kHalfLog2Pi);
    row[c.mean()] = static_cast<float>(old_mean);
    row[c.log_std()] = static_cast<float>(old_ls);
    row[c.advantage()] = static_cast<float>(rng.Normal());  // standardised advantage
    row[c.value_target()] = static_cast<float>(v.target_scale * rng.Normal());
  }
  return rows;
}

// Policy outputs that vary from row to row (the initial output layer has gain 0.01): means and
// log-stds spread around -0.3 by about +-1, so that a cap there is active on some rows only.
void SpreadOutputs(AgentLearner& learner) {
  torch::NoGradGuard ng;
  torch::nn::Linear& out = learner.model()->pi->net->layers.back();
  out->weight.normal_(0.0, 2.0 / std::sqrt(static_cast<double>(out->weight.size(1))));
  out->bias.fill_(-0.3);
}

// A learner on the hand-derived gradient and one on autograd, from `cfg` and `seed`, both with
// the reference's spread outputs.
struct FusedAndReference {
  std::unique_ptr<AgentLearner> fused, reference;
};
FusedAndReference MakeFusedAndReference(AgentId agent, Config cfg, uint64_t seed) {
  torch::manual_seed(seed);
  Config autograd_cfg = cfg;
  autograd_cfg.ppo.fused_update = false;
  cfg.ppo.fused_update = true;
  FusedAndReference r{std::make_unique<AgentLearner>(agent, cfg),
                      std::make_unique<AgentLearner>(agent, autograd_cfg)};
  torch::NoGradGuard ng;
  SpreadOutputs(*r.reference);
  const_cast<torch::Tensor&>(r.fused->flat_params()).copy_(r.reference->flat_params());
  return r;
}

double RelativeError(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).norm().item<double>() / std::max(1e-30, b.norm().item<double>());
}

TEST(FusedPpo, GradientEqualsAutogradsForBothAgentsSizesAndLossTerms) {
  const std::vector<Variant> variants = {
      {"plain 16x16", {16, 16}},
      {"64x64 with KL and entropy", {64, 64}, 0.3, 0.01},
      {"value clip and raw-scale targets", {64, 64}, 0.2, 0.0, 50.0, 1e9, false, 30.0},
      {"log-std cap", {32, 32}, 0.2, 0.005, 1e4, -0.3},
      {"free log-std under a cap", {64, 64}, 0.2, 0.01, 1e4, 0.2, true},
      {"three layers", {32, 48, 24}, 0.1},
      {"256x256", {256, 256}, 0.2, 0.0, 2.0},
      {"central critic", {64, 64}, 0.2, 0.01, 1e4, 0.0, false, 1.0, true},
      {"fixed free log-std", {64, 64}, 0.2, 0.01, 1e4, 1e9, true, 1.0, true, false},
  };
  for (AgentId agent : {AgentId::kObserver, AgentId::kTarget}) {
    for (const Variant& v : variants) {
      SCOPED_TRACE(std::string(AgentName(agent)) + ", " + v.name);
      Config cfg;
      cfg.model.hidden = v.hidden;
      cfg.model.vf_hidden = v.hidden;
      cfg.model.free_log_std = v.free_log_std;
      cfg.model.init_log_std = -0.2;
      cfg.model.log_std_max = v.log_std_max;
      cfg.ppo.kl_coeff = v.kl_coeff;
      cfg.ppo.entropy_coeff = v.entropy_coeff;
      cfg.ppo.vf_clip_param = v.vf_clip;
      cfg.ppo.clip_param = 0.2;
      cfg.model.orthogonal_init = true;
      cfg.model.central_critic = v.central_critic;
      cfg.model.learn_log_std = v.learn_log_std;
      FusedAndReference pair = MakeFusedAndReference(agent, cfg, 7);
      AgentLearner &fused = *pair.fused, &reference = *pair.reference;
      const torch::Tensor rows = MakeRows(reference, 512, v, 99);
      const PpoLossValues a = reference.ComputeGradients(rows);
      const torch::Tensor want = reference.flat_grad().clone();
      const PpoLossValues b = fused.ComputeGradients(rows);
      const torch::Tensor got = fused.flat_grad().clone();
      {
        // For the record: both against the same loss computed in double precision.
        ActorCritic ref64(ObsDim(agent), CriticInputDim(agent, cfg.model), cfg.model);
        ref64->to(torch::kFloat64);
        {
          torch::NoGradGuard ng;
          auto src = reference.model()->parameters();
          auto dst = ref64->parameters();
          for (size_t i = 0; i < src.size(); ++i) dst[i].copy_(src[i]);
        }
        const torch::Tensor r64 = rows.to(torch::kFloat64);
        const PackedColumns& c = reference.columns();
        const auto col = [&](int i) { return r64.narrow(1, i, 1); };
        auto [m64, ls64] = ref64->pi->forward(r64.narrow(1, 0, c.obs_dim));
        PpoLossTerms t =
            PpoLoss(col(c.action()), col(c.logp()), col(c.mean()), col(c.log_std()),
                    col(c.advantage()), col(c.value_target()), m64, ls64,
                    ref64->vf->net->forward(r64.narrow(1, c.critic_begin(), c.critic_width())),
                    cfg.ppo, v.kl_coeff);
        t.total.backward();
        if (!v.learn_log_std) ref64->pi->log_std.grad().zero_();  // a fixed std gets no gradient
        std::vector<torch::Tensor> gs;
        for (auto& p : ref64->parameters()) gs.push_back(p.grad().flatten());
        const torch::Tensor exact = torch::cat(gs).to(torch::kFloat32);
        std::printf("%s, %s: relative error vs double: autograd %.2e, fused %.2e\n",
                    AgentName(agent), v.name.c_str(), RelativeError(want, exact),
                    RelativeError(got, exact));
      }
      EXPECT_LT(RelativeError(got, want), 1e-5);
      EXPECT_NEAR(b.surrogate, a.surrogate, 1e-6 * (1 + std::abs(a.surrogate)));
      EXPECT_NEAR(b.kl, a.kl, 1e-6 * (1 + std::abs(a.kl)));
      EXPECT_NEAR(b.vf_loss, a.vf_loss, 1e-6 * (1 + std::abs(a.vf_loss)));
      EXPECT_NEAR(b.entropy, a.entropy, 1e-6 * (1 + std::abs(a.entropy)));
      if (!v.learn_log_std) {
        EXPECT_EQ(fused.model()->pi->log_std.grad().abs().sum().item<double>(), 0.0);
        EXPECT_EQ(reference.model()->pi->log_std.grad().abs().sum().item<double>(), 0.0);
      }
      // Every parameter tensor, not only the whole: a wrong bias gradient would hide in the norm.
      auto pa = reference.model()->parameters();
      auto pb = fused.model()->parameters();
      for (size_t i = 0; i < pa.size(); ++i) {
        EXPECT_LT(RelativeError(pb[i].grad(), pa[i].grad()), 2e-5) << "parameter " << i;
      }
    }
  }
}

// Minibatches of every size, odd ones too: the two halves that ComputeGradients adds up from
// 2 * kMinHalfRows rows on (one of them on a helper thread when there is one), weighted by their
// rows, make autograd's gradient of the whole minibatch, and so does a minibatch computed whole.
TEST(FusedPpo, TheTwoHalvesOfAnyMinibatchMakeAutogradsGradient) {
  const Variant v{"free log-std, KL and entropy", {64, 64}, 0.3, 0.01, 1e4, 1e9, true};
  static_assert(AgentLearner::kMinHalfRows == 128, "the sizes below straddle 2 * 128");
  for (int64_t rows_count : {513, 257, 256, 255, 3, 1}) {
    SCOPED_TRACE("rows " + std::to_string(rows_count));
    Config cfg;
    cfg.model.free_log_std = true;
    cfg.model.init_log_std = -0.2;
    cfg.ppo.kl_coeff = v.kl_coeff;
    cfg.ppo.entropy_coeff = v.entropy_coeff;
    FusedAndReference pair = MakeFusedAndReference(AgentId::kTarget, cfg, 3);
    AgentLearner &fused = *pair.fused, &reference = *pair.reference;
    const torch::Tensor rows = MakeRows(reference, rows_count, v, 5);
    const PpoLossValues a = reference.ComputeGradients(rows);
    const PpoLossValues b = fused.ComputeGradients(rows);
    EXPECT_LT(RelativeError(fused.flat_grad(), reference.flat_grad()), 1e-5);
    EXPECT_NEAR(b.surrogate, a.surrogate, 1e-6 * (1 + std::abs(a.surrogate)));
    EXPECT_NEAR(b.kl, a.kl, 1e-6 * (1 + std::abs(a.kl)));
    EXPECT_NEAR(b.vf_loss, a.vf_loss, 1e-6 * (1 + std::abs(a.vf_loss)));
    EXPECT_NEAR(b.entropy, a.entropy, 1e-6 * (1 + std::abs(a.entropy)));
    // The second half's buffer is scratch: a second call on the same rows gives the same bits.
    const torch::Tensor first = fused.flat_grad().clone();
    fused.ComputeGradients(rows);
    EXPECT_TRUE(torch::equal(first, fused.flat_grad()));
  }
}

// The rows above must reach the branches the test is about.
TEST(FusedPpo, TheTestRowsClipRatiosAndValuesAndHitTheCap) {
  Config cfg;
  cfg.model.init_log_std = -0.2;
  cfg.model.log_std_max = -0.3;
  torch::manual_seed(7);
  AgentLearner learner(AgentId::kObserver, cfg);
  {
    torch::NoGradGuard ng;
    SpreadOutputs(learner);
  }
  Variant v;
  v.target_scale = 30.0;
  const torch::Tensor rows = MakeRows(learner, 512, v, 99);
  const int d = kObserverObsDim;
  const PackedColumns& c = learner.columns();
  torch::NoGradGuard ng;
  auto [mean, log_std] = learner.model()->pi->forward(rows.narrow(1, 0, d));
  const torch::Tensor logp = GaussianLogProb(rows.narrow(1, c.action(), 1), mean, log_std);
  const torch::Tensor ratio = torch::exp(logp - rows.narrow(1, c.logp(), 1));
  EXPECT_GT(((ratio < 0.8) | (ratio > 1.2)).sum().item<int64_t>(), 100);
  const torch::Tensor raw = learner.model()->pi->net->forward(rows.narrow(1, 0, d)).narrow(1, 1, 1);
  const int64_t capped = (raw > -0.3).sum().item<int64_t>();
  EXPECT_GT(capped, 50);
  EXPECT_LT(capped, 462);
  const torch::Tensor err =
      learner.model()->vf->net->forward(rows.narrow(1, 0, d)) - rows.narrow(1, c.value_target(), 1);
  EXPECT_GT((err * err > 50.0).sum().item<int64_t>(), 100);
}

// The bound is absolute, 4e-7 (about 7 float ulp near |tanh| = 1, far more ulp near 0): what the
// policies need, not a claim of ulp accuracy.
TEST(FastMath, TanhWithin4e7AbsoluteOfStdTanhAndItsBackward) {
  std::vector<float> x(1003), y;
  Rng rng(3);
  for (float& v : x) v = static_cast<float>(12.0 * rng.Uniform() - 6.0);
  x[0] = 0.0f;
  x[1] = 1e-5f;
  x[2] = -20.0f;
  x[3] = 20.0f;
  y = x;
  TanhInPlace(y.data(), static_cast<int64_t>(y.size()));
  for (size_t i = 0; i < x.size(); ++i) {
    EXPECT_NEAR(y[i], std::tanh(x[i]), 4e-7f * std::max(1.0f, std::abs(std::tanh(x[i])))) << x[i];
  }
  std::vector<float> dh(x.size(), 2.0f), dz(x.size());
  TanhBackward(y.data(), dh.data(), dz.data(), static_cast<int64_t>(x.size()));
  for (size_t i = 0; i < x.size(); ++i) EXPECT_NEAR(dz[i], 2.0f * (1.0f - y[i] * y[i]), 1e-6f);
  std::printf("fast tanh: %s\n", FastMathVectorised() ? "AVX2 + FMA" : "generic");
}

// The Adam kernel is torch::optim::Adam's formula, evaluated in double here, over a length that
// leaves a scalar tail after the 8-wide loop.
TEST(FastMath, AdamStepIsTheAdamFormula) {
  constexpr int kN = 37;
  Rng rng(11);
  std::vector<float> p(kN), m(kN), v(kN), g(kN);
  for (int i = 0; i < kN; ++i) {
    p[i] = static_cast<float>(rng.Uniform() - 0.5);
    m[i] = static_cast<float>(0.1 * (rng.Uniform() - 0.5));
    v[i] = static_cast<float>(0.01 * rng.Uniform());
    g[i] = static_cast<float>(rng.Uniform() - 0.5);
  }
  v[0] = 0.0f;  // a fresh moment: the update is step * m / (|g| * ... + eps)
  const std::vector<float> p0 = p, m0 = m, v0 = v;
  // The betas as the learner passes them, in float (1 - 0.999f differs from 1e-3 by 1.3e-5).
  const double b1 = 0.9f, b2 = 0.999f, t = 7, lr = 3e-3, eps = 1e-5;
  const double step = lr / (1.0 - std::pow(b1, t)),
               inv_sqrt_bc2 = 1.0 / std::sqrt(1.0 - std::pow(b2, t));
  AdamStep(p.data(), m.data(), v.data(), g.data(), kN, static_cast<float>(b1),
           static_cast<float>(b2), static_cast<float>(step), static_cast<float>(inv_sqrt_bc2),
           static_cast<float>(eps));
  for (int i = 0; i < kN; ++i) {
    const double mi = b1 * m0[i] + (1.0 - b1) * g[i];
    const double vi = b2 * v0[i] + (1.0 - b2) * static_cast<double>(g[i]) * g[i];
    const double pi = p0[i] - step * mi / (std::sqrt(vi) * inv_sqrt_bc2 + eps);
    EXPECT_NEAR(m[i], mi, 1e-7) << i;
    EXPECT_NEAR(v[i], vi, 1e-9) << i;
    EXPECT_NEAR(p[i], pi, 1e-6 * std::max(1.0, std::abs(pi))) << i;
    EXPECT_NE(p[i], p0[i]) << i;
  }
}

// Adam's pass with the squared norm: the same parameters and moments as AdamStep, bit for bit, and
// the norm of the plain eight-lane loop, bit for bit, as SquaredNorm's, for lengths
// with and without a tail, up to paper.yaml's 135,000 parameters.
TEST(FastMath, AdamStepAndSquaredNormIsAdamStepAndThePlainNorm) {
  for (int n : {1, 7, 8, 37, 1000, 135003}) {
    Rng rng(static_cast<uint64_t>(n));
    std::vector<float> p(n), m(n), v(n), g(n);
    for (int i = 0; i < n; ++i) {
      p[i] = static_cast<float>(rng.Uniform() - 0.5);
      m[i] = static_cast<float>(0.1 * (rng.Uniform() - 0.5));
      v[i] = static_cast<float>(0.01 * rng.Uniform());
      g[i] = static_cast<float>((rng.Uniform() - 0.5) * std::exp(8.0 * (rng.Uniform() - 0.5)));
    }
    std::vector<float> p2 = p, m2 = m, v2 = v;
    const float b1 = 0.9f, b2 = 0.999f, step = 3e-3f, inv_sqrt_bc2 = 1.7f, eps = 1e-5f;
    AdamStep(p.data(), m.data(), v.data(), g.data(), n, b1, b2, step, inv_sqrt_bc2, eps);
    const double got = AdamStepAndSquaredNorm(p2.data(), m2.data(), v2.data(), g.data(), n, b1, b2,
                                              step, inv_sqrt_bc2, eps);
    double acc[8] = {};
    int i = 0;
    for (; i + 8 <= n; i += 8) {
      for (int k = 0; k < 8; ++k) {
        acc[k] += static_cast<double>(g[i + k]) * g[i + k];
      }
    }
    for (; i < n; ++i) {
      acc[0] += static_cast<double>(g[i]) * g[i];
    }
    double want = 0.0;
    for (double a : acc) want += a;
    EXPECT_EQ(got, want) << n;
    EXPECT_EQ(SquaredNorm(g.data(), n), want) << n;
    EXPECT_EQ(p2, p) << n;
    EXPECT_EQ(m2, m) << n;
    EXPECT_EQ(v2, v) << n;
    // With a gradient scale (the learner ranks' 1/N): the bits of scaling g in place with
    // ScaleAndSquaredNorm and then AdamStep, and g itself left as it was.
    for (const float scale : {0.5f, 1.0f / 3.0f}) {
      std::vector<float> gs = g, p3 = p, m3 = m, v3 = v, p4 = p, m4 = m, v4 = v;
      const double want_scaled = ScaleAndSquaredNorm(gs.data(), n, scale);
      AdamStep(p3.data(), m3.data(), v3.data(), gs.data(), n, b1, b2, step, inv_sqrt_bc2, eps);
      const std::vector<float> g_before = g;
      const double got_scaled = AdamStepAndSquaredNorm(p4.data(), m4.data(), v4.data(), g.data(), n,
                                                       b1, b2, step, inv_sqrt_bc2, eps, scale);
      EXPECT_EQ(got_scaled, want_scaled) << n << " " << scale;
      EXPECT_EQ(p4, p3) << n << " " << scale;
      EXPECT_EQ(m4, m3) << n << " " << scale;
      EXPECT_EQ(v4, v3) << n << " " << scale;
      EXPECT_EQ(g, g_before) << n << " " << scale;
    }
  }
}

// The bias gradient's column sums add each column's rows in order from 0, as the plain loop does,
// so the vectorised kernel is bit for bit that loop: every width the networks use (1, 2, 11, 22,
// 32, 64, 256) and the tails around them, with a row stride wider than the columns.
TEST(FastMath, ColumnSumsAreThePlainLoopBitForBit) {
  Rng rng(5);
  for (const int64_t cols : {1, 2, 7, 8, 9, 11, 16, 22, 31, 32, 33, 63, 64, 65, 130, 256}) {
    for (const int64_t rows : {0, 1, 5, 128, 257}) {
      const int64_t ld = cols + 3;
      std::vector<float> a(static_cast<size_t>(std::max<int64_t>(rows, 1) * ld));
      for (float& v : a) v = static_cast<float>(rng.Uniform() * 2.0 - 1.0) * 1e3f;
      std::vector<float> got(static_cast<size_t>(cols) + 1, -7.0f), want(cols, 0.0f);
      for (int64_t r = 0; r < rows; ++r) {
        for (int64_t c = 0; c < cols; ++c) want[c] += a[r * ld + c];
      }
      ColumnSums(a.data(), rows, cols, ld, got.data());
      for (int64_t c = 0; c < cols; ++c) {
        ASSERT_EQ(got[c], want[c]) << "cols " << cols << " rows " << rows << " column " << c;
      }
      EXPECT_EQ(got[cols], -7.0f) << "wrote past column " << cols;
    }
  }
}

TEST(FastMath, CountAbsAboveCountsStrictlyBeyondTheThreshold) {
  const std::vector<float> x = {0.0f, 0.99f, -0.99f, 0.991f, -0.995f, 1.0f, -1.0f, 0.5f, 2.0f};
  EXPECT_EQ(CountAbsAbove(x.data(), static_cast<int64_t>(x.size()), 0.99f), 5);
  EXPECT_EQ(CountAbsAbove(x.data(), 0, 0.99f), 0);
}

}  // namespace
}  // namespace cotrain
