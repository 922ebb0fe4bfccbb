// The sampling loop (issue 3): a VectorEnv of E copies driven by both agents' current Gaussian
// policies, one batched forward per agent per step, producing Fragments of L steps. No networking:
// the cotrain-actor process and `cotrain train-local` both use this class.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "common/config/config.h"
#include "common/env/vector_env.h"
#include "common/nn/models.h"
#include "common/rollout/fragment.h"
#include "common/util/status.h"

namespace cotrain {

class Sampler {
 public:
  // Copies are seeded seed + i (VectorEnv, kPerCopy); the action noise of copy i comes from the
  // copy's per-agent policy stream (VectorEnv::policy_rngs), so a run is deterministic. Until the
  // first SetWeights the policies are freshly initialised from a generator seeded by `seed`.
  Sampler(const Config& config, int num_envs, uint64_t seed);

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
  // Preallocated inference: obs views the VectorEnv buffer; hidden activations and outputs are
  // written with addmm_out; transposed weight views are made once per SetWeights.
  torch::Tensor obs_[kNumAgents];
  std::vector<torch::Tensor> wt_[kNumAgents], bias_[kNumAgents], act_[kNumAgents];
  torch::Tensor log_std_free_[kNumAgents];
  void PrepareInference(int agent);
};

}  // namespace cotrain
