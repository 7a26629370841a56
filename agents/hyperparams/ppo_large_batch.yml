# PPO hyperparameters from Optuna study 'haptic-ppo-large-batch', best trial 0
# (mean validation return -126.4), written by:
#   python -m agents.sweep --algo ppo-large-batch --trials 10 --n-timesteps 300000 --evaluations 4 --eval-episodes 32 --conf agents/hyperparams/ppo.yml --storage agents/sweeps/ppo-large-batch.journal --study-name haptic-ppo-large-batch --env-kwargs action_repeat:10 history:4 --no-progress --summary agents/sweeps/ppo-large-batch.json --write-conf agents/hyperparams/ppo_large_batch.yml
# The study's env options (not hyperparameters: give them to agents.train or rl_zoo3.train as --env-kwargs action_repeat:10 history:4).
HapticGym/Randomized-v0:
  n_envs: 64
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003662525040303342
  clip_range: 0.2
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/WallContact-v0:
  n_envs: 64
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003662525040303342
  clip_range: 0.2
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/ActiveWall-v0:
  n_envs: 64
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003662525040303342
  clip_range: 0.2
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/Resetting-v0:
  n_envs: 64
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003662525040303342
  clip_range: 0.2
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/ActiveDisplay-v0:
  n_envs: 64
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003662525040303342
  clip_range: 0.2
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
HapticGym/Teleop-Randomized-v0:
  n_envs: 64
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003662525040303342
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.5)
HapticGym/Teleop-WallContact-v0:
  n_envs: 64
  n_timesteps: 1000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003662525040303342
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.5)
