# One-factor ablation of the -v1 PPO study (ppo_tuned_v1.yml, Optuna study 'haptic-ppo-v1'):
# its best trial's entry with v0's discount (gamma 0.995, in the reward normalisation too).
HapticGym/Randomized-v1:
  n_envs: 8
  n_timesteps: 1500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True, ''gamma'': 0.995}'
  n_steps: 512
  batch_size: 1024
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.9
  learning_rate: 0.00019811527942985234
  clip_range: 0.2
  ent_coef: 0.0034159619901259035
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.7474)
