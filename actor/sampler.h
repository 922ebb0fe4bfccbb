// The sampling loop: a VectorEnv of E copies driven by both agents' current Gaussian
// policies, one batched forward per agent per step, producing Fragments of L steps. No networking:
// the cotrain-actor process and `cotrain train-local` both use this class.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <memory>
#include <utility>
#include <vector>

#include "common/config/config.h"
#include "common/env/vector_env.h"
#include "common/nn/frozen_policy.h"
#include "common/nn/models.h"
#include "common/policy/policy.h"
#include "common/rollout/fragment.h"
#include "common/rollout/weights.h"
#include "common/util/status.h"

namespace cotrain {

class Sampler {
 public:
  // Copies are seeded seed + i (VectorEnv, kPerCopy); the action noise of copy i comes from the
  // copy's per-agent policy stream (VectorEnv::policy_rngs), so a run is deterministic. Until the
  // first SetWeights the policies are freshly initialised from a generator seeded by `seed`.
  //
  // A frozen agent (config.frozen.observer / .target set) acts with that policy, deterministically
  // as in `cotrain eval` ("random" draws from the copy's policy stream), and its weights from
  // SetWeights are ignored. Its fragment arrays are filled as for a trained agent, with
  // mean = action, log_std = 0 and logp the matching Gaussian density, and are never trained on.
  // If the frozen policy cannot be made, init_status() says why and Sample() must not be called.
  Sampler(const Config& config, int num_envs, uint64_t seed);
  const Status& init_status() const { return init_status_; }
  bool frozen(AgentId a) const { return frozen_[static_cast<int>(a)] != nullptr; }

  // Validates names and shapes against this sampler's model; on success copies the weights and
  // adopts w.version. On failure nothing changes.
  //
  // Opponent pool (config.pool.enabled): w.pool replaces this sampler's pool (each
  // snapshot's tensors are checked like the agent's own; probabilities in [0, 1], sum <= 1).
  // Every copy draws at each episode start (from its own stream, seed-derived) whether it plays
  // both latest policies or one learning agent against a snapshot of the other (DrawPoolChoice);
  // a snapshot in use keeps acting until its episode ends even if the pool dropped it. The
  // snapshot-played agent's steps get trainable = 0, its episodes go to Fragment::pool_episodes.
  // Snapshot inference runs one forward per snapshot in use over the copies that play it (this
  // allocates; with the pool off the loop stays allocation-free).
  Status SetWeights(const PolicyWeights& w);
  int64_t policy_version() const { return version_; }

  // Steps config.train.fragment_length steps of every copy and fills *out, reusing its buffers
  // (no heap allocation per step once the buffers have grown).
  void Sample(Fragment* out);

  int num_envs() const { return env_.size(); }
  int fragment_length() const { return length_; }
  const VectorEnv& env() const { return env_; }
  int64_t env_steps() const { return env_steps_; }
  // The sampler's policy network of one agent (for tests).
  GaussianPolicy& policy(AgentId a) { return pi_[static_cast<int>(a)]; }
  // What copy e's current episode plays (both latest unless the pool is on).
  const PoolChoice& choice(int e) const { return choice_[e]; }
  // Snapshot networks held (in the pool or still in use by a copy).
  size_t num_snapshot_nets() const { return snapshot_nets_.size(); }
  // Fixed pool members of agent a (config.pool.fixed_observers / fixed_targets), in list order.
  size_t num_fixed(AgentId a) const { return fixed_[static_cast<int>(a)].size(); }

 private:
  void Forward(int agent);
  Status CheckAgentWeights(int agent, const std::vector<NamedTensor>& v, const std::string& what);
  // Fills snap_mean_/snap_log_std_/played_by_snapshot_ for agent a's copies that play a snapshot
  // (log_std = 0 and mean = the action for a copy that plays one of a's fixed members, flagged 2).
  void ForwardSnapshots(int agent);
  void ForwardFixed(int agent);
  void DrawChoice(int e);
  // Sample's parts: sizes every array of *out for this sampler's E copies and L steps and clears
  // its episodes; writes step `base / E`'s actions, means, log-stds and logps of a frozen agent
  // (its policy's actions, log_std 0) or a learned one (sampled, snapshots and fixed members
  // where they play); after env_.Step, copies the step's rewards and flags and the truncated
  // copies' final observations, and records and redraws the finished episodes.
  void ShapeFragment(Fragment* out) const;
  void ActFrozen(int agent, size_t base, AgentFragment* f);
  void ActLearned(int agent, size_t base, AgentFragment* f);
  void RecordStep(size_t base, Fragment* out);

  // What sampling reads of the run's config after construction (the env, fragment length and
  // frozen agents are taken at construction).
  ModelConfig model_;
  PoolConfig pool_config_;
  int length_;
  VectorEnv env_;
  GaussianPolicy pi_[kNumAgents]{GaussianPolicy{nullptr}, GaussianPolicy{nullptr}};
  int64_t version_ = 0;
  int64_t env_steps_ = 0;
  std::unique_ptr<Policy> frozen_[kNumAgents];  // nullptr = the agent acts with pi_
  Status init_status_;
  // Preallocated inference: obs views the VectorEnv buffer; hidden activations and outputs are
  // written with addmm_out; transposed weight views are made once per SetWeights.
  torch::Tensor obs_[kNumAgents];
  std::vector<torch::Tensor> wt_[kNumAgents], bias_[kNumAgents], act_[kNumAgents];
  torch::Tensor log_std_free_[kNumAgents];
  void PrepareInference(int agent);

  // Opponent pool (only used with config.pool.enabled).
  std::vector<PoolEntry> pool_;  // the current pool, ids and probabilities (weights dropped)
  std::map<std::pair<int, int64_t>, GaussianPolicy> snapshot_nets_;  // (agent, id) -> network
  std::vector<PoolChoice> choice_;  // per copy: what its current episode plays
  Rng pool_rng_;
  std::vector<uint8_t> played_by_snapshot_;      // per copy, for the agent being stepped: 0 its own
                                                 // policy, 1 a snapshot, 2 a fixed member
  std::vector<float> snap_mean_, snap_log_std_;  // per copy, valid where played_by_snapshot_
  // Fixed members (config.pool.fixed_*), per agent; scratch of their batched Act over a subset.
  std::vector<std::unique_ptr<Policy>> fixed_[kNumAgents];
  std::vector<float> fixed_obs_, fixed_actions_;
  std::vector<double> fixed_bearing_;
  std::vector<Rng> fixed_rngs_;
};

}  // namespace cotrain
