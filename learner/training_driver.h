// The one training loop from fragments to weights, shared by `cotrain train-local` (fragments
// sampled in the same process) and the cotrain-learner process (fragments from actors over gRPC):
// the resume policy, the update, the metrics row and progress line, learning-health warnings,
// periodic evaluation, checkpoints and the export at the step budget. Where the fragments come
// from, and where new weights go, is a BatchSource.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "common/config/config.h"
#include "common/rollout/weights.h"
#include "common/util/status.h"
#include "learner/co_trainer.h"
#include "learner/eval/periodic_evaluator.h"
#include "learner/learning_health.h"
#include "learner/metrics.h"

namespace cotrain {

// What a source delivers for one training iteration.
struct TrainBatch {
  std::vector<Fragment> fragments;  // together at least ppo.train_batch_size env steps
  int64_t steps = 0;                // env steps of `fragments`
  // Latest-vs-latest episodes finished in every fragment received since the previous batch,
  // including fragments the source dropped (they were played all the same).
  std::vector<EpisodeStats> episodes;
  double wait_seconds = 0.0;  // wall time spent assembling the batch (sampling or waiting), s
};

// A source's figures for one metrics row; the same columns whatever the source (NaN where a
// figure does not apply to it).
struct SourceStats {
  static constexpr double kNone = std::numeric_limits<double>::quiet_NaN();
  double sampled_sps = 0.0;  // env steps received per second since the previous row
  double lag_mean = 0.0;     // policy versions the batch's fragments were behind
  double lag_max = 0.0;
  double dropped_fragments = 0.0;  // too old to train on, in the whole run
  double dropped_steps = 0.0;
  double refused = kNone;        // messages refused at the edge (service only)
  double sessions = kNone;       // actor sessions open now (service only)
  double sessions_lost = kNone;  // actor sessions broken so far (service only)
  double queue = kNone;          // fragments waiting in the queue (service only)
};

class BatchSource {
 public:
  virtual ~BatchSource() = default;
  // Called once by TrainingDriver::Start, after any resume: hands out the starting weights.
  virtual Status Begin(const CoTrainer& trainer) = 0;
  // Assembles the next batch for a trainer whose weights are at `version`. False when the run has
  // to stop first (the stop flag, or the source cannot go on); a partial batch is then left
  // unused (the source counts it).
  virtual bool Next(int64_t version, TrainBatch* batch) = 0;
  // After an update: hands the new weights to whoever samples.
  virtual Status Publish(const PolicyWeights& weights) = 0;
  virtual SourceStats Stats() = 0;
  // Why Next() returned false when that was not a stop (the stop flag): OK when it was.
  virtual Status Failure() const { return OkStatus(); }
  // The source's own counters (RunCounters' service fields), saved with every checkpoint
  // (state.json "extra") and given back on resume; the driver sets its own fields.
  virtual void SaveCounters(RunCounters* /*counters*/) const {}
  virtual void RestoreCounters(const RunCounters& /*saved*/) {}
};

struct DriverOptions {
  std::string run_dir;  // metrics.csv, checkpoints/, export/
  bool resume = false;  // continue from the newest loadable checkpoint of run_dir
  bool quiet = false;   // no progress line per iteration
  const std::atomic<bool>* stop = nullptr;  // checked between iterations and by the source
  int delay_after_iteration_ms = 0;         // testing only: a deliberately slow learner
  // Data-parallel learner ranks (learner/collective.h; nullptr: one learner). Every rank runs a
  // driver with its own source; the trainers stay identical (CoTrainer::SetGroup). Rank 0 alone
  // resumes, writes metrics.csv, evaluates, checkpoints and exports; the others start from its
  // state. A rank that stops (the stop flag, its source ends) tells the others, which stop too.
  LearnerGroup* group = nullptr;
  int verify_every = 10;  // iterations between checks that every rank holds the same weights
  // Where lines go: a progress line per iteration, information, warnings, errors. Unset: dropped.
  std::function<void(const std::string&)> progress, info, warn, error;
  // Called with every iteration's metrics row, on every rank (rank 0's is the metrics.csv row;
  // the other ranks' carry their own source's figures and episodes). Unset: not called.
  std::function<void(const MetricsRow&)> on_row;
};

class TrainingDriver {
 public:
  TrainingDriver(const Config& config, DriverOptions options);

  // With options.resume: loads the newest checkpoint that is complete and loads (newer partial or
  // corrupt ones are skipped with a warning; NotFound when there is none, DataLoss when none
  // loads, FailedPrecondition for another model config) and trims metrics.csv to its iteration.
  // A fresh run starts metrics.csv anew. Gives the source its saved counters, then Begin().
  Status Start(BatchSource* source);
  // Iterations until the step budget, the stop flag, or the end of the source. A checkpoint every
  // train.checkpoint_every iterations; a failed one is reported and training goes on (the next
  // interval tries again) until train.checkpoint_max_failures fail in a row, which is an error
  // naming the checkpoint a resume would use.
  Status Run(BatchSource* source);
  // The final checkpoint and, when the budget was reached, the export of both policies.
  Status Finish(BatchSource* source);

  CoTrainer& trainer() { return trainer_; }
  const CoTrainer& trainer() const { return trainer_; }
  bool budget_reached() const { return budget_reached_; }
  bool exported() const { return exported_; }
  int64_t iterations_run() const { return iterations_run_; }     // by this process
  int64_t steps_trained_here() const { return steps_trained_; }  // by this process
  double train_seconds() const { return train_seconds_; }        // inside CoTrainer::Train
  double wait_seconds() const { return wait_seconds_; }          // assembling batches
  std::string export_dir() const;
  bool stopped_by_peer() const { return stopped_by_peer_; }  // another rank stopped the group
  double allreduce_seconds() const;  // inside the group's collectives so far (0 without), s

 private:
  void Say(const std::function<void(const std::string&)>& sink, const std::string& line) const;
  Status Checkpoint(BatchSource* source);
  Status CheckpointOrCount(BatchSource* source);
  int64_t RunElapsedMs() const;
  MetricsRow Row(const TrainReport& report, const TrainBatch& batch, BatchSource* source);

  TrainConfig train_;  // the budget and the checkpoint cadence; the rest is trainer_.config()
  DriverOptions o_;
  CoTrainer trainer_;
  MetricsWriter metrics_;
  EpisodeWindow window_;
  PeriodicEvaluator evaluator_;
  LearningHealth health_;
  std::chrono::steady_clock::time_point start_;
  int64_t start_steps_ = 0;
  int64_t episodes_ = 0;            // finished latest-vs-latest episodes received, over resumes
  int64_t earlier_elapsed_ms_ = 0;  // wall time of the earlier processes of this run
  bool budget_reached_ = false;
  bool exported_ = false;
  std::string resumed_from_;
  int64_t iterations_run_ = 0;
  int64_t steps_trained_ = 0;
  double train_seconds_ = 0.0;
  double wait_seconds_ = 0.0;
  int64_t checkpoint_failures_ = 0;  // in this process
  int consecutive_checkpoint_failures_ = 0;
  bool stopped_by_peer_ = false;
  double last_allreduce_seconds_ = 0.0;  // allreduce_seconds() at the previous metrics row
  // Rank 0, or no group: the rank that keeps the run's files.
  bool lead() const { return o_.group == nullptr || o_.group->rank() == 0; }
  // The loop ends on this rank's own account (`failed`: an error): tells the other ranks (if any).
  Status StopHere(bool failed = false);
};

// Keeps the header and the rows of metrics.csv up to `iteration`: later rows describe iterations
// lost with an interrupted run, which are trained again. Rewrites the file atomically; returns
// the number of rows removed.
Result<int> TrimMetrics(const std::string& path, int64_t iteration);

}  // namespace cotrain
