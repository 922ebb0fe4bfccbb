// TorchScript export of a trained policy (docs/model.md, section 12): a torch::jit::Module built in
// C++ with the policy's parameters registered and its methods define()d, so that the file loads
// with torch.jit.load / torch::jit::load and needs no code of this project.
//   forward(obs [B, n] float32) -> clamp(mean, -1, 1) [B, 1]
//   distribution(obs) -> (mean [B, 1], log_std [B, 1])
//   extra file meta.json: agent, observation names, action range, env parameters, steps, config.
#pragma once

#include <torch/script.h>

#include <string>
#include <vector>

#include "common/config/config.h"
#include "common/env/vector_env.h"
#include "common/nn/models.h"
#include "common/util/status.h"

namespace cotrain {

std::vector<std::string> ObservationNames(AgentId agent);

// The script module of one policy (parameters copied).
torch::jit::Module BuildScriptModule(GaussianPolicy& pi, AgentId agent);

// meta.json text.
std::string ExportMetaJson(AgentId agent, const Config& config, int64_t env_steps, int64_t version);

// Writes `path` (e.g. ".../observer.pt").
Status ExportPolicy(GaussianPolicy& pi, AgentId agent, const Config& config, int64_t env_steps,
                    int64_t version, const std::string& path);

}  // namespace cotrain
