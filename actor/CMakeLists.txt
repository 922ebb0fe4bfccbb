# actor/: filled in by the PPO and service issues.
