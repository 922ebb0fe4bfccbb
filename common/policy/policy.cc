#include "common/policy/policy.h"

#include <cmath>
#include <map>
#include <mutex>

#include "common/env/geometry.h"

namespace cotrain {

void RandomPolicy::Act(const ActInput& in, float* actions) {
  for (int i = 0; i < in.batch; ++i) actions[i] = static_cast<float>(in.rngs[i].Uniform(-1.0, 1.0));
}

void PControllerObserver::Act(const ActInput& in, float* actions) {
  for (int i = 0; i < in.batch; ++i) {
    actions[i] = static_cast<float>(ClipAction(gain_ * in.true_bearing[i] / kPi));
  }
}

void PControllerTarget::Act(const ActInput& in, float* actions) {
  for (int i = 0; i < in.batch; ++i) {
    const double th = in.true_bearing[i];
    const double sgn = th > 0.0 ? 1.0 : (th < 0.0 ? -1.0 : 0.0);
    actions[i] = static_cast<float>(ClipAction(-sgn * gain_ * (1.0 - std::abs(th) / kPi)));
  }
}

namespace {

std::mutex& RegistryMutex() {
  static std::mutex m;
  return m;
}
std::map<std::string, PolicyLoader>& Registry() {
  static std::map<std::string, PolicyLoader> r;
  return r;
}

}  // namespace

void RegisterPolicyScheme(const std::string& scheme, PolicyLoader loader) {
  std::lock_guard<std::mutex> lock(RegistryMutex());
  Registry()[scheme] = std::move(loader);
}

Result<std::unique_ptr<Policy>> MakePolicy(const std::string& spec, AgentId agent,
                                           const Config& config) {
  if (spec == "random") return std::unique_ptr<Policy>(new RandomPolicy(agent));
  if (spec == "p") {
    if (agent == AgentId::kObserver) {
      return std::unique_ptr<Policy>(new PControllerObserver(config.baselines.k_observer));
    }
    return std::unique_ptr<Policy>(new PControllerTarget(config.baselines.k_target));
  }
  const size_t colon = spec.find(':');
  if (colon != std::string::npos) {
    const std::string scheme = spec.substr(0, colon);
    PolicyLoader loader;
    {
      std::lock_guard<std::mutex> lock(RegistryMutex());
      auto it = Registry().find(scheme);
      if (it != Registry().end()) loader = it->second;
    }
    if (loader) {
      if (colon + 1 == spec.size()) {
        return InvalidArgument("policy spec '" + spec + "' names no file or directory");
      }
      return loader(spec.substr(colon + 1), agent, config);
    }
  }
  std::string known = "random, p";
  {
    std::lock_guard<std::mutex> lock(RegistryMutex());
    for (const auto& [k, v] : Registry()) known += ", " + k + ":...";
  }
  return InvalidArgument("unknown policy spec '" + spec + "' for the " + AgentName(agent) +
                         " (known: " + known + ")");
}

}  // namespace cotrain
