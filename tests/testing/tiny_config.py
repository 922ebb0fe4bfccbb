"""The tiny training config of the Python tests: a few hundred env steps train in about a second.

The binaries read it over configs/default.yaml, so every key it does not name is the default's
(the shared PPO keys it sets replace the default's per-agent values, README "Configuration").
"""


def tiny_config(checkpoint_every=2, eval_every=0, eval_episodes=None):
    """YAML text: 8 copies x 32 steps, batches of 256, one epoch, 16-wide networks."""
    text = f"""\
train:
  num_envs: 8
  fragment_length: 32
  num_threads: 1
  checkpoint_every: {checkpoint_every}
ppo:
  train_batch_size: 256
  sgd_minibatch_size: 128
  num_sgd_iter: 1
model:
  hidden: [16, 16]
  vf_hidden: [16, 16]
eval:
  every: {eval_every}
"""
    if eval_episodes is not None:
        text += f"  episodes: {eval_episodes}\n"
    return text
