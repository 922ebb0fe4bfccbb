// Collectives among data-parallel learner ranks (cotrain-learner --world-size N): what the PPO
// update needs to keep every rank's weights identical. Torch-free; the implementation over Gloo
// is learner/gloo_group.h.
//
// Contract: the calls on one channel are matched by order across the ranks, so every rank makes
// the same sequence of calls with the same sizes, and one channel is used by one thread at a time
// (each agent's update thread has its own). An error (a peer died, hung past the timeout, or the
// sizes differ) leaves the channel unusable: the run has to stop.
#pragma once

#include <cstdint>
#include <memory>

#include "common/core/agents.h"
#include "common/util/status.h"

namespace cotrain {

// A sum over the ranks bound to one buffer of the caller's (CollectiveChannel::BindFloats):
// Run() is SumFloats on that buffer without the copies into and out of the channel's own buffers,
// for the large sums of every minibatch (configs/paper.yaml: 2 x 540 KB a call; docs/cluster.md).
class BoundSum {
 public:
  virtual ~BoundSum() = default;
  virtual Status Run() = 0;
};

class CollectiveChannel {
 public:
  virtual ~CollectiveChannel() = default;
  virtual int rank() const = 0;
  virtual int world_size() const = 0;
  // Element-wise sum over the ranks, in place: afterwards every rank holds the same sums.
  virtual Status SumFloats(float* data, int64_t n) = 0;
  virtual Status SumDoubles(double* data, int64_t n) = 0;
  // A BoundSum of data[0, n): made in the same order on every rank, as the calls are; `data` must
  // outlive it. Its Run()s are calls on this channel, with the same contract.
  virtual std::unique_ptr<BoundSum> BindFloats(float* data, int64_t n) = 0;
  // Rank 0's values to every rank, in place.
  virtual Status BroadcastFloats(float* data, int64_t n) = 0;
  virtual Status BroadcastDoubles(double* data, int64_t n) = 0;
  // Wall time spent inside this channel's calls so far, s (waiting for peers included).
  virtual double seconds() const = 0;
};

// One rank's view of the group: a channel per agent (its update thread) and one for the
// trainer's own per-iteration exchange.
struct LearnerGroup {
  std::unique_ptr<CollectiveChannel> agents[kNumAgents];
  std::unique_ptr<CollectiveChannel> control;
  // For ranks sharing a host's cores (GroupOptions::cpu): the CPU that, in each update, the
  // thread of the agent still training keeps once the other agent is done; -1: none.
  int cpu = -1;
  int rank() const { return control->rank(); }
  int world_size() const { return control->world_size(); }
  double seconds() const {
    double s = control->seconds();
    for (const auto& a : agents) s += a->seconds();
    return s;
  }
};

}  // namespace cotrain
