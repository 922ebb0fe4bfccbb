// A training checkpoint of both agents, saved and loaded in one place: which tensors and counters
// go in, how they are written (atomically, through CheckpointWriter) and how they are read back
// and checked. The directory layout, the marker and the state.json schema are in
// common/nn/checkpoint_layout.h, shared with the policy loaders that read `ckpt:DIR` without this
// library; the LibTorch file helpers are in common/nn/checkpoint_files.h.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "common/config/config.h"
#include "common/core/agents.h"
#include "common/nn/checkpoint_layout.h"
#include "common/util/rng.h"
#include "common/util/status.h"
#include "learner/opponent_pool.h"
#include "learner/ppo.h"

namespace cotrain {

// What a checkpoint holds, as views into the trainer that saves it.
struct CheckpointSource {
  const Config* config = nullptr;                                 // written as config.yaml
  const AgentLearner* learners[kNumAgents] = {nullptr, nullptr};  // model, Adam, KL coefficient
  const Rng* rngs[kNumAgents] = {nullptr, nullptr};               // the minibatch streams
  const OpponentPool* pool = nullptr;                             // saved when config->pool.enabled
  // The trainer's counters and its caller's (state.json "extra"), each declared with its
  // state.json keys in common/nn/checkpoint_layout.h.
  Counters counters;
  int64_t version = 0;
  RunCounters extra;
};

// RUN_DIR/checkpoints/ckpt-<counters.iterations>/, complete or not there at all: a failed save
// (a full disk) returns its error and leaves the previous checkpoints as they were.
Status SaveTrainingCheckpoint(const std::string& run_dir, const CheckpointSource& source);

// A checkpoint read back into fresh objects, for a trainer to take over.
struct LoadedCheckpoint {
  std::unique_ptr<AgentLearner> learners[kNumAgents];
  Rng rngs[kNumAgents];
  std::optional<OpponentPool> pool;  // empty when the config has no pool
  Counters counters;
  int64_t version = 0;
  RunCounters extra;  // zero for a checkpoint without any
};

// Reads the complete checkpoint in `ckpt_dir` for a run with `config`. DataLoss for a partial,
// truncated or corrupt checkpoint; FailedPrecondition when its model config differs from
// config.model. A checkpoint without an opponent pool (a run without one) gives an empty pool.
Result<LoadedCheckpoint> LoadTrainingCheckpoint(const std::string& ckpt_dir, const Config& config);

}  // namespace cotrain
