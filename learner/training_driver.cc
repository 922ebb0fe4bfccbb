#include "learner/training_driver.h"

#include <charconv>
#include <filesystem>
#include <fstream>
#include <thread>

#include "common/nn/checkpoint_layout.h"
#include "common/util/atomic_file.h"

namespace cotrain {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

// The newest checkpoint of run_dir that is complete and loads into `trainer`.
Result<std::string> ResumeFrom(const std::string& run_dir, CoTrainer* trainer, RunCounters* extra,
                               const std::function<void(const std::string&)>& warn) {
  const CheckpointScan scan = ScanCheckpoints(run_dir);
  for (const std::string& why : scan.skipped) {
    if (warn) warn("--resume: skipping " + why);
  }
  std::string errors;
  for (const std::string& dir : scan.complete) {
    const Status st = trainer->LoadCheckpoint(dir, extra);
    if (st.ok()) return dir;
    if (st.code() == StatusCode::kFailedPrecondition) return st;  // another model: not a fault
    if (warn) warn("--resume: skipping " + dir + ": " + st.message());
    errors += "\n  " + st.message();
  }
  const std::string where = (fs::path(run_dir) / "checkpoints").string();
  if (scan.complete.empty() && scan.skipped.empty()) {
    return NotFound("no checkpoint in '" + where +
                    "' to resume from (start without --resume for a new run)");
  }
  return DataLoss("no loadable checkpoint in '" + where +
                  "': " + std::to_string(scan.skipped.size()) + " partial or corrupt, " +
                  std::to_string(scan.complete.size()) + " failed to load" + errors);
}

}  // namespace

Result<int> TrimMetrics(const std::string& file, int64_t iteration) {
  const fs::path path(file);
  std::error_code ec;
  if (!fs::exists(path, ec)) return 0;
  std::ifstream in(path);
  if (!in) return Internal("cannot read '" + path.string() + "'");
  std::string line, kept;
  int removed = 0;
  bool header = true;
  while (std::getline(in, line)) {
    if (header) {
      kept += line + "\n";
      header = false;
      continue;
    }
    long long it = -1;
    const auto [end, err] = std::from_chars(line.data(), line.data() + line.size(), it);
    // A row cut short by the crash (no full first cell or no newline) is dropped as well.
    if (err != std::errc() || end == line.data() + line.size() || *end != ',' || it > iteration ||
        in.eof()) {
      ++removed;
      continue;
    }
    kept += line + "\n";
  }
  in.close();
  if (removed == 0) return 0;
  COTRAIN_RETURN_IF_ERROR(WriteFileAtomically(path.string(), kept));
  return removed;
}

TrainingDriver::TrainingDriver(const Config& config, DriverOptions options)
    : train_(config.train),
      o_(std::move(options)),
      trainer_(config),
      evaluator_(config),
      health_(config),
      start_(Clock::now()) {}

void TrainingDriver::Say(const std::function<void(const std::string&)>& sink,
                         const std::string& line) const {
  if (sink) sink(line);
}

std::string TrainingDriver::export_dir() const {
  return (fs::path(o_.run_dir) / "export").string();
}

int64_t TrainingDriver::RunElapsedMs() const {
  return earlier_elapsed_ms_ +
         std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - start_).count();
}

double TrainingDriver::allreduce_seconds() const {
  return o_.group == nullptr ? 0.0 : o_.group->seconds();
}

Status TrainingDriver::StopHere(bool failed) {
  if (o_.group == nullptr) return OkStatus();
  return trainer_.AnnounceStop(failed);
}

Status TrainingDriver::Start(BatchSource* source) {
  if (const std::string w = LearningHealth::FrozenLogStdWarning(trainer_.config().model);
      !w.empty()) {
    Say(o_.warn, w);
  }
  if (o_.group != nullptr) {
    trainer_.SetGroup(o_.group);
    if (!lead()) {  // the run's state is rank 0's: its checkpoint, its metrics.csv
      COTRAIN_RETURN_IF_ERROR(trainer_.SyncFromRankZero());
      start_steps_ = trainer_.counters().env_steps;
      Say(o_.info, "learner rank " + std::to_string(o_.group->rank()) + " of " +
                       std::to_string(o_.group->world_size()) + ": starting from rank 0's state (" +
                       std::to_string(start_steps_) + " env steps trained, version " +
                       std::to_string(trainer_.version()) + ")");
      return source->Begin(trainer_);
    }
  }
  const std::string metrics_path = (fs::path(o_.run_dir) / "metrics.csv").string();
  std::error_code ec;
  int restored = 0;
  if (const int stale = RemoveStaleCheckpointTemporaries(o_.run_dir, &restored); stale > 0) {
    Say(o_.info, "removed " + std::to_string(stale) +
                     " temporary checkpoint directories of an interrupted save");
  }
  if (restored > 0) {
    Say(o_.warn, "put back " + std::to_string(restored) +
                     " checkpoint(s) that an interrupted save had moved aside to replace them");
  }
  if (o_.resume) {
    RunCounters extra;
    Result<std::string> from = ResumeFrom(o_.run_dir, &trainer_, &extra, o_.warn);
    if (!from.ok()) return from.status();
    resumed_from_ = *from;
    episodes_ = extra.episodes;
    earlier_elapsed_ms_ = extra.elapsed_ms;
    source->RestoreCounters(extra);
    Say(o_.info, "resumed from " + resumed_from_ + " (iteration " +
                     std::to_string(trainer_.counters().iterations) + ", " +
                     std::to_string(trainer_.counters().env_steps) +
                     " env steps trained, version " + std::to_string(trainer_.version()) + ")");
    Result<int> trimmed = TrimMetrics(metrics_path, trainer_.counters().iterations);
    if (!trimmed.ok()) return trimmed.status();
    if (*trimmed > 0) {
      Say(o_.warn, "--resume: removed " + std::to_string(*trimmed) +
                       " metrics.csv rows of iterations after " +
                       std::to_string(trainer_.counters().iterations) +
                       " (lost with the interrupted run; they are trained again)");
    }
  } else {
    fs::remove(metrics_path, ec);
  }
  // Even a fresh run: the other ranks take rank 0's initial weights rather than trust that
  // their own initialisation came out bit for bit the same.
  COTRAIN_RETURN_IF_ERROR(trainer_.SyncFromRankZero());
  start_steps_ = trainer_.counters().env_steps;
  COTRAIN_RETURN_IF_ERROR(metrics_.Open(o_.run_dir));
  return source->Begin(trainer_);
}

MetricsRow TrainingDriver::Row(const TrainReport& r, const TrainBatch& batch, BatchSource* source) {
  const Counters& c = trainer_.counters();
  MetricsRow row;
  row.iteration = c.iterations;
  row.env_steps = c.env_steps;
  row.total_steps = train_.total_steps;
  row.elapsed_s = static_cast<double>(RunElapsedMs()) / 1000.0;
  const double here = std::chrono::duration<double>(Clock::now() - start_).count();
  row.steps_per_s = static_cast<double>(c.env_steps - start_steps_) / std::max(here, 1e-9);
  row.version = r.version;
  row.episodes = episodes_;
  window_.Fill(&row);
  row.train_seconds = r.seconds;
  for (int a = 0; a < kNumAgents; ++a) row.agents[a] = r.agents[a];
  const SourceStats s = source->Stats();
  const double allreduce = allreduce_seconds();
  row.extra = {{"lr", trainer_.CurrentLr()},
               {"ranks", o_.group == nullptr ? 1.0 : static_cast<double>(o_.group->world_size())},
               {"allreduce_seconds", allreduce - last_allreduce_seconds_},
               {"wait_seconds", batch.wait_seconds},
               {"sampled_sps", s.sampled_sps},
               {"lag_mean", s.lag_mean},
               {"lag_max", s.lag_max},
               {"dropped_fragments", s.dropped_fragments},
               {"dropped_steps", s.dropped_steps},
               {"refused", s.refused},
               {"sessions", s.sessions},
               {"sessions_lost", s.sessions_lost},
               {"queue", s.queue},
               {"checkpoint_failures", static_cast<double>(checkpoint_failures_)}};
  last_allreduce_seconds_ = allreduce;
  AddPoolColumns(trainer_.pool(), trainer_.config(), r, &row);
  return row;
}

Status TrainingDriver::Checkpoint(BatchSource* source) {
  RunCounters extra;
  source->SaveCounters(&extra);
  extra.episodes = episodes_;
  extra.elapsed_ms = RunElapsedMs();
  return trainer_.SaveCheckpoint(o_.run_dir, extra);
}

Status TrainingDriver::Run(BatchSource* source) {
  const int64_t budget = train_.total_steps;
  TrainBatch batch;
  while (true) {
    if (o_.stop != nullptr && o_.stop->load()) return StopHere();
    if (trainer_.counters().env_steps >= budget) {  // the same counters on every rank
      budget_reached_ = true;
      return OkStatus();
    }
    batch = TrainBatch{};
    if (!source->Next(trainer_.version(), &batch)) {
      const Status failure = source->Failure();
      COTRAIN_RETURN_IF_ERROR(StopHere(/*failed=*/!failure.ok()));
      return failure;
    }
    window_.Add(batch.episodes);
    episodes_ += static_cast<int64_t>(batch.episodes.size());
    wait_seconds_ += batch.wait_seconds;

    const TrainReport r = trainer_.Train(batch.fragments);
    COTRAIN_RETURN_IF_ERROR(r.status);
    if (r.peer_stopped && r.peer_failed) {
      return Unavailable(
          "another learner rank stopped on an error (see its log); the group cannot go on "
          "(resume every rank with --resume)");
    }
    if (r.peer_stopped) {
      stopped_by_peer_ = true;
      Say(o_.info, "another learner rank stopped: stopping too");
      return OkStatus();
    }
    if (o_.delay_after_iteration_ms > 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(o_.delay_after_iteration_ms));
    }
    ++iterations_run_;
    steps_trained_ += batch.steps;
    train_seconds_ += r.seconds;
    COTRAIN_RETURN_IF_ERROR(source->Publish(trainer_.Weights()));
    const int64_t iteration = trainer_.counters().iterations;
    if (o_.group != nullptr && o_.verify_every > 0 && iteration % o_.verify_every == 0) {
      COTRAIN_RETURN_IF_ERROR(trainer_.VerifyIdenticalWeights());
    }
    if (!lead()) {  // rank 0 keeps the run's metrics, evaluations and checkpoints
      if (o_.on_row) o_.on_row(Row(r, batch, source));
      continue;
    }

    MetricsRow row = Row(r, batch, source);
    for (const std::string& w : health_.Update(row.iteration, r.agents, r.trained)) {
      Say(o_.warn, w);
    }
    if (const Status st = evaluator_.Update(
            row.iteration, evaluator_.Due(row.iteration) ? trainer_.Weights() : PolicyWeights{},
            &row);
        !st.ok()) {
      Say(o_.warn, "evaluation skipped: " + st.message());
    }
    if (!o_.quiet)
      Say(o_.progress, MetricsWriter::FormatProgress(row) + evaluator_.ProgressSuffix());
    if (const Status st = metrics_.Append(row); !st.ok()) Say(o_.warn, "metrics: " + st.message());
    if (std::string n = metrics_.TakeNotice(); !n.empty()) Say(o_.warn, "metrics: " + n);
    if (o_.on_row) o_.on_row(row);
    if (row.iteration % train_.checkpoint_every == 0) {
      COTRAIN_RETURN_IF_ERROR(CheckpointOrCount(source));
    }
  }
}

Status TrainingDriver::CheckpointOrCount(BatchSource* source) {
  const Status st = Checkpoint(source);
  if (st.ok()) {
    consecutive_checkpoint_failures_ = 0;
    PruneCheckpoints(o_.run_dir, train_.checkpoint_keep, train_.checkpoint_keep_every);
    return st;
  }
  ++checkpoint_failures_;
  ++consecutive_checkpoint_failures_;
  Say(o_.error, "checkpoint of iteration " + std::to_string(trainer_.counters().iterations) +
                    " failed: " + st.message());
  if (consecutive_checkpoint_failures_ < train_.checkpoint_max_failures) return OkStatus();
  Result<std::string> latest = LatestCheckpointDir(o_.run_dir);
  return Internal(std::to_string(consecutive_checkpoint_failures_) +
                  " checkpoints in a row failed (train.checkpoint_max_failures); the last: " +
                  st.message() + "; --resume would continue from " +
                  (latest.ok() ? *latest : std::string("nothing (no complete checkpoint)")));
}

Status TrainingDriver::Finish(BatchSource* source) {
  if (!lead()) return OkStatus();
  if (const Status st = Checkpoint(source); !st.ok()) {
    Result<std::string> latest = LatestCheckpointDir(o_.run_dir);
    return Internal("final checkpoint failed: " + st.message() + "; --resume would continue from " +
                    (latest.ok() ? *latest : std::string("nothing (no complete checkpoint)")));
  }
  PruneCheckpoints(o_.run_dir, train_.checkpoint_keep, train_.checkpoint_keep_every);
  if (!budget_reached_) return OkStatus();
  COTRAIN_RETURN_IF_ERROR(trainer_.Export(export_dir()));
  exported_ = true;
  return OkStatus();
}

}  // namespace cotrain
