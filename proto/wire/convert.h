// Copies between the wire messages of cotrain.v1 and the torch-free types of common/rollout.
// No validation here: the learner validates a message (learner/server/validate.h) before it calls
// FromProto; the actor trusts what its own Sampler produced.
#pragma once

#include <cstdint>
#include <string>

#include "common/rollout/fragment.h"
#include "common/rollout/weights.h"
#include "cotrain/v1/learner.pb.h"

namespace cotrain::wire {

void ToProto(const Fragment& f, const std::string& actor_id, uint64_t sequence,
             cotrain::v1::RolloutFragment* out);
// Expects a message accepted by ValidateFragment.
Fragment FromProto(const cotrain::v1::RolloutFragment& m);

void ToProto(const PolicyWeights& w, cotrain::v1::WeightsUpdate* out);
PolicyWeights FromProto(const cotrain::v1::WeightsUpdate& m);

}  // namespace cotrain::wire
