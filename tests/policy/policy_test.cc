#include "common/policy/policy.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/policy/evaluate.h"

namespace cotrain {
namespace {

float ActOne(Policy& p, double bearing, Rng* rng = nullptr) {
  float obs[6] = {0, 0, 0, 0, 0, 0};
  Rng local(0);
  float a = 0.0f;
  p.Act({1, obs, &bearing, rng ? rng : &local}, &a);
  return a;
}

TEST(PController, ObserverTurnsTowardTarget) {
  PControllerObserver p(1.0);
  EXPECT_GT(ActOne(p, 0.5), 0.0f);   // target to the left: turn left (positive omega)
  EXPECT_LT(ActOne(p, -0.5), 0.0f);  // to the right: turn right
  EXPECT_FLOAT_EQ(ActOne(p, 0.5), static_cast<float>(0.5 / kPi));
  EXPECT_FLOAT_EQ(ActOne(p, 0.0), 0.0f);
  PControllerObserver strong(10.0);
  EXPECT_FLOAT_EQ(ActOne(strong, 1.0), 1.0f);  // clipped
}

TEST(PController, TargetTurnsAwayFromObserver) {
  PControllerTarget p(0.2);
  EXPECT_LT(ActOne(p, 0.5), 0.0f);   // observer on the left: turn right
  EXPECT_GT(ActOne(p, -0.5), 0.0f);  // observer on the right: turn left
  EXPECT_FLOAT_EQ(ActOne(p, 0.5), static_cast<float>(-0.2 * (1.0 - 0.5 / kPi)));
  // Hardest when the observer is ahead.
  EXPECT_GT(std::abs(ActOne(p, 0.01)), std::abs(ActOne(p, 3.0)));
}

// In closed loop: the P observer reduces its bearing error, the P target increases its bearing
// to the observer (turns its back to it).
TEST(PController, ClosedLoopBehaviour) {
  const EnvConfig cfg;
  TrackingEnv env(cfg, 17);
  float oo[6], ot[4];
  PControllerObserver po(1.0);
  int toward = 0, samples = 0;
  for (int ep = 0; ep < 5; ++ep) {
    env.Reset(oo, ot);
    while (!env.done()) {
      const double before = std::abs(env.true_bearing_to_target());
      const float a = ActOne(po, env.true_bearing_to_target());
      env.Step(a, 0.0, oo, ot);  // target drives straight
      if (before > 0.2 && !env.done()) {
        ++samples;
        if (std::abs(env.true_bearing_to_target()) < before) ++toward;
      }
    }
  }
  ASSERT_GT(samples, 20);
  EXPECT_GT(toward, 0.8 * samples);

  PControllerTarget pt(0.2);
  int away = 0;
  samples = 0;
  for (int ep = 0; ep < 5; ++ep) {
    env.Reset(oo, ot);
    for (int k = 0; k < 40 && !env.done(); ++k) {
      const double before = std::abs(env.true_bearing_to_observer());
      const float a = ActOne(pt, env.true_bearing_to_observer());
      const double phi0 = env.target().phi;
      env.Step(-1.0, a, oo, ot);
      if (before < 2.5) {
        ++samples;
        // Turned to the side opposite the observer.
        const double turned = WrapAngle(env.target().phi - phi0);
        if (turned * env.true_bearing_to_observer() <= 0.0 || turned == 0.0) ++away;
      }
    }
  }
  ASSERT_GT(samples, 20);
  EXPECT_GT(away, 0.8 * samples);
}

TEST(RandomPolicy, UniformInRangeFromRowStreams) {
  RandomPolicy p(AgentId::kTarget);
  std::vector<Rng> rngs = {Rng(1), Rng(2)};
  float obs[8] = {};
  double bearing[2] = {0, 0};
  float a[2];
  double sum = 0.0;
  for (int i = 0; i < 5000; ++i) {
    p.Act({2, obs, bearing, rngs.data()}, a);
    for (float x : a) {
      ASSERT_GE(x, -1.0f);
      ASSERT_LE(x, 1.0f);
      sum += x;
    }
  }
  EXPECT_NEAR(sum / 10000.0, 0.0, 0.03);
  Rng r1(1);
  EXPECT_FLOAT_EQ(ActOne(p, 0.0, &r1), static_cast<float>(Rng(1).Uniform(-1.0, 1.0)));
}

TEST(MakePolicy, KnownAndUnknownSpecs) {
  const Config cfg;
  auto p = MakePolicy("p", AgentId::kObserver, cfg);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ((*p)->agent(), AgentId::kObserver);
  EXPECT_EQ((*p)->name(), "p");
  auto r = MakePolicy("random", AgentId::kTarget, cfg);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ((*r)->agent(), AgentId::kTarget);
  auto bad = MakePolicy("pp", AgentId::kTarget, cfg);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), ::testing::HasSubstr("unknown policy spec 'pp'"));
  EXPECT_FALSE(MakePolicy("", AgentId::kTarget, cfg).ok());
  EXPECT_FALSE(MakePolicy("zz:file", AgentId::kTarget, cfg).ok());
}

TEST(Summarize, MeanAndTwoPopulationSigma) {
  const MeanTwoSigma s = Summarize({1.0, 2.0, 3.0, 4.0});
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.two_sigma, 2.0 * std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(Summarize({5.0}).two_sigma, 0.0);
}

TEST(Evaluate, DeterministicAndIndependentOfCopyCount) {
  const Config cfg;
  RandomPolicy ro(AgentId::kObserver);
  PControllerTarget pt(0.2);
  const CellResult a = Evaluate(ro, pt, cfg.env, 10, 3, 1);
  const CellResult b = Evaluate(ro, pt, cfg.env, 10, 3, 4);
  const CellResult c = Evaluate(ro, pt, cfg.env, 10, 3, 16);
  ASSERT_EQ(a.per_episode.size(), 10u);
  for (int i = 0; i < 10; ++i) {
    EXPECT_EQ(a.per_episode[i].observer_return, b.per_episode[i].observer_return);
    EXPECT_EQ(a.per_episode[i].observer_return, c.per_episode[i].observer_return);
    EXPECT_EQ(a.per_episode[i].ospa, c.per_episode[i].ospa);
  }
  EXPECT_EQ(a.observer_return.mean, c.observer_return.mean);
  const CellResult other = Evaluate(ro, pt, cfg.env, 10, 4, 4);
  EXPECT_NE(other.observer_return.mean, a.observer_return.mean);
}

// Pairings stepped together play exactly what each plays alone: a stochastic target (its random
// streams per row), pairings that finish at different times, the same observer twice.
TEST(Evaluate, ObserversSteppedTogetherPlayWhatEachPlaysAlone) {
  const Config cfg;
  PControllerObserver po(1.0);
  RandomPolicy ro(AgentId::kObserver);
  RandomPolicy rt(AgentId::kTarget);
  PControllerTarget pt(0.2);
  for (Policy* target : {static_cast<Policy*>(&rt), static_cast<Policy*>(&pt)}) {
    for (const int num_envs : {1, 3, 16}) {
      const std::vector<CellResult> together =
          EvaluateObservers({&po, &ro, &po}, *target, cfg.env, 7, 11, num_envs);
      ASSERT_EQ(together.size(), 3u);
      const CellResult alone[3] = {Evaluate(po, *target, cfg.env, 7, 11, num_envs),
                                   Evaluate(ro, *target, cfg.env, 7, 11, num_envs),
                                   Evaluate(po, *target, cfg.env, 7, 11, num_envs)};
      for (int p = 0; p < 3; ++p) {
        ASSERT_EQ(together[p].per_episode.size(), 7u);
        for (int i = 0; i < 7; ++i) {
          EXPECT_EQ(together[p].per_episode[i].observer_return,
                    alone[p].per_episode[i].observer_return)
              << target->name() << " num_envs " << num_envs << " pairing " << p << " episode " << i;
          EXPECT_EQ(together[p].per_episode[i].ospa, alone[p].per_episode[i].ospa);
          EXPECT_EQ(together[p].per_episode[i].length, alone[p].per_episode[i].length);
        }
        EXPECT_EQ(together[p].observer_return.mean, alone[p].observer_return.mean);
      }
      EXPECT_NE(together[0].observer_return.mean, together[1].observer_return.mean);
    }
  }
}

TEST(Evaluate, PControllerObserverBeatsRandom) {
  const Config cfg;
  PControllerObserver po(1.0);
  RandomPolicy ro(AgentId::kObserver);
  PControllerTarget pt(0.2);
  RandomPolicy rt(AgentId::kTarget);
  const double pp = Evaluate(po, pt, cfg.env, 100, 1).observer_return.mean;
  const double rp = Evaluate(ro, pt, cfg.env, 100, 1).observer_return.mean;
  const double pr = Evaluate(po, rt, cfg.env, 100, 1).observer_return.mean;
  const double rr = Evaluate(ro, rt, cfg.env, 100, 1).observer_return.mean;
  EXPECT_GT(pp, rp + 15.0);
  EXPECT_GT(pr, rr + 10.0);
}

}  // namespace
}  // namespace cotrain
