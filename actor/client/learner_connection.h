// The actor's way to a learner: the addresses it may feed (home first, then the other ranks'),
// the channel to the one in use, and Hello with retry, backoff, failover and give-up. What the
// actor does once connected (the Session stream) is actor_client.cc's.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "actor/client/actor_client.h"
#include "actor/client/session_stream.h"
#include "cotrain/v1/learner.grpc.pb.h"

namespace cotrain::actor {

// A refusal of the message itself (learner.proto: INVALID_ARGUMENT, FAILED_PRECONDITION): the same
// actor would be refused again, so the actor ends instead of retrying.
bool IsRefusal(const grpc::Status& st);

// True once *o.stop is set (never without a stop flag).
bool Stopped(const ActorOptions& o);

class LearnerConnection {
 public:
  // `o` (with its name set) outlives the connection. Starts at the home address, o.learner.
  explicit LearnerConnection(const ActorOptions& o);

  // Calls Hello until a learner answers (*reply filled, nullopt), waiting 0.1 s, 0.2 s, ... up to
  // o.max_backoff_s between attempts and moving to the next address after o.failover_s without
  // an answer. Returns an exit code instead (logged) when the actor is to end: kExitOk when
  // stopped, kExitGaveUp after o.give_up_s, kExitUnauthenticated, kExitTlsFailed or kExitRefused
  // for a failure that retrying cannot fix.
  std::optional<int> Connect(cotrain::v1::HelloReply* reply);

  // After a broken session: back to the home address (a restarted group wants its actors back)
  // and a pause of 0.1 s (shorter when stopped) before the next Connect.
  void AfterBrokenSession();

  // The address in use and its stub (valid until the next Connect or AfterBrokenSession).
  const std::string& address() const { return addresses_[current_]; }
  cotrain::v1::Learner::Stub* stub() const { return stub_.get(); }

  // The metadata every call carries: the token's, if any.
  SessionStream::Metadata CallMetadata() const;

 private:
  using Clock = std::chrono::steady_clock;

  void UseAddress(size_t index);
  void MaybeFailOver(Clock::time_point* unreachable_since);
  double RemainingS(Clock::time_point since) const;
  grpc::Status HelloWithReason(cotrain::v1::HelloReply* reply);
  grpc::Status Hello(cotrain::v1::HelloReply* reply, bool wait_for_ready);
  std::optional<int> FinalHelloFailure(const grpc::Status& st) const;
  bool GaveUp(Clock::time_point unconnected_since) const;

  const ActorOptions& o_;
  std::vector<std::string> addresses_;  // home first, then o_.other_learners
  size_t current_ = 0;                  // index into addresses_ of the stub's learner
  std::unique_ptr<cotrain::v1::Learner::Stub> stub_;
  // The longest the next Hello may take, s (what is left of give_up_s; infinity without it).
  double call_cap_s_ = std::numeric_limits<double>::infinity();
};

}  // namespace cotrain::actor
