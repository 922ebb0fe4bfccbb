// Fuzz target: validation of an actor's HelloRequest.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "common/config/config.h"
#include "learner/server/validate.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const cotrain::Config config;
  cotrain::v1::HelloRequest m;
  if (!m.ParseFromArray(data, static_cast<int>(size))) return 0;
  const cotrain::Status st = cotrain::server::ValidateHello(m, config, 64u << 20);
  if (!st.ok() && st.message().empty()) std::abort();
  if (st.ok() && (m.num_envs() < 1 || m.protocol_version() != cotrain::wire::kProtocolVersion)) {
    std::abort();
  }
  return 0;
}
