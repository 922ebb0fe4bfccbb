// The in-process training loop (Sampler + CoTrainer, the classes the distributed service uses) with
// metrics, checkpoints and export: the body of `cotrain train-local`, shared with `cotrain exploit`
// (which trains best responses against a frozen agent through it).
#pragma once

#include <string>

#include "common/config/config.h"

namespace cotrain {

struct InProcessTrainOptions {
  std::string command = "train-local";  // names the command in messages
  std::string run_dir;                  // metrics.csv, checkpoints/, export/
  bool resume = false;                  // continue from the run dir's latest checkpoint
  bool quiet = false;                   // no progress lines (the header and summary still print)
};

// Trains until config.train.total_steps, checkpoints, exports. Returns the process exit code: 0,
// or 2 after printing "cotrain <command>: error: ..." (bad frozen spec, unwritable run dir, ...).
int TrainInProcess(const Config& config, const InProcessTrainOptions& options);

}  // namespace cotrain
