# The RLlib PPO defaults the paper used: train batch 4000, minibatch 128, 30 epochs,
# lr 5e-5, lambda 1.0, clip 0.3, vf clip 10, kl_coeff 0.2, kl_target 0.01, [256, 256] tanh.
# Four keys depart from RLlib's run, so that the target learns at all (docs/training.md, "configs/paper.yaml"):
#   ppo.value_normalization: true  the critics predict in units of their running value statistics;
#                                  raw, the target's returns (tens to a hundred below zero) saturate
#                                  its tanh critic and the vf clip of 10 passes no gradient
#   model.central_critic: true     each critic also sees the other agent's observation: the
#                                  target's return depends on the observer's track, which the
#                                  target's own 4 entries do not show (with normalisation alone its
#                                  critic explained ~0.0 over the last iterations of 800k steps)
#   train.num_envs: 100            the same 4000-step batch as 100 copies x 40 steps rather than
#   train.fragment_length: 40      40 x 100: more episodes per batch, so that the target's value
#                                  targets vary within every batch (with 40 x 100, two of the last
#                                  20 batches of a run held almost none, and its critic's mean
#                                  explained variance fell to -0.20)
# The policies see only their own observations either way, as in the paper.
seed: 0
env:
  fov: 1.4                 # rad
  sigma_range: 40.0        # m
  sigma_bearing: 0.005     # rad
  kappa_base: 1.05
  entropy_max: 50.0        # nats
  d_max: 5000.0            # m
  t_max: 1200.0            # s (600 steps)
  tau: 0.5                 # Hz
  sigma_accel: 2.0         # m/s^2
  init_pos_sigma: 100.0    # m
  init_vel_sigma: 20.0     # m/s
  init_range_min: 1000.0   # m
  init_range_max: 3000.0   # m
  init_heading_jitter: 0.5 # rad
  ospa_cutoff: 500.0       # m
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
  hidden: [256, 256]
  vf_hidden: [256, 256]
  free_log_std: false
  orthogonal_init: false
  init_log_std: 0.0
  log_std_max: 1.0e+9      # no cap on the action log-std (RLlib has none)
  central_critic: true     # departs from RLlib (above): the value MLP sees both agents' observations
  learn_log_std: true      # false: the free log-std stays at init_log_std
  target:
    init_log_std: 1.0e+9   # the shared model.init_log_std
ppo:
  gamma: 0.99
  lambda: 1.0
  lr: 5.0e-05
  clip_param: 0.3
  vf_clip_param: 10.0
  vf_loss_coeff: 1.0
  kl_coeff: 0.2
  kl_target: 0.01
  entropy_coeff: 0.0
  grad_clip: 0.0
  num_sgd_iter: 30
  sgd_minibatch_size: 128
  train_batch_size: 4000
  adam_eps: 1.0e-08
  lr_anneal: false
  standardize_advantages: true
  value_normalization: true   # departs from RLlib (above): PopArt value targets
  value_norm_decay: 0.1
  fused_update: true       # hand-derived minibatch gradient (false: autograd, for checking)
  observer:                # both agents train with the shared values above (0 = shared)
    lr: 0
    num_sgd_iter: 0
    sgd_minibatch_size: 0
  target:
    lr: 0
    num_sgd_iter: 0
    sgd_minibatch_size: 0
train:
  total_steps: 800000
  num_envs: 100
  fragment_length: 40
  num_threads: 2
  checkpoint_every: 10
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
pool:                      # plain co-training: each agent against the other's latest policy
  enabled: false
  probability: 0.5
  fixed_targets: []
  fixed_probability: 0.0
  fixed_observers: []
  fixed_target_share: 0.5
