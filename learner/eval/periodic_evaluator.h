// Evaluation during training (the paper's training-curve figure): every eval.every
// iterations, eval.episodes deterministic episodes (mean actions, clamped) of
//   the current observer, the P-controller observer and the random observer
// against the current target, with the fixed seeds eval.seed + i of common/policy Evaluate(), so
// every evaluation of a run (and of every run) plays the same initial states. Runs in the caller's
// thread, between training iterations; the cost is measured and reported.
//
// Wiring (train-local and the learner loop), after the MetricsRow is filled and before Append:
//   PeriodicEvaluator evaluator(cfg);                      // once
//   Status st = evaluator.Update(row.iteration,                   // every iteration
//       evaluator.Due(row.iteration) ? trainer.Weights() : PolicyWeights{}, &row);
//   ... FormatProgress(row) + evaluator.ProgressSuffix()
// Update always appends the six columns of ColumnNames() to row.extra (NaN when no evaluation was
// due) so metrics.csv stays rectangular.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/config/config.h"
#include "common/policy/evaluate.h"
#include "common/rollout/fragment.h"
#include "common/rollout/weights.h"
#include "common/util/status.h"
#include "learner/metrics.h"

namespace cotrain {

struct PeriodicEvalResult {
  int64_t iteration = 0;
  int64_t version = 0;
  CellResult cotrained;  // current observer vs current target
  CellResult p;          // P-controller observer vs current target
  CellResult random;     // random observer vs current target
  double seconds = 0.0;  // wall time of the three cells
};

class PeriodicEvaluator {
 public:
  explicit PeriodicEvaluator(const Config& config);

  // eval_cotrained_return, eval_cotrained_ospa, eval_p_return, eval_p_ospa, eval_random_return,
  // eval_random_ospa.
  static const std::vector<std::string>& ColumnNames();

  bool enabled() const { return every_ > 0; }
  // True when an evaluation is due after `iteration` (a positive multiple of eval.every).
  bool Due(int64_t iteration) const {
    return every_ > 0 && iteration > 0 && iteration % every_ == 0;
  }

  // Plays the three cells now with these weights (names and shapes as CoTrainer::Weights()).
  Result<PeriodicEvalResult> Run(const PolicyWeights& weights, int64_t iteration = 0);

  // When Due(iteration): Run() and append its six numbers to row->extra; otherwise append six NaN.
  // The columns are appended in either case (also when evaluation is off), so a metrics file keeps
  // one header. On an error nothing is evaluated, NaNs are appended and the Status is returned.
  Status Update(int64_t iteration, const PolicyWeights& weights, MetricsRow* row);

  // " | eval R co 123.4 p 45.6 rnd 28.1, ospa 301/420/470 (0.8 s)" after an Update that evaluated,
  // "" after one that did not.
  std::string ProgressSuffix() const;

  const PeriodicEvalResult& last() const { return last_; }
  int evaluations() const { return evaluations_; }
  double total_seconds() const { return total_seconds_; }

 private:
  // What it reads of the run's config.
  EnvConfig env_;
  BaselineConfig baselines_;
  ModelConfig model_;
  EvalConfig eval_;
  int every_;
  bool evaluated_now_ = false;
  PeriodicEvalResult last_;
  int evaluations_ = 0;
  double total_seconds_ = 0.0;
};

}  // namespace cotrain
