# The training configuration, mounted into the learner at /etc/cotrain/config/cotrain.yaml and
# passed by --config. It is configs/default.yaml, whole, so that a cluster run trains what
# ./scripts/train.sh trains; scripts/check_manifests.py fails when the two differ. Written by
# `scripts/check_manifests.py --write-configmap`: change configs/default.yaml, regenerate, `kubectl
# apply -k docker/k8s`, then restart the learner (`kubectl -n cotrain rollout restart
# statefulset/cotrain-learner`): it resumes from its checkpoint.
apiVersion: v1
kind: ConfigMap
metadata:
  name: cotrain-config
data:
  cotrain.yaml: |
    # cotrain default configuration: every key of every section. env/baselines are the model's values (docs/model.md).
    # Training is the paper's method, plain co-training (each agent learns against the other's latest
    # policy), with two additions: in 20% of the episodes the observer learns against the scripted
    # P-controller or random target, and in 5% the target learns against the P-controller observer.
    # Chosen for the observer's worst case, its return against best responses trained against it
    # (docs/training.md, "The default: chosen for the observer's worst case"; candidate files in
    # configs/candidates/, this one is coplain_ft2_sd2t5_fpo05.yaml: 1.6M steps, a fixed std of 0.82
    # for the observer and 0.61 for the target).
    # model/ppo/train were chosen earlier by scripts/sweep.sh (docs/training.md, "Choosing the defaults: the sweep").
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
      hidden: [32, 32]         # both agents' policy MLP (docs/training.md, "Narrower networks")
      vf_hidden: [32, 32]      # both agents' value MLP
      free_log_std: true       # state-independent log-std parameter (docs/training.md, "Choosing the defaults")
      orthogonal_init: true
      init_log_std: -0.2       # a fixed exploration std exp(-0.2) = 0.82, the observer's (docs/training.md,
                               # "A fixed std"; 0.61 left more observers exploitable, "The default: ...")
      log_std_max: -0.2        # cap of the action log-std (std <= 0.82), should it be learned
      central_critic: true     # value MLP sees both agents' observations (docs/training.md)
      learn_log_std: false     # the free log-std stays at init_log_std
      observer:                # this agent's own widths, [] = the shared lists above
        hidden: []
        vf_hidden: []
        policy_ignores: []     # observation entries (docs/model.md, section 7) its policy does not see
        init_log_std: 1.0e+9   # this agent's own init_log_std (at most log_std_max), 1e9 = the shared one
      target:
        hidden: []
        vf_hidden: []
        policy_ignores: []
        init_log_std: -0.5     # the target's own fixed std, exp(-0.5) = 0.61: with 0.82 its critic explained
                               # < 0.2 in more runs (its returns pinned near -370), docs/training.md
    ppo:
      gamma: 0.99
      lambda: 0.95
      lr: 0.001
      clip_param: 0.2
      # Value errors are not clipped in effect: discounted returns reach ~100 (r_O in [0, 1],
      # gamma 0.99), and RLlib's default 10 would zero the critic's gradient whenever |V - V_t| > 3.2.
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
      value_normalization: true  # PopArt value targets (docs/training.md, "Value normalisation")
      value_norm_decay: 0.1
      fused_update: true       # hand-derived minibatch gradient (false: autograd, for checking)
      observer:                # this agent's own step sizes, 0 = the shared value above
        lr: 0.003              # (docs/training.md, "Per-agent step sizes"; a rate of 1e-3 gave less
        num_sgd_iter: 10       # robust observers, "The default: chosen for the observer's worst case")
        sgd_minibatch_size: 256
      target:                  # the target's larger steps make it a stronger adversary; they are also
        lr: 0.005              # the settings of the best responses that measure the observer's worst
        num_sgd_iter: 15       # case (scripts/reproduce.sh --exploit-config)
        sgd_minibatch_size: 256
    train:
      total_steps: 1600000     # env steps (both agents step together): the observer's worst case was >= 150
                               # in 48 of 50 runs (with std 0.82 for both: 56 of 60, at 800k 49 of 60;
                               # docs/training.md)
      num_envs: 128            # 128 copies x 32 steps: twice the episodes per batch of 4096, so that the
      fragment_length: 32      # observer's few long episodes still vary (its critic; docs/training.md)
      num_threads: 2
      checkpoint_every: 50
      checkpoint_max_failures: 3  # failed checkpoints in a row that stop the run (docs/reliability.md)
      checkpoint_keep: 5          # newest complete checkpoints kept
      checkpoint_keep_every: 0    # also keep every K-th iteration's checkpoint (0: none)
    eval:                    # evaluation during training (docs/results.md): deterministic episodes of
      every: 10              # the current, P-controller and random observers vs the current target
      episodes: 20           # per observer, episode i seeded seed + i
      seed: 1000003
      num_envs: 64           # env copies stepped together: >= episodes plays each pairing in one round
    service:
      max_policy_lag: 1
      sync: false
      rollout_queue_fragments: 64
      max_unacked_fragments: 1 # per actor: fragments sent but not yet queued by the learner
      max_message_mb: 64
    pool:                    # opponent pool: snapshots (prioritised fictitious self-play, docs/robustness.md)
      enabled: true          # and fixed members; the default uses fixed members only (docs/training.md)
      snapshot_every: 10     # iterations between snapshots of both agents
      capacity: 8            # snapshots kept per agent (oldest evicted)
      probability: 0.0       # chance that an episode plays a pool snapshot (none: snapshots lowered the
                             # observer's worst case, docs/training.md)
      priority_power: 2.0    # snapshot weight (1 - learner's score against it)^power
      score_decay: 0.9       # EMA factor of a snapshot's score per recorded episode
      fixed_targets: [p, random] # scripted targets the observer also learns against: p, random, ts:, ckpt:
      fixed_observers: [p]   # the target also learns against the P-controller observer, so that its value
                             # targets still vary once the co-trained observer wins nearly every step
                             # (docs/training.md, "The default: chosen for the observer's worst case")
      fixed_probability: 0.25 # chance that an episode plays a fixed member (per episode, drawn when one
                             # ends): 75% of the episodes both latest policies, 20% the observer learns
                             # against the P-controller or the random target (10% each), 5% the target
                             # learns against the P-controller observer
      fixed_target_share: 0.2 # share of the fixed-member episodes in which the target learns
    frozen:                  # agents that act but never train (docs/robustness.md); "" = trains
      observer: ""
      target: ""
