# SAC hyperparameters from Optuna study 'haptic-sac', best trial 2
# (mean validation return -205.5), written by:
#   python -m agents.sweep --algo sac --trials 12 --n-timesteps 200000 --evaluations 4 --eval-episodes 32 --storage agents/sweeps/sac.journal --study-name haptic-sac --env-kwargs action_repeat:10 history:4 --no-progress --summary agents/sweeps/sac.json --write-conf agents/hyperparams/sac_tuned.yml
# The study's env options (not hyperparameters: give them to agents.train or rl_zoo3.train as --env-kwargs action_repeat:10 history:4).
HapticGym/Randomized-v0: &randomized
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  learning_rate: 0.0003417398279907675
  buffer_size: 300000
  batch_size: 128
  gamma: 0.99
  tau: 0.01
  train_freq: 16
  gradient_steps: 1
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-2.2812)
HapticGym/WallContact-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  learning_rate: 0.0003417398279907675
  buffer_size: 300000
  batch_size: 128
  gamma: 0.99
  tau: 0.01
  train_freq: 16
  gradient_steps: 1
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-2.2812)
HapticGym/ActiveWall-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  learning_rate: 0.0003417398279907675
  buffer_size: 300000
  batch_size: 128
  gamma: 0.99
  tau: 0.01
  train_freq: 16
  gradient_steps: 1
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-2.2812)
HapticGym/Resetting-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  learning_rate: 0.0003417398279907675
  buffer_size: 300000
  batch_size: 128
  gamma: 0.99
  tau: 0.01
  train_freq: 16
  gradient_steps: 1
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-2.2812)
HapticGym/ActiveDisplay-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  learning_rate: 0.0003417398279907675
  buffer_size: 300000
  batch_size: 128
  gamma: 0.99
  tau: 0.01
  train_freq: 16
  gradient_steps: 1
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-2.2812)
# The -v1 task (bounded physical costs) trains with the v0 study's hyperparameters, untuned
# for its reward (its gamma, 0.99, is the one the -v1 PPO study chose for PPO).
HapticGym/Randomized-v1: *randomized
