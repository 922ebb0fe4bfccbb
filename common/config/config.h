// Configuration: one struct per component, loaded from YAML and validated where it is loaded.
// Every key of every struct is declared once, in its VisitFields function; loading rejects unknown
// keys, wrong types and out-of-range values with a message naming the key and the value.
// Units: metres, seconds, radians, Hz, unless a key says otherwise.
#pragma once

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "common/config/eval_config.h"
#include "common/config/fields.h"
#include "common/config/frozen_config.h"
#include "common/config/pool_config.h"
#include "common/config/ppo_config.h"
#include "common/config/service_config.h"
#include "common/util/status.h"

namespace cotrain {

// One moving platform's limits (docs/model.md, section 2).
struct PlatformConfig {
  double omega_min = 0.0;  // rad/s, turn rate at action -1
  double omega_max = 0.0;  // rad/s, turn rate at action +1
  double speed = 0.0;      // m/s, constant forward speed
};

template <class V>
void VisitFields(PlatformConfig& c, V& v) {
  v("omega_min", c.omega_min, Bounds::Any(), "turn rate at action -1, rad/s");
  v("omega_max", c.omega_max, Bounds::Any(), "turn rate at action +1, rad/s");
  v("speed", c.speed, Bounds::Positive(), "constant forward speed, m/s");
}

// The tracking environment (docs/model.md, sections 1-9 and 11).
struct EnvConfig {
  double fov = 1.4;                  // alpha, full opening of the radar's field of view, rad
  double sigma_range = 40.0;         // sigma_d, m
  double sigma_bearing = 0.005;      // sigma_theta, rad
  double kappa_base = 1.05;          // k in kappa = k^(-dt_z), > 1
  double entropy_max = 50.0;         // S_max, nats
  double d_max = 5000.0;             // termination distance, m
  double t_max = 1200.0;             // episode length limit, s (600 steps at tau = 0.5 Hz)
  double tau = 0.5;                  // simulation frequency, Hz (dt = 1/tau)
  double sigma_accel = 2.0;          // EKF white-acceleration process noise, m/s^2
  double init_pos_sigma = 100.0;     // initial track position error and sigma, m
  double init_vel_sigma = 20.0;      // initial track velocity sigma, m/s
  double init_range_min = 1000.0;    // initial observer-target range, m
  double init_range_max = 3000.0;    // m
  double init_heading_jitter = 0.5;  // observer heading = toward target + U(-j, j), rad
  double ospa_cutoff = 500.0;        // OSPA cut-off c, m
  PlatformConfig observer{-0.25, 0.25, 50.0};
  PlatformConfig target{-0.75, 0.75, 20.0};

  double dt() const { return 1.0 / tau; }
  int max_steps() const { return static_cast<int>(std::lround(t_max * tau)); }
};

template <class V>
void VisitFields(EnvConfig& c, V& v) {
  v("fov", c.fov, Bounds::LeftOpen(0.0, 2.0 * std::numbers::pi), "radar FOV opening alpha, rad");
  v("sigma_range", c.sigma_range, Bounds::Positive(), "range noise sigma_d, m");
  v("sigma_bearing", c.sigma_bearing, Bounds::Positive(), "bearing noise sigma_theta, rad");
  v("kappa_base", c.kappa_base, Bounds::Open(1.0, 1e9), "k in kappa = k^-dt_z, > 1");
  v("entropy_max", c.entropy_max, Bounds::Positive(), "S_max, nats");
  v("d_max", c.d_max, Bounds::Positive(), "termination distance, m");
  v("t_max", c.t_max, Bounds::Positive(), "episode time limit, s");
  v("tau", c.tau, Bounds::Positive(), "simulation frequency, Hz");
  v("sigma_accel", c.sigma_accel, Bounds::NonNegative(), "EKF process noise sigma_a, m/s^2");
  v("init_pos_sigma", c.init_pos_sigma, Bounds::Positive(), "initial track position sigma, m");
  v("init_vel_sigma", c.init_vel_sigma, Bounds::Positive(), "initial track velocity sigma, m/s");
  v("init_range_min", c.init_range_min, Bounds::Positive(), "initial range lower bound, m");
  v("init_range_max", c.init_range_max, Bounds::Positive(), "initial range upper bound, m");
  v("init_heading_jitter", c.init_heading_jitter, Bounds::Closed(0.0, std::numbers::pi),
    "observer initial heading error bound, rad");
  v("ospa_cutoff", c.ospa_cutoff, Bounds::Positive(), "OSPA cut-off c, m");
  v.Section("observer", c.observer);
  v.Section("target", c.target);
}

// The hand-written baseline policies (docs/model.md, section 10).
struct BaselineConfig {
  double k_observer = 1.0;  // K_O
  double k_target = 0.2;    // K_T
};

template <class V>
void VisitFields(BaselineConfig& c, V& v) {
  v("k_observer", c.k_observer, Bounds::Any(), "P-controller observer gain K_O");
  v("k_target", c.k_target, Bounds::Any(), "P-controller target gain K_T");
}

// The whole configuration file. Later components add their struct here and one Section line below.
struct Config {
  EnvConfig env;
  BaselineConfig baselines;
  ModelConfig model;
  PpoConfig ppo;
  TrainConfig train;
  ServiceConfig service;
  EvalConfig eval;
  FrozenConfig frozen;          // an agent fixed to a policy spec, never trained
  PoolConfig pool;              // opponent pool (prioritised fictitious self-play)
  unsigned long long seed = 0;  // base seed of the run
};

template <class V>
void VisitFields(Config& c, V& v) {
  v.Section("env", c.env);
  v.Section("baselines", c.baselines);
  v.Section("model", c.model);
  v.Section("ppo", c.ppo);
  v.Section("train", c.train);
  v.Section("service", c.service);
  v.Section("eval", c.eval);
  v.Section("frozen", c.frozen);
  v.Section("pool", c.pool);
  v("seed", c.seed, Bounds::Any(), "base seed of the run");
}

// Checks relations between fields that single-field bounds cannot express.
Status ValidateConfig(const Config& c);

// Parses YAML text. `origin` names the source in error messages (a file path or "<string>").
Result<Config> LoadConfigFromString(const std::string& yaml,
                                    const std::string& origin = "<string>");
Result<Config> LoadConfigFromFile(const std::string& path);

// `yaml` over `base_yaml`: the keys `yaml` sets replace the base's (sections merged key by key,
// lists replaced whole), every other key is the base's. Errors are reported against `origin`
// (the file of `yaml`); `base_yaml` must load by itself.
Result<Config> LoadConfigOver(const std::string& base_yaml, const std::string& yaml,
                              const std::string& origin);

// The complete configuration as YAML (every key), loadable by LoadConfigFromString.
std::string DumpConfig(const Config& c);

}  // namespace cotrain
