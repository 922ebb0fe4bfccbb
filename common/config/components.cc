// Cross-field checks for component sections beyond the environment. Each component that adds a
// section to Config adds its relations here.
#include <cstdio>

#include "common/config/visitors.h"

namespace cotrain {

std::string FormatNumber(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

Status ValidateComponents(const Config& c) {
  COTRAIN_RETURN_IF_ERROR(ValidatePpoConfig(c));
  COTRAIN_RETURN_IF_ERROR(ValidateServiceConfig(c));
  COTRAIN_RETURN_IF_ERROR(ValidateFrozenConfig(c));
  COTRAIN_RETURN_IF_ERROR(ValidatePoolConfig(c));
  if (c.pool.enabled && !(c.frozen.observer.empty() && c.frozen.target.empty())) {
    return InvalidArgument("pool.enabled = true with frozen." +
                           std::string(c.frozen.observer.empty()
                                           ? "target = '" + c.frozen.target
                                           : "observer = '" + c.frozen.observer) +
                           "': the opponent pool needs both agents trained");
  }
  return OkStatus();
}

}  // namespace cotrain
