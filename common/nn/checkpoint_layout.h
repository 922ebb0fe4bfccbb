// The on-disk layout of a training checkpoint (saved and loaded by learner/checkpoint.h), shared
// with the policy loaders so that `ckpt:DIR` works without the learner library. LibTorch-free (the
// marker, the scan, state.json and config.yaml), so that it builds with clang for libFuzzer
// (tests/fuzz/fuzz_checkpoint.cc); the tensor files are read in checkpoint_files.h.
//   RUN_DIR/checkpoints/ckpt-<iteration, 8 digits>/
//     observer_model.pt observer_optim.pt target_model.pt target_optim.pt   (torch::save)
//     state.json   counters, version, KL coefficients, RNG state
//     config.yaml  DumpConfig of the run
//     opponent_pool.json opponent_pool.bin   only with pool.enabled (learner/opponent_pool.h)
//     COMPLETE     marker, written last; a directory without it is a partial checkpoint. Its first
//                  line is the directory name, then one line "FILE SIZE HASH" per other file
//                  (bytes; FNV-1a 64 of the content, 16 hex digits), so that a file truncated or
//                  damaged after the save is refused before LibTorch parses it. A marker of the
//                  name only, or of "FILE SIZE" lines, is checked as far as it goes.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/config/config.h"
#include "common/core/agents.h"
#include "common/util/atomic_file.h"  // WriteFileBytes, the one file writer
#include "common/util/status.h"

namespace cotrain {

inline constexpr const char* kCheckpointMarker = "COMPLETE";
inline constexpr const char* kCheckpointState = "state.json";
inline constexpr const char* kCheckpointConfig = "config.yaml";
inline constexpr const char* kCheckpointPrefix = "ckpt-";
// The opponent pool's two files (only with pool.enabled; their contents: learner/opponent_pool.h).
inline constexpr const char* kCheckpointPoolState = "opponent_pool.json";
inline constexpr const char* kCheckpointPoolTensors = "opponent_pool.bin";

std::string CheckpointModelFile(AgentId agent);    // "observer_model.pt"
std::string CheckpointOptimFile(AgentId agent);    // "observer_optim.pt"
std::string CheckpointDirName(int64_t iteration);  // "ckpt-00000012"

// OK iff `dir` holds a complete checkpoint: marker and every file present, and every file the
// marker lists has the size (and checksum) recorded there. DataLoss naming the problem otherwise.
Status CheckCheckpointComplete(const std::string& dir);

// The marker text for the files in `dir` (written by the saver once every file is on disk).
Result<std::string> MakeCheckpointMarker(const std::string& dir, const std::string& name);

// The checkpoints of RUN_DIR/checkpoints, newest (highest iteration) first.
struct CheckpointScan {
  std::vector<std::string> complete;  // directories that pass CheckCheckpointComplete
  std::vector<std::string> skipped;   // "DIR: reason" for each ckpt-* directory that does not
};
CheckpointScan ScanCheckpoints(const std::string& run_dir);

// The complete checkpoint of RUN_DIR/checkpoints with the highest iteration; partial ones (no
// marker, missing or truncated files) are skipped. NotFound when there is none.
Result<std::string> LatestCheckpointDir(const std::string& run_dir);

// `dir` itself if it is a complete checkpoint, else the latest one under it taken as a run dir.
Result<std::string> ResolveCheckpointDir(const std::string& dir);

// The config stored in a checkpoint. DataLoss for a model config beyond 32 hidden layers or ~64M
// parameters per network (a damaged file; the config's own bounds limit only each layer's width).
Result<Config> LoadCheckpointConfig(const std::string& dir);

// The trainer's counters (CoTrainer), state.json "counters"; resuming continues them.
struct Counters {
  int64_t env_steps = 0;        // env steps trained on
  int64_t iterations = 0;       // train batches
  int64_t episodes = 0;         // finished episodes seen in trained fragments
  int64_t fragments = 0;        // fragments trained on
  int64_t stale_fragments = 0;  // fragments acted by an older version than the current one
};

// Every counter with its state.json key, once: v(key, int64_t& value) (const C: const value).
template <class C, class V>
void VisitCounters(C& c, V&& v) {
  v("env_steps", c.env_steps);
  v("iterations", c.iterations);
  v("episodes", c.episodes);
  v("fragments", c.fragments);
  v("stale_fragments", c.stale_fragments);
}

// The run's counters besides the trainer's, state.json "extra": the training loop's
// (learner/training_driver.h) and the learner service's (learner/server/learner_run.cc), saved
// and restored atomically with the trainer's. A key that a checkpoint lacks (a train-local run
// has no service) reads as 0.
struct RunCounters {
  int64_t episodes = 0;           // latest-vs-latest episodes finished over the run
  int64_t elapsed_ms = 0;         // the run's wall time before this process, ms
  int64_t dropped_steps = 0;      // env steps the service received but could not train on
  int64_t dropped_fragments = 0;  // their fragments
  int64_t received_steps = 0;     // env steps the service received
};

template <class C, class V>
void VisitRunCounters(C& c, V&& v) {
  v("episodes", c.episodes);
  v("elapsed_ms", c.elapsed_ms);
  v("dropped_steps", c.dropped_steps);
  v("dropped_fragments", c.dropped_fragments);
  v("received_steps", c.received_steps);
}

// The parsed state.json of a checkpoint (what learner/checkpoint.cc saves besides the tensors).
struct CheckpointState {
  int64_t version = 0;
  Counters counters;
  double kl_coeff[kNumAgents] = {0.0, 0.0};  // finite, >= 0
  std::string rng_hex[kNumAgents];           // as saved; decoded by the trainer
  RunCounters extra;                         // "extra" (absent in the oldest checkpoints)
};

// Parses and checks state.json text: every field present with its type, counters (both kinds)
// and version >= 0, KL coefficients finite and >= 0; "extra" keys of no RunCounters are ignored.
// DataLoss naming the first problem; never throws.
Result<CheckpointState> ParseCheckpointState(const std::string& text);

// The state.json text of `s`, which ParseCheckpointState reads back; num_parameters (per agent)
// is recorded for people reading the file.
std::string FormatCheckpointState(const CheckpointState& s,
                                  const int64_t (&num_parameters)[kNumAgents]);

// Writes one checkpoint so that it is either complete or invisible: its files go into
// RUN_DIR/checkpoints/.tmp-ckpt-<iteration>-<pid>; Commit() fsyncs them, writes the marker last
// and renames the directory to ckpt-<iteration> (replacing one of that name). Begin also removes
// temporaries left by processes that died while saving (their pid is gone, or is this one).
// A writer that is destroyed without a successful Commit removes its temporary directory, so that
// a failed save (a full disk) leaves nothing behind and the previous checkpoints as they were.
class CheckpointWriter {
 public:
  static Result<CheckpointWriter> Begin(const std::string& run_dir, int64_t iteration);
  CheckpointWriter(CheckpointWriter&& other) noexcept;
  CheckpointWriter& operator=(CheckpointWriter&&) = delete;
  CheckpointWriter(const CheckpointWriter&) = delete;
  ~CheckpointWriter();
  const std::string& dir() const { return tmp_; }  // where the caller writes its files
  Status WriteText(const std::string& file, const std::string& text) const;
  Status Commit();  // once; the checkpoint exists only after it returns OK

 private:
  CheckpointWriter() = default;
  std::string root_, name_, tmp_;
  bool owns_tmp_ = false;  // false once committed or moved from
};

// Removes RUN_DIR/checkpoints/.tmp-* directories left by saves whose process is gone (or is this
// one), and puts back a checkpoint that such a save had moved aside (.old-*) when nothing took its
// name (else deletes it). Returns how many were removed; *restored (if given): how many put back.
int RemoveStaleCheckpointTemporaries(const std::string& run_dir, int* restored = nullptr);

// Tests only: `at_step` is called at each step of a Commit that replaces an existing checkpoint
// ("swapped"; without the exchange: "moved aside", "renamed"), so that a test can end the process
// there as a crash would; `no_exchange` makes Commit take the path of a filesystem without
// RENAME_EXCHANGE. Not thread-safe; set before any Commit runs.
struct CommitTestingHooks {
  void (*at_step)(const char* step) = nullptr;
  bool no_exchange = false;
};
void SetCommitHooksForTesting(const CommitTestingHooks& hooks);

// Retention: deletes the complete checkpoints of RUN_DIR beyond the newest `keep`, except those
// whose iteration is a multiple of `keep_every` (> 0). Incomplete ones are left for --resume to
// report. Returns the directories deleted.
std::vector<std::string> PruneCheckpoints(const std::string& run_dir, int keep, int keep_every);

}  // namespace cotrain
