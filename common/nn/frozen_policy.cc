#include "common/nn/frozen_policy.h"

#include "common/nn/torch_policy.h"

namespace cotrain {

const std::string& FrozenSpec(const Config& config, AgentId agent) {
  return agent == AgentId::kObserver ? config.frozen.observer : config.frozen.target;
}

Result<std::unique_ptr<Policy>> MakeFrozenPolicy(const Config& config, AgentId agent) {
  const std::string& spec = FrozenSpec(config, agent);
  if (spec.empty()) return std::unique_ptr<Policy>();
  RegisterTorchPolicies();
  Result<std::unique_ptr<Policy>> p = MakePolicy(spec, agent, config);
  if (!p.ok()) {
    return Status(p.status().code(), std::string("frozen.") + AgentName(agent) + " = '" + spec +
                                         "': " + p.status().message());
  }
  return p;
}

const std::vector<std::string>& FixedMemberSpecs(const Config& config, AgentId agent) {
  return agent == AgentId::kObserver ? config.pool.fixed_observers : config.pool.fixed_targets;
}

Result<std::vector<std::unique_ptr<Policy>>> MakeFixedMembers(const Config& config, AgentId agent) {
  RegisterTorchPolicies();
  std::vector<std::unique_ptr<Policy>> members;
  const std::vector<std::string>& specs = FixedMemberSpecs(config, agent);
  for (size_t i = 0; i < specs.size(); ++i) {
    Result<std::unique_ptr<Policy>> p = MakePolicy(specs[i], agent, config);
    if (!p.ok()) {
      return Status(p.status().code(), std::string("pool.fixed_") + AgentName(agent) + "s[" +
                                           std::to_string(i) + "] = '" + specs[i] +
                                           "': " + p.status().message());
    }
    members.push_back(std::move(p).value());
  }
  return members;
}

Status CheckFrozenAgents(const Config& config) {
  for (AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
    Result<std::unique_ptr<Policy>> p = MakeFrozenPolicy(config, a);
    if (!p.ok()) return p.status();
    Result<std::vector<std::unique_ptr<Policy>>> members = MakeFixedMembers(config, a);
    if (!members.ok()) return members.status();
  }
  return OkStatus();
}

const char* ExportedPolicyFiles(const Config& config) {
  if (IsFrozen(config, AgentId::kObserver)) return "target.pt";
  if (IsFrozen(config, AgentId::kTarget)) return "observer.pt";
  return "observer.pt and target.pt";
}

}  // namespace cotrain
