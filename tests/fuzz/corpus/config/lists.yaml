model:
  hidden: [32, 32]
train: {num_envs: 8}
seed: 3
