// The observer-target tracking environment of docs/model.md, sections 1-9 and 8. Plain code:
// Reset/Step write into buffers the caller owns; no I/O, no threads, no allocation after
// construction. Each copy owns its random number generator, seeded by the caller (a vector env
// seeds copy i with seed + i).
#pragma once

#include <cstdint>

#include "common/config/config.h"
#include "common/core/agents.h"
#include "common/env/ekf.h"
#include "common/env/geometry.h"
#include "common/util/rng.h"

namespace cotrain {

// What one step earned and whether it ended the episode.
struct StepResult {
  double reward_observer = 0.0;  // r_O = 1 - min(S, S_max) / S_max
  double reward_target = 0.0;    // r_T = -r_O
  bool terminated = false;       // d > d_max or d_tilde > d_max
  bool truncated = false;        // time limit reached without termination
  bool done() const { return terminated || truncated; }
};

// Statistics of one finished episode (docs/model.md, section 11).
struct EpisodeStats {
  double observer_return = 0.0;  // undiscounted sum of r_O over the episode's steps
  int length = 0;                // steps survived, t_end
  double ospa = 0.0;             // m, with the config's cut-off over max_steps
  bool terminated = false;       // false when the episode was truncated
};

class TrackingEnv {
 public:
  explicit TrackingEnv(const EnvConfig& config, uint64_t seed = 0);

  // Restarts the random stream; the next Reset draws from it.
  void Seed(uint64_t seed) { rng_.Seed(seed); }

  // Starts an episode (docs/model.md, section 6 "Reset" and 6) and writes both agents' observations
  // at t = 0.
  void Reset(float* obs_observer, float* obs_target);

  // Advances t -> t+1 with both agents' actions in [-1, 1] (clipped if outside, NaN taken as 0),
  // writes the observations at t+1 and returns the rewards and flags. Must not be called after the
  // episode ended, before the next Reset.
  StepResult Step(double action_observer, double action_target, float* obs_observer,
                  float* obs_target);

  // Observations of the current state (docs/model.md, sections 7-8), in float or double.
  template <class T>
  void WriteObservations(T* obs_observer, T* obs_target) const;

  // The state after the last Reset or Step.
  const EnvConfig& config() const { return config_; }
  const Platform& observer() const { return observer_; }
  const Platform& target() const { return target_; }
  const Track& track() const { return track_; }
  int t() const { return t_; }
  bool done() const { return done_; }
  bool measured() const { return measured_; }     // a measurement was registered at t
  const Vec2& measurement() const { return z_; }  // (range m, bearing rad), valid if measured()
  int steps_since_measurement() const { return dt_z_; }
  double kappa() const { return kappa_; }
  double entropy() const { return entropy_; }
  double distance() const { return d_; }                        // true observer-target range d, m
  double track_distance() const { return d_tilde_; }            // |p_hat - p_O|, m
  double true_bearing_to_target() const { return theta_t_; }    // bearing(observer, target)
  double true_bearing_to_observer() const { return theta_o_; }  // bearing(target, observer)
  double position_error() const;                                // |p_T - p_hat|, m
  // Valid once done(): the statistics of the episode that just ended.
  EpisodeStats episode_stats() const;
  // Reward function of the current state: 1 - min(S, S_max) / S_max.
  double ObserverReward() const;

 private:
  void RadarLook();
  void UpdateDerived();

  EnvConfig config_;
  double dt_;
  int max_steps_;
  double inv_kappa_base_;
  Rng rng_;

  Platform observer_;
  Platform target_;
  Track track_;
  int t_ = 0;
  bool done_ = true;
  bool terminated_ = false;
  bool measured_ = false;
  Vec2 z_ = Vec2::Zero();
  int dt_z_ = 0;
  double kappa_ = 1.0;
  double entropy_ = 0.0;
  double d_ = 0.0;
  double d_tilde_ = 0.0;
  double theta_t_ = 0.0;
  double theta_o_ = 0.0;
  double return_ = 0.0;
  double ospa_sum_ = 0.0;
};

}  // namespace cotrain
