// Plays fixed numbers of episodes of an observer policy against a target policy and aggregates
// them (docs/model.md, section 11). Episode i is seeded with seed + i, whatever the number of
// parallel copies.
#pragma once

#include <cstdint>
#include <vector>

#include "common/env/tracking_env.h"
#include "common/policy/policy.h"

namespace cotrain {

// Mean and 2 sigma (population standard deviation, numpy's default ddof = 0) of a sample.
struct MeanTwoSigma {
  double mean = 0.0;
  double two_sigma = 0.0;
};
MeanTwoSigma Summarize(const std::vector<double>& values);

struct CellResult {
  int episodes = 0;
  MeanTwoSigma observer_return;
  MeanTwoSigma ospa;
  double length_mean = 0.0;
  std::vector<EpisodeStats> per_episode;  // in episode order
};

// Plays `episodes` episodes on `num_envs` copies in lock step. Deterministic for a given seed.
CellResult Evaluate(Policy& observer, Policy& target, const EnvConfig& env, int episodes,
                    uint64_t seed, int num_envs = 16);

// Each observer against the same target, every pairing exactly as Evaluate(observer, target,
// env, episodes, seed, num_envs) would play it (its own copies, episode i seeded seed + i), but
// stepped together so that `target` acts once per step on all pairings' rows: a periodic
// evaluation of three observers costs one batched target inference per step instead of three.
// Returns one result per observer, in order. Non-null observers only.
std::vector<CellResult> EvaluateObservers(const std::vector<Policy*>& observers, Policy& target,
                                          const EnvConfig& env, int episodes, uint64_t seed,
                                          int num_envs = 16);

}  // namespace cotrain
