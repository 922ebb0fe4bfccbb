// The learner's gRPC service (callback API): Hello registers actors, one Session reactor per actor
// stream reads fragments into the bounded RolloutQueue and writes weight versions and Stop back.
// Torch-free: the trainer (learner_run.h) pops fragments and publishes weights through this class.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "common/config/config.h"
#include "common/rollout/fragment.h"
#include "cotrain/v1/learner.grpc.pb.h"
#include "learner/server/rollout_queue.h"
#include "learner/server/validate.h"

namespace cotrain::server {

struct ServiceOptions {
  Config config;              // the run's config; sent to actors as YAML
  std::string run_id;         // identity of this learner run
  size_t queue_capacity = 8;  // fragments
};

// Monotonic counters, readable at any time.
struct ServiceCounters {
  std::atomic<int64_t> hellos{0};                // accepted Hello calls
  std::atomic<int64_t> hellos_refused{0};
  std::atomic<int64_t> sessions_opened{0};
  std::atomic<int64_t> sessions_closed{0};       // ended cleanly by the actor or by Stop
  std::atomic<int64_t> sessions_lost{0};         // cancelled or broken (actor killed, network)
  std::atomic<int64_t> sessions_ended_early{0};  // ended before the learner's Stop (any reason)
  std::atomic<int64_t> fragments_received{0};    // accepted by validation and queued
  std::atomic<int64_t> steps_received{0};        // env steps of those
  std::atomic<int64_t> fragments_refused{0};     // refused by validation (session ended)
  std::atomic<int64_t> refused_invalid_argument{0};
  std::atomic<int64_t> refused_failed_precondition{0};
  std::atomic<int64_t> sequence_gaps{0};         // fragments missing inside a session
  std::atomic<int64_t> backpressure_waits{0};    // times a session stopped reading (queue full)
  std::atomic<int64_t> fragments_discarded{0};   // left in the queue at shutdown
  std::atomic<int64_t> fragments_after_stop{0};  // valid but arrived after Stop: not queued
};

class SessionReactor;

class LearnerService final : public cotrain::v1::Learner::CallbackService {
 public:
  explicit LearnerService(ServiceOptions options);
  ~LearnerService() override;

  // --- trainer side ---
  bool PopFragment(QueuedFragment* out, std::chrono::milliseconds timeout);
  // Makes `w` the current version and starts sending it to every session.
  void PublishWeights(const PolicyWeights& w);
  int64_t current_version() const { return current_version_.load(); }
  // The trainer is done with the fragments of `actor_id` up to `sequence` (batched without
  // completing a batch, dropped, or trained on and the new weights published): lets that actor
  // sample its next fragment (flow control, HelloReply.max_unacked_fragments).
  void Ack(const std::string& actor_id, uint64_t sequence);
  // Sends Stop to every session (and to sessions opened later) and stops queueing fragments.
  void BeginStop(const std::string& reason);
  // Ends every remaining session (after BeginStop and a grace period).
  void CancelAllSessions();
  size_t NumSessions() const;
  size_t QueueSize() const { return queue_.size(); }
  const ServiceCounters& counters() const { return counters_; }
  size_t max_message_bytes() const { return max_message_bytes_; }

  // --- gRPC side ---
  grpc::ServerUnaryReactor* Hello(grpc::CallbackServerContext* ctx,
                                  const cotrain::v1::HelloRequest* req,
                                  cotrain::v1::HelloReply* reply) override;
  grpc::ServerBidiReactor<cotrain::v1::RolloutFragment, cotrain::v1::LearnerMessage>* Session(
      grpc::CallbackServerContext* ctx) override;

 private:
  friend class SessionReactor;
  struct ActorInfo {
    std::string name;
    ExpectedShapes shapes;
    uint64_t seed = 0;
  };

  // Called by the queue after a pop: lets parked sessions retry their push.
  void OnQueueSpace();
  void Unregister(SessionReactor* r, bool lost);
  void CountRefusal(const Status& s);

  const ServiceOptions options_;
  const std::string config_yaml_;
  const size_t max_message_bytes_;
  RolloutQueue queue_;
  ServiceCounters counters_;
  std::atomic<int64_t> current_version_{-1};  // -1 until the first PublishWeights

  // One lock for all session state: the set of live reactors, their flags and the messages they
  // send. Recursive because gRPC may run a reaction inline inside a Start* call made under it.
  // Reactors are only touched under mu_ while they are in sessions_; OnDone removes them.
  mutable std::recursive_mutex mu_;
  std::map<std::string, ActorInfo> actors_;                         // guarded by mu_
  std::set<SessionReactor*> sessions_;                              // guarded by mu_
  std::vector<SessionReactor*> parked_;                             // guarded by mu_
  std::shared_ptr<const cotrain::v1::LearnerMessage> weights_msg_;  // guarded by mu_
  std::shared_ptr<const cotrain::v1::LearnerMessage> stop_msg_;     // guarded by mu_
  int next_actor_ = 0;                                              // guarded by mu_
};

// Starts a server on `listen` (HOST:PORT; port 0 picks a free one) with the limits of the config:
// max message sizes, keepalive, the health service. `*bound_port` receives the port.
std::unique_ptr<grpc::Server> StartServer(LearnerService* service, const std::string& listen,
                                          int max_message_mb, int* bound_port);

}  // namespace cotrain::server
