# cotrain default configuration. Units: m, s, rad, Hz. Every environment key is listed with its
# SPEC default (SPEC.md section 2); the training sections are tuned for a 2-core machine.
env:
  fov: 1.4                 # alpha, radar field of view opening, rad
  sigma_range: 40.0        # range noise sigma_d, m
  sigma_bearing: 0.005     # bearing noise sigma_theta, rad
  kappa_base: 1.05         # k in kappa = k^(-dt_z)
  entropy_max: 50.0        # S_max, nats
  d_max: 5000.0            # termination distance, m
  t_max: 1200.0            # episode time limit, s (600 steps)
  tau: 0.5                 # simulation frequency, Hz (dt = 2 s)
  sigma_accel: 2.0         # EKF white-acceleration process noise, m/s^2
  init_pos_sigma: 100.0    # initial track position sigma, m
  init_vel_sigma: 20.0     # initial track velocity sigma, m/s
  init_range_min: 1000.0   # initial observer-target range, m
  init_range_max: 3000.0   # m
  init_heading_jitter: 0.5 # observer heading = toward the target + U(-j, j), rad
  ospa_cutoff: 500.0       # OSPA cut-off c, m
  observer:
    omega_min: -0.25       # rad/s at action -1
    omega_max: 0.25        # rad/s at action +1
    speed: 50.0            # m/s
  target:
    omega_min: -0.75
    omega_max: 0.75
    speed: 20.0
baselines:
  k_observer: 1.0          # P-controller observer gain K_O
  k_target: 0.2            # P-controller target gain K_T
