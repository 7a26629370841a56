# Recurrent PPO (sb3-contrib's RecurrentPPO, an LSTM in the actor and the critic): the tuned
# PPO's entry (ppo_tuned.yml, Optuna study 'haptic-ppo') with the MLP's first layer replaced by
# an LSTM of 64 units, not swept of its own. Memory is the LSTM's: train it with history:1
# (python -m agents.train --algo ppo_lstm --conf agents/hyperparams/ppo_lstm.yml
#  --env-kwargs action_repeat:10 history:1).
HapticGym/Randomized-v0: &randomized-lstm
  n_envs: 8
  n_timesteps: 500000.0
  policy: MlpLstmPolicy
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
  policy_kwargs: dict(net_arch=dict(pi=[64], vf=[64]), lstm_hidden_size=64, log_std_init=-1.3633)
# The -v1 task (bounded physical costs) trains with the same entry, as ppo-v1 trains with
# ppo_tuned.yml's v0 entry: the LSTM row is then ppo-v1 with memory in place of frames. Its
# policy is sb3-contrib's MlpLstmPolicy with the training pass in one LSTM call per sequence
# (haptic_gym/controllers/recurrent_policy.py: the same function, its throughput in the
# training-bench block of docs/learning.md), so that the row can train until its curve flattens.
HapticGym/Randomized-v1:
  <<: *randomized-lstm
  policy: WholeSequenceMlpLstmPolicy
