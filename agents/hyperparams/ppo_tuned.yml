# PPO hyperparameters from Optuna study 'haptic-ppo', best trial 0
# (mean validation return -145.3), written by:
#   python -m agents.sweep --algo ppo --trials 14 --n-timesteps 200000 --evaluations 4 --eval-episodes 32 --storage agents/sweeps/ppo.journal --study-name haptic-ppo --env-kwargs action_repeat:10 history:4 --no-progress --summary agents/sweeps/ppo.json --write-conf agents/hyperparams/ppo_tuned.yml
# The study's env options (not hyperparameters: give them to agents.train or rl_zoo3.train as --env-kwargs action_repeat:10 history:4).
HapticGym/Randomized-v0: &randomized
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 1024
  batch_size: 1024
  n_epochs: 3
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0004263740306096587
  clip_range: 0.1
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/WallContact-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 1024
  batch_size: 1024
  n_epochs: 3
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0004263740306096587
  clip_range: 0.1
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/ActiveWall-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 1024
  batch_size: 1024
  n_epochs: 3
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0004263740306096587
  clip_range: 0.1
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/Resetting-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 1024
  batch_size: 1024
  n_epochs: 3
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0004263740306096587
  clip_range: 0.1
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/ActiveDisplay-v0:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 1024
  batch_size: 1024
  n_epochs: 3
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0004263740306096587
  clip_range: 0.1
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
# The -v1 task (bounded physical costs) trains with the v0 study's hyperparameters, untuned
# for its reward: the first retraining on the corrected ids.
HapticGym/Randomized-v1: *randomized
