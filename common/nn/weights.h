// Conversion between a policy module's parameters and the torch-free NamedTensor lists that
// PolicyWeights carries (names are the module's recursive parameter names, e.g. "net.l0.weight").
#pragma once

#include <torch/torch.h>

#include <vector>

#include "common/rollout/fragment.h"
#include "common/rollout/weights.h"
#include "common/util/status.h"

namespace cotrain {

// Copies every parameter of `module` (in registration order) into plain float vectors.
std::vector<NamedTensor> ModuleToNamedTensors(const torch::nn::Module& module);

// Copies `tensors` into the parameters of `module`: names, order and shapes must match exactly;
// on a mismatch nothing is changed and the Status names the first offending tensor.
Status NamedTensorsToModule(const std::vector<NamedTensor>& tensors, torch::nn::Module& module,
                            const std::string& what);

}  // namespace cotrain
