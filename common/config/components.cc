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
  return ValidateFrozenConfig(c);
}

}  // namespace cotrain
