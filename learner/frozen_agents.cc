#include "learner/frozen_agents.h"

#include "common/nn/torch_policy.h"
#include "common/policy/policy.h"

namespace cotrain {

namespace {
const std::string& Spec(const Config& c, AgentId a) {
  return a == AgentId::kObserver ? c.frozen.observer : c.frozen.target;
}
}  // namespace

bool IsFrozen(const Config& config, AgentId agent) { return !Spec(config, agent).empty(); }

Status CheckFrozenAgents(const Config& config) {
  RegisterTorchPolicies();
  for (AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
    if (!IsFrozen(config, a)) continue;
    Result<std::unique_ptr<Policy>> p = MakePolicy(Spec(config, a), a, config);
    if (!p.ok()) {
      return Status(p.status().code(), std::string("frozen.") + AgentName(a) + " = '" +
                                           Spec(config, a) + "': " + p.status().message());
    }
  }
  return OkStatus();
}

}  // namespace cotrain
