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
  // Each agent's own model keys, checked against its observation and the shared log-std cap.
  const struct {
    const char* name;
    const AgentModelConfig& model;
    int obs_dim;
  } agents[] = {{"model.observer", c.model.observer, kObserverObsDim},
                {"model.target", c.model.target, kTargetObsDim}};
  for (const auto& [name, model, obs_dim] : agents) {
    for (const int k : model.policy_ignores) {
      if (k >= obs_dim) {
        return InvalidArgument(std::string(name) + ".policy_ignores entry " + std::to_string(k) +
                               " is not an observation entry (0.." + std::to_string(obs_dim - 1) +
                               ")");
      }
    }
    const double log_std = model.init_log_std;
    if (log_std == AgentModelConfig::kSharedLogStd) continue;
    const std::string key = std::string(name) + ".init_log_std " + FormatNumber(log_std);
    if (log_std > 2.0) return InvalidArgument(key + " is above 2 (1e9 = model.init_log_std)");
    if (log_std > c.model.log_std_max) {
      return InvalidArgument(
          key + " is above model.log_std_max " + FormatNumber(c.model.log_std_max) +
          ", which would hold this agent's std at exp(" + FormatNumber(c.model.log_std_max) + ")");
    }
  }
  if (c.model.vf_hidden.empty()) {
    return InvalidArgument("model.vf_hidden must list at least one layer");
  }
  return OkStatus();
}

}  // namespace cotrain
