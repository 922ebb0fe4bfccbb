#include "common/nn/models.h"

#include <ATen/CPUGeneratorImpl.h>

#include <cmath>
#include <mutex>
#include <string>

#include "common/nn/fast_math.h"

namespace cotrain {

ScopedTorchSeed::ScopedTorchSeed(uint64_t seed) {
  at::Generator gen = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(gen.mutex());
  saved_state_ = gen.get_state();
  gen.set_current_seed(seed);  // what torch::manual_seed does for the CPU generator
}

ScopedTorchSeed::~ScopedTorchSeed() {
  at::Generator gen = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(gen.mutex());
  gen.set_state(saved_state_);
}

MlpImpl::MlpImpl(int in, const std::vector<int>& hidden, int out, bool orthogonal,
                 double out_gain) {
  int prev = in;
  std::vector<int> sizes = hidden;
  sizes.push_back(out);
  for (size_t i = 0; i < sizes.size(); ++i) {
    auto lin = register_module("l" + std::to_string(i), torch::nn::Linear(prev, sizes[i]));
    if (orthogonal) {
      torch::NoGradGuard ng;
      const bool last = i + 1 == sizes.size();
      torch::nn::init::orthogonal_(lin->weight, last ? out_gain : std::sqrt(2.0));
      lin->bias.zero_();
    }
    layers.push_back(lin);
    prev = sizes[i];
  }
}

torch::Tensor MlpImpl::forward(torch::Tensor x) {
  const size_t n = layers.size();
  // Without a graph to record (inference, GAE values, health probes) the hidden activations go
  // through the vectorised tanh of fast_math.h, in place: LibTorch's costs 2.2 ns per element,
  // more than the layer's matrix product at these sizes.
  const bool fast =
      !torch::GradMode::is_enabled() && x.scalar_type() == torch::kFloat32 && x.device().is_cpu();
  for (size_t i = 0; i + 1 < n; ++i) {
    x = layers[i]->forward(x);
    if (fast && x.is_contiguous()) {
      TanhInPlace(x.data_ptr<float>(), x.numel());
    } else {
      x = torch::tanh(x);
    }
  }
  return layers[n - 1]->forward(x);
}

GaussianPolicyImpl::GaussianPolicyImpl(int obs_dim_, const ModelConfig& config)
    : obs_dim(obs_dim_), free_log_std(config.free_log_std), log_std_max(config.log_std_max) {
  net = register_module(
      "net", Mlp(obs_dim, config.hidden, free_log_std ? 1 : 2, config.orthogonal_init, 0.01));
  if (free_log_std) {
    log_std = register_parameter("log_std", torch::full({1, 1}, config.init_log_std));
  } else {
    // The initial log-std is the output bias whatever the weight initialisation.
    torch::NoGradGuard ng;
    net->layers.back()->bias[1].fill_(config.init_log_std);
  }
  torch::NoGradGuard ng;
  for (const int k : config.policy_ignores) net->layers.front()->weight.narrow(1, k, 1).zero_();
}

std::pair<torch::Tensor, torch::Tensor> GaussianPolicyImpl::forward(torch::Tensor obs) {
  torch::Tensor out = net->forward(obs);
  if (free_log_std) return {out, log_std.expand_as(out).clamp_max(log_std_max)};
  return {out.narrow(1, 0, 1), out.narrow(1, 1, 1).clamp_max(log_std_max)};
}

ValueNetImpl::ValueNetImpl(int obs_dim, const ModelConfig& config) {
  net = register_module("net", Mlp(obs_dim, config.vf_hidden, 1, config.orthogonal_init, 1.0));
  ret_mean = register_buffer("ret_mean", torch::zeros({1}));
  ret_std = register_buffer("ret_std", torch::ones({1}));
  ret_updates = register_buffer("ret_updates", torch::zeros({1}));
}

torch::Tensor ValueNetImpl::forward(torch::Tensor obs) {
  return torch::addcmul(ret_mean, ret_std, net->forward(obs).squeeze(1));
}

void ValueNetImpl::SetReturnStats(double mean, double std) {
  torch::NoGradGuard ng;
  const double old_mean = ret_mean_value(), old_std = ret_std_value();
  torch::nn::Linear& out = net->layers.back();
  out->weight.mul_(old_std / std);
  out->bias.mul_(old_std).add_(old_mean - mean).div_(std);
  ret_mean.fill_(mean);
  ret_std.fill_(std);
}

ActorCriticImpl::ActorCriticImpl(int obs_dim, int critic_dim, const ModelConfig& config) {
  pi = register_module("pi", GaussianPolicy(obs_dim, config));
  vf = register_module("vf", ValueNet(critic_dim, config));
}

}  // namespace cotrain
