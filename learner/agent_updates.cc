#include "learner/agent_updates.h"

#include <pthread.h>

#include <mutex>
#include <thread>

#include "common/util/cpu_affinity.h"

namespace cotrain {

void RunAgentUpdates(const AgentUpdatePlan& plan, AgentLearner* const (&learners)[kNumAgents],
                     Rng (&rngs)[kNumAgents],
                     const std::vector<const AgentFragment*> (&fragments)[kNumAgents], double lr,
                     const std::vector<int>& caller_cpus, AgentTrainStats (&stats)[kNumAgents],
                     ThreadPinning* pinning) {
  const bool(&train)[kNumAgents] = plan.train;
  const auto train_one = [&](int a) {
    stats[a] = learners[a]->Train(fragments[a], lr, rngs[a], fragments[1 - a]);
  };
  // Two agent threads when the budget has two, and with learner ranks whatever the budget: each
  // agent has its own channel, so while one agent's thread waits (blocked, not spinning) for its
  // gradients' all-reduce the other agent's thread computes. (Measured with one thread per rank,
  // configs/paper.yaml, 2 ranks on 2 vCPUs: 0.70 of the wall time of the agents in turn; against
  // one rank 0.81, where a token letting only one of the two compute at a time gave 0.93;
  // docs/cluster.md.) A rank given one thread does not help: its second agent thread is there to
  // wait, not to compute.
  if (!(plan.help ? (train[0] || train[1]) : (plan.with_group && train[0] && train[1]))) {
    for (int a = 0; a < kNumAgents; ++a) {
      if (train[a]) train_one(a);
    }
    return;
  }
  // Ranks on one host (plan.cpu): once one agent is done, the other's thread moves to the rank's
  // own CPU. Left to the scheduler, the ranks' threads of that agent, which wake each other
  // through their sockets at every minibatch, often shared one CPU while the other idled
  // (docs/cluster.md, "Ranks on one host").
  std::mutex pin_mu;
  pthread_t threads[kNumAgents] = {pthread_self(), pthread_self()};  // guarded by pin_mu
  bool done[kNumAgents] = {false, false};                            // guarded by pin_mu
  bool moved_caller = false;  // agent 0's thread, this one, was moved; guarded by pin_mu
  // A frozen agent's thread goes straight to helping (Serve of a closed slot returns at once).
  const auto train_then_help = [&](int a) {
    if (train[a]) train_one(a);
    if (plan.cpu >= 0) {
      std::lock_guard<std::mutex> lock(pin_mu);
      done[a] = true;
      if (!done[1 - a]) {
        const Status st = SetThreadCpus(threads[1 - a], {plan.cpu});
        if (st.ok()) {
          ++pinning->pinned_updates;
          moved_caller = a == 1;
        } else if (pinning->first_error.ok()) {
          pinning->first_error = st;
        }
      }
    }
    learners[a]->help_slot().Close();
    if (plan.help) learners[1 - a]->help_slot().Serve();
  };
  if (plan.help) {
    for (AgentLearner* l : learners) l->help_slot().Open();
  }
  std::unique_lock<std::mutex> starting(pin_mu);
  std::thread other([&] { train_then_help(1); });
  threads[1] = other.native_handle();
  starting.unlock();
  train_then_help(0);
  other.join();
  if (moved_caller) {  // it goes on with the driver's work, on the CPUs it had
    if (const Status st = SetThreadCpus(pthread_self(), caller_cpus);
        !st.ok() && pinning->first_error.ok()) {
      pinning->first_error = st;
    }
  }
}

}  // namespace cotrain
