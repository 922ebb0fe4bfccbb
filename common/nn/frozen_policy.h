// Frozen agents (config.frozen): one agent acts with a fixed policy SPEC and is never
// trained. Shared by the samplers (which act with it), the learner (which checks at start-up that
// it loads and skips the agent's update) and the tools.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "common/config/config.h"
#include "common/env/vector_env.h"
#include "common/policy/policy.h"
#include "common/util/status.h"

namespace cotrain {

// The spec `agent` is frozen to, or "" when it trains.
const std::string& FrozenSpec(const Config& config, AgentId agent);
inline bool IsFrozen(const Config& config, AgentId agent) {
  return !FrozenSpec(config, agent).empty();
}

// The frozen agent's policy (MakePolicy with the ts:/ckpt: schemes registered), or nullptr when
// the agent trains. Errors name the config key and the spec.
Result<std::unique_ptr<Policy>> MakeFrozenPolicy(const Config& config, AgentId agent);

// Makes each frozen agent's policy once and returns the first error; OK when none is frozen.
// Also makes every fixed opponent-pool member (pool.fixed_observers, pool.fixed_targets).
Status CheckFrozenAgents(const Config& config);

// The fixed opponent-pool members that play `agent` (pool.fixed_observers for the observer,
// pool.fixed_targets for the target), in list order; errors name the key and the spec.
const std::vector<std::string>& FixedMemberSpecs(const Config& config, AgentId agent);
Result<std::vector<std::unique_ptr<Policy>>> MakeFixedMembers(const Config& config, AgentId agent);

// The files CoTrainer::Export writes for this config: "observer.pt and target.pt", or only the
// trained agent's file (a frozen agent is not exported).
const char* ExportedPolicyFiles(const Config& config);

}  // namespace cotrain
