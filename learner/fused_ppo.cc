#include "learner/fused_ppo.h"

#include <algorithm>
#include <cmath>

#include "common/nn/blas.h"
#include "common/nn/fast_math.h"
#include "common/util/check.h"

namespace cotrain {

FusedPpoGradient::FusedPpoGradient(ActorCritic model, PackedColumns columns, bool learn_log_std)
    : model_(std::move(model)), cols_(columns), learn_log_std_(learn_log_std) {}

torch::Tensor FusedPpoGradient::GradOf(const torch::Tensor& p, const FlatGradient* into) {
  if (into == nullptr) return p.grad();
  const int64_t off = p.data_ptr<float>() - into->params;
  COTRAIN_CHECK_GE(off, 0);  // the parameter lies inside the flat buffer
  COTRAIN_CHECK_LE(off + p.numel(), into->grad.numel());
  return into->grad.narrow(0, off, p.numel()).view(p.sizes());
}

void FusedPpoGradient::Bind(Mlp& mlp, Net* net, int64_t batch, const FlatGradient* into) {
  const size_t n = mlp->layers.size();
  // Views into a FlatGradient cost an allocation each: made again only when the buffer or the
  // parameters' storage (AgentLearner::Flatten) changed.
  const void* grads_for = into ? into->grad.data_ptr() : nullptr;
  const bool keep_views = into != nullptr && net->grads_for == grads_for && net->w.size() == n &&
                          net->w[0].data_ptr() == mlp->layers[0]->weight.data_ptr();
  net->w.resize(n);
  net->b.resize(n);
  net->gw.resize(n);
  net->gb.resize(n);
  for (size_t i = 0; i < n; ++i) {
    torch::nn::Linear& l = mlp->layers[i];
    net->w[i] = l->weight;
    net->b[i] = l->bias;
    if (keep_views) continue;
    net->gw[i] = GradOf(l->weight, into);
    net->gb[i] = GradOf(l->bias, into);
    COTRAIN_CHECK(net->gw[i].defined() && net->gb[i].defined());
  }
  net->grads_for = grads_for;
  if (batch == batch_ && net->h.size() + 1 == n) return;
  net->h.clear();
  net->dh.clear();
  for (size_t i = 0; i + 1 < n; ++i) {
    const int64_t width = mlp->layers[i]->weight.size(0);
    net->h.push_back(torch::empty({batch, width}, torch::kFloat32));
    net->dh.push_back(torch::empty({batch, width}, torch::kFloat32));
  }
  net->out = torch::empty({batch, mlp->layers.back()->weight.size(0)}, torch::kFloat32);
}

namespace {

using RowMajor = FusedPpoGradient::RowMajor;

RowMajor View(const torch::Tensor& t) {
  COTRAIN_CHECK_EQ(t.dim(), 2);
  COTRAIN_CHECK_EQ(t.stride(1), 1);
  return {t.data_ptr<float>(), static_cast<int>(t.size(0)), static_cast<int>(t.size(1)),
          static_cast<int>(t.stride(0))};
}

}  // namespace

void FusedPpoGradient::Forward(Net& net, const RowMajor& x) {
  const size_t n = net.w.size();
  RowMajor in = x;
  for (size_t i = 0; i < n; ++i) {
    const RowMajor w = View(net.w[i]);                        // [out, in]
    const RowMajor h = View(i + 1 < n ? net.h[i] : net.out);  // contiguous: ld == cols
    COTRAIN_CHECK_EQ(w.ld, in.cols);
    LinearForward(in.data, in.ld, h.rows, in.cols, w.data, net.b[i].data_ptr<float>(), h.cols,
                  h.data);
    if (i + 1 < n) TanhInPlace(h.data, static_cast<int64_t>(h.rows) * h.cols);
    in = h;
  }
}

void FusedPpoGradient::Backward(Net& net, const RowMajor& x, const torch::Tensor& dout) {
  const size_t n = net.w.size();
  RowMajor g = View(dout);
  for (size_t i = n; i-- > 0;) {
    const RowMajor input = i == 0 ? x : View(net.h[i - 1]);
    const RowMajor gw = View(net.gw[i]);
    // gW = g^T input: [out, B] x [B, in].
    Sgemm(true, false, gw.rows, gw.cols, g.rows, g.data, g.ld, input.data, input.ld, 0.0f, gw.data,
          gw.ld);
    ColumnSums(g.data, g.rows, g.cols, g.ld, net.gb[i].data_ptr<float>());
    if (i == 0) break;
    const RowMajor w = View(net.w[i]);
    const RowMajor dh = View(net.dh[i - 1]);
    // dh = g W: [B, out] x [out, in], then through the tanh of layer i - 1.
    Sgemm(false, false, dh.rows, dh.cols, g.cols, g.data, g.ld, w.data, w.ld, 0.0f, dh.data, dh.ld);
    TanhBackward(net.h[i - 1].data_ptr<float>(), dh.data, dh.data,
                 static_cast<int64_t>(dh.rows) * dh.cols);
    g = dh;
  }
}

PpoLossValues FusedPpoGradient::Compute(const torch::Tensor& rows, const PpoConfig& ppo,
                                        double kl_coeff, const FlatGradient* into) {
  COTRAIN_CHECK_EQ(rows.dim(), 2);
  COTRAIN_CHECK_EQ(rows.size(1), cols_.count());
  COTRAIN_CHECK(rows.is_contiguous());
  return Compute(rows.data_ptr<float>(), rows.size(0), ppo, kl_coeff, into);
}

PpoLossValues FusedPpoGradient::Compute(const float* rows, int64_t B, const PpoConfig& ppo,
                                        double kl_coeff, const FlatGradient* into) {
  torch::NoGradGuard ng;
  const PackedColumns& c = cols_;
  const int cols = c.count();
  GaussianPolicy& pi = model_->pi;
  Bind(pi->net, &pi_, B, into);
  Bind(model_->vf->net, &vf_, B, into);
  if (B != batch_) {
    batch_ = B;
    dpi_ = torch::empty({B, pi_.out.size(1)}, torch::kFloat32);
    dvf_ = torch::empty({B, 1}, torch::kFloat32);
  }
  // Column blocks of the rows as raw views: a narrow() per block costs a tensor allocation and a
  // dispatch (with item() and fill_() below, the learner's LibTorch fell from 12.2% to 8.7% of all
  // perf samples of train.sh at 32-wide layers when they went; docs/performance.md).
  float* data = const_cast<float*>(rows);  // read only: RowMajor is the kernels' mutable view
  const int b32 = static_cast<int>(B);
  const RowMajor x{data, b32, c.obs_dim, cols};
  const RowMajor xv{data + c.critic_begin(), b32, c.critic_width(), cols};
  Forward(pi_, x);
  Forward(vf_, xv);

  const bool free_ls = pi->free_log_std;
  const int k = free_ls ? 1 : 2;
  const double cap = pi->log_std_max;
  const double free_raw = free_ls ? static_cast<double>(*pi->log_std.data_ptr<float>()) : 0.0;
  // With a free log-std, exp(-ls) and exp(-2 ls) are the same for every row: once, not per row
  // (the same doubles, so the same results).
  const double free_ls_capped = std::min(free_raw, cap);
  const double free_inv_std = std::exp(-free_ls_capped),
               free_e2ls = std::exp(-2.0 * free_ls_capped);
  const float* r = rows;
  const float* o = pi_.out.data_ptr<float>();
  const float* v = vf_.out.data_ptr<float>();
  float* dpi = dpi_.data_ptr<float>();
  float* dvf = dvf_.data_ptr<float>();
  const double inv_b = 1.0 / static_cast<double>(B);
  const double lo = 1.0 - ppo.clip_param, hi = 1.0 + ppo.clip_param;
  const double kl_w = kl_coeff * inv_b, ent_w = ppo.entropy_coeff * inv_b;
  const double vf_w = 2.0 * ppo.vf_loss_coeff * inv_b;
  double sum_surr = 0, sum_kl = 0, sum_vf = 0, sum_ent = 0, sum_dls = 0;
  for (int64_t i = 0; i < B; ++i) {
    const float* row = r + i * cols;
    const double a = row[c.action()], old_logp = row[c.logp()], om = row[c.mean()];
    const double ols = row[c.log_std()], adv = row[c.advantage()], vt = row[c.value_target()];
    const double m = o[i * k];
    const double raw = free_ls ? free_raw : o[i * k + 1];
    const double ls = std::min(raw, cap);
    const bool ls_passes = raw <= cap;  // clamp_max lets the gradient through where raw <= cap
    const double inv_std = free_ls ? free_inv_std : std::exp(-ls);
    const double z = (a - m) * inv_std;
    const double logp = -0.5 * z * z - ls - kHalfLog2Pi;
    const double ratio = std::exp(logp - old_logp);
    const bool inside = ratio >= lo && ratio <= hi;
    const double s1 = adv * ratio, s2 = adv * std::clamp(ratio, lo, hi);
    sum_surr += std::min(s1, s2);
    // d min(s1, s2) / d ratio as autograd takes it: the unclipped branch where it is the smaller
    // (ties split evenly, both branches then having the same derivative inside the clip range).
    const double dsurr = (s1 < s2 || inside) ? adv : 0.0;
    const double g_logp = -dsurr * ratio * inv_b;  // d(-mean surr) / d logp_i
    const double dm_ = om - m;
    const double var_ratio = std::exp(2.0 * ols - 2.0 * ls);
    const double e2ls = free_ls ? free_e2ls : std::exp(-2.0 * ls);
    sum_kl += ls - ols + 0.5 * var_ratio + 0.5 * dm_ * dm_ * e2ls - 0.5;
    sum_ent += ls + 0.5 + kHalfLog2Pi;
    const double d_mean = g_logp * z * inv_std + kl_w * (-dm_ * e2ls);
    const double d_ls =
        ls_passes ? g_logp * (z * z - 1.0) + kl_w * (1.0 - var_ratio - dm_ * dm_ * e2ls) - ent_w
                  : 0.0;
    dpi[i * k] = static_cast<float>(d_mean);
    if (free_ls) {
      sum_dls += d_ls;
    } else {
      dpi[i * k + 1] = static_cast<float>(d_ls);
    }
    const double err = v[i] - vt;
    const double e2 = err * err;
    sum_vf += std::min(e2, ppo.vf_clip_param);
    dvf[i] = static_cast<float>(e2 <= ppo.vf_clip_param ? vf_w * err : 0.0);
  }
  Backward(pi_, x, dpi_);
  Backward(vf_, xv, dvf_);
  if (free_ls) {
    // A view into `into` is made again only when the buffer changed (it holds the old one alive,
    // so a new buffer never has the old address).
    if (into == nullptr) {
      log_std_grad_ = pi->log_std.grad();
    } else if (log_std_grad_for_ != into->grad.data_ptr() || !log_std_grad_.defined()) {
      log_std_grad_ = GradOf(pi->log_std, into);
    }
    log_std_grad_for_ = into ? into->grad.data_ptr() : nullptr;
    float* gls = log_std_grad_.data_ptr<float>();
    std::fill(gls, gls + log_std_grad_.numel(),
              learn_log_std_ ? static_cast<float>(sum_dls) : 0.0f);
  }
  PpoLossValues out;
  out.surrogate = sum_surr * inv_b;
  out.kl = sum_kl * inv_b;
  out.vf_loss = sum_vf * inv_b;
  out.entropy = sum_ent * inv_b;
  return out;
}

}  // namespace cotrain
