# PPO hyperparameters from Optuna study 'haptic-ppo-v1', best trial 21
# (mean validation return -9.503), written by:
#   python -m agents.sweep --algo ppo --env HapticGym/Randomized-v1 --trials 24 --n-timesteps 600000 --evaluations 4 --eval-episodes 32 --storage agents/sweeps/ppo-v1.journal --study-name haptic-ppo-v1 --conf agents/hyperparams/ppo_tuned.yml --env-kwargs action_repeat:10 history:4 --no-progress --summary agents/sweeps/ppo-v1.json --write-conf agents/hyperparams/ppo_tuned_v1.yml
# The study's env options (not hyperparameters: give them to agents.train or rl_zoo3.train as --env-kwargs action_repeat:10 history:4).
HapticGym/Randomized-v1:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  n_steps: 512
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.9
  learning_rate: 0.00019811527942985234
  clip_range: 0.2
  ent_coef: 0.0034159619901259035
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.7474)
