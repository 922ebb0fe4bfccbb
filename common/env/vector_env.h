// K copies of TrackingEnv stepped together. Both agents' actions go in as contiguous arrays; both
// agents' observations, rewards and flags come out as contiguous arrays owned by this class.
// Finished copies reset automatically; the observation that ended the episode is kept in
// final_obs_*() for bootstrapping a truncated episode. No allocation after construction.
#pragma once

#include <cstdint>
#include <vector>

#include "common/env/tracking_env.h"
#include "common/util/rng.h"

namespace cotrain {

struct FinishedEpisode {
  int env_index = 0;       // copy that finished
  int64_t episode_id = 0;  // see EpisodeSeeding
  EpisodeStats stats;
};

// How copies are seeded.
enum class EpisodeSeeding {
  // Copy i is seeded once with seed + i and its later episodes continue that stream (training).
  kPerCopy,
  // Every episode gets an id 0, 1, 2, ... in the order episodes start (copies in index order)
  // and is seeded with seed + id, so an episode's outcome does not depend on the number of
  // copies (evaluation).
  kPerEpisode,
};

// Seeds of the per-episode random streams that policies may draw from (the random baseline), one
// per agent, derived from the environment seed of that copy or episode.
inline uint64_t PolicyStreamSeed(uint64_t env_seed, AgentId agent) {
  return StreamSeed(env_seed,
                    agent == AgentId::kObserver ? kStreamObserverPolicy : kStreamTargetPolicy);
}

class VectorEnv {
 public:
  VectorEnv(const EnvConfig& config, int num_envs, uint64_t seed,
            EpisodeSeeding seeding = EpisodeSeeding::kPerCopy);

  int size() const { return static_cast<int>(envs_.size()); }

  // Resets every copy (in kPerEpisode mode: episodes 0..K-1).
  void Reset();

  // Steps every copy with actions[i] for copy i (size() values per agent). Copies whose episode
  // ends are reset after their final observation was copied to final_obs_*().
  void Step(const float* actions_observer, const float* actions_target);

  // After Reset or Step. Rows are copies, row-major.
  const float* obs(AgentId a) const { return obs_[static_cast<int>(a)].data(); }
  const float* final_obs(AgentId a) const { return final_obs_[static_cast<int>(a)].data(); }
  const float* reward(AgentId a) const { return reward_[static_cast<int>(a)].data(); }
  const uint8_t* terminated() const { return terminated_.data(); }
  const uint8_t* truncated() const { return truncated_.data(); }
  // Privileged truth per copy for baselines: observer: bearing(observer, target); target:
  // bearing(target, observer); rad. Of the current state (the new episode where a copy reset).
  const double* true_bearing(AgentId a) const { return bearing_[static_cast<int>(a)].data(); }
  // Per-copy random streams reserved for agent a's policy.
  Rng* policy_rngs(AgentId a) { return policy_rng_[static_cast<int>(a)].data(); }
  // Episodes that ended in the last Step, in copy order.
  const std::vector<FinishedEpisode>& finished() const { return finished_; }
  // Id of the episode copy i is playing now.
  int64_t episode_id(int i) const { return episode_id_[i]; }
  const TrackingEnv& env(int i) const { return envs_[i]; }
  int64_t total_steps() const { return total_steps_; }

 private:
  void ResetCopy(int i);
  void WriteBearings(int i);

  EpisodeSeeding seeding_;
  uint64_t seed_;
  int64_t next_episode_id_ = 0;
  int64_t total_steps_ = 0;
  std::vector<TrackingEnv> envs_;
  std::vector<int64_t> episode_id_;
  std::vector<float> obs_[kNumAgents];
  std::vector<float> final_obs_[kNumAgents];
  std::vector<float> reward_[kNumAgents];
  std::vector<double> bearing_[kNumAgents];
  std::vector<Rng> policy_rng_[kNumAgents];
  std::vector<uint8_t> terminated_;
  std::vector<uint8_t> truncated_;
  std::vector<FinishedEpisode> finished_;
};

}  // namespace cotrain
