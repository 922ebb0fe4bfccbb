#include "common/env/tracking_env.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>

namespace cotrain {
namespace {

// Recomputes both observations of docs/model.md, sections 7-8 from the environment's state, in
// double.
void ExpectObservationsFollowSpec(const TrackingEnv& env, const float* oo, const float* ot) {
  const EnvConfig& c = env.config();
  auto clip = [](double v) { return std::max(-1.0, std::min(1.0, v)); };
  const Platform& o = env.observer();
  const Platform& g = env.target();
  const Vec4& x = env.track().x;
  const double theta_tilde = std::atan2(x(1) - o.y, x(0) - o.x) - o.phi;
  const double d_tilde = std::hypot(x(0) - o.x, x(1) - o.y);
  const double expected_o[6] = {clip(o.omega / c.observer.omega_max),
                                clip(std::pow(c.kappa_base, -env.steps_since_measurement())),
                                clip(d_tilde / c.d_max),
                                clip(std::sin(theta_tilde)),
                                clip(std::cos(theta_tilde)),
                                clip(env.entropy() / c.entropy_max)};
  const double theta_o = std::atan2(o.y - g.y, o.x - g.x) - g.phi;
  const double expected_t[4] = {clip(g.omega / c.target.omega_max),
                                clip(std::hypot(o.x - g.x, o.y - g.y) / c.d_max),
                                clip(std::sin(theta_o)), clip(std::cos(theta_o))};
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(oo[i], expected_o[i], 2e-7) << "observer obs " << i;
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(ot[i], expected_t[i], 2e-7) << "target obs " << i;
}

TEST(TrackingEnv, ResetDistributionWithinBounds) {
  const EnvConfig cfg;
  TrackingEnv env(cfg, 3);
  float oo[6], ot[4];
  double range_sum = 0.0;
  const int n = 3000;
  for (int i = 0; i < n; ++i) {
    env.Reset(oo, ot);
    EXPECT_EQ(env.t(), 0);
    EXPECT_DOUBLE_EQ(env.target().x, 0.0);
    EXPECT_DOUBLE_EQ(env.target().y, 0.0);
    EXPECT_DOUBLE_EQ(env.target().omega, 0.0);
    EXPECT_DOUBLE_EQ(env.observer().omega, 0.0);
    EXPECT_GT(env.target().phi, -kPi);
    EXPECT_LE(env.target().phi, kPi);
    const double range = env.distance();
    EXPECT_GE(range, 1000.0);
    EXPECT_LE(range, 3000.0);
    range_sum += range;
    // Heading points at the target plus at most 0.5 rad, so the first look always measures.
    EXPECT_LE(std::abs(env.true_bearing_to_target()), 0.5 + 1e-12);
    EXPECT_TRUE(env.measured());
    EXPECT_EQ(env.steps_since_measurement(), 0);
    EXPECT_DOUBLE_EQ(env.kappa(), 1.0);
    EXPECT_DOUBLE_EQ(oo[0], 0.0f);
    EXPECT_DOUBLE_EQ(ot[0], 0.0f);
    ExpectObservationsFollowSpec(env, oo, ot);
  }
  EXPECT_NEAR(range_sum / n, 2000.0, 30.0);
}

TEST(TrackingEnv, StepFollowsKinematicsAndSpec) {
  const EnvConfig cfg;
  TrackingEnv env(cfg, 11);
  float oo[6], ot[4];
  env.Reset(oo, ot);
  Rng rng(5);
  int steps = 0;
  while (!env.done()) {
    const Platform o0 = env.observer(), g0 = env.target();
    const int dtz0 = env.steps_since_measurement();
    const double ao = rng.Uniform(-1.2, 1.2), at = rng.Uniform(-1.2, 1.2);
    const StepResult r = env.Step(ao, at, oo, ot);
    ++steps;
    const double om = ActionToTurnRate(ao, -0.25, 0.25),
                 ot_rate = ActionToTurnRate(at, -0.75, 0.75);
    EXPECT_NEAR(env.observer().x, o0.x + 2.0 * 50.0 * std::cos(o0.phi), 1e-9);
    EXPECT_NEAR(env.observer().y, o0.y + 2.0 * 50.0 * std::sin(o0.phi), 1e-9);
    EXPECT_NEAR(env.observer().phi, WrapAngle(o0.phi + 2.0 * om), 1e-12);
    EXPECT_NEAR(env.target().x, g0.x + 2.0 * 20.0 * std::cos(g0.phi), 1e-9);
    EXPECT_NEAR(env.target().phi, WrapAngle(g0.phi + 2.0 * ot_rate), 1e-12);
    EXPECT_EQ(env.t(), steps);
    // Radar from the new pose.
    const double bearing = Bearing(env.observer(), env.target().x, env.target().y);
    EXPECT_EQ(env.measured(), std::abs(bearing) < 0.7);
    EXPECT_EQ(env.steps_since_measurement(), env.measured() ? 0 : dtz0 + 1);
    EXPECT_NEAR(env.kappa(), std::pow(1.05, -env.steps_since_measurement()), 1e-12);
    EXPECT_NEAR(env.entropy(), TrackEntropy(env.track().P), 1e-12);
    // Rewards.
    EXPECT_NEAR(r.reward_observer, 1.0 - std::min(env.entropy(), 50.0) / 50.0, 1e-12);
    EXPECT_EQ(r.reward_target, -r.reward_observer);
    // Flags.
    const bool far = env.distance() > 5000.0 || env.track_distance() > 5000.0;
    EXPECT_EQ(r.terminated, far);
    EXPECT_EQ(r.truncated, !far && steps == 600);
    EXPECT_FALSE(r.terminated && r.truncated);
    EXPECT_EQ(env.done(), r.terminated || r.truncated);
    ExpectObservationsFollowSpec(env, oo, ot);
  }
  EXPECT_LE(steps, 600);
}

TEST(TrackingEnv, RewardsArePositiveForObserverNegativeForTarget) {
  const EnvConfig cfg;
  TrackingEnv env(cfg, 1);
  float oo[6], ot[4];
  Rng rng(2);
  for (int ep = 0; ep < 20; ++ep) {
    env.Reset(oo, ot);
    while (!env.done()) {
      const StepResult r = env.Step(rng.Uniform(-1, 1), rng.Uniform(-1, 1), oo, ot);
      // r_O = 1 - min(S, S_max)/S_max is in [0, 1] while S >= 0 and above 0 while S < S_max.
      EXPECT_GE(r.reward_observer, 0.0);
      EXPECT_LE(r.reward_observer, 1.0 - std::min(env.entropy(), 50.0) / 50.0 + 1e-12);
      if (env.entropy() < 50.0) {
        EXPECT_GT(r.reward_observer, 0.0);
      }
      EXPECT_LE(r.reward_target, 0.0);
    }
  }
}

TEST(TrackingEnv, TruncatesAtTimeLimitAndTerminatesOnDistance) {
  EnvConfig cfg;
  cfg.t_max = 20.0;  // 10 steps
  TrackingEnv env(cfg, 4);
  float oo[6], ot[4];
  env.Reset(oo, ot);
  StepResult r;
  for (int i = 0; i < 10; ++i) {
    ASSERT_FALSE(env.done());
    r = env.Step(0.0, 0.0, oo, ot);
  }
  EXPECT_TRUE(r.truncated);
  EXPECT_FALSE(r.terminated);
  EXPECT_EQ(env.episode_stats().length, 10);
  EXPECT_FALSE(env.episode_stats().terminated);

  // A small d_max: the target flees straight away from an observer that keeps circling.
  EnvConfig far;
  far.d_max = 3200.0;
  TrackingEnv env2(far, 9);
  int terminated = 0;
  for (int ep = 0; ep < 20; ++ep) {
    env2.Reset(oo, ot);
    while (!env2.done()) {
      const StepResult s = env2.Step(1.0, 0.0, oo, ot);
      if (s.terminated) {
        ++terminated;
        EXPECT_TRUE(env2.distance() > 3200.0 || env2.track_distance() > 3200.0);
        EXPECT_FALSE(s.truncated);
      }
    }
  }
  EXPECT_GT(terminated, 0);
}

TEST(TrackingEnv, EpisodeStatsFollowSection8) {
  const EnvConfig cfg;
  TrackingEnv env(cfg, 21);
  float oo[6], ot[4];
  env.Reset(oo, ot);
  double ret = 0.0, err_sum = 0.0;
  Rng rng(3);
  while (!env.done()) {
    const StepResult r = env.Step(rng.Uniform(-1, 1), rng.Uniform(-1, 1), oo, ot);
    ret += r.reward_observer;
    err_sum += std::min(env.position_error(), 500.0);
  }
  const EpisodeStats s = env.episode_stats();
  EXPECT_NEAR(s.observer_return, ret, 1e-9);
  EXPECT_EQ(s.length, env.t());
  EXPECT_NEAR(s.ospa, (err_sum + (600 - s.length) * 500.0) / 600.0, 1e-9);
  EXPECT_GE(s.ospa, 0.0);
  EXPECT_LE(s.ospa, 500.0);
}

TEST(TrackingEnv, SameSeedSameEpisode) {
  const EnvConfig cfg;
  TrackingEnv a(cfg, 99), b(cfg, 99);
  float oa[6], ta[4], ob[6], tb[4];
  a.Reset(oa, ta);
  b.Reset(ob, tb);
  while (!a.done()) {
    a.Step(0.3, -0.2, oa, ta);
    b.Step(0.3, -0.2, ob, tb);
    for (int i = 0; i < 6; ++i) ASSERT_EQ(oa[i], ob[i]);
  }
  EXPECT_TRUE(b.done());
  EXPECT_EQ(a.episode_stats().observer_return, b.episode_stats().observer_return);
}

TEST(TrackingEnv, CovarianceStaysPositiveDefiniteOverEpisodes) {
  const EnvConfig cfg;
  TrackingEnv env(cfg, 5);
  float oo[6], ot[4];
  Rng rng(8);
  for (int ep = 0; ep < 30; ++ep) {
    env.Reset(oo, ot);
    while (!env.done()) {
      env.Step(rng.Uniform(-1, 1), rng.Uniform(-1, 1), oo, ot);
      const Mat4& P = env.track().P;
      ASSERT_LE((P - P.transpose()).cwiseAbs().maxCoeff(), 1e-9 * P.cwiseAbs().maxCoeff());
      ASSERT_EQ(Eigen::LLT<Mat4>(P).info(), Eigen::Success);
    }
  }
}

}  // namespace
}  // namespace cotrain
