// The version of the cotrain.v1 wire protocol this build speaks (HelloRequest.protocol_version),
// and the keepalive both ends of a Session stream agree on (docs/service.md, "The stream").
#pragma once

#include <cstdint>

namespace cotrain::wire {
inline constexpr uint32_t kProtocolVersion = 1;

// HTTP/2 keepalive, ms. The actor pings every kActorPingMs, also without a call in flight; the
// learner pings idle streams every kLearnerPingMs; either drops a peer whose ping is not answered
// within kPingTimeoutMs. The learner accepts pings kMinPingIntervalMs apart (below kActorPingMs,
// so that a little jitter is not punished) and never counts strikes against an actor.
inline constexpr int kActorPingMs = 5000;
inline constexpr int kLearnerPingMs = 10000;
inline constexpr int kPingTimeoutMs = 5000;
inline constexpr int kMinPingIntervalMs = 4000;
static_assert(kMinPingIntervalMs < kActorPingMs, "the learner would refuse the actor's pings");
}  // namespace cotrain::wire
