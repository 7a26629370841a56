# TD3 for the haptic dissipation task (rl-zoo3 format, see ppo.yml).
HapticGym/Randomized-v0: &haptic-td3
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.995
  train_freq: 8
  gradient_steps: 2
  learning_starts: 5000
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
HapticGym/WallContact-v0: *haptic-td3
HapticGym/ActiveWall-v0: *haptic-td3
HapticGym/Resetting-v0: *haptic-td3
HapticGym/ActiveDisplay-v0: *haptic-td3
