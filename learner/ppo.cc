#include "learner/ppo.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>

#include "common/nn/fast_math.h"
#include "common/util/check.h"

namespace cotrain {

void ComputeGae(const AgentFragment& f, const float* values, const float* truncated_values,
                const float* last_values, double gamma, double lambda, float* advantages,
                float* value_targets) {
  const int E = f.num_envs, L = f.length;
  // Index of each truncated step's row in truncated_obs, in (t, e) order.
  thread_local std::vector<int> trunc_row;
  trunc_row.assign(static_cast<size_t>(L) * E, -1);
  int k = 0;
  for (int i = 0; i < L * E; ++i) {
    if (f.truncated[i] && !f.terminated[i]) trunc_row[i] = k++;
  }
  for (int e = 0; e < E; ++e) {
    double gae = 0.0;
    for (int t = L - 1; t >= 0; --t) {
      const int i = t * E + e;
      double next_value;
      bool chain;  // whether the next step belongs to the same episode
      if (f.terminated[i]) {
        next_value = 0.0;
        chain = false;
      } else if (f.truncated[i]) {
        next_value = truncated_values[trunc_row[i]];
        chain = false;
      } else if (t == L - 1) {
        next_value = last_values[e];
        chain = false;
      } else {
        next_value = values[i + E];
        chain = true;
      }
      const double delta = f.rewards[i] + gamma * next_value - values[i];
      gae = delta + (chain ? gamma * lambda * gae : 0.0);
      advantages[i] = static_cast<float>(gae);
      value_targets[i] = static_cast<float>(gae + values[i]);
    }
  }
}

PpoLossTerms PpoLoss(const torch::Tensor& actions, const torch::Tensor& old_logp,
                     const torch::Tensor& old_mean, const torch::Tensor& old_log_std,
                     const torch::Tensor& advantages, const torch::Tensor& value_targets,
                     const torch::Tensor& mean, const torch::Tensor& log_std,
                     const torch::Tensor& value, const PpoConfig& ppo, double kl_coeff) {
  PpoLossTerms t;
  const torch::Tensor logp = GaussianLogProb(actions, mean, log_std);
  const torch::Tensor ratio = torch::exp(logp - old_logp);
  const torch::Tensor surr =
      torch::min(advantages * ratio,
                 advantages * torch::clamp(ratio, 1.0 - ppo.clip_param, 1.0 + ppo.clip_param));
  t.surrogate = surr.mean();
  t.kl = GaussianKl(old_mean, old_log_std, mean, log_std).mean();
  const torch::Tensor err = value - value_targets;
  t.vf_loss = torch::clamp_max(err * err, ppo.vf_clip_param).mean();
  t.entropy = GaussianEntropy(log_std).mean();
  t.total = ppo.vf_loss_coeff * t.vf_loss - t.surrogate;
  if (kl_coeff != 0.0) t.total = t.total + kl_coeff * t.kl;
  if (ppo.entropy_coeff != 0.0) t.total = t.total - ppo.entropy_coeff * t.entropy;
  return t;
}

AgentLearner::AgentLearner(AgentId agent, const Config& config)
    : agent_(agent),
      ppo_(config.ppo),
      learn_log_std_(config.model.learn_log_std),
      obs_dim_(ObsDim(agent)),
      policy_ignores_(AgentModel(config.model, agent).policy_ignores),
      steps_(ResolveStepSizes(
          config.ppo, agent == AgentId::kObserver ? config.ppo.observer : config.ppo.target)),
      kl_coeff_(config.ppo.kl_coeff) {
  cols_.obs_dim = obs_dim_;
  cols_.critic_dim = config.model.central_critic ? kObserverObsDim + kTargetObsDim : 0;
  model_ =
      ActorCritic(obs_dim_, CriticInputDim(agent, config.model), AgentModel(config.model, agent));
  Flatten();
  adam_.exp_avg = torch::zeros_like(flat_);
  adam_.exp_avg_sq = torch::zeros_like(flat_);
}

void AgentLearner::Flatten() {
  torch::NoGradGuard ng;
  params_.clear();
  for (auto& p : model_->parameters(/*recurse=*/true)) params_.push_back(p);
  int64_t total = 0;
  for (auto& p : params_) total += p.numel();
  torch::Tensor flat = torch::empty({total}, torch::kFloat32);
  torch::Tensor grad = torch::zeros({total}, torch::kFloat32);
  int64_t off = 0;
  for (auto& p : params_) {
    const int64_t n = p.numel();
    torch::Tensor view = flat.narrow(0, off, n).view(p.sizes());
    view.copy_(p.detach());
    p.set_data(view);
    p.mutable_grad() = grad.narrow(0, off, n).view(p.sizes());
    off += n;
  }
  flat_ = flat;
  flat_grad_ = grad;
  half_grad_ = torch::zeros({total}, torch::kFloat32);
}

namespace {

// Rows of the central critic's input: the observer's observation, then the target's, of `rows`
// consecutive rows of each (`obs_o`, `obs_t`), into `out`.
void JointRows(const float* obs_o, const float* obs_t, int64_t rows, float* out) {
  for (int64_t i = 0; i < rows; ++i) {
    std::memcpy(out, obs_o + i * kObserverObsDim, sizeof(float) * kObserverObsDim);
    std::memcpy(out + kObserverObsDim, obs_t + i * kTargetObsDim, sizeof(float) * kTargetObsDim);
    out += kObserverObsDim + kTargetObsDim;
  }
}

}  // namespace

torch::Tensor AgentLearner::PackBatch(const std::vector<const AgentFragment*>& fragments,
                                      AgentTrainStats* stats,
                                      const std::vector<const AgentFragment*>& others) {
  torch::NoGradGuard ng;
  // Only trainable steps become rows (AgentFragment::trainable); GAE runs over every step, and
  // since a masked stretch is a whole episode no trainable step's advantage depends on it.
  int64_t n = 0;
  for (const auto* f : fragments) {
    const size_t m = static_cast<size_t>(f->length) * f->num_envs;
    if (f->trainable.empty()) {
      n += static_cast<int64_t>(m);
    } else {
      COTRAIN_CHECK_EQ(f->trainable.size(), m);
      for (size_t i = 0; i < m; ++i) n += f->trainable[i] != 0;
    }
  }
  const int d = obs_dim_;
  const PackedColumns& c = cols_;
  const int cols = c.count();
  const bool central = c.critic_dim > 0;
  if (central || !others.empty()) COTRAIN_CHECK_EQ(others.size(), fragments.size());
  torch::Tensor packed = torch::empty({n, cols}, torch::kFloat32);
  float* out = packed.data_ptr<float>();
  int64_t row = 0;
  for (size_t k = 0; k < fragments.size(); ++k) {
    const AgentFragment* f = fragments[k];
    COTRAIN_CHECK_EQ(f->obs_dim, d);
    const AgentFragment* other = others.empty() ? nullptr : others[k];
    if (other != nullptr)
      COTRAIN_CHECK_EQ(other->length * other->num_envs, f->length * f->num_envs);
    const int64_t m = static_cast<int64_t>(f->length) * f->num_envs;
    const int64_t nt = static_cast<int64_t>(f->truncated_obs.size()) / d;
    const int64_t total = m + nt + f->num_envs;
    // One value forward over the critic's inputs of obs, truncated finals and last obs.
    const int dv = c.critic_width();
    torch::Tensor in = torch::empty({total, dv}, torch::kFloat32);
    float* ip = in.data_ptr<float>();
    if (central) {
      const AgentFragment* g = others[k];
      COTRAIN_CHECK_EQ(g->length, f->length);
      COTRAIN_CHECK_EQ(g->num_envs, f->num_envs);
      COTRAIN_CHECK_EQ(static_cast<int64_t>(g->truncated_obs.size()) / g->obs_dim, nt);
      const AgentFragment* o = agent_ == AgentId::kObserver ? f : g;
      const AgentFragment* t = agent_ == AgentId::kObserver ? g : f;
      JointRows(o->obs.data(), t->obs.data(), m, ip);
      JointRows(o->truncated_obs.data(), t->truncated_obs.data(), nt, ip + m * dv);
      JointRows(o->last_obs.data(), t->last_obs.data(), f->num_envs, ip + (m + nt) * dv);
    } else {
      std::memcpy(ip, f->obs.data(), sizeof(float) * m * d);
      std::memcpy(ip + m * d, f->truncated_obs.data(), sizeof(float) * nt * d);
      std::memcpy(ip + (m + nt) * d, f->last_obs.data(), sizeof(float) * f->num_envs * d);
    }
    const torch::Tensor v = model_->vf->forward(in).contiguous();
    const float* vp = v.data_ptr<float>();
    adv_.resize(m);
    vt_.resize(m);
    ComputeGae(*f, vp, vp + m, vp + m + nt, ppo_.gamma, ppo_.lambda, adv_.data(), vt_.data());
    for (int64_t i = 0; i < m; ++i) {
      if (!f->Trainable(static_cast<size_t>(i))) continue;
      values_.push_back(vp[i]);
      latest_.push_back(other == nullptr || other->Trainable(static_cast<size_t>(i)));
      float* r = out + row * cols;
      ++row;
      std::memcpy(r, f->obs.data() + i * d, sizeof(float) * d);
      for (const int k : policy_ignores_) r[k] = 0.0f;  // no gradient reaches their weights
      if (central) std::memcpy(r + d, ip + i * dv, sizeof(float) * dv);
      r[c.action()] = f->actions[i];
      r[c.logp()] = f->logp[i];
      r[c.mean()] = f->mean[i];
      r[c.log_std()] = f->log_std[i];
      r[c.advantage()] = adv_[i];
      r[c.value_target()] = vt_[i];
    }
  }
  COTRAIN_CHECK_EQ(row, n);
  AgentTrainStats scratch;
  AgentTrainStats* st = stats ? stats : &scratch;
  st->value_mean = model_->vf->ret_mean_value();
  st->value_std = model_->vf->ret_std_value();
  // Explained variance of the targets by the pre-update values; advantage standardisation.
  // With ranks, over every rank's samples.
  // The same sums over the rows of latest-vs-latest episodes (kL*) give explained_var_latest.
  enum { kN, kT, kT2, kE, kE2, kA, kA2, kLN, kLT, kLT2, kLE, kLE2, kSums };
  double sum[kSums] = {static_cast<double>(n)};
  for (int64_t i = 0; i < n; ++i) {
    const float* r = out + i * cols;
    const double vt = r[c.value_target()], e = vt - values_[i], a = r[c.advantage()];
    sum[kT] += vt;
    sum[kT2] += vt * vt;
    sum[kE] += e;
    sum[kE2] += e * e;
    sum[kA] += a;
    sum[kA2] += a * a;
    if (latest_[i]) {
      sum[kLN] += 1.0;
      sum[kLT] += vt;
      sum[kLT2] += vt * vt;
      sum[kLE] += e;
      sum[kLE2] += e * e;
    }
  }
  values_.clear();
  latest_.clear();
  if (!GroupSum(sum, kSums)) return packed;
  // 1 - var(error) / var(target) from the sums at [n, t, t2, e, e2]: 0 when the targets do not
  // vary, NaN without rows.
  const auto explained = [&](int kn, int kt, int kt2, int ke, int ke2) {
    const double m = sum[kn];
    if (m == 0) return std::numeric_limits<double>::quiet_NaN();
    const double var_t = sum[kt2] / m - (sum[kt] / m) * (sum[kt] / m);
    const double var_e = sum[ke2] / m - (sum[ke] / m) * (sum[ke] / m);
    return var_t > 1e-12 ? 1.0 - var_e / var_t : 0.0;
  };
  const double total = sum[kN];
  st->rows = static_cast<int64_t>(total);
  st->explained_var_latest = explained(kLN, kLT, kLT2, kLE, kLE2);
  if (total == 0) {
    st->explained_var = 0.0;
    return packed;
  }
  st->explained_var = explained(kN, kT, kT2, kE, kE2);
  if (ppo_.value_normalization) {
    UpdateValueStats(sum[kT] / total, sum[kT2] / total);
    const double mu = model_->vf->ret_mean_value(), inv = 1.0 / model_->vf->ret_std_value();
    for (int64_t i = 0; i < n; ++i) {
      float& vt = out[i * cols + c.value_target()];
      vt = static_cast<float>((vt - mu) * inv);
    }
    st->value_mean = mu;
    st->value_std = 1.0 / inv;
  }
  if (ppo_.standardize_advantages) {
    const double mean_a = sum[kA] / total;
    const double std_a = std::sqrt(std::max(0.0, sum[kA2] / total - mean_a * mean_a));
    const double inv = 1.0 / std::max(std_a, 1e-4);
    for (int64_t i = 0; i < n; ++i) {
      float& a = out[i * cols + c.advantage()];
      a = static_cast<float>((a - mean_a) * inv);
    }
  }
  return packed;
}

bool AgentLearner::GroupSum(double* data, int64_t n) {
  if (channel_ == nullptr) return true;
  if (group_error_.ok()) group_error_ = channel_->SumDoubles(data, n);
  return group_error_.ok();
}

void AgentLearner::UpdateValueStats(double batch_mean, double batch_mean_square) {
  // The smallest std the statistics take: targets are rewards summed over tens of steps, so a
  // batch whose targets are all equal is the only way to get near it.
  constexpr double kMinStd = 1e-2;
  ValueNet& vf = model_->vf;
  const bool first = vf->ret_updates.item<double>() == 0.0;
  const double beta = first ? 1.0 : ppo_.value_norm_decay;
  const double mean = vf->ret_mean_value(), std = vf->ret_std_value();
  const double new_mean = (1.0 - beta) * mean + beta * batch_mean;
  const double new_square = (1.0 - beta) * (std * std + mean * mean) + beta * batch_mean_square;
  const double new_std =
      std::max(kMinStd, std::sqrt(std::max(0.0, new_square - new_mean * new_mean)));
  vf->SetReturnStats(new_mean, new_std);
  torch::NoGradGuard ng;
  vf->ret_updates.add_(1.0);
}

void AgentLearner::MeasureHealth(const torch::Tensor& packed, AgentTrainStats* stats) {
  torch::NoGradGuard ng;
  constexpr int64_t kMaxRows = 2048;
  constexpr double kSaturated = 0.99;
  const int64_t n = packed.size(0);
  const auto hidden_saturation = [&](Mlp& net, const torch::Tensor& x0, std::vector<double>* sat) {
    torch::Tensor x = x0;
    const size_t layers = net->layers.size();
    sat->assign(layers - 1, std::nan(""));
    for (size_t i = 0; i + 1 < layers; ++i) {
      // The activations the update's forward computes (fast_math.h's tanh), counted in one pass:
      // LibTorch's tanh and four reductions had cost ~5% of the learner's time at 32-wide.
      x = net->layers[i]->forward(x).contiguous();
      float* h = x.data_ptr<float>();
      TanhInPlace(h, x.numel());
      // A float quotient, as the float mean it replaces.
      (*sat)[i] = static_cast<float>(CountAbsAbove(h, x.numel(), static_cast<float>(kSaturated))) /
                  static_cast<float>(x.numel());
    }
    return net->layers.back()->forward(x);
  };
  if (n == 0) {  // nothing to measure on: the right number of columns, all NaN
    stats->pi_saturation.assign(model_->pi->net->layers.size() - 1, std::nan(""));
    stats->vf_saturation.assign(model_->vf->net->layers.size() - 1, std::nan(""));
    stats->policy_std = stats->std_capped = std::nan("");
    return;
  }
  const int64_t stride = (n + kMaxRows - 1) / kMaxRows;  // every stride-th row: <= kMaxRows
  const torch::Tensor sample = packed.index_select(0, torch::arange(0, n, stride, torch::kInt64));
  const torch::Tensor obs = sample.narrow(1, 0, obs_dim_);
  const torch::Tensor out = hidden_saturation(model_->pi->net, obs, &stats->pi_saturation);
  hidden_saturation(model_->vf->net, sample.narrow(1, cols_.critic_begin(), cols_.critic_width()),
                    &stats->vf_saturation);
  GaussianPolicy& pi = model_->pi;
  const torch::Tensor raw_log_std =
      pi->free_log_std ? pi->log_std.expand({obs.size(0), 1}) : out.narrow(1, 1, 1);
  const double cap = pi->log_std_max;
  stats->policy_std = torch::exp(raw_log_std.clamp_max(cap)).mean().item<double>();
  stats->std_capped = (raw_log_std >= cap).to(torch::kFloat32).mean().item<double>();
}

PpoLossValues AgentLearner::ComputeGradients(const torch::Tensor& rows) {
  if (ppo_.fused_update) {
    if (!fused_) {
      fused_ = std::make_unique<FusedPpoGradient>(model_, cols_, learn_log_std_);
      fused_half_ = std::make_unique<FusedPpoGradient>(model_, cols_, learn_log_std_);
    }
    const int64_t rows_all = rows.size(0), rows_first = rows_all / 2;
    if (rows_first < kMinHalfRows) return fused_->Compute(rows, ppo_, kl_coeff_);
    COTRAIN_CHECK(rows.is_contiguous());
    const float* first = rows.data_ptr<float>();
    const float* second = first + rows_first * cols_.count();
    const FlatGradient into{flat_.data_ptr<float>(), half_grad_};
    PpoLossValues v_second;
    const std::function<void()> second_half = [&] {
      v_second = fused_half_->Compute(second, rows_all - rows_first, ppo_, kl_coeff_, &into);
    };
    help_.Offer(&second_half);
    const PpoLossValues v_first = fused_->Compute(first, rows_first, ppo_, kl_coeff_);
    help_.Finish();
    // Both halves' losses are means over their rows: weight them by their rows.
    const double d1 = static_cast<double>(rows_first) / static_cast<double>(rows_all);
    const double d2 = 1.0 - d1;
    const float w1 = static_cast<float>(d1), w2 = 1.0f - w1;
    Eigen::Map<Eigen::ArrayXf> g(flat_grad_.data_ptr<float>(), flat_grad_.numel());
    g = w1 * g + w2 * Eigen::Map<const Eigen::ArrayXf>(half_grad_.data_ptr<float>(), g.size());
    PpoLossValues v;
    v.surrogate = d1 * v_first.surrogate + d2 * v_second.surrogate;
    v.kl = d1 * v_first.kl + d2 * v_second.kl;
    v.vf_loss = d1 * v_first.vf_loss + d2 * v_second.vf_loss;
    v.entropy = d1 * v_first.entropy + d2 * v_second.entropy;
    return v;
  }
  const PackedColumns& c = cols_;
  auto [mean, log_std] = model_->pi->forward(rows.narrow(1, 0, c.obs_dim));
  const torch::Tensor value =
      model_->vf->net->forward(rows.narrow(1, c.critic_begin(), c.critic_width()));
  const auto col = [&](int i) { return rows.narrow(1, i, 1); };
  PpoLossTerms t =
      PpoLoss(col(c.action()), col(c.logp()), col(c.mean()), col(c.log_std()), col(c.advantage()),
              col(c.value_target()), mean, log_std, value, ppo_, kl_coeff_);
  flat_grad_.zero_();
  t.total.backward();
  if (model_->pi->free_log_std && !learn_log_std_) {
    torch::NoGradGuard ng;
    model_->pi->log_std.grad().zero_();
  }
  PpoLossValues v;
  v.surrogate = t.surrogate.item<double>();
  v.kl = t.kl.item<double>();
  v.vf_loss = t.vf_loss.item<double>();
  v.entropy = t.entropy.item<double>();
  return v;
}

double AgentLearner::UpdateMinibatch(const torch::Tensor& rows, double lr, PpoLossValues* values) {
  const PpoLossValues v = ComputeGradients(rows);
  torch::NoGradGuard ng;
  const int64_t n = flat_.numel();
  float* g = flat_grad_.data_ptr<float>();
  const bool clip = ppo_.grad_clip > 0.0;
  double gnorm = -1.0;  // < 0: taken in Adam's pass below, as nothing needs it before
  // The factor that makes the ranks' summed gradients their mean, applied where the gradient is
  // next read: in the clipping pass, or else in Adam's.
  float grad_scale = 1.0f;
  if (channel_ != nullptr) {
    if (grad_sum_ == nullptr) grad_sum_ = channel_->BindFloats(g, n);
    if (group_error_.ok()) group_error_ = grad_sum_->Run();
    if (!group_error_.ok()) return 0.0;  // no step: this rank's weights stay as they were
    grad_scale = 1.0f / static_cast<float>(channel_->world_size());
  }
  if (clip && grad_scale != 1.0f) {
    gnorm = std::sqrt(ScaleAndSquaredNorm(g, n, grad_scale));
    grad_scale = 1.0f;
  } else if (clip) {
    gnorm = std::sqrt(SquaredNorm(g, n));
  }
  if (clip && gnorm > ppo_.grad_clip) {
    Eigen::Map<Eigen::ArrayXf>(g, n) *= static_cast<float>(ppo_.grad_clip / (gnorm + 1e-6));
  }
  // Adam, as torch::optim::Adam (betas 0.9, 0.999, bias-corrected, no weight decay), over the
  // flat buffer in one pass.
  constexpr float b1 = 0.9f, b2 = 0.999f;
  ++adam_.step;
  const double bc1 = 1.0 - std::pow(0.9, static_cast<double>(adam_.step));
  const double bc2 = 1.0 - std::pow(0.999, static_cast<double>(adam_.step));
  const float inv_sqrt_bc2 = static_cast<float>(1.0 / std::sqrt(bc2));
  const float step = static_cast<float>(lr / bc1);
  const float eps = static_cast<float>(ppo_.adam_eps);
  float* p = flat_.data_ptr<float>();
  float* m = adam_.exp_avg.data_ptr<float>();
  float* sq = adam_.exp_avg_sq.data_ptr<float>();
  if (gnorm < 0.0) {
    // SquaredNorm's bits (of the scaled gradient), without a pass of its own over g (2% of a
    // paper.yaml profile; with ranks, the scaling pass was 1.0% of two ranks' samples).
    gnorm = std::sqrt(
        AdamStepAndSquaredNorm(p, m, sq, g, n, b1, b2, step, inv_sqrt_bc2, eps, grad_scale));
  } else {
    AdamStep(p, m, sq, g, n, b1, b2, step, inv_sqrt_bc2, eps);
  }
  if (values) *values = v;
  return gnorm;
}

AgentTrainStats AgentLearner::Train(const std::vector<const AgentFragment*>& fragments, double lr,
                                    Rng& rng, const std::vector<const AgentFragment*>& others) {
  AgentTrainStats s;
  lr *= steps_.lr_scale;
  const torch::Tensor packed = PackBatch(fragments, &s, others);
  MeasureHealth(packed, &s);
  const int64_t n = packed.size(0);
  s.kl_coeff = kl_coeff_;
  const int64_t mb = std::min<int64_t>(steps_.sgd_minibatch_size, std::max<int64_t>(n, 1));
  int64_t num_mb = n == 0 ? 0 : std::max<int64_t>(1, n / mb);
  if (channel_ != nullptr) {  // every rank runs as many minibatches as the one with the fewest
    std::vector<double> counts(static_cast<size_t>(channel_->world_size()), 0.0);
    counts[static_cast<size_t>(channel_->rank())] = static_cast<double>(num_mb);
    if (!GroupSum(counts.data(), static_cast<int64_t>(counts.size()))) return s;
    num_mb = static_cast<int64_t>(*std::min_element(counts.begin(), counts.end()));
  }
  // No samples (every step was played as a pool snapshot, here or on another rank): nothing of
  // this agent to learn.
  if (num_mb == 0) return s;
  perm_.resize(static_cast<size_t>(n));
  int64_t* pp = perm_.data();
  for (int64_t i = 0; i < n; ++i) pp[i] = i;
  const int cols = cols_.count();
  if (rows_.dim() != 2 || rows_.size(0) != mb) rows_ = torch::empty({mb, cols}, torch::kFloat32);
  const float* src = packed.data_ptr<float>();
  float* dst = rows_.data_ptr<float>();
  double sum_surr = 0, sum_kl = 0, sum_vf = 0, sum_ent = 0, sum_gn = 0;
  int64_t count = 0;
  for (int epoch = 0; epoch < steps_.num_sgd_iter; ++epoch) {
    for (int64_t i = n - 1; i > 0; --i) {  // Fisher-Yates with the trainer's stream
      const int64_t j = static_cast<int64_t>(rng.NextU64() % static_cast<uint64_t>(i + 1));
      std::swap(pp[i], pp[j]);
    }
    for (int64_t b = 0; b < num_mb; ++b) {
      for (int64_t k = 0; k < mb; ++k) {
        std::memcpy(dst + k * cols, src + pp[b * mb + k] * cols, sizeof(float) * cols);
      }
      PpoLossValues t;
      sum_gn += UpdateMinibatch(rows_, lr, &t);
      if (!group_error_.ok()) return s;
      sum_surr += t.surrogate;
      sum_kl += t.kl;
      sum_vf += t.vf_loss;
      sum_ent += t.entropy;
      ++count;
    }
  }
  double losses[4] = {sum_surr, sum_kl, sum_vf, sum_ent};
  if (!GroupSum(losses, 4)) return s;
  const double per = static_cast<double>(count) * (channel_ ? channel_->world_size() : 1);
  s.policy_loss = -losses[0] / per;
  s.kl = losses[1] / per;  // over all ranks: the KL coefficient stays the same on every rank
  s.vf_loss = losses[2] / per;
  s.entropy = losses[3] / per;
  s.grad_norm = sum_gn / count;
  kl_coeff_ = UpdateKlCoeff(kl_coeff_, s.kl, ppo_.kl_target);
  s.kl_coeff = kl_coeff_;
  return s;
}

}  // namespace cotrain
