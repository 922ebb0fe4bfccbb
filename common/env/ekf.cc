#include "common/env/ekf.h"

#include <Eigen/LU>
#include <cmath>

namespace cotrain {

Mat4 TransitionMatrix(double dt) {
  Mat4 F = Mat4::Identity();
  F(0, 2) = dt;
  F(1, 3) = dt;
  return F;
}

Mat4 ProcessNoise(double dt, double sigma_accel) {
  const double q = sigma_accel * sigma_accel;
  const double a = q * dt * dt * dt * dt / 4.0;
  const double b = q * dt * dt * dt / 2.0;
  const double c = q * dt * dt;
  Mat4 Q = Mat4::Zero();
  Q(0, 0) = a;
  Q(1, 1) = a;
  Q(0, 2) = Q(2, 0) = b;
  Q(1, 3) = Q(3, 1) = b;
  Q(2, 2) = c;
  Q(3, 3) = c;
  return Q;
}

void EkfPredict(Track& t, double dt, double sigma_accel) {
  const Mat4 F = TransitionMatrix(dt);
  t.x = F * t.x;
  t.P = (F * t.P * F.transpose() + ProcessNoise(dt, sigma_accel)).eval();
  t.P = 0.5 * (t.P + t.P.transpose()).eval();
}

Vec2 MeasurementFunction(const Vec4& x, const Platform& o) {
  const double dx = x(0) - o.x;
  const double dy = x(1) - o.y;
  return Vec2(std::hypot(dx, dy), WrapAngle(std::atan2(dy, dx) - o.phi));
}

Mat24 MeasurementJacobian(const Vec4& x, const Platform& o) {
  const double dx = x(0) - o.x;
  const double dy = x(1) - o.y;
  const double r2 = dx * dx + dy * dy;
  const double r = std::sqrt(r2);
  Mat24 H = Mat24::Zero();
  H(0, 0) = dx / r;
  H(0, 1) = dy / r;
  H(1, 0) = -dy / r2;
  H(1, 1) = dx / r2;
  return H;
}

bool EkfUpdate(Track& t, const Vec2& z, const Platform& o, double sigma_range,
               double sigma_bearing) {
  const double dx = t.x(0) - o.x;
  const double dy = t.x(1) - o.y;
  if (dx * dx + dy * dy < 1e-6) return false;
  const Mat24 H = MeasurementJacobian(t.x, o);
  Vec2 y = z - MeasurementFunction(t.x, o);
  y(1) = WrapAngle(y(1));
  Mat2 R = Mat2::Zero();
  R(0, 0) = sigma_range * sigma_range;
  R(1, 1) = sigma_bearing * sigma_bearing;
  const Mat42 PHt = t.P * H.transpose();
  const Mat2 S = H * PHt + R;
  const Mat42 K = PHt * S.inverse();
  t.x += K * y;
  const Mat4 IKH = Mat4::Identity() - K * H;
  t.P = (IKH * t.P * IKH.transpose() + K * R * K.transpose()).eval();
  t.P = 0.5 * (t.P + t.P.transpose()).eval();
  return true;
}

double TrackEntropy(const Mat4& P) {
  // ln det(2 pi e P) = 4 ln(2 pi e) + ln det P.
  static const double k4Ln2PiE = 4.0 * std::log(2.0 * kPi * std::exp(1.0));
  return 0.5 * (k4Ln2PiE + std::log(P.determinant()));
}

}  // namespace cotrain
