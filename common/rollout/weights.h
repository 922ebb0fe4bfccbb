// What a learner hands back to the samplers: both agents' inference weights at one version and the
// opponent pool's snapshots, and how a sampler draws what an episode plays from that pool.
// Torch-free plain data, shared by the wire layer (proto/) and both processes.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/core/agents.h"

namespace cotrain {

// One named parameter tensor of a policy, row-major float32.
struct NamedTensor {
  std::string name;
  std::vector<int64_t> shape;
  std::vector<float> data;
};

// One opponent-pool snapshot as the samplers receive it: the policy of `agent` taken at some
// iteration, and the probability that an episode of an env copy plays it (the other agent then
// learns). The probabilities of all entries sum to at most 1; the rest is "both latest".
struct PoolEntry {
  AgentId agent = AgentId::kObserver;
  int64_t id = 0;
  double probability = 0.0;
  std::vector<NamedTensor> weights;
};

// Inference weights of both agents' policies at one version, with the opponent pool (empty when
// the pool is off or has no snapshots yet).
struct PolicyWeights {
  int64_t version = 0;
  std::vector<NamedTensor> agents[kNumAgents];
  std::vector<PoolEntry> pool;
};

// What one episode of one env copy plays.
struct PoolChoice {
  bool both_latest = true;
  AgentId learner = AgentId::kObserver;  // when !both_latest: the agent that learns
  int64_t snapshot_id = -1;              // when !both_latest: snapshot of the other agent, or -1
  // When !both_latest and snapshot_id < 0: the other agent's fixed member, 1-based as in
  // PoolEpisode::fixed_member (0: none).
  int fixed_member = 0;
};

// Draws an episode's choice from `pool` with u uniform in [0, 1): entry i with its probability,
// both latest with the remaining mass.
inline PoolChoice DrawPoolChoice(const std::vector<PoolEntry>& pool, double u) {
  PoolChoice c;
  double acc = 0.0;
  for (const PoolEntry& e : pool) {
    acc += e.probability;
    if (u < acc) {
      c.both_latest = false;
      c.learner = OtherAgent(e.agent);
      c.snapshot_id = e.id;
      return c;
    }
  }
  return c;
}

}  // namespace cotrain
