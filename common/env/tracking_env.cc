#include "common/env/tracking_env.h"

#include <algorithm>
#include <cmath>

#include "common/util/check.h"

namespace cotrain {

namespace {

template <class T>
T Clip1(double v) {
  return static_cast<T>(v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v));
}

}  // namespace

TrackingEnv::TrackingEnv(const EnvConfig& config, uint64_t seed)
    : config_(config),
      dt_(config.dt()),
      max_steps_(config.max_steps()),
      inv_kappa_base_(1.0 / config.kappa_base),
      rng_(seed) {}

void TrackingEnv::Reset(float* obs_observer, float* obs_target) {
  target_ = Platform{0.0, 0.0, rng_.UniformAngle(), 0.0};
  const double range = rng_.Uniform(config_.init_range_min, config_.init_range_max);
  const double beta = rng_.UniformAngle();
  const double jitter = rng_.Uniform(-config_.init_heading_jitter, config_.init_heading_jitter);
  observer_.x = target_.x + range * std::cos(beta);
  observer_.y = target_.y + range * std::sin(beta);
  // Pointing at the target is the direction beta + pi.
  observer_.phi = WrapAngle(beta + kPi + jitter);
  observer_.omega = 0.0;

  const double ex = config_.init_pos_sigma * rng_.Normal();
  const double ey = config_.init_pos_sigma * rng_.Normal();
  track_.x = Vec4(target_.x + ex, target_.y + ey, 0.0, 0.0);
  track_.P = Mat4::Zero();
  track_.P(0, 0) = track_.P(1, 1) = config_.init_pos_sigma * config_.init_pos_sigma;
  track_.P(2, 2) = track_.P(3, 3) = config_.init_vel_sigma * config_.init_vel_sigma;

  t_ = 0;
  done_ = false;
  terminated_ = false;
  return_ = 0.0;
  ospa_sum_ = 0.0;
  RadarLook();
  dt_z_ = 0;  // docs/model.md, section 6: zero after reset whether or not the first look measured
  kappa_ = 1.0;
  UpdateDerived();
  WriteObservations(obs_observer, obs_target);
}

StepResult TrackingEnv::Step(double action_observer, double action_target, float* obs_observer,
                             float* obs_target) {
  COTRAIN_CHECK(!done_);
  const double omega_o =
      ActionToTurnRate(action_observer, config_.observer.omega_min, config_.observer.omega_max);
  const double omega_t =
      ActionToTurnRate(action_target, config_.target.omega_min, config_.target.omega_max);
  MovePlatform(observer_, config_.observer.speed, omega_o, dt_);
  MovePlatform(target_, config_.target.speed, omega_t, dt_);
  EkfPredict(track_, dt_, config_.sigma_accel);
  RadarLook();
  ++t_;
  UpdateDerived();

  StepResult r;
  r.reward_observer = ObserverReward();
  r.reward_target = -r.reward_observer;
  r.terminated = d_ > config_.d_max || d_tilde_ > config_.d_max;
  r.truncated = !r.terminated && t_ == max_steps_;
  return_ += r.reward_observer;
  ospa_sum_ += std::min(position_error(), config_.ospa_cutoff);
  done_ = r.done();
  terminated_ = r.terminated;
  WriteObservations(obs_observer, obs_target);
  return r;
}

void TrackingEnv::RadarLook() {
  d_ = Distance(observer_.x, observer_.y, target_.x, target_.y);
  theta_t_ = Bearing(observer_, target_.x, target_.y);
  measured_ = InFieldOfView(theta_t_, config_.fov);
  if (measured_) {
    z_(0) = d_ + config_.sigma_range * rng_.Normal();
    z_(1) = theta_t_ + config_.sigma_bearing * rng_.Normal();
    EkfUpdate(track_, z_, observer_, config_.sigma_range, config_.sigma_bearing);
    dt_z_ = 0;
    kappa_ = 1.0;
  } else {
    ++dt_z_;
    kappa_ *= inv_kappa_base_;
  }
}

void TrackingEnv::UpdateDerived() {
  entropy_ = TrackEntropy(track_.P);
  d_tilde_ = Distance(observer_.x, observer_.y, track_.x(0), track_.x(1));
  theta_o_ = Bearing(target_, observer_.x, observer_.y);
}

double TrackingEnv::ObserverReward() const {
  return 1.0 - std::min(entropy_, config_.entropy_max) / config_.entropy_max;
}

double TrackingEnv::position_error() const {
  return Distance(target_.x, target_.y, track_.x(0), track_.x(1));
}

EpisodeStats TrackingEnv::episode_stats() const {
  EpisodeStats s;
  s.observer_return = return_;
  s.length = t_;
  s.ospa = (ospa_sum_ + (max_steps_ - t_) * config_.ospa_cutoff) / max_steps_;
  s.terminated = terminated_;
  return s;
}

template <class T>
void TrackingEnv::WriteObservations(T* o, T* g) const {
  // sin and cos of theta_tilde = atan2(dy, dx) - phi_O, from the rotated offset (no trig needed).
  const double dx = track_.x(0) - observer_.x;
  const double dy = track_.x(1) - observer_.y;
  const double c = std::cos(observer_.phi);
  const double s = std::sin(observer_.phi);
  double sin_tt = 0.0;
  double cos_tt = 1.0;
  if (d_tilde_ > 0.0) {
    sin_tt = (dy * c - dx * s) / d_tilde_;
    cos_tt = (dx * c + dy * s) / d_tilde_;
  }
  o[0] = Clip1<T>(observer_.omega / config_.observer.omega_max);
  o[1] = Clip1<T>(kappa_);
  o[2] = Clip1<T>(d_tilde_ / config_.d_max);
  o[3] = Clip1<T>(sin_tt);
  o[4] = Clip1<T>(cos_tt);
  o[5] = Clip1<T>(entropy_ / config_.entropy_max);

  g[0] = Clip1<T>(target_.omega / config_.target.omega_max);
  g[1] = Clip1<T>(d_ / config_.d_max);
  g[2] = Clip1<T>(std::sin(theta_o_));
  g[3] = Clip1<T>(std::cos(theta_o_));
}

template void TrackingEnv::WriteObservations<float>(float*, float*) const;
template void TrackingEnv::WriteObservations<double>(double*, double*) const;

}  // namespace cotrain
