// The opponent pool of prioritised fictitious self-play: bounded per-agent lists of
// policy snapshots with a recent "score" each, the choice of opponent per episode, and its own
// save/load into a checkpoint directory. Torch-free: snapshots are PolicyWeights tensors.
//
// Per episode of an env copy: with probability 1 - p (or always while the pool is empty) both
// agents play their latest policies ("both latest"); otherwise a learning agent A is drawn
// uniformly among the agents whose opponent has snapshots, and A plays against snapshot i of the
// other agent B with probability w_i / sum(w), w_i = (1 - s_i)^priority_power, where s_i in [0, 1]
// is A's recent score against snapshot i (an EMA of A's per-step reward mean: r_O for the
// observer, 1 - r_O = 1 + r_T for the target). Hard opponents (low s_i) are drawn more often. In
// such an episode B's samples are not B's on-policy data and must be masked out of B's training.
#pragma once

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "common/config/pool_config.h"
#include "common/core/agents.h"
#include "common/rollout/fragment.h"
#include "common/rollout/weights.h"
#include "common/util/rng.h"
#include "common/util/status.h"

namespace cotrain {

struct PoolSnapshot {
  int64_t id = 0;                    // unique per agent, increasing
  int64_t iteration = 0;             // training iteration at which it was taken
  std::vector<NamedTensor> weights;  // the agent's policy tensors at that iteration
  double score = 0.5;                // the *other* agent's recent score against it, [0, 1]
  int64_t episodes = 0;              // episodes recorded against it
};

// A snapshot's fields in opponent_pool.json with their keys, once: v(key, value) (the weights go
// to opponent_pool.bin). Save writes them, Load reads them back.
template <class S, class V>
void VisitSnapshotFields(S& s, V&& v) {
  v("id", s.id);
  v("iteration", s.iteration);
  v("score", s.score);
  v("episodes", s.episodes);
}

class OpponentPool {
 public:
  OpponentPool(const PoolConfig& config, uint64_t seed);

  // Takes a snapshot of both agents when iteration % snapshot_every == 0 (and the pool is
  // enabled); evicts each agent's oldest snapshot beyond capacity. Returns true when it did.
  bool MaybeSnapshot(int64_t iteration, const PolicyWeights& w);

  // The choice for one episode, drawn from this pool's own stream.
  PoolChoice Choose();
  // The probability of "both latest" and, per snapshot of `opponent` (in snapshots() order), the
  // probability that an episode plays it (with the other agent learning). Sums to 1 over both
  // agents' lists and both_latest.
  double BothLatestProbability() const;
  std::vector<double> SnapshotProbabilities(AgentId opponent) const;

  // Every snapshot of both agents with its probability (SnapshotProbabilities) and weights, as
  // the samplers receive them with each weight version; empty when disabled or empty.
  std::vector<PoolEntry> Entries() const { return Entries(/*with_weights=*/true); }

  // Records one finished episode of `learner` against snapshot `snapshot_id` of the other agent,
  // `score` = learner's per-step reward mean in [0, 1] (clamped). Unknown ids (evicted) are
  // ignored.
  void Record(AgentId learner, int64_t snapshot_id, double score);

  const std::deque<PoolSnapshot>& snapshots(AgentId agent) const {
    return snapshots_[static_cast<int>(agent)];
  }
  const PoolSnapshot* Find(AgentId agent, int64_t id) const;
  const PoolConfig& config() const { return config_; }
  // Episodes played against pool snapshots / all episodes chosen, since construction or load.
  int64_t pool_episodes() const { return pool_episodes_; }
  int64_t chosen_episodes() const { return chosen_episodes_; }
  // Episodes recorded by Record (known snapshots only), since construction or load.
  int64_t recorded_episodes() const { return recorded_episodes_; }

  // CKPT_DIR/opponent_pool.json (ids, iterations, scores, counters, RNG state) and
  // CKPT_DIR/opponent_pool.bin (every snapshot's tensors, in the json's order). Load replaces this
  // pool's state only when everything read back is valid.
  Status Save(const std::string& ckpt_dir) const;
  Status Load(const std::string& ckpt_dir);

 private:
  std::vector<double> Weights(AgentId opponent) const;
  std::vector<PoolEntry> Entries(bool with_weights) const;
  // The pool's counters in opponent_pool.json with their keys, once: v(key, value, required);
  // a key that is not required reads as 0 when absent (older checkpoints lack it).
  template <class P, class V>
  static void VisitCounters(P& pool, V&& v) {
    v("pool_episodes", pool.pool_episodes_, true);
    v("chosen_episodes", pool.chosen_episodes_, true);
    v("recorded_episodes", pool.recorded_episodes_, false);
  }

  PoolConfig config_;
  Rng rng_;
  std::deque<PoolSnapshot> snapshots_[kNumAgents];
  int64_t next_id_[kNumAgents] = {0, 0};
  int64_t pool_episodes_ = 0;
  int64_t chosen_episodes_ = 0;
  int64_t recorded_episodes_ = 0;
};

}  // namespace cotrain
