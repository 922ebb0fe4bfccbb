// What one training iteration reports (CoTrainer::Train) and the counters a run keeps, as plain
// data without LibTorch: the metrics row, the periodic evaluation and the learning-health checks
// read these without depending on the trainer.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "common/core/agents.h"
#include "common/nn/checkpoint_layout.h"
#include "common/util/status.h"

namespace cotrain {

// One agent's PPO update of one train batch (AgentLearner::Train).
struct AgentTrainStats {
  double policy_loss = 0.0;    // mean over minibatches of -mean(clipped surrogate)
  double vf_loss = 0.0;        // mean clipped squared value error (before vf_loss_coeff)
  double kl = 0.0;             // mean KL(behaviour || current) over minibatches
  double kl_coeff = 0.0;       // coefficient after this batch's update of it
  double entropy = 0.0;        // mean policy entropy
  double explained_var = 0.0;  // of the value targets by the pre-update value function
  // The same over the rows of episodes in which both agents played their latest policies (no
  // opponent-pool member on the other side); NaN when the batch has none. Equal to
  // explained_var without a pool.
  double explained_var_latest = std::numeric_limits<double>::quiet_NaN();
  double grad_norm = 0.0;  // mean global gradient norm (before clipping)
  // Learning health, of the pre-update networks on (up to 2048 rows of) the train batch:
  double policy_std = 0.0;            // mean action std exp(log_std) (after the cap)
  double std_capped = 0.0;            // share of rows whose log-std is held at model.log_std_max
  std::vector<double> pi_saturation;  // per policy hidden layer: share of tanh units |h| > 0.99
  std::vector<double> vf_saturation;  // per value hidden layer: the same
  // The critic's value-target statistics after this batch (ppo.value_normalization; 0 and 1
  // when off).
  double value_mean = 0.0;
  double value_std = 1.0;
  // Rows trained on: this agent's trainable steps in the batch, all ranks' (fewer than the
  // batch's env steps when opponent-pool members played this agent in some episodes).
  int64_t rows = 0;
};

// The episodes of one train batch against one fixed opponent-pool member.
struct FixedMemberEpisodes {
  AgentId agent = AgentId::kTarget;  // the member's agent (the other one learned)
  int index = 0;                     // in pool.fixed_observers / pool.fixed_targets
  int64_t episodes = 0;
  double observer_return_sum = 0.0;
};

struct TrainReport {
  AgentTrainStats agents[kNumAgents];
  bool trained[kNumAgents] = {false, false};  // the agent was updated (not frozen, batch not empty)
  int64_t trained_steps = 0;                  // env steps (samples per agent) in this batch
  int64_t version = 0;                        // version after the update
  double seconds = 0.0;                       // wall time of the update
  int64_t pool_episodes = 0;  // opponent-pool episodes in this batch (snapshots and fixed members)
  // One entry per fixed member of the config (observers' first), with this batch's episodes.
  std::vector<FixedMemberEpisodes> fixed_members;
  bool pool_snapshot = false;  // a snapshot of both agents was taken after this update
  // With learner ranks: a collective failed (the run cannot go on; no update happened unless
  // it failed mid-update, and then this rank's weights are no longer the group's) ...
  Status status;
  // ... or another rank announced that it stops (CoTrainer::AnnounceStop): nothing was trained;
  // peer_failed: it stops on an error of its own (logged there), not at a stop.
  bool peer_stopped = false;
  bool peer_failed = false;
  int64_t local_steps = 0;  // env steps of this rank's batch (trained_steps: of all ranks')
};

}  // namespace cotrain
