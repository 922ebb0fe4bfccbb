// What a sampler hands to a learner: torch-free plain data, so that the wire layer (proto/) and
// both processes share one definition. What a learner hands back is in weights.h.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/core/agents.h"
#include "common/env/tracking_env.h"

namespace cotrain {

// How many values one of a fragment's arrays holds: rows x width, where a row is one step (L*E
// rows, time-major: index t * E + e), one truncated step (a row per step with truncated = 1, in
// (t, e) order) or one env copy (E rows), and width is 1 or the agent's obs_dim.
enum class ArrayRows { kSteps, kTruncatedSteps, kEnvs };
enum class ArrayWidth { kOne, kObsDim };

// The sizes an agent's arrays are counted in.
struct ArrayDims {
  int num_envs = 0;            // E
  int length = 0;              // L
  int obs_dim = 0;             // ObsDim(agent)
  size_t truncated_steps = 0;  // steps with truncated = 1
};

struct ArrayShape {
  ArrayRows rows = ArrayRows::kSteps;
  ArrayWidth width = ArrayWidth::kOne;
  bool optional = false;  // may also be empty, which stands for a documented default

  size_t Rows(const ArrayDims& d) const {
    switch (rows) {
      case ArrayRows::kSteps:
        return static_cast<size_t>(d.num_envs) * static_cast<size_t>(d.length);
      case ArrayRows::kTruncatedSteps:
        return d.truncated_steps;
      case ArrayRows::kEnvs:
        return static_cast<size_t>(d.num_envs);
    }
    return 0;
  }
  // The number of values the array holds (when not empty for an optional one).
  size_t Count(const ArrayDims& d) const {
    return Rows(d) * (width == ArrayWidth::kObsDim ? static_cast<size_t>(d.obs_dim) : 1);
  }
};

// L steps of E environment copies for one agent. The per-step arrays are listed, with their sizes
// and meanings, once: in VisitArrays below, which the wire conversion, the learner's validation
// and the tests' builders follow.
struct AgentFragment {
  AgentId agent = AgentId::kObserver;
  int num_envs = 0;  // E
  int length = 0;    // L
  int obs_dim = 0;   // ObsDim(agent)
  std::vector<float> obs;
  std::vector<float> actions;
  std::vector<float> logp;
  std::vector<float> mean;
  std::vector<float> log_std;
  std::vector<float> rewards;
  std::vector<uint8_t> terminated;
  std::vector<uint8_t> truncated;
  std::vector<float> truncated_obs;
  std::vector<float> last_obs;
  std::vector<uint8_t> trainable;
  bool Trainable(size_t i) const { return trainable.empty() || trainable[i] != 0; }
};

namespace internal {
template <class F, class V>
void VisitArrays(F& f, V& v) {
  using R = ArrayRows;
  using W = ArrayWidth;
  v("obs", f.obs, ArrayShape{R::kSteps, W::kObsDim}, "observation the action was chosen on");
  v("actions", f.actions, ArrayShape{R::kSteps, W::kOne},
    "sampled action, unclipped (the env clips)");
  v("logp", f.logp, ArrayShape{R::kSteps, W::kOne},
    "behaviour log-probability of the unclipped action, nats");
  v("mean", f.mean, ArrayShape{R::kSteps, W::kOne}, "behaviour Gaussian mean");
  v("log_std", f.log_std, ArrayShape{R::kSteps, W::kOne}, "behaviour Gaussian log-std");
  v("rewards", f.rewards, ArrayShape{R::kSteps, W::kOne}, "reward earned by the step");
  v("terminated", f.terminated, ArrayShape{R::kSteps, W::kOne},
    "1: the step ended the episode by termination");
  v("truncated", f.truncated, ArrayShape{R::kSteps, W::kOne},
    "1: the step ended the episode by the time limit (never both flags)");
  v("truncated_obs", f.truncated_obs, ArrayShape{R::kTruncatedSteps, W::kObsDim},
    "final observation of a truncated step's episode (before the automatic reset), for "
    "bootstrapping V at truncation");
  v("last_obs", f.last_obs, ArrayShape{R::kEnvs, W::kObsDim},
    "observation after the fragment's last step");
  // 0: this agent was played by an opponent-pool snapshot at that step, so the step is not this
  // agent's on-policy data and is left out of its PPO loss. Whole episodes are masked: a copy's
  // choice changes only at an episode start.
  v("trainable", f.trainable, ArrayShape{R::kSteps, W::kOne, /*optional=*/true},
    "1: the step is this agent's own (empty: every step is)");
}
}  // namespace internal

// Calls v(name, values, shape, help) for every per-step array of f, in wire order: `name` is the
// array's member and wire field name, `values` the std::vector (of float, or of uint8_t for 0/1
// flags), `shape` its size and `help` its meaning.
template <class V>
void VisitArrays(AgentFragment& f, V&& v) {
  internal::VisitArrays(f, v);
}
template <class V>
void VisitArrays(const AgentFragment& f, V&& v) {
  internal::VisitArrays(f, v);
}

// The sizes of f's arrays: its E, L and obs_dim, and its truncated steps counted in f.truncated.
inline ArrayDims DimsOf(const AgentFragment& f) {
  ArrayDims d{f.num_envs, f.length, f.obs_dim, 0};
  for (uint8_t t : f.truncated) d.truncated_steps += t != 0;
  return d;
}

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
