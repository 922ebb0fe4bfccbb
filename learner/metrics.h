// Per-iteration metrics: one CSV row per iteration in RUN_DIR/metrics.csv and a one-line progress
// string. Shared by `cotrain train-local` and the cotrain-learner process.
#pragma once

#include <array>
#include <cstdint>
#include <cstdio>
#include <deque>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "common/config/config.h"
#include "common/env/tracking_env.h"
#include "common/util/metrics_exporter.h"
#include "common/util/status.h"
#include "learner/opponent_pool.h"
#include "learner/train_report.h"

namespace cotrain {

struct MetricsRow {
  int64_t iteration = 0;
  int64_t env_steps = 0;     // total so far
  int64_t total_steps = 0;   // budget (0: unknown; no % or ETA)
  double elapsed_s = 0.0;    // wall time since the run (or resume) started
  double steps_per_s = 0.0;  // recent throughput
  int64_t version = 0;
  int64_t episodes = 0;          // episodes finished so far
  double observer_return = 0.0;  // mean over the recent episode window (NaN: none yet)
  double target_return = 0.0;    // = -observer_return
  double episode_length = 0.0;   // mean over the window
  double ospa = 0.0;             // mean over the window, m
  double train_seconds = 0.0;    // time of the last update
  AgentTrainStats agents[kNumAgents];
  std::vector<std::pair<std::string, double>> extra;  // optional extra columns, fixed per file
  // The vs_<agent>_<index>_<spec>_return columns of `extra` (AddPoolColumns) as their parts, for
  // the metric with labels (LearnerMetrics).
  struct FixedMemberReturn {
    std::string column;  // its name in `extra`
    std::string agent;   // "observer" | "target": the agent the member plays
    int index = 0;       // in pool.fixed_<agent>
    std::string spec;    // the member's spec as written in the config
    double value = 0.0;  // the observer's mean return against it in this batch (NaN: none)
  };
  std::vector<FixedMemberReturn> fixed_member_returns;
};

// Mean return, length and OSPA over the last `capacity` finished episodes.
class EpisodeWindow {
 public:
  explicit EpisodeWindow(size_t capacity = 100) : capacity_(capacity) {}
  void Add(const EpisodeStats& s);
  void Add(const std::vector<EpisodeStats>& v) {
    for (const auto& s : v) Add(s);
  }
  size_t size() const { return window_.size(); }
  // Fills observer_return, target_return, episode_length, ospa (NaN when empty).
  void Fill(MetricsRow* row) const;

 private:
  size_t capacity_;
  std::deque<EpisodeStats> window_;
};

// Appends the opponent-pool columns: pool_episodes (opponent-pool episodes scored so far in this
// run, across resumes) and pool_snapshots (snapshots now in the pool, both agents), NaN (so "nan"
// in the CSV and left out of the progress line) when pool.enabled is false, like
// observer_rows and target_rows (the rows each agent trained on in this batch: its own steps, the
// batch's env steps less those an opponent-pool member played it in); then per fixed member
// vs_<agent>_<index>_<spec>_return, the observer's mean return against it in this batch (NaN
// when it played no episode).
void AddPoolColumns(const OpponentPool& pool, const Config& config, const TrainReport& report,
                    MetricsRow* row);

class MetricsWriter {
 public:
  MetricsWriter() = default;
  ~MetricsWriter();
  MetricsWriter(const MetricsWriter&) = delete;
  MetricsWriter& operator=(const MetricsWriter&) = delete;

  // Opens RUN_DIR/metrics.csv for appending (creating RUN_DIR); the header is written with the
  // first row when the file is new or empty.
  Status Open(const std::string& run_dir);
  // Appends one row and flushes. On the first row appended to an existing file (a resume), the
  // file's header must be this row's: if it is not (a run begun by a build with other columns),
  // the old file is renamed to metrics.old-columns-<k>.csv beside it (k the first free number),
  // a new metrics.csv begun, and TakeNotice() says so. No row lands under another header.
  Status Append(const MetricsRow& row);
  // What the last Append did that the user should hear of (empty: nothing); cleared by the call.
  std::string TakeNotice() { return std::exchange(notice_, std::string()); }
  const std::string& path() const { return path_; }

  // The columns of `row` (the per-layer saturation columns follow its vectors' sizes).
  static std::string Header(const MetricsRow& row);
  // One line of values; `layers`, when given, fixes the saturation columns per agent (policy,
  // value) to the header's: missing entries are NaN, extra ones dropped.
  static std::string Csv(const MetricsRow& row,
                         const std::array<std::pair<size_t, size_t>, kNumAgents>* layers = nullptr);
  // "it 12 | 49152/800000 steps (6.1%) | 41234 steps/s | ETA 18s | R_obs 123.4 R_tgt -123.4 |
  //  len 512 ospa 301 | obs: pi -0.01 vf 3.2 kl 0.004 H 0.9 | tgt: ..."
  static std::string FormatProgress(const MetricsRow& row);

 private:
  // A resume's first row: keep the existing file if its header is this row's (adopting its
  // saturation column counts), else move it aside and begin a new one (Append's contract).
  Status AdoptOrMoveAside(const MetricsRow& row);

  std::string path_;
  std::FILE* file_ = nullptr;
  bool need_header_ = true;
  bool header_checked_ = false;  // an existing file's header was compared with the rows'
  std::string notice_;
  Status failed_;              // set when the file cannot be written without mixing columns
  bool layers_known_ = false;  // layers_ holds the header's saturation column counts
  std::array<std::pair<size_t, size_t>, kNumAgents> layers_{};
};

// The learner's Prometheus metrics that follow the metrics rows (the names, types and labels are
// docs/metrics.md's): counters of the run's totals (iterations, env steps trained, episodes,
// fragments and steps dropped for lag, checkpoint failures, ...), histograms of the update, batch
// wait and all-reduce times, and gauges of the latest row with the label agent="observer" |
// "target" where a figure is per agent. What the service counts (fragments received, sessions,
// the queue) is not here: learner/server/learner_run.cc reads it at scrape time.
//
// The NaN rule: a gauge always shows the latest row's value, and a row's NaN (no episode yet, a
// member that played no episode in the batch) is set as NaN, never skipped, so no gauge keeps an
// older row's value. The exceptions are defined as such: the evaluation gauges show the latest
// evaluation (rows without one leave them; cotrain_learner_eval_iteration says which), and a
// metric whose figure does not apply to the run (the pool's with pool.enabled false) is not
// exported at all. NaN is never observed into a histogram nor added to a counter.
class LearnerMetrics {
 public:
  // Registers the metrics in `registry` (not owned; outlives this).
  explicit LearnerMetrics(prometheus::Registry* registry);
  LearnerMetrics(const LearnerMetrics&) = delete;
  LearnerMetrics& operator=(const LearnerMetrics&) = delete;

  // Sets the metrics from `row`. Thread-safe with scrapes (prometheus-cpp's metrics are); called
  // from one thread.
  void Publish(const MetricsRow& row);

 private:
  // Publish's parts: the run's totals, histograms and latest-row gauges; each agent's gauges; the
  // opponent pool's; the evaluation's and every other column of row.extra.
  void PublishRun(const MetricsRow& row);
  void PublishAgents(const MetricsRow& row);
  void PublishPool(const MetricsRow& row);
  void PublishOtherColumns(const MetricsRow& row);
  prometheus::Gauge& Gauge(const std::string& name, const std::string& help,
                           const std::map<std::string, std::string>& labels = {});
  prometheus::Counter& Counter(const std::string& name, const std::string& help,
                               const std::map<std::string, std::string>& labels = {});
  prometheus::Histogram& Histogram(const std::string& name, const std::string& help);

  prometheus::Registry* registry_;
};

}  // namespace cotrain
