// Fuzz target: the learner's edge validation of a RolloutFragment (the bytes an actor streams).
// Whatever the bytes, parsing + validation must not crash; a fragment that passes validation must
// convert to a Fragment whose arrays have exactly the validated shapes and finite values.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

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
    const size_t n = static_cast<size_t>(shapes.num_envs) * shapes.fragment_length;
    if (g.num_envs != shapes.num_envs || g.length != shapes.fragment_length) std::abort();
    if (g.obs.size() != n * shapes.obs_dim[a] || g.actions.size() != n || g.rewards.size() != n ||
        g.logp.size() != n || g.mean.size() != n || g.log_std.size() != n ||
        g.terminated.size() != n || g.truncated.size() != n ||
        g.last_obs.size() != static_cast<size_t>(shapes.num_envs) * shapes.obs_dim[a]) {
      std::abort();
    }
    size_t truncated = 0;
    for (uint8_t t : g.truncated) truncated += t;
    if (g.truncated_obs.size() != truncated * shapes.obs_dim[a]) std::abort();
    CheckFinite(g.obs);
    CheckFinite(g.actions);
    CheckFinite(g.rewards);
    CheckFinite(g.logp);
    CheckFinite(g.last_obs);
  }
  return 0;
}
