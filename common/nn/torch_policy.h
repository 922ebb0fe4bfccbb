// Trained policies behind the cotrain::Policy interface: deterministic action clamp(mean, -1, 1),
// one batched forward per Act under torch::NoGradGuard. Schemes "ts:FILE.pt" (an exported
// TorchScript file) and "ckpt:DIR" (a checkpoint directory, or a run directory: its latest
// complete checkpoint).
#pragma once

#include <torch/script.h>

#include <memory>
#include <string>
#include <vector>

#include "common/nn/models.h"
#include "common/policy/policy.h"

namespace cotrain {

// Wraps a module (shared, not copied).
class ModulePolicy : public Policy {
 public:
  ModulePolicy(GaussianPolicy pi, AgentId agent, std::string name)
      : pi_(std::move(pi)), agent_(agent), name_(std::move(name)) {}
  AgentId agent() const override { return agent_; }
  std::string name() const override { return name_; }
  // The module's forward pass and clamp, bit for bit (Policies.ModulePolicyActsAsItsModule), on
  // raw buffers: LinearForwardAsLibTorch per layer and fast_math's tanh, as MlpImpl::forward
  // computes without a graph, but none of LibTorch's ~10 dispatches per call (the periodic
  // evaluation's forwards were ~40% of its time). Not thread-safe: the buffers are members.
  void Act(const ActInput& in, float* actions) override;

 private:
  GaussianPolicy pi_;
  AgentId agent_;
  std::string name_;
  std::vector<float> h_[2];  // alternate layers' outputs, [batch, width] each
};

class ScriptPolicy : public Policy {
 public:
  ScriptPolicy(torch::jit::Module module, AgentId agent, std::string name)
      : module_(std::move(module)), agent_(agent), name_(std::move(name)) {}
  AgentId agent() const override { return agent_; }
  std::string name() const override { return name_; }
  void Act(const ActInput& in, float* actions) override;

 private:
  torch::jit::Module module_;
  AgentId agent_;
  std::string name_;
};

Result<std::unique_ptr<Policy>> LoadScriptPolicy(const std::string& file, AgentId agent);

// The message of an exception as one line a user may read: for a c10::Error (LibTorch, c10d),
// without its C++ backtrace ("Exception raised from ...", "frame #0: ..."); at most ~400 chars.
std::string FirstLineOf(const std::exception& e);
Result<std::unique_ptr<Policy>> LoadCheckpointPolicy(const std::string& dir, AgentId agent);
// Loads one agent's policy network from a checkpoint directory (complete or run dir).
Result<GaussianPolicy> LoadCheckpointPolicyNet(const std::string& dir, AgentId agent);

// Registers "ts" and "ckpt" with RegisterPolicyScheme. Idempotent.
void RegisterTorchPolicies();

}  // namespace cotrain
