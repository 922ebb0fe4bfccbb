// The policy interface shared by baselines and trained policies, and the registry that turns a
// policy SPEC ("random", "p", "ts:FILE.pt", "ckpt:DIR") into a policy for one agent.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "common/config/config.h"
#include "common/env/vector_env.h"
#include "common/util/rng.h"
#include "common/util/status.h"

namespace cotrain {

// One batched call: `batch` rows of one agent's observations plus what baselines may use.
struct ActInput {
  int batch = 0;
  const float* obs = nullptr;  // batch x ObsDim(agent), row-major, docs/model.md, sections 7-8
  const double* true_bearing = nullptr;  // batch; privileged truth, see VectorEnv::true_bearing
  Rng* rngs = nullptr;                   // batch random streams, one per environment copy
};

class Policy {
 public:
  virtual ~Policy() = default;
  virtual AgentId agent() const = 0;
  // The SPEC it was made from, for tables.
  virtual std::string name() const = 0;
  // Writes `in.batch` actions. Values outside [-1, 1] are allowed; the environment clips them.
  virtual void Act(const ActInput& in, float* actions) = 0;
};

// a ~ U(-1, 1) from the row's stream, for either agent (docs/model.md, section 10).
class RandomPolicy : public Policy {
 public:
  explicit RandomPolicy(AgentId agent) : agent_(agent) {}
  AgentId agent() const override { return agent_; }
  std::string name() const override { return "random"; }
  void Act(const ActInput& in, float* actions) override;

 private:
  AgentId agent_;
};

// Observer: a = clip(K_O theta_T / pi, -1, 1) with the true bearing theta_T (docs/model.md, section
// 10).
class PControllerObserver : public Policy {
 public:
  explicit PControllerObserver(double gain) : gain_(gain) {}
  AgentId agent() const override { return AgentId::kObserver; }
  std::string name() const override { return "p"; }
  void Act(const ActInput& in, float* actions) override;

 private:
  double gain_;
};

// Target: a = -sgn(theta_O) K_T (1 - |theta_O| / pi), theta_O = bearing(target, observer)
// (docs/model.md, section 10).
class PControllerTarget : public Policy {
 public:
  explicit PControllerTarget(double gain) : gain_(gain) {}
  AgentId agent() const override { return AgentId::kTarget; }
  std::string name() const override { return "p"; }
  void Act(const ActInput& in, float* actions) override;

 private:
  double gain_;
};

// Makes a policy from "scheme:argument" specs registered below, or "random" / "p".
using PolicyLoader = std::function<Result<std::unique_ptr<Policy>>(
    const std::string& argument, AgentId agent, const Config& config)>;

// Registers a scheme ("ts", "ckpt"). Libraries that provide policies offer a Register...() call
// that the binaries make at start-up.
void RegisterPolicyScheme(const std::string& scheme, PolicyLoader loader);

Result<std::unique_ptr<Policy>> MakePolicy(const std::string& spec, AgentId agent,
                                           const Config& config);

}  // namespace cotrain
