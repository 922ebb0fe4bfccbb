// Extended Kalman filter for one ground target with the piecewise-constant white-acceleration model
// (Bar-Shalom), observed by a range-bearing radar (docs/model.md, section 6). Pure functions on
// fixed-size Eigen types. State x = (px, py, vx, vy) in the world frame (m, m/s).
#pragma once

#include <Eigen/Core>

#include "common/env/geometry.h"

namespace cotrain {

using Vec2 = Eigen::Matrix<double, 2, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using Mat2 = Eigen::Matrix<double, 2, 2>;
using Mat4 = Eigen::Matrix<double, 4, 4>;
using Mat24 = Eigen::Matrix<double, 2, 4>;
using Mat42 = Eigen::Matrix<double, 4, 2>;

struct Track {
  Vec4 x = Vec4::Zero();  // (px, py, vx, vy)
  Mat4 P = Mat4::Identity();
};

// F for a step of dt seconds.
Mat4 TransitionMatrix(double dt);
// Q = sigma_a^2 * [[dt^4/4, 0, dt^3/2, 0], ..., [0, dt^3/2, 0, dt^2]].
Mat4 ProcessNoise(double dt, double sigma_accel);

// x = F x, P = F P F^T + Q.
void EkfPredict(Track& track, double dt, double sigma_accel);

// h(x) = (|p - p_O|, wrap(atan2(py - pOy, px - pOx) - phi_O)).
Vec2 MeasurementFunction(const Vec4& x, const Platform& observer);
// Jacobian of h at x. Requires the position estimate not to coincide with the observer.
Mat24 MeasurementJacobian(const Vec4& x, const Platform& observer);

// Update with z = (range m, bearing rad); the bearing residual is wrapped; Joseph form. Returns
// false (and leaves the track unchanged) when the estimate is within 1 mm of the observer, where
// the bearing's Jacobian is undefined.
bool EkfUpdate(Track& track, const Vec2& z, const Platform& observer, double sigma_range,
               double sigma_bearing);

// S = 0.5 ln det(2 pi e P) for the 4-dimensional track, nats.
double TrackEntropy(const Mat4& P);

}  // namespace cotrain
