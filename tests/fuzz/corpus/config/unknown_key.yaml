env:
  fov: 1.0
  observer: {speed: 30}
ppo: {lr: 0.001, hidden_dummy: 1}
