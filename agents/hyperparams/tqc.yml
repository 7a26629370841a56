# TQC (sb3-contrib; Kuznetsov et al. 2020: truncated mixtures of quantile critics, which drop
# the top quantiles of the return's distribution and so overestimate less on heavy-tailed
# returns than SAC's mean critics): the tuned SAC's entry (sac_tuned.yml, Optuna study
# 'haptic-sac') with TQC's defaults for the critics (the top 2 of 25 quantiles dropped per
# net, 2 nets),
# not swept of its own.
HapticGym/Randomized-v0: &randomized-tqc
  n_envs: 4
  n_timesteps: 500000.0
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
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: dict(net_arch=[64, 64], log_std_init=-2.2812, n_quantiles=25, n_critics=2)
# The -v1 task (bounded physical costs) trains with the same entry, as sac-v1 trains with
# sac_tuned.yml's v0 entry: the TQC row is then sac-v1 with quantile critics in place of
# mean critics.
HapticGym/Randomized-v1: *randomized-tqc
