#include "common/config/ppo_config.h"

#include <string>
#include <utility>

#include "common/config/config.h"
#include "common/config/visitors.h"
#include "common/core/agents.h"

namespace cotrain {

Status ValidatePpoConfig(const Config& c) {
  const std::pair<const char*, int> minibatches[] = {
      {"ppo.sgd_minibatch_size", c.ppo.sgd_minibatch_size},
      {"ppo.observer.sgd_minibatch_size", c.ppo.observer.sgd_minibatch_size},
      {"ppo.target.sgd_minibatch_size", c.ppo.target.sgd_minibatch_size}};
  for (const auto& [key, size] : minibatches) {
    if (size > c.ppo.train_batch_size) {
      return InvalidArgument(std::string(key) + " (" + std::to_string(size) +
                             ") must not exceed ppo.train_batch_size (" +
                             std::to_string(c.ppo.train_batch_size) + ")");
    }
  }
  if (c.model.hidden.empty()) return InvalidArgument("model.hidden must list at least one layer");
  if (!c.model.learn_log_std && !c.model.free_log_std) {
    return InvalidArgument(
        "model.learn_log_std = false needs model.free_log_std = true (a "
        "state-dependent log-std is an output of the policy MLP)");
  }
  const struct {
    const char* key;
    const std::vector<int>& entries;
    int obs_dim;
  } ignores[] = {
      {"model.observer.policy_ignores", c.model.observer.policy_ignores, kObserverObsDim},
      {"model.target.policy_ignores", c.model.target.policy_ignores, kTargetObsDim}};
  for (const auto& [key, entries, obs_dim] : ignores) {
    for (const int k : entries) {
      if (k >= obs_dim) {
        return InvalidArgument(std::string(key) + " entry " + std::to_string(k) +
                               " is not an observation entry (0.." + std::to_string(obs_dim - 1) +
                               ")");
      }
    }
  }
  const std::pair<const char*, double> stds[] = {
      {"model.observer.init_log_std", c.model.observer.init_log_std},
      {"model.target.init_log_std", c.model.target.init_log_std}};
  for (const auto& [key, log_std] : stds) {
    if (log_std == AgentModelConfig::kSharedLogStd) continue;
    if (log_std > 2.0) {
      return InvalidArgument(std::string(key) + " " + FormatNumber(log_std) +
                             " is above 2 (1e9 = model.init_log_std)");
    }
    if (log_std > c.model.log_std_max) {
      return InvalidArgument(std::string(key) + " " + FormatNumber(log_std) +
                             " is above model.log_std_max " + FormatNumber(c.model.log_std_max) +
                             ", which would hold this agent's std at exp(" +
                             FormatNumber(c.model.log_std_max) + ")");
    }
  }
  if (c.model.vf_hidden.empty()) {
    return InvalidArgument("model.vf_hidden must list at least one layer");
  }
  return OkStatus();
}

}  // namespace cotrain
