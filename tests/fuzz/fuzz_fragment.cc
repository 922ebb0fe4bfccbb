// Fuzz target: the learner's edge validation of a RolloutFragment (the bytes an actor streams).
// Whatever the bytes, parsing + validation must not crash; a fragment that passes validation must
// convert to a Fragment whose arrays have exactly the validated shapes and finite values.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <type_traits>

#include "common/config/config.h"
#include "learner/server/validate.h"
#include "proto/wire/convert.h"

namespace {

void CheckFinite(const std::vector<float>& v) {
  for (float x : v) {
    if (!std::isfinite(x)) std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const cotrain::Config config = [] {
    cotrain::Config c;
    c.train.fragment_length = 4;
    return c;
  }();
  static const cotrain::server::ExpectedShapes shapes = cotrain::server::ShapesFor(config, 2);
  cotrain::v1::RolloutFragment m;
  if (!m.ParseFromArray(data, static_cast<int>(size))) return 0;
  const size_t limit = 1 << 20;
  const cotrain::Status st = cotrain::server::ValidateFragment(m, &shapes, 5, limit);
  // Unknown actor must always be refused.
  if (cotrain::server::ValidateFragment(m, nullptr, 5, limit).ok()) std::abort();
  if (!st.ok()) {
    if (st.message().empty()) std::abort();
    return 0;
  }
  const cotrain::Fragment f = cotrain::wire::FromProto(m);
  for (int a = 0; a < cotrain::kNumAgents; ++a) {
    const cotrain::AgentFragment& g = f.agents[a];
    if (g.num_envs != shapes.num_envs || g.length != shapes.fragment_length ||
        g.obs_dim != shapes.obs_dim[a]) {
      std::abort();
    }
    size_t truncated = 0;
    for (uint8_t t : g.truncated) truncated += t;
    const cotrain::ArrayDims dims{shapes.num_envs, shapes.fragment_length, shapes.obs_dim[a],
                                  truncated};
    // Every array at its size (an optional one may be empty), every float finite.
    cotrain::VisitArrays(
        g, [&](const char*, const auto& values, const cotrain::ArrayShape& shape, const char*) {
          if (values.size() != shape.Count(dims) && !(shape.optional && values.empty()))
            std::abort();
          using T = typename std::decay_t<decltype(values)>::value_type;
          if constexpr (std::is_same_v<T, float>) CheckFinite(values);
        });
  }
  return 0;
}
