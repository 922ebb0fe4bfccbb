// Evaluation during training (issue 5): every `every` iterations the learner plays `episodes`
// deterministic episodes of the current observer, the P-controller observer and the random observer
// against the current target, episode i seeded seed + i.
#pragma once

#include "common/config/fields.h"

namespace cotrain {

struct EvalConfig {
  int every = 0;           // iterations between evaluations; 0 = off
  int episodes = 20;       // episodes per opponent pairing
  unsigned long long seed = 1000003;  // base seed of evaluation episodes (fixed across the run)
};

template <class V>
void VisitFields(EvalConfig& c, V& v) {
  v("every", c.every, Bounds::Closed(0, 1000000), "iterations between evaluations, 0 = off");
  v("episodes", c.episodes, Bounds::Closed(1, 100000), "episodes per pairing");
  v("seed", c.seed, Bounds::Any(), "base seed of evaluation episodes");
}

}  // namespace cotrain
