# The configuration the learning diagnosis (python -m agents.diagnose) ran on: agents/hyperparams/sac_tuned.yml
# as it was then (commit 17b2df8), before the study was rerun at a decision every 5 ms. Kept so
# that the diagnosis reproduces from the files on main; the current study is sac_tuned.yml.
# SAC hyperparameters from Optuna study 'haptic-sac', best trial 7
# (mean validation return -680.9), written by:
#   python -m agents.sweep --algo sac --trials 12 --n-timesteps 100000 --evaluations 4 --eval-episodes 32 --storage agents/sweeps/sac.journal --study-name haptic-sac --no-progress --summary agents/sweeps/sac.json --write-conf agents/hyperparams/sac_tuned.yml
HapticGym/Randomized-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.999}'
  learning_rate: 0.0004618888534914155
  buffer_size: 300000
  batch_size: 128
  gamma: 0.999
  tau: 0.005
  train_freq: 16
  gradient_steps: 2
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[256, 256], log_std_init=-1.5707)
HapticGym/WallContact-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.999}'
  learning_rate: 0.0004618888534914155
  buffer_size: 300000
  batch_size: 128
  gamma: 0.999
  tau: 0.005
  train_freq: 16
  gradient_steps: 2
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[256, 256], log_std_init=-1.5707)
HapticGym/ActiveWall-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.999}'
  learning_rate: 0.0004618888534914155
  buffer_size: 300000
  batch_size: 128
  gamma: 0.999
  tau: 0.005
  train_freq: 16
  gradient_steps: 2
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[256, 256], log_std_init=-1.5707)
HapticGym/Resetting-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.999}'
  learning_rate: 0.0004618888534914155
  buffer_size: 300000
  batch_size: 128
  gamma: 0.999
  tau: 0.005
  train_freq: 16
  gradient_steps: 2
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[256, 256], log_std_init=-1.5707)
HapticGym/ActiveDisplay-v0:
  n_envs: 4
  n_timesteps: 300000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.999}'
  learning_rate: 0.0004618888534914155
  buffer_size: 300000
  batch_size: 128
  gamma: 0.999
  tau: 0.005
  train_freq: 16
  gradient_steps: 2
  learning_starts: 5000
  policy_kwargs: dict(net_arch=[256, 256], log_std_init=-1.5707)
