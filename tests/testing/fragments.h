// Fragment builders shared by the tests: well-formed fragments of constant contents, to be
// changed field by field by a test that needs something else, and fragments whose every array
// holds values found nowhere else, for round trips. Both size the arrays by VisitArrays, so an
// array added there is filled here too.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "common/rollout/fragment.h"

namespace cotrain::testing {

// UniformFragment's value of an array by name; any other array is zeros.
struct UniformValue {
  const char* name;
  float value;
};
inline constexpr UniformValue kUniformValues[] = {
    {"obs", 0.1f}, {"logp", -1.0f}, {"log_std", -0.5f}, {"rewards", 0.5f}, {"last_obs", 0.2f}};

// A fragment of `envs` copies x `length` steps for both agents, acted by weights `version`: every
// observation 0.1, action 0, log-prob -1, mean 0, log-std -0.5, reward 0.5, last observation 0.2,
// no step terminated or truncated (so no truncated_obs), every step trainable (trainable empty),
// no episodes. Any other array is zeros.
inline Fragment UniformFragment(int envs, int length, int64_t version) {
  Fragment f;
  f.policy_version = version;
  for (int a = 0; a < kNumAgents; ++a) {
    AgentFragment& g = f.agents[a];
    g.agent = static_cast<AgentId>(a);
    g.num_envs = envs;
    g.length = length;
    g.obs_dim = ObsDim(g.agent);
    const ArrayDims dims = DimsOf(g);  // no truncated step
    VisitArrays(g, [&](const char* name, auto& values, const ArrayShape& shape, const char*) {
      float value = 0.0f;
      for (const UniformValue& v : kUniformValues) {
        if (std::strcmp(v.name, name) == 0) value = v.value;
      }
      values.assign(shape.optional ? 0 : shape.Count(dims), value);
    });
  }
  return f;
}

// UniformFragment's shape with every array of VisitArrays filled with a sequence that no other
// array (of either agent) holds: array k of agent a, value i, is 1000 * (16 * a + k + 1) + i for
// floats (i < 1000) and (16 * a + k + i) mod 251 for flags. truncated_obs has `truncated_rows`
// rows whatever the flags say: for conversion only, not a fragment ValidateFragment accepts.
inline Fragment DistinctFragment(int envs, int length, size_t truncated_rows = 2) {
  Fragment f = UniformFragment(envs, length, 3);
  for (int a = 0; a < kNumAgents; ++a) {
    AgentFragment& g = f.agents[a];
    ArrayDims dims = DimsOf(g);
    dims.truncated_steps = truncated_rows;
    int k = 0;
    VisitArrays(g, [&](const char*, auto& values, const ArrayShape& shape, const char*) {
      values.resize(shape.Count(dims));
      const int salt = 16 * a + k++;
      using T = typename std::decay_t<decltype(values)>::value_type;
      for (size_t i = 0; i < values.size(); ++i) {
        if constexpr (std::is_same_v<T, float>) {
          values[i] = static_cast<float>(1000 * (salt + 1) + i);
        } else {
          values[i] = static_cast<T>((salt + i) % 251);
        }
      }
    });
  }
  return f;
}

}  // namespace cotrain::testing
