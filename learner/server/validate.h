// Validation at the learner's edge: every message a client sends is checked here, before it is
// converted or queued. Pure functions of the message and what the learner expects, so they are
// unit-testable without a server. A refusal is INVALID_ARGUMENT (malformed content) or
// FAILED_PRECONDITION (wrong protocol version, unknown actor) with a message naming the problem.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "common/config/config.h"
#include "common/util/status.h"
#include "cotrain/v1/learner.pb.h"
#include "proto/wire/protocol.h"

namespace grpc {
class Status;
}

namespace cotrain::server {

using wire::kProtocolVersion;
// Largest E an actor may announce (memory bound per fragment together with max_message_mb).
inline constexpr int kMaxEnvsPerActor = 65536;

// What the learner accepts from one actor.
struct ExpectedShapes {
  int num_envs = 0;               // E announced in Hello
  int fragment_length = 0;        // L of the config
  int obs_dim[2] = {0, 0};        // per agent
  int max_episode_steps = 0;      // an episode's length is at most this
  int fixed_members[2] = {0, 0};  // per agent: its fixed opponent-pool members (pool.fixed_*)
};

ExpectedShapes ShapesFor(const Config& config, int num_envs);

// Checks a Hello: protocol version (FAILED_PRECONDITION), num_envs range, and that one fragment of
// this actor fits into max_message_bytes (INVALID_ARGUMENT).
Status ValidateHello(const cotrain::v1::HelloRequest& m, const Config& config,
                     size_t max_message_bytes);

// Checks one fragment. `expected` is the sending actor's registration, nullptr when its actor_id is
// unknown (FAILED_PRECONDITION). `current_version` is the learner's weight version: a fragment
// cannot have been acted by a newer one. Checks counts, shapes, flags, finite numbers and sizes.
Status ValidateFragment(const cotrain::v1::RolloutFragment& m, const ExpectedShapes* expected,
                        int64_t current_version, size_t max_message_bytes);

// Bytes of a serialised fragment of this shape (upper estimate, for size checks).
size_t FragmentBytesEstimate(const ExpectedShapes& s);

grpc::Status ToGrpc(const Status& s);

}  // namespace cotrain::server
