// The learner ranks' group over Gloo (the collective library LibTorch's c10d uses), with the
// rendezvous on LibTorch's c10d::TCPStore served by rank 0. Gloo's all-reduce algorithms are
// called directly (for two ranks one exchange straight from the caller's buffer, TwoRankSum in
// gloo_group.cc; halving-doubling from three on: both give every rank the same bits), with their
// TCP pairs in synchronous mode (the calling thread reads its socket; no polling thread): on this
// machine ~60 us for a 64x64 agent's 9.5k gradients, where c10d::ProcessGroupGloo's queue takes
// ~2.3 ms (`cotrain bench allreduce`; docs/cluster.md).
#pragma once

#include <memory>
#include <string>

#include "common/util/host_port.h"
#include "common/util/status.h"
#include "learner/collective.h"

namespace cotrain {

struct GroupOptions {
  int world_size = 1;      // learner ranks in the group
  int rank = 0;            // this rank, 0 .. world_size - 1; rank 0 serves the rendezvous
  std::string rendezvous;  // HOST:PORT of rank 0's rendezvous store
  // Address other ranks reach this one's Gloo connections at; "" = 127.0.0.1 when the rendezvous
  // host is a loopback address, else this machine's host name.
  std::string host;
  // A collective that gets no answer from a peer within this long fails, and so does a
  // rendezvous in which not every rank showed up, s.
  double timeout_s = 120.0;
  // --rank-cpu, for ranks sharing a host (LearnerGroup::cpu): one of the CPUs this process may
  // use; -1: none.
  int cpu = -1;
};

// Checks the options (InvalidArgument naming the flag), meets every other rank at the
// rendezvous (Unavailable when they do not come within timeout_s) and connects the channels.
Result<std::unique_ptr<LearnerGroup>> ConnectLearnerGroup(const GroupOptions& options);

// A loopback TCP port that was free a moment ago, -1 if none could be bound: for groups of
// threads or local processes (tests, `cotrain bench allreduce`). The rendezvous store cannot
// report a port it picked itself, so this is the one place that asks the kernel and lets go.
int FreeLoopbackPort();

// --rendezvous: HOST:PORT by the one rule of every address flag (common/util/host_port.h), with
// a host and a port of 1-65535 (rank 0's store cannot serve on "any" or port 0). InvalidArgument
// naming the flag otherwise.
Result<HostPort> ParseRendezvous(const std::string& addr);

}  // namespace cotrain
