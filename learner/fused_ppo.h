// The PPO loss and its gradient for one agent's minibatch without autograd: both MLPs' forward
// and backward passes derived by hand, every matrix product an at::addmm_out / at::mm_out into
// buffers allocated once, tanh and its derivative in vectorised loops (common/nn/fast_math.h),
// and the Gaussian clipped-surrogate, KL, entropy and value terms with their derivatives in one
// loop over the rows. The gradients land in the parameters' .grad() tensors (AgentLearner makes
// them views of one flat buffer), overwriting them. It computes what PpoLoss + backward() compute
// (learner/ppo.h), to float rounding: tests/learner/fused_ppo_test.cc holds the two side by side.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "common/config/ppo_config.h"
#include "common/nn/models.h"

namespace cotrain {

// The columns of a packed train batch (AgentLearner::PackBatch), one row per trainable step: the
// policy's observation, the critic's input when it is not that observation (a central critic),
// then action, behaviour logp, mean and log-std, advantage and value target.
struct PackedColumns {
  int obs_dim = 0;
  int critic_dim = 0;  // 0: the critic reads the policy's observation
  int critic_begin() const { return critic_dim > 0 ? obs_dim : 0; }
  int critic_width() const { return critic_dim > 0 ? critic_dim : obs_dim; }
  int action() const { return obs_dim + critic_dim; }
  int logp() const { return action() + 1; }
  int mean() const { return action() + 2; }
  int log_std() const { return action() + 3; }
  int advantage() const { return action() + 4; }
  int value_target() const { return action() + 5; }
  int count() const { return action() + 6; }
};

// Means over the minibatch, as PpoLossTerms holds them.
struct PpoLossValues {
  double surrogate = 0.0;  // mean clipped surrogate
  double kl = 0.0;         // mean KL(behaviour || current)
  double vf_loss = 0.0;    // mean min((V - V_target)^2, vf_clip_param)
  double entropy = 0.0;    // mean entropy
};

// Where Compute writes the gradients instead of the parameters' .grad(): `grad` is a flat buffer
// laid out as the flat parameter buffer that starts at `params` (AgentLearner::Flatten), so that
// parameter p's gradient is grad[p.data_ptr() - params, + p.numel()). Lets two instances compute
// two halves of one minibatch at once.
struct FlatGradient {
  const float* params = nullptr;
  torch::Tensor grad;  // [numel of the flat parameter buffer], float
};

class FusedPpoGradient {
 public:
  // `model` must outlive this object; its parameters may be re-pointed (AgentLearner::Flatten)
  // between calls: they are looked up on every call.
  // learn_log_std false: a free log-std parameter gets a zero gradient (model.learn_log_std).
  FusedPpoGradient(ActorCritic model, PackedColumns columns, bool learn_log_std);

  // rows: [B, columns.count()] contiguous. Writes d(total loss)/d(parameter) into every
  // parameter's grad, or with `into` into that buffer (the parameters' grads untouched).
  PpoLossValues Compute(const torch::Tensor& rows, const PpoConfig& ppo, double kl_coeff,
                        const FlatGradient* into = nullptr);
  // The same on B rows at `rows`, contiguous, columns.count() floats each (read only). No tensor
  // is made or dispatched per call, so that halves of a minibatch cost no more than their rows.
  PpoLossValues Compute(const float* rows, int64_t B, const PpoConfig& ppo, double kl_coeff,
                        const FlatGradient* into = nullptr);

  // A [rows, cols] float matrix with unit column stride: its data and row stride.
  struct RowMajor {
    float* data;
    int rows, cols, ld;
  };

 private:
  // One MLP's tensors for this call: weights, biases and their gradients, activations.
  struct Net {
    std::vector<torch::Tensor> w, b, gw, gb;
    std::vector<torch::Tensor> h;     // [B, width] post-tanh activations of the hidden layers
    torch::Tensor out;                // [B, out] linear output
    std::vector<torch::Tensor> dh;    // [B, width] gradient scratch per hidden layer
    const void* grads_for = nullptr;  // the FlatGradient buffer gw, gb are views of, if any
  };
  void Bind(Mlp& mlp, Net* net, int64_t batch, const FlatGradient* into);
  // p's gradient: p.grad(), or its view in `into`.
  static torch::Tensor GradOf(const torch::Tensor& p, const FlatGradient* into);
  static void Forward(Net& net, const RowMajor& x);
  // dout: [B, out] gradient of the loss w.r.t. the output; fills gw, gb.
  static void Backward(Net& net, const RowMajor& x, const torch::Tensor& dout);

  ActorCritic model_;
  PackedColumns cols_;
  bool learn_log_std_;
  int64_t batch_ = -1;
  Net pi_, vf_;
  torch::Tensor dpi_, dvf_;     // [B, pi out], [B, 1]
  torch::Tensor log_std_grad_;  // the free log-std's gradient, as GradOf gives it
  const void* log_std_grad_for_ = nullptr;
};

}  // namespace cotrain
