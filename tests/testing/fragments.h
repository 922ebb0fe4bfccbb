// Fragment builders shared by the tests: well-formed fragments of constant contents, to be
// changed field by field by a test that needs something else.
#pragma once

#include <cstddef>
#include <cstdint>

#include "common/rollout/fragment.h"

namespace cotrain::testing {

// A fragment of `envs` copies x `length` steps for both agents, acted by weights `version`: every
// observation 0.1, action 0, log-prob -1, mean 0, log-std -0.5, reward 0.5, last observation 0.2,
// no step terminated or truncated, no episodes.
inline Fragment UniformFragment(int envs, int length, int64_t version) {
  Fragment f;
  f.policy_version = version;
  for (int a = 0; a < kNumAgents; ++a) {
    AgentFragment& g = f.agents[a];
    g.agent = static_cast<AgentId>(a);
    g.num_envs = envs;
    g.length = length;
    g.obs_dim = ObsDim(g.agent);
    const size_t n = static_cast<size_t>(envs) * length;
    g.obs.assign(n * g.obs_dim, 0.1f);
    g.actions.assign(n, 0.0f);
    g.logp.assign(n, -1.0f);
    g.mean.assign(n, 0.0f);
    g.log_std.assign(n, -0.5f);
    g.rewards.assign(n, 0.5f);
    g.terminated.assign(n, 0);
    g.truncated.assign(n, 0);
    g.last_obs.assign(static_cast<size_t>(envs) * g.obs_dim, 0.2f);
  }
  return f;
}

}  // namespace cotrain::testing
