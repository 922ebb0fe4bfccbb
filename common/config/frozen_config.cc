#include "common/config/frozen_config.h"

#include "common/config/config.h"

namespace cotrain {

Status CheckPolicySpec(const std::string& key, const std::string& spec, bool allow_empty) {
  if ((allow_empty && spec.empty()) || spec == "p" || spec == "random") return OkStatus();
  for (const char* scheme : {"ts:", "ckpt:"}) {
    const std::string s(scheme);
    if (spec.rfind(s, 0) == 0) {
      if (spec.size() == s.size()) {
        return InvalidArgument("key '" + key + "' = '" + spec + "' names no file or directory");
      }
      return OkStatus();
    }
  }
  return InvalidArgument("key '" + key + "' = '" + spec +
                         "' is not a policy spec (expected p, random, ts:FILE or ckpt:RUN_DIR" +
                         (allow_empty ? ", or empty to train the agent)" : ")"));
}

Status ValidateFrozenConfig(const Config& c) {
  COTRAIN_RETURN_IF_ERROR(CheckPolicySpec("frozen.observer", c.frozen.observer, true));
  COTRAIN_RETURN_IF_ERROR(CheckPolicySpec("frozen.target", c.frozen.target, true));
  if (!c.frozen.observer.empty() && !c.frozen.target.empty()) {
    return InvalidArgument("frozen.observer = '" + c.frozen.observer + "' and frozen.target = '" +
                           c.frozen.target + "' are both set: nothing would be trained");
  }
  return OkStatus();
}

}  // namespace cotrain

namespace cotrain {

Status ValidatePoolConfig(const Config& c) {
  const PoolConfig& p = c.pool;
  const bool members = !p.fixed_targets.empty() || !p.fixed_observers.empty();
  for (const auto& [key, list] : {std::pair{"pool.fixed_targets", &p.fixed_targets},
                                  std::pair{"pool.fixed_observers", &p.fixed_observers}}) {
    for (size_t i = 0; i < list->size(); ++i) {
      COTRAIN_RETURN_IF_ERROR(
          CheckPolicySpec(std::string(key) + "[" + std::to_string(i) + "]", (*list)[i], false));
    }
  }
  if (members && !p.enabled) {
    return InvalidArgument(
        "pool.fixed_targets / pool.fixed_observers are set but pool.enabled is "
        "false: fixed members are part of the opponent pool");
  }
  if (members && p.fixed_probability <= 0.0) {
    return InvalidArgument(
        "pool.fixed_targets / pool.fixed_observers are set but "
        "pool.fixed_probability = 0: they would never be played");
  }
  const bool both = !p.fixed_targets.empty() && !p.fixed_observers.empty();
  if (!both && p.fixed_target_share != 0.5) {
    return InvalidArgument("pool.fixed_target_share = " + std::to_string(p.fixed_target_share) +
                           " splits the fixed-member episodes between the agents, but only one "
                           "(or none) of pool.fixed_targets and pool.fixed_observers is set");
  }
  if (!members && p.fixed_probability > 0.0) {
    return InvalidArgument("pool.fixed_probability = " + std::to_string(p.fixed_probability) +
                           " but pool.fixed_targets and pool.fixed_observers are empty");
  }
  return OkStatus();
}

}  // namespace cotrain
