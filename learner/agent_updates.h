// The threads of one update of both agents (CoTrainer::Train): which agent trains on which thread,
// the hand-off of minibatch halves between them (AgentLearner::help_slot) and, for learner ranks
// on one host, moving the last agent's thread to the rank's CPU.
#pragma once

#include <cstdint>
#include <vector>

#include "common/core/agents.h"
#include "common/rollout/fragment.h"
#include "common/util/rng.h"
#include "common/util/status.h"
#include "learner/ppo.h"
#include "learner/train_report.h"

namespace cotrain {

// What the caller decided for this update.
struct AgentUpdatePlan {
  bool train[kNumAgents] = {true, true};  // false: frozen, or skipped in this update
  bool help = false;        // train.num_threads >= 2: the agent done first helps the other
  bool with_group = false;  // learner ranks: each agent has its own channel and thread
  int cpu = -1;             // >= 0: the last agent's thread moves to this CPU (one thread a rank)
};

// Moves of the last agent's thread to AgentUpdatePlan::cpu, over the trainer's life.
struct ThreadPinning {
  int64_t pinned_updates = 0;  // updates in which it moved
  Status first_error;          // the first failure to move it (the update went on in place)
};

// Runs `learners[a]->Train(fragments[a], lr, rngs[a], fragments[1 - a])` for every agent with
// plan.train[a], writing its stats to stats[a] (others are left as they are):
// - on two threads when plan.help (the thread whose agent is done first then computes half of
//   each of the other's minibatches; with one agent to train the second thread only helps), or
//   with plan.with_group and both agents training (while one agent's thread waits for its
//   gradients' all-reduce, blocked, the other's computes; docs/cluster.md);
// - else both in turn on the calling thread.
// With plan.cpu >= 0 the thread of the agent that finishes last is moved to that CPU when the
// other is done, and the calling thread gets `caller_cpus` back afterwards if it was moved.
void RunAgentUpdates(const AgentUpdatePlan& plan, AgentLearner* const (&learners)[kNumAgents],
                     Rng (&rngs)[kNumAgents],
                     const std::vector<const AgentFragment*> (&fragments)[kNumAgents], double lr,
                     const std::vector<int>& caller_cpus, AgentTrainStats (&stats)[kNumAgents],
                     ThreadPinning* pinning);

}  // namespace cotrain
