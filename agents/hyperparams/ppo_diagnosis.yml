# The configuration the learning diagnosis (python -m agents.diagnose) ran on: agents/hyperparams/ppo_tuned.yml
# as it was then (commit 17b2df8), before the study was rerun at a decision every 5 ms. Kept so
# that the diagnosis reproduces from the files on main; the current study is ppo_tuned.yml.
# PPO hyperparameters from Optuna study 'haptic-ppo', best trial 15
# (mean validation return -632), written by:
#   python -m agents.sweep --algo ppo --trials 16 --n-timesteps 250000 --evaluations 4 --eval-episodes 32 --storage agents/sweeps/ppo.journal --study-name haptic-ppo --no-progress --summary agents/sweeps/ppo.json --write-conf agents/hyperparams/ppo_tuned.yml
HapticGym/Randomized-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  n_steps: 1024
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.00013957246437983146
  clip_range: 0.2
  ent_coef: 0.008664458981605042
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.6802)
HapticGym/WallContact-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  n_steps: 1024
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.00013957246437983146
  clip_range: 0.2
  ent_coef: 0.008664458981605042
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.6802)
HapticGym/ActiveWall-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  n_steps: 1024
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.00013957246437983146
  clip_range: 0.2
  ent_coef: 0.008664458981605042
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.6802)
HapticGym/Resetting-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  n_steps: 1024
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.00013957246437983146
  clip_range: 0.2
  ent_coef: 0.008664458981605042
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.6802)
HapticGym/ActiveDisplay-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  n_steps: 1024
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.00013957246437983146
  clip_range: 0.2
  ent_coef: 0.008664458981605042
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-1.6802)
