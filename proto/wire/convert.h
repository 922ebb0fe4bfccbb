// Copies between the wire messages of cotrain.v1 and the torch-free types of common/rollout.
// No validation here: the learner validates a message (learner/server/validate.h) before it calls
// FromProto; the actor trusts what its own Sampler produced.
#pragma once

#include <cstdint>
#include <string>
#include <type_traits>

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

// The wire field of the fragment array `name` (VisitArrays) in one agent's message: a repeated
// float field for a float array, a bytes field for a flag array. nullptr when the wire has no
// such field, a bug in convert.cc's table that the conversion round-trip test catches.
const google::protobuf::RepeatedField<float>* WireFloats(const cotrain::v1::AgentArrays& m,
                                                         const char* name);
const std::string* WireBytes(const cotrain::v1::AgentArrays& m, const char* name);

// Calls v(name, shape, values) for every array of VisitArrays, in its order, with `values` its
// wire field in `m` as WireFloats or WireBytes gives it (a pointer, nullptr if absent).
template <class V>
void VisitWireArrays(const cotrain::v1::AgentArrays& m, V&& v) {
  static const AgentFragment kNoValues;  // only the names and shapes are visited
  VisitArrays(kNoValues, [&](const char* name, const auto& values, const ArrayShape& shape,
                             const char* /*help*/) {
    using T = typename std::decay_t<decltype(values)>::value_type;
    if constexpr (std::is_same_v<T, float>) {
      v(name, shape, WireFloats(m, name));
    } else {
      v(name, shape, WireBytes(m, name));
    }
  });
}

}  // namespace cotrain::wire
