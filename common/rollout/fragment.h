// What a sampler hands to a learner, and what a learner hands back: torch-free plain data, so that
// the wire layer (proto/) and both processes share one definition.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/env/tracking_env.h"
#include "common/env/vector_env.h"

namespace cotrain {

// L steps of E environment copies for one agent. Arrays are time-major: index (t * E + e).
struct AgentFragment {
  AgentId agent = AgentId::kObserver;
  int num_envs = 0;   // E
  int length = 0;     // L
  int obs_dim = 0;    // ObsDim(agent)
  std::vector<float> obs;         // L*E*obs_dim: observation the action was chosen on
  std::vector<float> actions;     // L*E: sampled action, unclipped (the env clips)
  std::vector<float> logp;        // L*E: behaviour log-probability of the unclipped action
  std::vector<float> mean;        // L*E: behaviour Gaussian mean
  std::vector<float> log_std;     // L*E: behaviour Gaussian log-std
  std::vector<float> rewards;     // L*E: reward earned by the step
  std::vector<uint8_t> terminated;  // L*E: the step ended the episode by termination
  std::vector<uint8_t> truncated;   // L*E: the step ended the episode by the time limit
  // One row of obs_dim per truncated step, in (t, e) order: the final observation of that episode
  // (before the automatic reset), for bootstrapping V at truncation.
  std::vector<float> truncated_obs;
  std::vector<float> last_obs;    // E*obs_dim: observation after the fragment's last step
};

struct Fragment {
  int64_t policy_version = 0;  // version of the weights that acted (both agents share it)
  AgentFragment agents[kNumAgents];
  std::vector<EpisodeStats> episodes;  // episodes that finished inside this fragment
  int64_t env_steps() const {
    return static_cast<int64_t>(agents[0].num_envs) * agents[0].length;
  }
};

// One named parameter tensor of a policy, row-major float32.
struct NamedTensor {
  std::string name;
  std::vector<int64_t> shape;
  std::vector<float> data;
};

// Inference weights of both agents' policies at one version.
struct PolicyWeights {
  int64_t version = 0;
  std::vector<NamedTensor> agents[kNumAgents];
};

}  // namespace cotrain
