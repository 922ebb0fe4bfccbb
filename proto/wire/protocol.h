// The version of the cotrain.v1 wire protocol this build speaks (HelloRequest.protocol_version).
// Increment on any incompatible change of proto/cotrain/v1/learner.proto.
#pragma once

#include <cstdint>

namespace cotrain::wire {
inline constexpr uint32_t kProtocolVersion = 1;
}  // namespace cotrain::wire
