# PPO for the haptic dissipation task: the shipped reference agent's hyperparameters
# (agents/reference/agent.json; chosen by the Optuna study of agents/hyperparams/ppo_tuned.yml),
# with the env options of agents/hyperparams/env_kwargs.yml (10 servo ticks a decision, 4 frames).
# rl-zoo3 reads this file as is, the env options given on its command line:
#   python -m rl_zoo3.train --gym-packages haptic_gym --env HapticGym/Randomized-v0 --algo ppo \
#       -conf agents/hyperparams/ppo.yml --env-kwargs action_repeat:10 history:4
# and so does `python -m agents.train --algo ppo` (which reads env_kwargs.yml itself).
HapticGym/Randomized-v0: &haptic-ppo
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  n_steps: 1024
  batch_size: 1024
  n_epochs: 3
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0004263740306096587
  clip_range: 0.1
  ent_coef: 4.2436013233332594e-08
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)"
HapticGym/WallContact-v0: *haptic-ppo
HapticGym/ActiveWall-v0: *haptic-ppo
HapticGym/Resetting-v0: *haptic-ppo
HapticGym/ActiveDisplay-v0: *haptic-ppo
# The teleoperation ids: the PPO their shipped agents (agents/teleop/) were trained with, for a
# 14-feature observation and two actions (a damping at each port), each step 10 servo samples;
# an episode is 303 steps.
HapticGym/Teleop-Randomized-v0: &teleop-ppo
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  n_steps: 512
  batch_size: 512
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.5)"
HapticGym/Teleop-WallContact-v0: *teleop-ppo
# The bounded-cost teleoperation ids (-v1) train with the same entry: it was not swept again.
HapticGym/Teleop-Randomized-v1: *teleop-ppo
HapticGym/Teleop-WallContact-v1: *teleop-ppo
