# SAC for the haptic dissipation task (rl-zoo3 format, see ppo.yml).
HapticGym/Randomized-v0: &haptic-sac
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.995
  tau: 0.01
  train_freq: 8
  gradient_steps: 2
  learning_starts: 5000
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
HapticGym/WallContact-v0: *haptic-sac
HapticGym/ActiveWall-v0: *haptic-sac
HapticGym/Resetting-v0: *haptic-sac
HapticGym/ActiveDisplay-v0: *haptic-sac
