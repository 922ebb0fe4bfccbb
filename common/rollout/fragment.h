// What a sampler hands to a learner: torch-free plain data, so that the wire layer (proto/) and
// both processes share one definition. What a learner hands back is in weights.h.
#pragma once

#include <cstdint>
#include <vector>

#include "common/core/agents.h"
#include "common/env/tracking_env.h"

namespace cotrain {

// L steps of E environment copies for one agent. Arrays are time-major: index (t * E + e).
struct AgentFragment {
  AgentId agent = AgentId::kObserver;
  int num_envs = 0;                 // E
  int length = 0;                   // L
  int obs_dim = 0;                  // ObsDim(agent)
  std::vector<float> obs;           // L*E*obs_dim: observation the action was chosen on
  std::vector<float> actions;       // L*E: sampled action, unclipped (the env clips)
  std::vector<float> logp;          // L*E: behaviour log-probability of the unclipped action
  std::vector<float> mean;          // L*E: behaviour Gaussian mean
  std::vector<float> log_std;       // L*E: behaviour Gaussian log-std
  std::vector<float> rewards;       // L*E: reward earned by the step
  std::vector<uint8_t> terminated;  // L*E: the step ended the episode by termination
  std::vector<uint8_t> truncated;   // L*E: the step ended the episode by the time limit
  // One row of obs_dim per truncated step, in (t, e) order: the final observation of that episode
  // (before the automatic reset), for bootstrapping V at truncation.
  std::vector<float> truncated_obs;
  std::vector<float> last_obs;  // E*obs_dim: observation after the fragment's last step
  // L*E, or empty (= every step trainable). 0: this agent was played by an opponent-pool snapshot
  // at that step, so the step is not this agent's on-policy data and is left out of its
  // PPO loss. Whole episodes are masked: a copy's choice changes only at an episode start.
  std::vector<uint8_t> trainable;
  bool Trainable(size_t i) const { return trainable.empty() || trainable[i] != 0; }
};

// An episode of one env copy in which `learner` played against snapshot `snapshot_id` of the
// other agent (an opponent-pool episode). Its stats are not mixed into the latest-vs-
// latest episode statistics; the learner scores the snapshot with them.
struct PoolEpisode {
  AgentId learner = AgentId::kObserver;
  int64_t snapshot_id = 0;  // -1 when the other agent played a fixed member
  EpisodeStats stats;
  // 0: the other agent played snapshot `snapshot_id`. k >= 1: it played the k-th (1-based) entry
  // of its fixed member list (pool.fixed_observers / pool.fixed_targets). As on the wire
  // (cotrain.v1.PoolEpisode.fixed_member).
  int fixed_member = 0;
};

struct Fragment {
  int64_t policy_version = 0;  // version of the weights that acted (both agents share it)
  AgentFragment agents[kNumAgents];
  std::vector<EpisodeStats> episodes;      // latest-vs-latest episodes that finished inside it
  std::vector<PoolEpisode> pool_episodes;  // opponent-pool episodes that finished inside it
  int64_t env_steps() const { return static_cast<int64_t>(agents[0].num_envs) * agents[0].length; }
};

}  // namespace cotrain
