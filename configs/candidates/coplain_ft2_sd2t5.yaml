# Candidate coplain_ft2_sd2t5: coplain_ft2_sd2 with the target's fixed std back at exp(-0.5) = 0.61 (model.target.init_log_std -0.5); the observer keeps 0.82. The default of 2026-12-24 before coplain_ft2_sd2t5_fpo05 (with train.total_steps 1600000).
# docs/training.md, "The default: chosen for the observer's worst case".
seed: 0
env:
  fov: 1.4
  sigma_range: 40.0
  sigma_bearing: 0.005
  kappa_base: 1.05
  entropy_max: 50.0
  d_max: 5000.0
  t_max: 1200.0
  tau: 0.5
  sigma_accel: 2.0
  init_pos_sigma: 100.0
  init_vel_sigma: 20.0
  init_range_min: 1000.0
  init_range_max: 3000.0
  init_heading_jitter: 0.5
  ospa_cutoff: 500.0
  observer:
    omega_min: -0.25
    omega_max: 0.25
    speed: 50.0
  target:
    omega_min: -0.75
    omega_max: 0.75
    speed: 20.0
baselines:
  k_observer: 1.0
  k_target: 0.2
model:
  hidden:
  - 32
  - 32
  vf_hidden:
  - 32
  - 32
  free_log_std: true
  orthogonal_init: true
  init_log_std: -0.2
  log_std_max: -0.2
  central_critic: true
  learn_log_std: false
  target:
    init_log_std: -0.5
ppo:
  gamma: 0.99
  lambda: 0.95
  lr: 0.001
  clip_param: 0.2
  vf_clip_param: 10000.0
  vf_loss_coeff: 1.0
  kl_coeff: 0.2
  kl_target: 0.01
  entropy_coeff: 0.0
  grad_clip: 0.0
  num_sgd_iter: 6
  sgd_minibatch_size: 512
  train_batch_size: 4096
  adam_eps: 1.0e-05
  lr_anneal: true
  standardize_advantages: true
  value_normalization: true
  value_norm_decay: 0.1
  fused_update: true
  observer:
    lr: 0.003
    num_sgd_iter: 10
    sgd_minibatch_size: 256
  target:
    lr: 0.005
    num_sgd_iter: 15
    sgd_minibatch_size: 256
train:
  total_steps: 800000
  num_envs: 128
  fragment_length: 32
  num_threads: 2
  checkpoint_every: 50
  checkpoint_max_failures: 3
  checkpoint_keep: 5
  checkpoint_keep_every: 0
eval:
  every: 10
  episodes: 20
  seed: 1000003
  num_envs: 64
service:
  max_policy_lag: 1
  sync: false
  rollout_queue_fragments: 64
  max_message_mb: 64
pool:
  enabled: true
  snapshot_every: 10
  capacity: 8
  probability: 0.0
  priority_power: 2.0
  score_decay: 0.9
  fixed_targets:
  - p
  - random
  fixed_observers: []
  fixed_probability: 0.2
  fixed_target_share: 0.5
