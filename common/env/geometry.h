// Angle and platform geometry (docs/model.md, section 1). Pure functions; angles in radians,
// positions in m.
#pragma once

#include <cmath>
#include <numbers>

namespace cotrain {

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kTwoPi = 2.0 * std::numbers::pi;

// Wraps an angle to (-pi, pi].
inline double WrapAngle(double a) {
  if (a > kPi || a <= -kPi) {
    a = std::remainder(a, kTwoPi);  // now in [-pi, pi]
    if (a <= -kPi) a += kTwoPi;
  }
  return a;
}

struct Platform {
  double x = 0.0;      // m, east
  double y = 0.0;      // m, north
  double phi = 0.0;    // heading, rad, counter-clockwise from +x, in (-pi, pi]
  double omega = 0.0;  // turn rate applied in the last step, rad/s (0 after reset)
};

// bearing(from, to) = wrap(atan2(to.y - from.y, to.x - from.x) - from.phi); positive = to the left.
inline double Bearing(const Platform& from, double to_x, double to_y) {
  return WrapAngle(std::atan2(to_y - from.y, to_x - from.x) - from.phi);
}

// The radar registers a target iff |bearing| < fov / 2 (strictly: the edge itself is outside).
inline bool InFieldOfView(double bearing, double fov) { return std::abs(bearing) < 0.5 * fov; }

inline double Distance(double ax, double ay, double bx, double by) {
  return std::hypot(bx - ax, by - ay);
}

// Maps an action in [-1, 1] (clipped if outside; NaN counts as 0) to a turn rate in
// [omega_min, omega_max].
inline double ActionToTurnRate(double a, double omega_min, double omega_max) {
  if (!(a == a)) a = 0.0;
  a = a < -1.0 ? -1.0 : (a > 1.0 ? 1.0 : a);
  return omega_min + (a + 1.0) * 0.5 * (omega_max - omega_min);
}

inline double ClipAction(double a) {
  if (!(a == a)) return 0.0;
  return a < -1.0 ? -1.0 : (a > 1.0 ? 1.0 : a);
}

// Moves a platform by one step of dt seconds with the heading it had at the start of the step
// (docs/model.md, section 5), then turns it: p += dt v (cos phi, sin phi); phi = wrap(phi + dt
// omega).
inline void MovePlatform(Platform& p, double speed, double omega, double dt) {
  p.x += dt * speed * std::cos(p.phi);
  p.y += dt * speed * std::sin(p.phi);
  p.phi = WrapAngle(p.phi + dt * omega);
  p.omega = omega;
}

}  // namespace cotrain
