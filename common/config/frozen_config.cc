#include "common/config/frozen_config.h"

#include "common/config/config.h"

namespace cotrain {

namespace {

// "" (trains), "p", "random", or "ts:ARG" / "ckpt:ARG" with a non-empty ARG.
Status CheckSpec(const std::string& key, const std::string& spec) {
  if (spec.empty() || spec == "p" || spec == "random") return OkStatus();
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
                         "' is not a policy spec (expected p, random, ts:FILE or ckpt:RUN_DIR, or "
                         "empty to train the agent)");
}

}  // namespace

Status ValidateFrozenConfig(const Config& c) {
  COTRAIN_RETURN_IF_ERROR(CheckSpec("frozen.observer", c.frozen.observer));
  COTRAIN_RETURN_IF_ERROR(CheckSpec("frozen.target", c.frozen.target));
  if (!c.frozen.observer.empty() && !c.frozen.target.empty()) {
    return InvalidArgument("frozen.observer = '" + c.frozen.observer + "' and frozen.target = '" +
                           c.frozen.target + "' are both set: nothing would be trained");
  }
  return OkStatus();
}

}  // namespace cotrain
