// The on-disk layout of a training checkpoint (written by learner/CoTrainer), shared with the
// policy loaders here so that `ckpt:DIR` works without the learner library:
//   RUN_DIR/checkpoints/ckpt-<iteration, 8 digits>/
//     observer_model.pt observer_optim.pt target_model.pt target_optim.pt   (torch::save)
//     state.json   counters, version, KL coefficients, RNG state
//     config.yaml  DumpConfig of the run
//     COMPLETE     marker, written last; a directory without it is a partial checkpoint
#pragma once

#include <torch/torch.h>

#include <string>

#include "common/config/config.h"
#include "common/env/vector_env.h"
#include "common/util/status.h"

namespace cotrain {

inline constexpr const char* kCheckpointMarker = "COMPLETE";
inline constexpr const char* kCheckpointState = "state.json";
inline constexpr const char* kCheckpointConfig = "config.yaml";
inline constexpr const char* kCheckpointPrefix = "ckpt-";

std::string CheckpointModelFile(AgentId agent);  // "observer_model.pt"
std::string CheckpointOptimFile(AgentId agent);  // "observer_optim.pt"
std::string CheckpointDirName(int64_t iteration);  // "ckpt-00000012"

// OK iff `dir` holds a complete checkpoint (marker and every file present).
Status CheckCheckpointComplete(const std::string& dir);

// The complete checkpoint of RUN_DIR/checkpoints with the highest iteration; partial ones (no
// marker) are skipped. NotFound when there is none.
Result<std::string> LatestCheckpointDir(const std::string& run_dir);

// `dir` itself if it is a complete checkpoint, else the latest one under it taken as a run dir.
Result<std::string> ResolveCheckpointDir(const std::string& dir);

// The config stored in a checkpoint.
Result<Config> LoadCheckpointConfig(const std::string& dir);

// torch::load into `module`, then checks that every parameter and buffer kept its name, shape and
// float32 dtype (torch::load itself does not: a model file of another shape would load and crash
// the first forward). Throws std::runtime_error naming the first mismatch.
void LoadModuleChecked(torch::nn::Module& module, const std::string& path);

}  // namespace cotrain
