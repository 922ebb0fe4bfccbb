// The vocabulary of the two agents, shared by every folder: which agent, how many, the size of
// each one's observation (docs/model.md, sections 7-8) and its name in files and messages. Header
// only; no dependencies, so that the wire, checkpoints, configs and the learner can name an agent
// without the environment.
#pragma once

namespace cotrain {

inline constexpr int kObserverObsDim = 6;  // docs/model.md, section 7: the observer's observation
inline constexpr int kTargetObsDim = 4;    // docs/model.md, section 7: the target's observation

enum class AgentId : int { kObserver = 0, kTarget = 1 };
inline constexpr int kNumAgents = 2;

inline int ObsDim(AgentId a) { return a == AgentId::kObserver ? kObserverObsDim : kTargetObsDim; }
// "observer" or "target": the agent's name in configs, checkpoints, metrics and exports.
inline const char* AgentName(AgentId a) { return a == AgentId::kObserver ? "observer" : "target"; }
inline AgentId OtherAgent(AgentId a) {
  return a == AgentId::kObserver ? AgentId::kTarget : AgentId::kObserver;
}

}  // namespace cotrain
