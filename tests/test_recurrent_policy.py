"""The whole-sequence LSTM pass (``haptic_gym.controllers.recurrent_policy``) computes the
function of sb3-contrib's stepwise loop: the same outputs and final states, the same gradients
to float32 rounding, on random sequences (hypothesis) and on RecurrentPPO's own minibatches,
whose sequences begin every episode at their first step (the property the one-call pass rests
on); a RecurrentPPO update with it moves the weights as sb3-contrib's policy moves them; and a
model trained with it is scored as RecurrentPPO."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("sb3_contrib")

import torch as th
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

from haptic_gym.controllers.recurrent_policy import WholeSequenceMlpLstmPolicy

ENV_ID = "HapticGym/ActiveDisplay-v0"  # the shortest PHANToM episode
#: float32 rounding of a sum taken in another order, relative to the largest gradient.
GRADIENT_RTOL = 1e-5


def _both(features, states, starts, lstm):
    stepwise = RecurrentActorCriticPolicy._process_sequence(features, states, starts, lstm)
    whole = WholeSequenceMlpLstmPolicy._process_sequence(features, states, starts, lstm)
    return stepwise, whole


def _gradients(output: th.Tensor, tensors: list[th.Tensor]) -> list[th.Tensor]:
    weights = th.linspace(-1.0, 1.0, output.numel()).reshape(output.shape)  # not a plain sum
    return list(th.autograd.grad((weights * output).sum(), tensors))


def _assert_gradients_close(expected: list[th.Tensor], got: list[th.Tensor]) -> None:
    for a, b in zip(expected, got, strict=True):
        scale = float(a.abs().max())
        assert float((a - b).abs().max()) <= GRADIENT_RTOL * max(scale, 1e-12)


@settings(max_examples=40, deadline=None)
@given(n_seq=st.integers(1, 6), length=st.integers(1, 30), input_size=st.integers(1, 5),
       starts=st.lists(st.booleans(), min_size=6, max_size=6), seed=st.integers(0, 2**16))
def test_one_call_equals_the_stepwise_loop_when_episodes_start_first(
        n_seq: int, length: int, input_size: int, starts: list[bool], seed: int) -> None:
    """Sequences whose episodes (if any) start at their first step: the outputs and the final
    states are the loop's bit for bit, the gradients to float32 rounding."""
    generator = th.Generator().manual_seed(seed)
    th.manual_seed(seed)
    lstm = th.nn.LSTM(input_size, 8)
    features = th.randn(n_seq * length, input_size, generator=generator, requires_grad=True)
    episode_starts = th.zeros(n_seq, length)
    episode_starts[:, 0] = th.tensor(starts[:n_seq], dtype=th.float32)
    states = (th.randn(1, n_seq, 8, generator=generator),
              th.randn(1, n_seq, 8, generator=generator))
    (out_a, states_a), (out_b, states_b) = _both(features, states, episode_starts.flatten(),
                                                 lstm)
    assert th.equal(out_a, out_b)
    assert th.equal(states_a[0], states_b[0]) and th.equal(states_a[1], states_b[1])
    tensors = [features, *lstm.parameters()]
    _assert_gradients_close(_gradients(out_a, tensors), _gradients(out_b, tensors))


def test_an_episode_starting_inside_a_sequence_takes_the_loop() -> None:
    """A start after a sequence's first step (no RecurrentPPO buffer makes one) is the loop's
    result exactly, the reset inside the sequence included."""
    th.manual_seed(0)
    lstm = th.nn.LSTM(3, 8)
    features = th.randn(2 * 10, 3)
    episode_starts = th.zeros(2, 10)
    episode_starts[1, 4] = 1.0
    states = (th.randn(1, 2, 8), th.randn(1, 2, 8))
    (out_a, _), (out_b, _) = _both(features, states, episode_starts.flatten(), lstm)
    assert th.equal(out_a, out_b)
    # and the reset matters: one call over the whole sequence would give another output
    one_call, _ = lstm(features.reshape(2, 10, 3).swapaxes(0, 1), states)
    assert not th.allclose(one_call.transpose(0, 1).reshape(20, 8), out_a)


def _tiny_model(policy, seed: int = 3):
    from sb3_contrib import RecurrentPPO

    from haptic_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(ENV_ID, 2, seed=seed, action_repeat=50, history=1)
    return RecurrentPPO(policy, venv, n_steps=128, batch_size=48, n_epochs=1, seed=seed,
                        device="cpu", policy_kwargs={"lstm_hidden_size": 8,
                                                     "net_arch": [16]})


def test_recurrent_ppo_s_minibatches_start_episodes_first_and_evaluate_alike() -> None:
    """On a real rollout (two envs, episodes ending inside it), every minibatch sequence of
    RecurrentPPO's buffer starts its episode at its first step, and ``evaluate_actions`` gives
    sb3-contrib's values, log-probabilities and entropies, and close gradients."""
    stepwise = _tiny_model(RecurrentActorCriticPolicy)
    stepwise.learn(total_timesteps=256)  # two rollouts: the buffer holds the second
    whole = WholeSequenceMlpLstmPolicy(stepwise.observation_space, stepwise.action_space,
                                       lambda _: 0.0, lstm_hidden_size=8, net_arch=[16])
    whole.load_state_dict(stepwise.policy.state_dict())
    assert float(stepwise.rollout_buffer.episode_starts[1:].sum()) > 0  # episodes ended
    minibatches = 0
    for data in stepwise.rollout_buffer.get(48):
        n_seq = data.lstm_states.pi[0].shape[1]
        assert float(data.episode_starts.reshape(n_seq, -1)[:, 1:].abs().sum()) == 0.0
        actions = data.actions
        outputs = [policy.evaluate_actions(data.observations, actions, data.lstm_states,
                                           data.episode_starts)
                   for policy in (stepwise.policy, whole)]
        for a, b in zip(*outputs, strict=True):
            assert th.equal(a, b)
        grads = [_gradients(values + log_prob, list(policy.parameters()))
                 for policy, (values, log_prob, _) in zip((stepwise.policy, whole), outputs,
                                                          strict=True)]
        _assert_gradients_close(*grads)
        minibatches += 1
    assert minibatches == 6  # 256 decisions in minibatches of 48


def test_an_update_moves_the_weights_as_sb3_contrib_s_policy_does() -> None:
    """Two RecurrentPPO runs from one seed, one with each policy: after one rollout and its
    update the weights agree to float32 rounding (RecurrentPPO with it is RecurrentPPO)."""
    runs = []
    for policy in (RecurrentActorCriticPolicy, WholeSequenceMlpLstmPolicy):
        model = _tiny_model(policy, seed=5)
        model.learn(total_timesteps=256)
        runs.append({k: v.clone() for k, v in model.policy.state_dict().items()})
    for name, value in runs[0].items():
        np.testing.assert_allclose(runs[1][name].numpy(), value.numpy(), rtol=1e-4,
                                   atol=1e-6, err_msg=name)


def test_a_run_trained_with_it_loads_and_scores_as_recurrent_ppo(tmp_path: Path) -> None:
    """``policy: WholeSequenceMlpLstmPolicy`` in a hyperparameter file trains RecurrentPPO
    with this policy; its archive loads as RecurrentPPO and is read as ``ppo_lstm`` bare."""
    from sb3_contrib import RecurrentPPO

    from agents.policy import load_agent
    from agents.train import train
    from haptic_gym.score.contestants import _sb3_algo

    conf = tmp_path / "ppo_lstm.yml"
    conf.write_text(f"""
{ENV_ID}:
  n_envs: 2
  policy: 'WholeSequenceMlpLstmPolicy'
  normalize: "{{'norm_obs': True, 'norm_reward': True}}"
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[16], lstm_hidden_size=8)"
""")
    run = train("ppo_lstm", ENV_ID, timesteps=128, seed=1, out=tmp_path / "runs",
                eval_freq=10**9, eval_episodes=1, progress_bar=False, conf=conf,
                env_kwargs={"action_repeat": 10, "history": 1})
    agent = load_agent(run)
    assert isinstance(agent.model, RecurrentPPO)
    assert type(agent.model.policy) is WholeSequenceMlpLstmPolicy
    assert json.loads((run / "agent.json").read_text())["hyperparams"]["policy"] == \
        "WholeSequenceMlpLstmPolicy"
    assert _sb3_algo(run / "model.zip") == "ppo_lstm"
