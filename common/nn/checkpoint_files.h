// Writing and loading the LibTorch files of a training checkpoint; the layout (file names, marker,
// scan, state.json, config.yaml) is in checkpoint_layout.h, included here.
#pragma once

#include <torch/torch.h>

#include <string>

#include "common/nn/checkpoint_layout.h"

namespace cotrain {

// torch::load into `module`, then checks that every parameter and buffer kept its name, shape and
// float32 dtype (torch::load itself does not: a model file of another shape would load and crash
// the first forward). Throws std::runtime_error naming the first mismatch.
void LoadModuleChecked(torch::nn::Module& module, const std::string& path);

// LibTorch's writers serialise into memory here and the bytes go to disk through WriteFileBytes:
// writing to a file themselves, they throw from a destructor when the disk fills up, which no
// handler can catch (std::terminate). Errors name the path; nothing throws.
Status SaveModule(const torch::nn::Module& module, const std::string& path);
Status SaveArchive(torch::serialize::OutputArchive& archive, const std::string& path);

}  // namespace cotrain
