// Opponent pool (prioritised fictitious self-play): snapshots of both agents kept by the
// learner; an episode of an env copy plays either both latest policies or one learning agent
// against a snapshot of the other. Disabled by default (today's behaviour).
#pragma once

#include <string>
#include <vector>

#include "common/config/fields.h"
#include "common/util/status.h"

namespace cotrain {

struct PoolConfig {
  bool enabled = false;         // off: every episode plays both latest policies
  int snapshot_every = 10;      // iterations between snapshots of both agents
  int capacity = 8;             // snapshots kept per agent; the oldest is evicted
  double probability = 0.5;     // p: chance that an episode plays a pool snapshot
  double priority_power = 2.0;  // weight of a snapshot = (1 - learner's score vs it)^power
  double score_decay = 0.9;     // EMA factor of a snapshot's score per recorded episode
  // Fixed members (league style): policies that never change, met besides the snapshots, so that
  // an agent also learns against opponents its partner never plays. Policy SPECs as `cotrain
  // eval` takes them (p, random, ts:FILE, ckpt:RUN_DIR). An episode plays a fixed member with
  // probability fixed_probability (the learning agent: the target with probability
  // fixed_target_share when both lists are set, else the one whose opponent has members; the
  // member uniformly); otherwise the snapshot pool above is drawn from. Drawn per episode: an
  // agent's share of the steps also depends on how long its episodes last.
  std::vector<std::string> fixed_targets;    // targets the observer meets
  std::vector<std::string> fixed_observers;  // observers the target meets
  double fixed_probability = 0.0;
  // Both lists set: the share of fixed-member episodes in which the target learns.
  double fixed_target_share = 0.5;
};

template <class V>
void VisitFields(PoolConfig& c, V& v) {
  v("enabled", c.enabled, Bounds::Any(), "use the opponent pool");
  v("snapshot_every", c.snapshot_every, Bounds::Closed(1, 1000000),
    "iterations between snapshots of both agents");
  v("capacity", c.capacity, Bounds::Closed(1, 1000), "snapshots kept per agent (oldest evicted)");
  v("probability", c.probability, Bounds::Closed(0.0, 1.0),
    "chance that an episode of an env copy plays a pool snapshot");
  v("priority_power", c.priority_power, Bounds::NonNegative(),
    "snapshot weight (1 - learner score)^power; 0 = uniform");
  v("score_decay", c.score_decay, Bounds::Closed(0.0, 1.0),
    "EMA factor of a snapshot's score per recorded episode");
  v("fixed_targets", c.fixed_targets, Bounds::Any(),
    "fixed target policy SPECs the observer also meets (league)");
  v("fixed_observers", c.fixed_observers, Bounds::Any(),
    "fixed observer policy SPECs the target also meets (league)");
  v("fixed_probability", c.fixed_probability, Bounds::Closed(0.0, 1.0),
    "chance that an episode plays a fixed member");
  v("fixed_target_share", c.fixed_target_share, Bounds::Closed(0.0, 1.0),
    "with fixed_observers and fixed_targets both set: share of the fixed-member episodes in "
    "which the target learns (against a fixed observer); the observer learns in the rest");
}

struct Config;
// Relations: fixed members need pool.enabled and a probability, and each is a policy SPEC.
Status ValidatePoolConfig(const Config& c);

}  // namespace cotrain
