#include "common/config/ppo_config.h"

#include <string>
#include <utility>

#include "common/config/config.h"
#include "common/config/visitors.h"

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
  if (c.model.vf_hidden.empty()) {
    return InvalidArgument("model.vf_hidden must list at least one layer");
  }
  return OkStatus();
}

}  // namespace cotrain
