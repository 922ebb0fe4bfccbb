// The command-line flags that override a config's run keys, declared and applied the same way by
// every command that trains (cotrain-learner, `cotrain train-local`): --steps (train.total_steps,
// env steps) and --seed (seed).
#pragma once

#include <CLI/CLI.hpp>

#include "common/config/config.h"
#include "common/util/cli.h"

namespace cotrain {

struct RunOverrides {
  long long steps = 0;          // --steps, when steps_opt was given
  unsigned long long seed = 0;  // --seed, when seed_opt was given
  CLI::Option* steps_opt = nullptr;
  CLI::Option* seed_opt = nullptr;
};

// Declares --steps and --seed on `app`, parsed into *o (which outlives the parse).
inline void AddRunOverrideFlags(CLI::App* app, RunOverrides* o) {
  o->steps_opt =
      app->add_option("--steps", o->steps, "environment step budget (overrides train.total_steps)")
          ->check(AtLeast(1));
  o->seed_opt = app->add_option("--seed", o->seed, "base seed of the run (overrides seed)")
                    ->check(WholeNumber());
}

// Writes the flags that were given over *config.
inline void ApplyRunOverrides(const RunOverrides& o, Config* config) {
  if (o.steps_opt != nullptr && o.steps_opt->count() > 0) config->train.total_steps = o.steps;
  if (o.seed_opt != nullptr && o.seed_opt->count() > 0) config->seed = o.seed;
}

}  // namespace cotrain
