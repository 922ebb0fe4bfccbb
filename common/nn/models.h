// Actor-critic modules of one agent: a Gaussian policy MLP with tanh hidden layers whose
// linear output holds the mean and log-std of a 1-d action (or the mean only, with a free,
// state-independent log-std parameter), and a separate value MLP. LibTorch style: FooImpl +
// TORCH_MODULE(Foo).
#pragma once

#include <torch/torch.h>

#include <utility>
#include <vector>

#include "common/config/ppo_config.h"
#include "common/env/vector_env.h"

namespace cotrain {

// While alive, LibTorch's default CPU generator (which module initialisation draws from) is seeded
// with `seed`; its previous state is restored on destruction, so that building modules leaves the
// process's global random state as it was. Not for concurrent use with other users of that
// generator.
class ScopedTorchSeed {
 public:
  explicit ScopedTorchSeed(uint64_t seed);
  ~ScopedTorchSeed();
  ScopedTorchSeed(const ScopedTorchSeed&) = delete;
  ScopedTorchSeed& operator=(const ScopedTorchSeed&) = delete;

 private:
  at::Tensor saved_state_;
};

// Linear layers with tanh between them (none after the last). Parameters are "l<i>.weight" and
// "l<i>.bias".
struct MlpImpl : torch::nn::Module {
  MlpImpl(int in, const std::vector<int>& hidden, int out, bool orthogonal, double out_gain);
  torch::Tensor forward(torch::Tensor x);
  std::vector<torch::nn::Linear> layers;
};
TORCH_MODULE(Mlp);

// Gaussian policy head: forward(obs [B, n]) -> (mean [B, 1], log_std [B, 1]).
struct GaussianPolicyImpl : torch::nn::Module {
  GaussianPolicyImpl(int obs_dim, const ModelConfig& config);
  std::pair<torch::Tensor, torch::Tensor> forward(torch::Tensor obs);
  int obs_dim;
  bool free_log_std;
  double log_std_max;  // cap of the log-std output (ModelConfig::log_std_max)
  Mlp net{nullptr};
  torch::Tensor log_std;  // [1, 1], only with free_log_std
};
TORCH_MODULE(GaussianPolicy);

// Value MLP: forward(obs [B, n]) -> V [B] = ret_mean + ret_std * net(obs). The MLP predicts the
// value in units of the value targets' running statistics (PopArt, ppo.value_normalization); with
// normalisation off the statistics stay (0, 1) and forward is net(obs) itself. The statistics are
// buffers, so they are saved and loaded with the module.
struct ValueNetImpl : torch::nn::Module {
  ValueNetImpl(int obs_dim, const ModelConfig& config);
  torch::Tensor forward(torch::Tensor obs);
  // Moves the statistics to (mean, std) and rescales the output layer so that forward() returns
  // the same values as before for every input (PopArt's "preserving outputs precisely").
  void SetReturnStats(double mean, double std);
  double ret_mean_value() const { return ret_mean.item<double>(); }
  double ret_std_value() const { return ret_std.item<double>(); }
  Mlp net{nullptr};
  torch::Tensor ret_mean, ret_std;  // [1] each, float32
  torch::Tensor ret_updates;        // [1]: train batches the statistics have seen
};
TORCH_MODULE(ValueNet);

// The value MLP's input width for `agent`: its own observation, or both agents' (observer's first)
// with model.central_critic.
inline int CriticInputDim(AgentId agent, const ModelConfig& config) {
  return config.central_critic ? kObserverObsDim + kTargetObsDim : ObsDim(agent);
}

// The model config of `agent`'s networks: the shared widths, or its own (model.observer.*,
// model.target.*). Every place that builds an agent's network from a config goes through this.
inline ModelConfig AgentModel(const ModelConfig& config, AgentId agent) {
  return WithAgentModel(config, agent == AgentId::kObserver ? config.observer : config.target);
}

// Both networks of one agent: submodules "pi" (input obs_dim) and "vf" (input critic_dim: obs_dim,
// or both agents' observations with model.central_critic).
struct ActorCriticImpl : torch::nn::Module {
  ActorCriticImpl(int obs_dim, int critic_dim, const ModelConfig& config);
  GaussianPolicy pi{nullptr};
  ValueNet vf{nullptr};
};
TORCH_MODULE(ActorCritic);

// Closed-form 1-d Gaussian quantities, elementwise.
inline constexpr double kHalfLog2Pi = 0.91893853320467274178;  // 0.5 ln(2 pi)
// ln N(a; mean, exp(log_std)^2).
inline torch::Tensor GaussianLogProb(const torch::Tensor& a, const torch::Tensor& mean,
                                     const torch::Tensor& log_std) {
  const torch::Tensor z = (a - mean) * torch::exp(-log_std);
  return -0.5 * z * z - log_std - kHalfLog2Pi;
}
// KL(p || q) of two 1-d Gaussians p = (mean_p, log_std_p), q = (mean_q, log_std_q).
inline torch::Tensor GaussianKl(const torch::Tensor& mean_p, const torch::Tensor& log_std_p,
                                const torch::Tensor& mean_q, const torch::Tensor& log_std_q) {
  const torch::Tensor d = mean_p - mean_q;
  return log_std_q - log_std_p +
         (torch::exp(2.0 * log_std_p) + d * d) * (0.5 * torch::exp(-2.0 * log_std_q)) - 0.5;
}
inline torch::Tensor GaussianEntropy(const torch::Tensor& log_std) {
  return log_std + (0.5 + kHalfLog2Pi);
}

}  // namespace cotrain
