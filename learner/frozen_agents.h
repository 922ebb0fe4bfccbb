// Frozen agents on the learner's side (issue 9). The learner never updates an agent whose
// config.frozen spec is set (CoTrainer::Train skips it); the actors act for it with that policy
// (actor/sampler.h). This checks at start-up that the spec can be loaded here, so that a missing
// or wrong file is a config error of the learner rather than of every actor.
#pragma once

#include "common/config/config.h"
#include "common/env/vector_env.h"
#include "common/util/status.h"

namespace cotrain {

// True when `agent` is frozen in `config` (acts, never trained).
bool IsFrozen(const Config& config, AgentId agent);

// Makes each frozen agent's policy once (ts:/ckpt: schemes registered) and returns the first
// error, naming the key and the spec. OK when no agent is frozen.
Status CheckFrozenAgents(const Config& config);

}  // namespace cotrain
