"""The recurrent row trained on the -v1 task (``agents/runs-v1/ppo-lstm-seed*``, the board's
``ppo-lstm-v1``): three blind seeds of sb3-contrib's RecurrentPPO on single frames, whose
actions depend on the LSTM's memory, and whose cards replay from the shipped archives."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RUNS = sorted((ROOT / "agents" / "runs-v1").glob("ppo-lstm-seed*"))
RANDOMIZED = "HapticGym/Randomized-v1"
#: Memory is the LSTM's: one frame, no stacked history (ppo_lstm.yml's header).
OPTIONS = {"action_repeat": 10, "history": 1}


def test_the_lstm_row_is_three_blind_seeds_of_recurrent_ppo_on_single_frames() -> None:
    from sb3_contrib import RecurrentPPO

    from agents.policy import load_agent
    from haptic_gym.score.contestants import resolve

    assert len(RUNS) == 3
    seeds = set()
    for run in RUNS:
        meta = json.loads((run / "agent.json").read_text())
        seeds.add(meta["seed"])
        assert meta["algo"] == "ppo_lstm" and meta["env_id"] == RANDOMIZED
        assert meta["env_kwargs"] == OPTIONS
        assert meta["selected"]["split"] == "validation"
        assert isinstance(load_agent(run).model, RecurrentPPO)
        contestant = resolve(str(run))
        assert contestant.kind == "sb3" and "informed" not in contestant.env_kwargs
    assert seeds == {0, 1, 2}


def test_the_lstm_row_trained_the_v1_entry_with_the_one_call_pass_to_its_budget() -> None:
    """Each seed's hyperparameters are ``ppo_lstm.yml``'s -v1 entry (its policy the one-call
    LSTM pass, the function of sb3-contrib's: tests/test_recurrent_policy.py), trained for
    the same number of decisions as the other seeds, and its model holds that policy."""
    from agents.policy import load_agent
    from agents.train import load_hyperparams
    from haptic_gym.controllers.recurrent_policy import WholeSequenceMlpLstmPolicy

    hyper = load_hyperparams("ppo_lstm", RANDOMIZED,
                             ROOT / "agents" / "hyperparams" / "ppo_lstm.yml")
    assert hyper["policy"] == "WholeSequenceMlpLstmPolicy"
    budgets = set()
    for run in RUNS:
        meta = json.loads((run / "agent.json").read_text())
        assert meta["hyperparams"] == hyper, run.name
        budgets.add(meta["timesteps_asked"])
        assert type(load_agent(run).model.policy) is WholeSequenceMlpLstmPolicy
    assert len(budgets) == 1


def test_a_bare_recurrent_archive_is_read_as_recurrent_ppo() -> None:
    from haptic_gym.score.contestants import _sb3_algo

    assert _sb3_algo(RUNS[0] / "model.zip") == "ppo_lstm"


def _actions(agent, env, seed: int) -> np.ndarray:
    """The agent's actions on one episode, its LSTM state carried from decision to decision."""
    obs, _ = env.reset(seed=seed)
    state, start = None, np.ones(1, dtype=bool)
    out = []
    while True:
        action, state = agent.predict(obs, state=state, episode_start=start,
                                      deterministic=True)
        out.append(float(np.asarray(action).reshape(-1)[0]))
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return np.array(out)


def test_the_lstm_s_actions_depend_on_its_memory() -> None:
    """On a validation episode, seed 0 with its state cleared before every decision acts
    otherwise than with its state carried: it reads its memory, not the frame alone."""
    from agents.policy import load_agent
    from haptic_gym.envs.haptic_env import HapticEnv
    from haptic_gym.evaluation.episodes import env_kwargs_for

    agent = load_agent(RUNS[0])
    env = HapticEnv(**env_kwargs_for(RANDOMIZED, "validation", **agent.env_kwargs))
    carried = _actions(agent, env, 20000)
    # The same observations: replay the carried actions, asking the forgetful policy each step.
    obs, _ = env.reset(seed=20000)
    forgetful = []
    for action in carried:
        chosen, _ = agent.predict(obs, state=None, episode_start=np.ones(1, dtype=bool),
                                  deterministic=True)
        forgetful.append(float(np.asarray(chosen).reshape(-1)[0]))
        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))
        if terminated or truncated:
            break
    forgetful = np.array(forgetful)
    assert len(forgetful) == len(carried) > 100
    assert carried[0] == pytest.approx(forgetful[0], abs=1e-6)  # no memory yet at the start
    assert np.max(np.abs(carried - forgetful)) > 1e-2


@pytest.mark.parametrize("name", ["ppo-lstm-v1-seed0"])
def test_a_shipped_lstm_card_s_episodes_replay(name: str) -> None:
    """The card's first episode of each id, played again from the shipped archive (its LSTM
    state carried, as the score runner carries it), gives the card's return."""
    from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy
    from haptic_gym.score import get_protocol, resolve

    card = json.loads((ROOT / "baselines/results/cards-v4" / name / "card.json").read_text())
    protocol = get_protocol("v4")
    assert card["controller"]["env_kwargs"] == OPTIONS
    contestant = resolve(str(ROOT / "agents/runs-v1" / name.replace("-v1-seed", "-seed")))
    for env_id in protocol.aggregate_ids:
        shipped = next(e for e in card["episodes"] if e["env_id"] == env_id)
        played = evaluate_policy(
            name, env_kwargs_for(env_id, protocol.split, **contestant.env_kwargs),
            lambda venv, e=env_id: contestant.make_policy(venv, e, protocol), [shipped["seed"]],
            env_id)[0]
        assert played["return"] == pytest.approx(shipped["return"], rel=1e-9, abs=1e-12), \
            env_id
