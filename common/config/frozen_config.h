// Frozen agents: one agent can be fixed to a policy SPEC ("p", "random", "ts:FILE.pt",
// "ckpt:RUN_DIR", exactly as `cotrain eval` accepts them) so that it acts in every environment copy
// but is never updated, while the other agent trains as usual. Used by `cotrain exploit` to train a
// best response. Empty strings (the default) keep both agents training.
#pragma once

#include <string>

#include "common/config/fields.h"
#include "common/util/status.h"

namespace cotrain {

struct FrozenConfig {
  std::string observer;  // policy SPEC the observer is frozen to; "" = the observer trains
  std::string target;    // policy SPEC the target is frozen to; "" = the target trains
};

template <class V>
void VisitFields(FrozenConfig& c, V& v) {
  v("observer", c.observer, Bounds::Any(),
    "policy SPEC (p, random, ts:FILE, ckpt:RUN_DIR) the observer acts with, never trained; empty = "
    "trains");
  v("target", c.target, Bounds::Any(),
    "policy SPEC (p, random, ts:FILE, ckpt:RUN_DIR) the target acts with, never trained; empty = "
    "trains");
}

// "p", "random", or "ts:ARG" / "ckpt:ARG" with a non-empty ARG (and "" when allow_empty); the
// error names `key`.
Status CheckPolicySpec(const std::string& key, const std::string& spec, bool allow_empty);

struct Config;
// Checks the syntax of both specs (the files are opened only where the policy is made) and that
// at most one agent is frozen.
Status ValidateFrozenConfig(const Config& c);

}  // namespace cotrain
