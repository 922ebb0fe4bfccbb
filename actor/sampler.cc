#include "actor/sampler.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "common/nn/torch_policy.h"
#include "common/nn/weights.h"
#include "common/util/check.h"

namespace cotrain {

const std::string& FrozenSpec(const Config& config, AgentId agent) {
  return agent == AgentId::kObserver ? config.frozen.observer : config.frozen.target;
}

Result<std::unique_ptr<Policy>> MakeFrozenPolicy(const Config& config, AgentId agent) {
  const std::string& spec = FrozenSpec(config, agent);
  if (spec.empty()) return std::unique_ptr<Policy>();
  RegisterTorchPolicies();
  Result<std::unique_ptr<Policy>> p = MakePolicy(spec, agent, config);
  if (!p.ok()) {
    return Status(p.status().code(), std::string("frozen.") + AgentName(agent) + " = '" + spec +
                                         "': " + p.status().message());
  }
  return p;
}

Sampler::Sampler(const Config& config, int num_envs, uint64_t seed)
    : config_(config), length_(config.train.fragment_length), env_(config.env, num_envs, seed) {
  env_.Reset();
  // Initial weights from a local generator state so that the global one is left as it was.
  torch::manual_seed(StreamSeed(seed, 991));
  for (int a = 0; a < kNumAgents; ++a) {
    pi_[a] = GaussianPolicy(ObsDim(static_cast<AgentId>(a)), config.model);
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
}

void Sampler::PrepareInference(int a) {
  torch::NoGradGuard ng;
  wt_[a].clear();
  bias_[a].clear();
  act_[a].clear();
  const int n = env_.size();
  for (auto& layer : pi_[a]->net->layers) {
    wt_[a].push_back(layer->weight.t());
    bias_[a].push_back(layer->bias);
    act_[a].push_back(torch::empty({n, layer->weight.size(0)}, torch::kFloat32));
  }
  if (pi_[a]->free_log_std) log_std_free_[a] = pi_[a]->log_std;
}

Status Sampler::SetWeights(const PolicyWeights& w) {
  // Validate both agents before changing either.
  for (int a = 0; a < kNumAgents; ++a) {
    const auto params = pi_[a]->named_parameters(true);
    const auto& v = w.agents[a];
    if (v.size() != params.size()) {
      return InvalidArgument(std::string(AgentName(static_cast<AgentId>(a))) + " weights: " +
                             std::to_string(v.size()) + " tensors, expected " +
                             std::to_string(params.size()));
    }
    for (size_t i = 0; i < v.size(); ++i) {
      std::vector<int64_t> want(params[i].value().sizes().begin(), params[i].value().sizes().end());
      if (v[i].name != params[i].key() || v[i].shape != want ||
          static_cast<int64_t>(v[i].data.size()) != params[i].value().numel()) {
        return InvalidArgument(std::string(AgentName(static_cast<AgentId>(a))) +
                               " weights: tensor " + std::to_string(i) + " '" + v[i].name +
                               "' does not match the model's '" + params[i].key() + "'");
      }
    }
  }
  for (int a = 0; a < kNumAgents; ++a) {
    COTRAIN_RETURN_IF_ERROR(
        NamedTensorsToModule(w.agents[a], *pi_[a], AgentName(static_cast<AgentId>(a))));
  }
  version_ = w.version;
  return OkStatus();
}

void Sampler::Forward(int a) {
  const size_t n = wt_[a].size();
  const torch::Tensor* x = &obs_[a];
  for (size_t i = 0; i < n; ++i) {
    torch::addmm_out(act_[a][i], bias_[a][i], *x, wt_[a][i]);
    if (i + 1 < n) act_[a][i].tanh_();
    x = &act_[a][i];
  }
}

void Sampler::Sample(Fragment* out) {
  torch::NoGradGuard ng;
  const int E = env_.size(), L = length_;
  const size_t LE = static_cast<size_t>(L) * E;
  out->policy_version = version_;
  out->episodes.clear();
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
  }
  constexpr double kHalfLog2PiD = 0.91893853320467274178;
  for (int t = 0; t < L; ++t) {
    const size_t base = static_cast<size_t>(t) * E;
    for (int a = 0; a < kNumAgents; ++a) {
      const AgentId id = static_cast<AgentId>(a);
      AgentFragment& f = out->agents[a];
      const int d = f.obs_dim;
      std::memcpy(&f.obs[base * d], env_.obs(id), sizeof(float) * E * d);
      if (frozen_[a]) {
        ActInput in;
        in.batch = E;
        in.obs = env_.obs(id);
        in.true_bearing = env_.true_bearing(id);
        in.rngs = env_.policy_rngs(id);
        float* act = &f.actions[base];
        frozen_[a]->Act(in, act);
        for (int e = 0; e < E; ++e) {
          f.mean[base + e] = act[e];
          f.log_std[base + e] = 0.0f;
          f.logp[base + e] = static_cast<float>(-kHalfLog2PiD);
        }
        continue;
      }
      Forward(a);
      const float* o = act_[a].back().data_ptr<float>();
      const int stride = pi_[a]->free_log_std ? 1 : 2;
      const float cap = static_cast<float>(std::min(pi_[a]->log_std_max, 1e30));
      const float free_ls =
          std::min(pi_[a]->free_log_std ? log_std_free_[a].data_ptr<float>()[0] : 0.0f, cap);
      Rng* rngs = env_.policy_rngs(id);
      for (int e = 0; e < E; ++e) {
        const float mean = o[e * stride];
        const float ls = pi_[a]->free_log_std ? free_ls : std::min(o[e * stride + 1], cap);
        const double eps = rngs[e].Normal();
        const float action = static_cast<float>(mean + std::exp(ls) * eps);
        // logp of the float action actually stored, so that training recomputes the same value.
        const double z = (static_cast<double>(action) - mean) * std::exp(-static_cast<double>(ls));
        f.actions[base + e] = action;
        f.mean[base + e] = mean;
        f.log_std[base + e] = ls;
        f.logp[base + e] = static_cast<float>(-0.5 * z * z - ls - kHalfLog2PiD);
      }
    }
    env_.Step(&out->agents[0].actions[base], &out->agents[1].actions[base]);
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
    for (const auto& fe : env_.finished()) out->episodes.push_back(fe.stats);
  }
  for (int a = 0; a < kNumAgents; ++a) {
    AgentFragment& f = out->agents[a];
    std::memcpy(f.last_obs.data(), env_.obs(static_cast<AgentId>(a)),
                sizeof(float) * E * f.obs_dim);
  }
  env_steps_ += static_cast<int64_t>(LE);
}

}  // namespace cotrain
