// The training loop's learning half: PPO updates of both agents from sample batches,
// versioned weights for the samplers, checkpoints and export. Used in-process by
// `cotrain train-local` and by the cotrain-learner process; no networking here.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/config/config.h"
#include "common/rollout/fragment.h"
#include "common/rollout/weights.h"
#include "common/util/rng.h"
#include "common/util/status.h"
#include "learner/agent_updates.h"
#include "learner/checkpoint.h"
#include "learner/collective.h"
#include "learner/opponent_pool.h"
#include "learner/ppo.h"
#include "learner/train_report.h"

namespace cotrain {

class CoTrainer {
 public:
  explicit CoTrainer(const Config& config);
  ~CoTrainer();

  // One PPO update of both agents on every fragment of `batch` (independent models, optimizers
  // and statistics; on two threads when config.train.num_threads >= 2). Increments version() and
  // the counters. The learning rate follows the linear schedule when ppo.lr_anneal is set.
  // With pool.enabled, the batch's opponent-pool episodes score their snapshots first, steps an
  // agent played as a snapshot are left out of its loss (AgentFragment::trainable), and every
  // pool.snapshot_every iterations the updated policies join the pool.
  TrainReport Train(const std::vector<Fragment>& batch);

  // Data-parallel learner ranks (cotrain-learner --world-size N): every Train exchanges the
  // ranks' step counts first, each agent's update takes its statistics and averaged gradients
  // over the group (AgentLearner::set_channel), and the counters advance by all ranks' steps, so
  // every rank holds the same weights, counters and learning rate. nullptr: this trainer alone.
  // Not owned; must outlive the trainer.
  // With group->cpu >= 0 and one thread per rank, the thread of the agent that finishes its
  // update last is moved to that CPU when the other agent's is done, and the calling thread gets
  // the CPUs it had at SetGroup back after each Train.
  void SetGroup(LearnerGroup* group);
  LearnerGroup* group() const { return group_; }
  // The CPU the last agent's thread moves to in each update: group->cpu with one thread per
  // rank; -1 without a group or CPU, and with train.num_threads >= 2, where the agent done first
  // helps the other instead.
  int pinned_cpu() const {
    return group_ != nullptr && config_.train.num_threads < 2 ? group_->cpu : -1;
  }
  // Updates in which the last agent's thread was moved to pinned_cpu(), and the first failure to
  // move it (the update goes on where the thread was).
  int64_t pinned_updates() const { return pinning_.pinned_updates; }
  const Status& pin_error() const { return pinning_.first_error; }
  // Makes every rank's trainer rank 0's: checks that the configs agree (FailedPrecondition
  // naming the ranks that differ), then copies rank 0's weights, Adam state, KL coefficients,
  // value statistics, counters and version to the others. Every rank calls it once, after rank 0
  // has resumed (or not). The opponent pool stays each rank's own.
  Status SyncFromRankZero();
  // Compares checksums of both agents' weights with rank 0's; FailedPrecondition naming the
  // ranks whose weights differ.
  Status VerifyIdenticalWeights();
  // This rank stops (`failed`: on an error of its own): the others' next Train returns with
  // peer_stopped (and peer_failed) set, and nothing trained.
  Status AnnounceStop(bool failed = false);

  // Inference weights of both policies, at version(), with the pool's entries
  // (PolicyWeights::pool).
  PolicyWeights Weights() const;
  int64_t version() const { return version_; }
  Counters& counters() { return counters_; }
  const Counters& counters() const { return counters_; }
  const OpponentPool& pool() const { return pool_; }
  const Config& config() const { return config_; }
  double CurrentLr() const;

  // RUN_DIR/checkpoints/ckpt-<iteration>/ (learner/checkpoint.h) written atomically (temporary
  // directory, fsync, marker with the file sizes last, rename).
  Status SaveCheckpoint(const std::string& run_dir, const RunCounters& extra = {}) const;
  // Restores models, optimizers, KL coefficients, counters, version, RNG state and the opponent
  // pool (a checkpoint without one, e.g. of a run without the pool, leaves it empty); `extra` (if
  // given) receives the saved extra counters (empty for a checkpoint without any). Rejects a
  // partial or corrupt checkpoint (DataLoss) or one whose model config differs from this
  // trainer's (FailedPrecondition); on any error this trainer is unchanged.
  Status LoadCheckpoint(const std::string& ckpt_dir, RunCounters* extra = nullptr);
  // out_dir/observer.pt and out_dir/target.pt (docs/model.md, section 12).
  Status Export(const std::string& out_dir) const;

  AgentLearner& learner(AgentId a) { return *learners_[static_cast<int>(a)]; }
  const AgentLearner& learner(AgentId a) const { return *learners_[static_cast<int>(a)]; }

 private:
  // Weights() without the pool: what a snapshot keeps.
  PolicyWeights LatestWeights() const;
  // Train's first step: each agent's fragments of `batch`, the batch's steps, episodes, stale
  // fragments and fixed-member episodes counted into r and the counters, its pool episodes
  // scored.
  void TallyBatch(const std::vector<Fragment>& batch,
                  std::vector<const AgentFragment*> (*frags)[kNumAgents], TrainReport* r);

  Config config_;
  std::unique_ptr<AgentLearner> learners_[kNumAgents];
  Rng rngs_[kNumAgents];
  int64_t version_ = 0;
  Counters counters_;
  OpponentPool pool_;
  LearnerGroup* group_ = nullptr;
  std::vector<int> cpus_;  // the calling thread's CPUs at SetGroup
  ThreadPinning pinning_;
  // The per-iteration exchange, summed over the ranks: env steps and fragments of each rank's
  // batch, and how many ranks stop (AnnounceStop).
  enum ExchangeSlot {
    kExchangeSteps,
    kExchangeFragments,
    kExchangeStops,
    kExchangeFailures,
    kExchangeSlots
  };
  Status ExchangeIteration(double* counts);
};

}  // namespace cotrain
