"""The whole suite in training (:mod:`agents.suite`): its env is its ids' envs row for row, it
never touches the test split, and its shipped rows are three seeds selected on validation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.suite import ENV_KWARGS, SUITE, ConcatVecEnv, make_suite_env
from haptic_gym.envs.sb3 import make_sb3_vec_env

ROOT = Path(__file__).resolve().parents[1]


def test_the_suite_env_is_its_ids_envs_row_for_row() -> None:
    rows = {"HapticGym/Randomized-v1": 2, "HapticGym/ActiveDisplay-v1": 3}
    suite = make_suite_env("train", rows, seed=7)
    alone = [make_sb3_vec_env("HapticGym/Randomized-v1", 2, seed=7, split="train", **ENV_KWARGS),
             make_sb3_vec_env("HapticGym/ActiveDisplay-v1", 3, seed=9, split="train",
                              randomize_hand=True, **ENV_KWARGS)]
    assert suite.num_envs == 5
    obs = suite.reset()
    np.testing.assert_array_equal(obs, np.concatenate([env.reset() for env in alone]))
    rng = np.random.default_rng(0)
    for _ in range(60):
        action = rng.uniform(-1, 1, size=(5, 1)).astype(np.float32)
        got = suite.step(action)
        want = [env.step(action[lo:hi]) for env, lo, hi in zip(alone, (0, 2), (2, 5),
                                                                 strict=True)]
        np.testing.assert_array_equal(got[0], np.concatenate([w[0] for w in want]))
        np.testing.assert_array_equal(got[1], np.concatenate([w[1] for w in want]))
        np.testing.assert_array_equal(got[2], np.concatenate([w[2] for w in want]))
    assert suite.get_attr("num_envs", [0, 4]) == [2, 3]


def test_the_suite_refuses_the_test_split_and_mismatched_spaces() -> None:
    with pytest.raises(ValueError, match="not 'test'"):
        make_suite_env("test", SUITE, seed=0)
    with pytest.raises(ValueError, match="share observation"):
        ConcatVecEnv([make_sb3_vec_env("HapticGym/Randomized-v1", 1, history=4),
                      make_sb3_vec_env("HapticGym/Randomized-v1", 1, history=2)])


def test_the_suite_weighs_every_aggregated_id_equally() -> None:
    from haptic_gym.score.protocol import get_protocol

    assert set(SUITE) == set(get_protocol("v4").aggregate_ids)
    assert len(set(SUITE.values())) == 1


@pytest.mark.parametrize(("method", "conf", "algo"),
                         [("ppo-suite", "ppo_tuned.yml", "ppo"),
                          ("ppo-swept-suite", "ppo_tuned_v1.yml", "ppo"),
                          ("ppo-lstm-suite", "ppo_lstm.yml", "ppo_lstm")])
def test_the_shipped_suite_rows_are_three_seeds_selected_on_the_validation_mix(
        method: str, conf: str, algo: str) -> None:
    from agents.suite import SUITE_ALGOS
    from agents.train import load_hyperparams

    hyper = load_hyperparams("ppo", "HapticGym/Randomized-v1",
                             ROOT / "agents" / "hyperparams" / conf)
    # agent.json keeps a hyperparameter that is not a scalar as its text.
    recorded = {k: (v if isinstance(v, (int, float, str, bool)) else str(v))
                for k, v in hyper.items()}
    runs = sorted((ROOT / "agents" / "runs-v1").glob(f"{method}-seed*"))
    assert len(runs) >= 3
    seeds = set()
    for run in runs:
        meta = json.loads((run / "agent.json").read_text())
        seeds.add(meta["seed"])
        assert meta["method"] == method
        assert meta["hyperparams"] == recorded, run.name
        assert meta["algo"] == algo
        assert meta["suite"] == SUITE and meta["env_kwargs"] == SUITE_ALGOS[algo][1]
        assert meta["selected"]["split"] == "validation"
        assert meta["selected"]["per_id"] == {env_id: 8 for env_id in SUITE}
    assert len(seeds) == len(runs)


def test_a_suite_run_refuses_a_method_name_that_cannot_name_a_row(tmp_path: Path) -> None:
    from agents.suite import train_suite

    with pytest.raises(ValueError, match="'PPO suite' is not a lower-case name"):
        train_suite(0, 8, tmp_path, method="PPO suite")
    assert not any(tmp_path.iterdir())


def test_a_recurrent_suite_run_trains_on_single_frames_and_ships_its_archive(
        tmp_path: Path) -> None:
    """``--algo ppo_lstm``: RecurrentPPO on the suite's rows with single frames, shipped as an
    SB3 archive that the score runner reads as a recurrent, blind contestant."""
    from sb3_contrib import RecurrentPPO

    from agents.policy import load_agent
    from agents.suite import RECURRENT_ENV_KWARGS, ship, train_suite
    from haptic_gym.score.contestants import resolve

    conf = tmp_path / "tiny_lstm.yml"
    conf.write_text("""
HapticGym/Randomized-v1:
  n_envs: 8
  policy: WholeSequenceMlpLstmPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.995}"
  n_steps: 16
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[8], lstm_hidden_size=8)"
""")
    run = train_suite(0, 128, tmp_path / "runs", eval_freq=10**9, hyperparams=conf,
                      method="tiny-lstm-suite", algo="ppo_lstm")
    meta = json.loads((run / "agent.json").read_text())
    assert meta["algo"] == "ppo_lstm" and meta["env_kwargs"] == RECURRENT_ENV_KWARGS
    assert "--algo ppo_lstm" in meta["command"]
    shipped = ship(run, tmp_path / "shipped")
    assert shipped.name == "tiny-lstm-suite-seed0"
    assert {p.name for p in shipped.iterdir()} == {"model.zip", "obs_normalization.npz",
                                                   "evaluations.npz", "agent.json"}
    assert isinstance(load_agent(shipped).model, RecurrentPPO)
    contestant = resolve(str(shipped))
    assert contestant.kind == "sb3" and contestant.env_kwargs == RECURRENT_ENV_KWARGS


def test_the_suite_refuses_an_algorithm_it_does_not_train(tmp_path: Path) -> None:
    from agents.suite import train_suite

    with pytest.raises(ValueError, match="not 'sac'"):
        train_suite(0, 8, tmp_path, algo="sac")
    assert not any(tmp_path.iterdir())
