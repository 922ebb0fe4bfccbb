// PPO for one agent as RLlib runs it: GAE with bootstrapping on truncation and at fragment
// ends (not on termination), advantage standardisation, clipped surrogate, adaptive KL penalty,
// RLlib's clipped value loss, entropy bonus, optional global-norm gradient clipping, epochs of
// shuffled minibatches, optional linear learning-rate schedule.
//
// The update is fast on purpose: each agent's parameters live in one flat buffer (every module
// parameter is a view into it, and so is every gradient), so zeroing, the gradient norm, clipping
// and the Adam step are a handful of tensor ops per minibatch instead of a handful per parameter.
// The maths is exactly torch::optim::Adam's (bias-corrected, no weight decay).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "common/config/config.h"
#include "common/nn/models.h"
#include "common/rollout/fragment.h"
#include "common/util/rng.h"
#include "common/util/status.h"
#include "learner/collective.h"
#include "learner/fused_ppo.h"
#include "learner/help_slot.h"
#include "learner/train_report.h"

namespace cotrain {

// GAE(gamma, lambda) of one fragment. `values` holds V(obs) for the L*E rows (time-major),
// `truncated_values` V of f.truncated_obs rows (in (t, e) order), `last_values` V(f.last_obs).
// Bootstraps from V(final obs) when a step was truncated, from V(last_obs) after the fragment's
// last step, from 0 when a step terminated. Writes L*E advantages and value targets
// (advantage + value).
void ComputeGae(const AgentFragment& f, const float* values, const float* truncated_values,
                const float* last_values, double gamma, double lambda, float* advantages,
                float* value_targets);

// The PPO loss terms of one minibatch.
struct PpoLossTerms {
  torch::Tensor total;      // scalar to minimise
  torch::Tensor surrogate;  // mean clipped surrogate (policy loss = -surrogate)
  torch::Tensor kl;         // mean KL(behaviour || current)
  torch::Tensor vf_loss;    // mean min((V - V_target)^2, vf_clip_param)
  torch::Tensor entropy;    // mean entropy
};
// All inputs [B, 1] except `value` [B, 1] too.
PpoLossTerms PpoLoss(const torch::Tensor& actions, const torch::Tensor& old_logp,
                     const torch::Tensor& old_mean, const torch::Tensor& old_log_std,
                     const torch::Tensor& advantages, const torch::Tensor& value_targets,
                     const torch::Tensor& mean, const torch::Tensor& log_std,
                     const torch::Tensor& value, const PpoConfig& ppo, double kl_coeff);

// RLlib's rule, after each train batch.
inline double UpdateKlCoeff(double kl_coeff, double mean_kl, double kl_target) {
  if (mean_kl > 2.0 * kl_target) return kl_coeff * 1.5;
  if (mean_kl < 0.5 * kl_target) return kl_coeff * 0.5;
  return kl_coeff;
}

// Adam on one flat parameter buffer.
struct FlatAdamState {
  torch::Tensor exp_avg, exp_avg_sq;
  int64_t step = 0;
};

// One agent: model, optimizer state, KL coefficient.
class AgentLearner {
 public:
  AgentLearner(AgentId agent, const Config& config);

  // Trains on every sample of the fragments (one train batch); lr for this batch is the run's
  // schedule at ppo.lr, which this agent scales to its own rate (ppo.observer.lr / ppo.target.lr).
  // With model.central_critic, others[i] is the other agent's side of fragments[i] (the same
  // steps), from which the critic's input is made; otherwise it is ignored.
  AgentTrainStats Train(const std::vector<const AgentFragment*>& fragments, double lr, Rng& rng,
                        const std::vector<const AgentFragment*>& others = {});

  // The gradient of the PPO loss on `rows` ([B, obs_dim + 6], PackBatch's columns) in the flat
  // gradient buffer (hand-derived with ppo.fused_update, else by autograd), and the loss terms.
  // The hand-derived gradient of B >= 2 * kMinHalfRows rows is always the row-weighted mean of
  // the gradients of its first B/2 rows and of the rest, the second half offered to a helper
  // thread through help_slot(): the same numbers whether a helper computes it or this thread
  // does. Smaller minibatches are computed whole (halves of 64 rows cost one thread 4-12% more
  // than the whole minibatch; halves of 128 or more, nothing measurable: docs/performance.md).
  static constexpr int64_t kMinHalfRows = 128;
  PpoLossValues ComputeGradients(const torch::Tensor& rows);
  // ComputeGradients, then global-norm clipping and one Adam step; returns the gradient norm
  // (before clipping).
  double UpdateMinibatch(const torch::Tensor& rows, double lr, PpoLossValues* values);

  // [N, columns().count()]: obs, the critic's input (central critic only), action, logp, mean,
  // log_std, advantage, value target (in the critic's normalised units when
  // ppo.value_normalization is on: PackBatch first moves the statistics to this batch's targets).
  // Fills stats->explained_var (and explained_var_latest: a row is of a latest-vs-latest episode
  // when the other agent's step in `others` is trainable too, every row without `others`) and
  // the value statistics. `others` as in Train.
  torch::Tensor PackBatch(const std::vector<const AgentFragment*>& fragments,
                          AgentTrainStats* stats,
                          const std::vector<const AgentFragment*>& others = {});
  const PackedColumns& columns() const { return cols_; }

  // The learning-health fields of *stats (policy_std, std_capped, saturations) on rows of `packed`.
  void MeasureHealth(const torch::Tensor& packed, AgentTrainStats* stats);

  AgentId agent() const { return agent_; }
  ActorCritic& model() { return model_; }
  const ActorCritic& model() const { return model_; }
  double kl_coeff() const { return kl_coeff_; }
  void set_kl_coeff(double k) { kl_coeff_ = k; }
  FlatAdamState& adam() { return adam_; }
  const FlatAdamState& adam() const { return adam_; }
  // Re-points every parameter and gradient into fresh flat buffers (after torch::load replaced
  // the parameters' storage). Keeps values.
  void Flatten();
  const torch::Tensor& flat_params() const { return flat_; }
  const torch::Tensor& flat_grad() const { return flat_grad_; }

  // Data-parallel ranks (learner/collective.h): with a channel, PackBatch's statistics (value
  // normalisation, advantage standardisation, explained variance), the number of minibatches,
  // every minibatch's gradient (averaged) and the KL of the batch are taken over all ranks, so
  // every rank makes the same update. nullptr (the default): this learner alone. Not owned.
  void set_channel(CollectiveChannel* channel) {
    channel_ = channel;
    grad_sum_.reset();
  }
  // The first failed collective (the run cannot go on); OK without a channel.
  const Status& group_error() const { return group_error_; }

  // Where another thread may take the second half of each minibatch's gradient while this
  // agent trains (HelpSlot: Open before Train, Serve on the helper, Close after Train).
  HelpSlot& help_slot() { return help_; }
  const HelpSlot& help_slot() const { return help_; }

 private:
  AgentId agent_;
  PpoConfig ppo_;       // the shared PPO keys (this agent's step sizes are steps_)
  bool learn_log_std_;  // model.learn_log_std
  int obs_dim_;
  // Observation entries the policy does not see (model.<agent>.policy_ignores): PackBatch writes
  // them as 0 into the policy's input columns, so their first-layer weights, zero from the
  // start, get no gradient.
  std::vector<int> policy_ignores_;
  AgentStepSizes steps_;  // this agent's rate, epochs and minibatch (ppo.observer / ppo.target)
  PackedColumns cols_;
  ActorCritic model_{nullptr};
  std::vector<torch::Tensor> params_;
  torch::Tensor flat_, flat_grad_;
  FlatAdamState adam_;
  double kl_coeff_;
  std::vector<int64_t> perm_;
  torch::Tensor rows_;                       // one minibatch, gathered from the packed batch
  std::unique_ptr<FusedPpoGradient> fused_;  // made on first use (ppo.fused_update)
  // The second half of each minibatch (ComputeGradients): its own scratch and gradient buffer.
  std::unique_ptr<FusedPpoGradient> fused_half_;
  torch::Tensor half_grad_;
  HelpSlot help_;
  CollectiveChannel* channel_ = nullptr;
  // The every-minibatch sum of flat_grad_ over the ranks, bound on first use (flat_grad_ keeps
  // its storage for the learner's life: Flatten runs once, in the constructor).
  std::unique_ptr<BoundSum> grad_sum_;
  Status group_error_;
  // Sums over the ranks in place (no-op without a channel); false once a collective failed.
  bool GroupSum(double* data, int64_t n);
  // PopArt: moves the critic's statistics towards a batch's value-target mean and mean square.
  void UpdateValueStats(double batch_mean, double batch_mean_square);

  // Scratch for PackBatch.
  std::vector<float> values_, adv_, vt_;
  std::vector<char> latest_;  // per packed row: both agents played their latest policies
};

}  // namespace cotrain
