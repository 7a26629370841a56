# One-factor ablation of the -v1 PPO study: v0's tuned entry (ppo_tuned.yml, Optuna study
# 'haptic-ppo') with the -v1 study's discount (gamma 0.99, in the reward normalisation too).
HapticGym/Randomized-v1:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.99}'
  n_steps: 1024
  batch_size: 1024
  n_epochs: 3
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0004263740306096587
  clip_range: 0.1
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
