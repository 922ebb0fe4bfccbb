// What the learner service and its per-actor stream reactors share: the registered actors, the
// live sessions, the bounded fragment queue, the messages to send (weights, Stop) and the
// counters, under one lock. The service (service.h) calls the trainer-side and Hello methods; a
// Session reactor implements SessionPeer and calls the *Locked methods with the lock held. Neither
// side touches the other's members: this class is the whole contract between them.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "common/util/status.h"
#include "cotrain/v1/learner.pb.h"
#include "learner/server/rollout_queue.h"
#include "learner/server/validate.h"

namespace cotrain::server {

// Monotonic counters, readable at any time.
struct ServiceCounters {
  std::atomic<int64_t> hellos{0};  // accepted Hello calls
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
  std::atomic<int64_t> sequence_gaps{0};          // fragments missing inside a session
  std::atomic<int64_t> backpressure_waits{0};     // times a session stopped reading (queue full)
  std::atomic<int64_t> fragments_discarded{0};    // left in the queue at shutdown
  std::atomic<int64_t> fragments_after_stop{0};   // valid but arrived after Stop: not queued
  std::atomic<int64_t> calls_unauthenticated{0};  // Hello/Session refused for a missing/wrong token
  std::atomic<int64_t> hellos_after_stop{0};      // Hello answered "run finished" (after Stop)
};

// One actor stream as the hub sees it. Every method is called with the hub's lock held, from a
// trainer thread or from gRPC's, so it must not block.
class SessionPeer {
 public:
  virtual ~SessionPeer() = default;
  // A newer weights version, an acknowledgement or Stop may be waiting to be written.
  virtual void WriteNextLocked() = 0;
  // The queue has room again: retry the push this session is parked on.
  virtual void RetryPushLocked() = 0;
  // Stop began while this session was parked: discard its pending fragment, keep reading.
  virtual void DrainLocked() = 0;
  // The trainer is done with this actor's fragments up to `sequence`.
  virtual void AckLocked(uint64_t sequence) = 0;
  // Ends the stream with `status` (once; later calls do nothing).
  virtual void FinishLocked(const grpc::Status& status) = 0;
  virtual const std::string& actor_id() const = 0;
  virtual bool stop_delivered() const = 0;  // Stop was written to the transport
};

struct ActorInfo {
  std::string name;
  ExpectedShapes shapes;
  uint64_t seed = 0;
  bool stopped = false;  // Stop was delivered on one of its sessions, which then ended
};

class SessionHub {
 public:
  explicit SessionHub(size_t queue_capacity);

  // The lock every *Locked method expects to be held. Recursive, because gRPC may run a reaction
  // inline inside a Start* call made under it.
  std::unique_lock<std::recursive_mutex> Lock() const {
    return std::unique_lock<std::recursive_mutex>(mu_);
  }

  // --- trainer side (each takes the lock) ---
  bool PopFragment(QueuedFragment* out, std::chrono::milliseconds timeout) {
    return queue_.PopFor(out, timeout);
  }
  // Makes `msg` (a weights message of `version`) current and asks every session to send it.
  void PublishWeights(std::shared_ptr<const cotrain::v1::LearnerMessage> msg, int64_t version);
  void Ack(const std::string& actor_id, uint64_t sequence);
  // Closes the queue (its fragments are counted as discarded), drains parked sessions and asks
  // every session to send `msg` (a Stop). Later calls do nothing.
  void BeginStop(std::shared_ptr<const cotrain::v1::LearnerMessage> msg);
  void CancelAllSessions(const grpc::Status& status);
  size_t NumSessions() const;
  size_t NumRegisteredActors() const;
  bool AllActorsStopped() const;  // see LearnerService::AllActorsStopped
  size_t QueueSize() const { return queue_.size(); }
  int64_t current_version() const { return current_version_.load(); }
  ServiceCounters& counters() { return counters_; }
  const ServiceCounters& counters() const { return counters_; }

  // --- Hello ---
  // Registers an actor and returns its id ("actor-<n>"), or std::nullopt after BeginStop, with
  // `*stop_reason` set to the Stop message's reason.
  std::optional<std::string> RegisterActor(ActorInfo info, std::string* stop_reason);

  // --- a session reactor, with Lock() held ---
  void OpenLocked(SessionPeer* peer);
  // The registered shapes of `actor_id`; false when that actor is unknown (not from this run).
  bool ActorShapesLocked(const std::string& actor_id, ExpectedShapes* shapes) const;
  bool StoppingLocked() const { return stop_msg_ != nullptr; }
  // kQueued: `*fragment` was moved into the queue. kParked: the queue is full; `peer` is called
  // back through RetryPushLocked when it has room (a backpressure wait is counted unless
  // `already_parked`). kStopping: after BeginStop; `*fragment` is left as it was.
  enum class PushOutcome { kQueued, kParked, kStopping };
  PushOutcome PushLocked(SessionPeer* peer, QueuedFragment* fragment, bool already_parked);
  // The next message for a session that has sent weights up to `sent_version`: Stop if the run
  // is stopping (then *is_stop is true), else the current weights when newer, else null.
  std::shared_ptr<const cotrain::v1::LearnerMessage> NextMessageLocked(int64_t sent_version,
                                                                       bool* is_stop) const;
  // The session has ended (its reactor is about to be deleted); `lost` when cancelled or broken.
  // Takes the lock itself.
  void Close(SessionPeer* peer, bool lost);

  // --- counting (lock-free) ---
  void CountRefusal(const Status& s);       // a fragment refused by validation
  void CountHelloRefusal(const Status& s);  // a Hello refused by validation
  void CountSequenceGap(uint64_t missing) { counters_.sequence_gaps += missing; }
  void CountAfterStop() { counters_.fragments_after_stop++; }

 private:
  // Called by the queue after a pop: lets parked sessions retry their push.
  void OnQueueSpace();
  void CountRefusedCode(const Status& s);

  RolloutQueue queue_;
  ServiceCounters counters_;
  std::atomic<int64_t> current_version_{-1};  // -1 until the first PublishWeights

  // One lock for all session state. Peers are only touched under mu_ while they are in
  // sessions_; Close removes them.
  mutable std::recursive_mutex mu_;
  std::map<std::string, ActorInfo> actors_;                         // guarded by mu_
  std::set<SessionPeer*> sessions_;                                 // guarded by mu_
  std::vector<SessionPeer*> parked_;                                // guarded by mu_
  std::shared_ptr<const cotrain::v1::LearnerMessage> weights_msg_;  // guarded by mu_
  std::shared_ptr<const cotrain::v1::LearnerMessage> stop_msg_;     // guarded by mu_
  int next_actor_ = 0;                                              // guarded by mu_
};

}  // namespace cotrain::server
