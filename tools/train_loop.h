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
  bool resume = false;  // continue from the run dir's newest loadable checkpoint; none: exit 1
  bool quiet = false;   // no progress lines (the header and summary still print)
};

// Trains until config.train.total_steps, checkpoints, exports (learner/training_driver.h, the loop
// the cotrain-learner process runs too). Returns the process exit code after printing
// "cotrain <command>: error: ..." for a failure: 0; 2 for a bad frozen or fixed-member spec; 1 for
// a failure while training (nothing to resume, an unwritable run dir, checkpoints failing).
int TrainInProcess(const Config& config, const InProcessTrainOptions& options);

}  // namespace cotrain
