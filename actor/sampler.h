// The sampling loop (issue 3): a VectorEnv of E copies driven by both agents' current Gaussian
// policies, one batched forward per agent per step, producing Fragments of L steps. No networking:
// the cotrain-actor process and `cotrain train-local` both use this class.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "common/config/config.h"
#include "common/env/vector_env.h"
#include "common/nn/models.h"
#include "common/policy/policy.h"
#include "common/rollout/fragment.h"
#include "common/util/status.h"

namespace cotrain {

// The spec an agent is frozen to (config.frozen, issue 9), or "" when the agent trains.
const std::string& FrozenSpec(const Config& config, AgentId agent);
// The frozen agent's policy (MakePolicy with the ts:/ckpt: schemes registered), or nullptr when
// the agent trains. Errors name the config key and the spec.
Result<std::unique_ptr<Policy>> MakeFrozenPolicy(const Config& config, AgentId agent);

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

 private:
  void Forward(int agent);

  Config config_;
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
};

}  // namespace cotrain
