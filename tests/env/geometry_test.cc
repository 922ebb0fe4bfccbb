#include "common/env/geometry.h"

#include <gtest/gtest.h>

namespace cotrain {
namespace {

TEST(WrapAngle, MapsIntoHalfOpenInterval) {
  EXPECT_DOUBLE_EQ(WrapAngle(0.1), 0.1);
  EXPECT_DOUBLE_EQ(WrapAngle(kPi), kPi);
  EXPECT_DOUBLE_EQ(WrapAngle(-kPi), kPi);
  EXPECT_NEAR(WrapAngle(1.5 * kPi), -0.5 * kPi, 1e-15);
  EXPECT_NEAR(WrapAngle(-1.5 * kPi), 0.5 * kPi, 1e-15);
  EXPECT_NEAR(WrapAngle(7.0 * kPi + 0.25), -kPi + 0.25, 1e-12);
  for (double a = -20.0; a < 20.0; a += 0.37) {
    const double w = WrapAngle(a);
    EXPECT_GT(w, -kPi);
    EXPECT_LE(w, kPi);
    EXPECT_NEAR(std::remainder(a - w, kTwoPi), 0.0, 1e-12);
  }
}

TEST(Bearing, PositiveIsLeft) {
  Platform o{0.0, 0.0, 0.0, 0.0};
  EXPECT_DOUBLE_EQ(Bearing(o, 0.0, 10.0), 0.5 * kPi);    // north of an east-facing observer: left
  EXPECT_DOUBLE_EQ(Bearing(o, 0.0, -10.0), -0.5 * kPi);  // south: right
  EXPECT_DOUBLE_EQ(Bearing(o, 10.0, 0.0), 0.0);          // dead ahead
  o.phi = 0.5 * kPi;                                     // facing north
  EXPECT_NEAR(Bearing(o, 10.0, 0.0), -0.5 * kPi, 1e-15);
  EXPECT_NEAR(Bearing(o, -10.0, 0.0), 0.5 * kPi, 1e-15);
  // Behind: atan2 gives pi, minus heading 0.
  o.phi = 0.0;
  EXPECT_DOUBLE_EQ(Bearing(o, -10.0, 0.0), kPi);
  // 45 degrees to the left of an observer at (100, 100) facing south-west (-3pi/4).
  Platform p{100.0, 100.0, -0.75 * kPi, 0.0};
  EXPECT_NEAR(Bearing(p, 100.0, 0.0), 0.25 * kPi, 1e-12);
}

TEST(FieldOfView, EdgesAreOutside) {
  const double fov = 1.4;
  EXPECT_TRUE(InFieldOfView(0.0, fov));    // dead ahead
  EXPECT_FALSE(InFieldOfView(kPi, fov));   // behind
  EXPECT_FALSE(InFieldOfView(0.7, fov));   // exactly +alpha/2
  EXPECT_FALSE(InFieldOfView(-0.7, fov));  // exactly -alpha/2
  EXPECT_TRUE(InFieldOfView(0.6999999, fov));
  EXPECT_TRUE(InFieldOfView(-0.6999999, fov));
  EXPECT_FALSE(InFieldOfView(0.7000001, fov));
}

TEST(Kinematics, MovesWithOldHeadingThenTurns) {
  Platform p{0.0, 0.0, 0.0, 0.0};
  MovePlatform(p, 50.0, 0.25, 2.0);
  EXPECT_DOUBLE_EQ(p.x, 100.0);
  EXPECT_DOUBLE_EQ(p.y, 0.0);
  EXPECT_DOUBLE_EQ(p.phi, 0.5);
  EXPECT_DOUBLE_EQ(p.omega, 0.25);
  MovePlatform(p, 50.0, 0.25, 2.0);
  EXPECT_NEAR(p.x, 100.0 + 100.0 * 0.87758256189037276, 1e-12);
  EXPECT_NEAR(p.y, 100.0 * 0.47942553860420301, 1e-12);
  EXPECT_DOUBLE_EQ(p.phi, 1.0);
  // Heading wraps.
  Platform q{0.0, 0.0, 3.0, 0.0};
  MovePlatform(q, 20.0, 0.75, 2.0);
  EXPECT_NEAR(q.phi, 4.5 - kTwoPi, 1e-12);
  EXPECT_NEAR(q.x, 40.0 * std::cos(3.0), 1e-12);
}

TEST(Kinematics, ActionMapsLinearlyAndClips) {
  EXPECT_DOUBLE_EQ(ActionToTurnRate(-1.0, -0.25, 0.25), -0.25);
  EXPECT_DOUBLE_EQ(ActionToTurnRate(1.0, -0.25, 0.25), 0.25);
  EXPECT_DOUBLE_EQ(ActionToTurnRate(0.0, -0.25, 0.25), 0.0);
  EXPECT_DOUBLE_EQ(ActionToTurnRate(0.5, -0.75, 0.75), 0.375);
  EXPECT_DOUBLE_EQ(ActionToTurnRate(3.0, -0.75, 0.75), 0.75);
  EXPECT_DOUBLE_EQ(ActionToTurnRate(-3.0, -0.75, 0.75), -0.75);
  EXPECT_DOUBLE_EQ(ActionToTurnRate(std::nan(""), -0.75, 0.75), 0.0);
  // Asymmetric range.
  EXPECT_DOUBLE_EQ(ActionToTurnRate(0.0, -0.1, 0.3), 0.1);
}

}  // namespace
}  // namespace cotrain
