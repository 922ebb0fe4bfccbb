// Evaluation during training: every `every` iterations the learner plays `episodes`
// deterministic episodes of the current observer, the P-controller observer and the random observer
// against the current target, episode i seeded seed + i (learner/eval/periodic_evaluator.h).
#pragma once

#include "common/config/fields.h"

namespace cotrain {

struct EvalConfig {
  int every = 0;                      // iterations between evaluations; 0 = off
  int episodes = 20;                  // episodes per opponent pairing
  unsigned long long seed = 1000003;  // base seed of evaluation episodes (fixed across the run)
  int num_envs = 64;  // environment copies stepped together (does not change the numbers);
                      // >= episodes plays all of a pairing's episodes in one round
};

template <class V>
void VisitFields(EvalConfig& c, V& v) {
  v("every", c.every, Bounds::Closed(0, 1000000), "iterations between evaluations, 0 = off");
  v("episodes", c.episodes, Bounds::Closed(1, 100000), "episodes per pairing");
  v("seed", c.seed, Bounds::Any(), "base seed of evaluation episodes");
  v("num_envs", c.num_envs, Bounds::Closed(1, 4096),
    "environment copies stepped together in an evaluation (results do not depend on it)");
}

}  // namespace cotrain
