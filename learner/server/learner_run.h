// The cotrain-learner process as a function: serves cotrain.v1, trains with CoTrainer (the one
// training loop, learner/co_trainer.h) whenever train_batch_size env steps are assembled, publishes
// every new weight version, logs progress and metrics, checkpoints, exports at the step budget and
// stops the actors. In-process callable for tests.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>

#include "common/config/config.h"
#include "learner/gloo_group.h"
#include "proto/wire/security.h"

namespace cotrain::server {

struct LearnerOptions {
  Config config;
  std::string listen = "127.0.0.1:0";  // HOST:PORT; port 0 picks a free port
  std::string run_dir;                 // checkpoints, metrics.csv, export/
  // Continue from the newest loadable checkpoint of run_dir (newer partial or corrupt ones are
  // skipped with a warning); an error (exit 1) when there is none.
  bool resume = false;
  const std::atomic<bool>* stop = nullptr;     // SIGINT/SIGTERM: checkpoint, stop actors, return 0
  std::function<void(int port)> on_listening;  // called once the server is up
  // After Stop, keep serving up to this long, s: open sessions close, and late actors (a Hello
  // or a Session arriving now) are told the run finished. Ends early once every actor registered
  // in this run has received Stop and closed its stream (LearnerService::AllActorsStopped).
  double stop_grace_s = 3.0;
  wire::ServerSecurity
      security;             // TLS certificate and token (LoadServerSecurity); empty = plaintext
  bool insecure = false;    // allow a non-loopback listen address without TLS and a token
  std::string health_addr;  // HOST:PORT of a plaintext health-only server; "" = none
  // HOST:PORT of a plaintext HTTP server of Prometheus metrics on GET /metrics (read-only
  // figures of the run; docs/metrics.md); "" = none. Port 0 picks a free port.
  std::string metrics_addr;
  std::function<void(int port)> on_metrics_listening;  // called once the metrics server is up
  bool quiet = false;                                  // no progress lines on stdout (tests)
  // Once listening, write the bound port (decimal, one line) to this file, atomically; "" = none.
  // With --listen HOST:0 this is how a launcher learns the port without racing for a free one.
  std::string port_file;
  // Start training (and counting the budget) only once this many actors have registered; the
  // fragments of earlier ones wait in the queue. 0 = at once.
  int wait_for_actors = 0;
  // Testing only (--debug-train-delay-ms): sleep this long after every training iteration, to
  // make a slow learner for the backpressure and memory tests, ms.
  int debug_train_delay_ms = 0;
  // Data-parallel learner ranks (docs/cluster.md, "Learner ranks"): world_size >= 2 meets the
  // other ranks at group.rendezvous before training. 1 (the default): one learner.
  GroupOptions group;
  int verify_every = 10;  // iterations between checks that the ranks' weights are identical
};

// Totals of one run; every env step received is exactly one of trained, dropped_lag, unused.
struct LearnerSummary {
  int64_t iterations = 0;      // training iterations of this process (not counting a resumed run)
  int64_t version = 0;         // final weight version
  int64_t steps_received = 0;  // env steps taken off the queue by the trainer
  int64_t steps_trained = 0;   // env steps that went into a training batch
  int64_t steps_dropped_lag = 0;  // env steps of fragments older than max_policy_lag
  int64_t steps_unused = 0;       // env steps received but neither trained nor dropped (left over)
  int64_t fragments_queued = 0;   // accepted at the edge (= received + discarded)
  int64_t fragments_discarded = 0;  // still queued at the stop, never taken off
  int64_t fragments_received = 0;   // taken off the queue by the trainer
  int64_t fragments_trained = 0;
  int64_t fragments_dropped_lag = 0;
  int64_t fragments_unused = 0;
  int64_t fragments_refused = 0;
  int64_t sessions_lost = 0;
  int64_t sessions_ended_early = 0;   // actor sessions that ended before the Stop (killed, ...)
  int64_t total_trained_steps = 0;    // including a resumed run's earlier steps
  int64_t calls_unauthenticated = 0;  // Hello/Session calls refused for a missing or wrong token
  int64_t hellos_after_stop = 0;      // late actors told at Hello that the run had finished
  bool budget_reached = false;
  bool exported = false;
};

// Returns the process exit code: 0 on the budget or on *stop, 1 on an error (logged).
int RunLearner(const LearnerOptions& options, LearnerSummary* summary = nullptr);

}  // namespace cotrain::server
