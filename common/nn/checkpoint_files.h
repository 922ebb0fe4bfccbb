// Loading the LibTorch files of a training checkpoint; the layout (file names, marker, scan,
// state.json, config.yaml) is in checkpoint_layout.h, included here.
#pragma once

#include <torch/torch.h>

#include <string>

#include "common/nn/checkpoint_layout.h"

namespace cotrain {

// torch::load into `module`, then checks that every parameter and buffer kept its name, shape and
// float32 dtype (torch::load itself does not: a model file of another shape would load and crash
// the first forward). Throws std::runtime_error naming the first mismatch.
void LoadModuleChecked(torch::nn::Module& module, const std::string& path);

}  // namespace cotrain
