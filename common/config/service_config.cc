#include "common/config/service_config.h"

#include "common/config/config.h"

namespace cotrain {

Status ValidateServiceConfig(const Config& /*c*/) { return OkStatus(); }

}  // namespace cotrain
