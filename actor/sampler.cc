#include "actor/sampler.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "common/nn/blas.h"
#include "common/nn/fast_math.h"
#include "common/nn/weights.h"
#include "common/util/check.h"

namespace cotrain {

Sampler::Sampler(const Config& config, int num_envs, uint64_t seed)
    : model_(config.model),
      pool_config_(config.pool),
      length_(config.train.fragment_length),
      env_(config.env, num_envs, seed),
      choice_(static_cast<size_t>(num_envs)),
      pool_rng_(StreamSeed(seed, kStreamSamplerPool)),
      played_by_snapshot_(static_cast<size_t>(num_envs), 0),
      snap_mean_(static_cast<size_t>(num_envs), 0.0f),
      snap_log_std_(static_cast<size_t>(num_envs), 0.0f) {
  env_.Reset();
  // Initial weights (replaced by the first SetWeights) from their own stream; LibTorch's global
  // generator is left as it was.
  const ScopedTorchSeed init_seed(StreamSeed(seed, kStreamSamplerInitWeights));
  for (int a = 0; a < kNumAgents; ++a) {
    pi_[a] = GaussianPolicy(ObsDim(static_cast<AgentId>(a)),
                            AgentModel(config.model, static_cast<AgentId>(a)));
    pi_[a]->eval();
    obs_[a] = torch::from_blob(const_cast<float*>(env_.obs(static_cast<AgentId>(a))),
                               {num_envs, ObsDim(static_cast<AgentId>(a))}, torch::kFloat32);
    PrepareInference(a);
    Result<std::unique_ptr<Policy>> frozen = MakeFrozenPolicy(config, static_cast<AgentId>(a));
    if (frozen.ok()) {
      frozen_[a] = std::move(frozen).value();
    } else if (init_status_.ok()) {
      init_status_ = frozen.status();
    }
  }
  if (config.pool.enabled) {
    Result<std::vector<std::unique_ptr<Policy>>> members[kNumAgents] = {
        MakeFixedMembers(config, AgentId::kObserver), MakeFixedMembers(config, AgentId::kTarget)};
    for (int a = 0; a < kNumAgents; ++a) {
      if (members[a].ok()) {
        fixed_[a] = std::move(members[a]).value();
      } else if (init_status_.ok()) {
        init_status_ = members[a].status();
      }
    }
  }
}

void Sampler::PrepareInference(int a) {
  torch::NoGradGuard ng;
  wt_[a].clear();
  bias_[a].clear();
  act_[a].clear();
  const int n = env_.size();
  for (auto& layer : pi_[a]->net->layers) {
    COTRAIN_CHECK(layer->weight.is_contiguous());  // Forward reads it as [out, in] row-major
    wt_[a].push_back(layer->weight.t());
    bias_[a].push_back(layer->bias);
    act_[a].push_back(torch::empty({n, layer->weight.size(0)}, torch::kFloat32));
  }
  if (pi_[a]->free_log_std) log_std_free_[a] = pi_[a]->log_std;
}

Status Sampler::CheckAgentWeights(int a, const std::vector<NamedTensor>& v,
                                  const std::string& what) {
  const auto params = pi_[a]->named_parameters(true);
  if (v.size() != params.size()) {
    return InvalidArgument(what + " weights: " + std::to_string(v.size()) + " tensors, expected " +
                           std::to_string(params.size()));
  }
  for (size_t i = 0; i < v.size(); ++i) {
    std::vector<int64_t> want(params[i].value().sizes().begin(), params[i].value().sizes().end());
    if (v[i].name != params[i].key() || v[i].shape != want ||
        static_cast<int64_t>(v[i].data.size()) != params[i].value().numel()) {
      return InvalidArgument(what + " weights: tensor " + std::to_string(i) + " '" + v[i].name +
                             "' does not match the model's '" + params[i].key() + "'");
    }
  }
  return OkStatus();
}

Status Sampler::SetWeights(const PolicyWeights& w) {
  // Validate everything before changing anything.
  for (int a = 0; a < kNumAgents; ++a) {
    COTRAIN_RETURN_IF_ERROR(CheckAgentWeights(a, w.agents[a], AgentName(static_cast<AgentId>(a))));
  }
  if (!w.pool.empty() && !pool_config_.enabled) {
    return InvalidArgument("the weights carry " + std::to_string(w.pool.size()) +
                           " opponent-pool snapshots but this run's pool.enabled is false");
  }
  double total = 0.0;
  for (const PoolEntry& e : w.pool) {
    const std::string what =
        std::string("pool snapshot ") + AgentName(e.agent) + "-" + std::to_string(e.id);
    if (e.id < 0 || !(e.probability >= 0.0 && e.probability <= 1.0)) {
      return InvalidArgument(what + ": id must be >= 0 and probability in [0, 1], got " +
                             std::to_string(e.probability));
    }
    total += e.probability;
    if (!snapshot_nets_.count({static_cast<int>(e.agent), e.id})) {
      COTRAIN_RETURN_IF_ERROR(CheckAgentWeights(static_cast<int>(e.agent), e.weights, what));
    }
  }
  if (total > 1.0 + 1e-9) {
    return InvalidArgument("opponent-pool probabilities sum to " + std::to_string(total) + " > 1");
  }
  for (int a = 0; a < kNumAgents; ++a) {
    COTRAIN_RETURN_IF_ERROR(
        NamedTensorsToModule(w.agents[a], *pi_[a], AgentName(static_cast<AgentId>(a))));
  }
  version_ = w.version;
  if (!pool_config_.enabled) return OkStatus();
  // The pool: new snapshots get a network (snapshots are immutable: a known id is not reloaded),
  // those gone from the pool are dropped unless a copy still plays them.
  pool_.clear();
  for (const PoolEntry& e : w.pool) {
    const std::pair<int, int64_t> key{static_cast<int>(e.agent), e.id};
    if (!snapshot_nets_.count(key)) {
      GaussianPolicy net(ObsDim(e.agent), AgentModel(model_, e.agent));
      net->eval();
      COTRAIN_RETURN_IF_ERROR(NamedTensorsToModule(e.weights, *net, "pool snapshot"));
      snapshot_nets_.emplace(key, net);
    }
    PoolEntry light = e;
    light.weights.clear();
    pool_.push_back(std::move(light));
  }
  for (auto it = snapshot_nets_.begin(); it != snapshot_nets_.end();) {
    const auto [agent, id] = it->first;
    bool keep = false;
    for (const PoolEntry& e : pool_) keep |= static_cast<int>(e.agent) == agent && e.id == id;
    for (const PoolChoice& c : choice_) {
      keep |=
          !c.both_latest && static_cast<int>(OtherAgent(c.learner)) == agent && c.snapshot_id == id;
    }
    it = keep ? std::next(it) : snapshot_nets_.erase(it);
  }
  return OkStatus();
}

void Sampler::DrawChoice(int e) {
  choice_[e] = PoolChoice{};
  if (!pool_config_.enabled) return;
  if (pool_config_.fixed_probability > 0.0 &&
      pool_rng_.Uniform() < pool_config_.fixed_probability) {
    // A learner whose opponent has fixed members (the target with probability
    // fixed_target_share when both have), then one of its members uniformly.
    const bool has[kNumAgents] = {!fixed_[0].empty(), !fixed_[1].empty()};
    const int opponent = has[0] && has[1]
                             ? (pool_rng_.Uniform() < pool_config_.fixed_target_share ? 0 : 1)
                             : (has[0] ? 0 : 1);
    const int n = static_cast<int>(fixed_[opponent].size());
    PoolChoice& c = choice_[e];
    c.both_latest = false;
    c.learner = OtherAgent(static_cast<AgentId>(opponent));
    c.fixed_member = 1 + std::min(n - 1, static_cast<int>(pool_rng_.Uniform() * n));
    return;
  }
  choice_[e] = DrawPoolChoice(pool_, pool_rng_.Uniform());
}

void Sampler::ForwardFixed(int a) {
  if (fixed_[a].empty()) return;
  const int E = env_.size();
  const AgentId id = static_cast<AgentId>(a);
  const int d = ObsDim(id);
  const float* obs = env_.obs(id);
  const double* bearing = env_.true_bearing(id);
  Rng* rngs = env_.policy_rngs(id);
  for (size_t k = 0; k < fixed_[a].size(); ++k) {
    // The copies whose opponent of agent a is member k, gathered into one batch: a member that
    // draws noise ("random") draws from those copies' own streams, as in `cotrain eval`.
    fixed_obs_.clear();
    fixed_bearing_.clear();
    fixed_rngs_.clear();
    thread_local std::vector<int> copies;
    copies.clear();
    for (int e = 0; e < E; ++e) {
      const PoolChoice& c = choice_[e];
      if (!c.both_latest && static_cast<int>(OtherAgent(c.learner)) == a && c.snapshot_id < 0 &&
          c.fixed_member == static_cast<int>(k) + 1) {
        copies.push_back(e);
        fixed_obs_.insert(fixed_obs_.end(), obs + static_cast<size_t>(e) * d,
                          obs + static_cast<size_t>(e + 1) * d);
        fixed_bearing_.push_back(bearing[e]);
        fixed_rngs_.push_back(rngs[e]);
      }
    }
    if (copies.empty()) continue;
    fixed_actions_.resize(copies.size());
    ActInput in;
    in.batch = static_cast<int>(copies.size());
    in.obs = fixed_obs_.data();
    in.true_bearing = fixed_bearing_.data();
    in.rngs = fixed_rngs_.data();
    fixed_[a][k]->Act(in, fixed_actions_.data());
    for (size_t i = 0; i < copies.size(); ++i) {
      const int e = copies[i];
      rngs[e] = fixed_rngs_[i];
      snap_mean_[e] = fixed_actions_[i];
      snap_log_std_[e] = 0.0f;
      played_by_snapshot_[e] = 2;
    }
  }
}

void Sampler::ForwardSnapshots(int a) {
  if (!pool_config_.enabled) return;  // played_by_snapshot_ stays all 0
  const int E = env_.size();
  std::fill(played_by_snapshot_.begin(), played_by_snapshot_.end(), 0);
  const int d = ObsDim(static_cast<AgentId>(a));
  const float* obs = env_.obs(static_cast<AgentId>(a));
  for (auto& [key, net] : snapshot_nets_) {
    if (key.first != a) continue;
    std::vector<int> copies;
    for (int e = 0; e < E; ++e) {
      const PoolChoice& c = choice_[e];
      if (!c.both_latest && static_cast<int>(OtherAgent(c.learner)) == a &&
          c.snapshot_id == key.second) {
        copies.push_back(e);
      }
    }
    if (copies.empty()) continue;
    const int64_t k = static_cast<int64_t>(copies.size());
    torch::Tensor x = torch::empty({k, d}, torch::kFloat32);
    float* xp = x.data_ptr<float>();
    for (int64_t i = 0; i < k; ++i) {
      std::memcpy(xp + i * d, obs + static_cast<size_t>(copies[i]) * d, sizeof(float) * d);
    }
    auto [mean, log_std] = net->forward(x);
    mean = mean.contiguous();
    log_std = log_std.contiguous();
    const float* mp = mean.data_ptr<float>();
    const float* lp = log_std.data_ptr<float>();
    for (int64_t i = 0; i < k; ++i) {
      snap_mean_[copies[i]] = mp[i];
      snap_log_std_[copies[i]] = lp[i];
      played_by_snapshot_[copies[i]] = 1;
    }
  }
}

// act = x W^T + b per layer, straight into BLAS (Sgemm): LibTorch's addmm_out dispatch was most of
// the 17% of a `cotrain bench rollout --envs 64` profile spent in libtorch_cpu.
void Sampler::Forward(int a) {
  const size_t n = wt_[a].size();
  const float* x = obs_[a].data_ptr<float>();
  int64_t in = obs_[a].size(1), ldx = obs_[a].stride(0);
  for (size_t i = 0; i < n; ++i) {
    torch::Tensor& act = act_[a][i];
    const int64_t rows = act.size(0), out = act.size(1);
    float* y = act.data_ptr<float>();
    // wt_ is weight.t(): its storage is the [out, in] row-major weight.
    LinearForward(x, static_cast<int>(ldx), static_cast<int>(rows), static_cast<int>(in),
                  wt_[a][i].data_ptr<float>(), bias_[a][i].data_ptr<float>(), static_cast<int>(out),
                  y);
    if (i + 1 < n) TanhInPlace(y, rows * out);
    x = y;
    in = out;
    ldx = out;
  }
}

namespace {

constexpr double kHalfLog2PiD = 0.91893853320467274178;

}  // namespace

void Sampler::ShapeFragment(Fragment* out) const {
  const int E = env_.size(), L = length_;
  const size_t LE = static_cast<size_t>(L) * E;
  out->policy_version = version_;
  out->episodes.clear();
  out->pool_episodes.clear();
  for (int a = 0; a < kNumAgents; ++a) {
    AgentFragment& f = out->agents[a];
    const int d = ObsDim(static_cast<AgentId>(a));
    f.agent = static_cast<AgentId>(a);
    f.num_envs = E;
    f.length = L;
    f.obs_dim = d;
    f.obs.resize(LE * d);
    f.actions.resize(LE);
    f.logp.resize(LE);
    f.mean.resize(LE);
    f.log_std.resize(LE);
    f.rewards.resize(LE);
    f.terminated.resize(LE);
    f.truncated.resize(LE);
    f.truncated_obs.clear();
    f.last_obs.resize(static_cast<size_t>(E) * d);
    if (pool_config_.enabled) {
      f.trainable.resize(LE);
    } else {
      f.trainable.clear();
    }
  }
}

void Sampler::ActFrozen(int a, size_t base, AgentFragment* f) {
  const AgentId id = static_cast<AgentId>(a);
  const int E = env_.size();
  ActInput in;
  in.batch = E;
  in.obs = env_.obs(id);
  in.true_bearing = env_.true_bearing(id);
  in.rngs = env_.policy_rngs(id);
  float* act = &f->actions[base];
  frozen_[a]->Act(in, act);
  for (int e = 0; e < E; ++e) {
    f->mean[base + e] = act[e];
    f->log_std[base + e] = 0.0f;
    f->logp[base + e] = static_cast<float>(-kHalfLog2PiD);
  }
}

void Sampler::ActLearned(int a, size_t base, AgentFragment* f) {
  const AgentId id = static_cast<AgentId>(a);
  const int E = env_.size();
  Forward(a);
  ForwardSnapshots(a);
  ForwardFixed(a);
  const float* o = act_[a].back().data_ptr<float>();
  const int stride = pi_[a]->free_log_std ? 1 : 2;
  const float cap = static_cast<float>(std::min(pi_[a]->log_std_max, 1e30));
  const float free_ls =
      std::min(pi_[a]->free_log_std ? log_std_free_[a].data_ptr<float>()[0] : 0.0f, cap);
  Rng* rngs = env_.policy_rngs(id);
  for (int e = 0; e < E; ++e) {
    const bool snapshot = played_by_snapshot_[e] != 0;
    const float mean = snapshot ? snap_mean_[e] : o[e * stride];
    const float ls = snapshot ? snap_log_std_[e]
                              : (pi_[a]->free_log_std ? free_ls : std::min(o[e * stride + 1], cap));
    if (!f->trainable.empty()) f->trainable[base + e] = snapshot ? 0 : 1;
    // A fixed member acts deterministically: its action is the mean, logp that of log_std 0.
    const double eps = played_by_snapshot_[e] == 2 ? 0.0 : rngs[e].Normal();
    const float action = static_cast<float>(mean + std::exp(ls) * eps);
    // logp of the float action actually stored, so that training recomputes the same value.
    const double z = (static_cast<double>(action) - mean) * std::exp(-static_cast<double>(ls));
    f->actions[base + e] = action;
    f->mean[base + e] = mean;
    f->log_std[base + e] = ls;
    f->logp[base + e] = static_cast<float>(-0.5 * z * z - ls - kHalfLog2PiD);
  }
}

void Sampler::RecordStep(size_t base, Fragment* out) {
  const int E = env_.size();
  const uint8_t* term = env_.terminated();
  const uint8_t* trunc = env_.truncated();
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentId id = static_cast<AgentId>(a);
    AgentFragment& f = out->agents[a];
    const int d = f.obs_dim;
    std::memcpy(&f.rewards[base], env_.reward(id), sizeof(float) * E);
    std::memcpy(&f.terminated[base], term, E);
    std::memcpy(&f.truncated[base], trunc, E);
    for (int e = 0; e < E; ++e) {
      if (trunc[e] && !term[e]) {
        const float* fo = env_.final_obs(id) + static_cast<size_t>(e) * d;
        f.truncated_obs.insert(f.truncated_obs.end(), fo, fo + d);
      }
    }
  }
  for (const auto& fe : env_.finished()) {
    const PoolChoice& c = choice_[fe.env_index];
    if (c.both_latest) {
      out->episodes.push_back(fe.stats);
    } else {
      out->pool_episodes.push_back({c.learner, c.snapshot_id, fe.stats, c.fixed_member});
    }
    DrawChoice(fe.env_index);
  }
}

void Sampler::Sample(Fragment* out) {
  torch::NoGradGuard ng;
  const int E = env_.size(), L = length_;
  ShapeFragment(out);
  for (int t = 0; t < L; ++t) {
    const size_t base = static_cast<size_t>(t) * E;
    for (int a = 0; a < kNumAgents; ++a) {
      AgentFragment& f = out->agents[a];
      std::memcpy(&f.obs[base * f.obs_dim], env_.obs(static_cast<AgentId>(a)),
                  sizeof(float) * E * f.obs_dim);
      if (frozen_[a]) {
        ActFrozen(a, base, &f);
      } else {
        ActLearned(a, base, &f);
      }
    }
    env_.Step(&out->agents[0].actions[base], &out->agents[1].actions[base]);
    RecordStep(base, out);
  }
  for (int a = 0; a < kNumAgents; ++a) {
    AgentFragment& f = out->agents[a];
    std::memcpy(f.last_obs.data(), env_.obs(static_cast<AgentId>(a)),
                sizeof(float) * E * f.obs_dim);
  }
  env_steps_ += static_cast<int64_t>(L) * E;
}

}  // namespace cotrain
