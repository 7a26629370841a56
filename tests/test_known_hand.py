"""The causal informed reference: its features, its fit (the train split only, the validation
split choosing the penalty alone), its causality (it reads the informed block and nothing
else) and the shipped fit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from haptic_gym import known_hand
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation import episodes
from haptic_gym.evaluation.episodes import env_kwargs_for
from haptic_gym.known_hand import (
    KnownHandConstant,
    episode_features,
    fit_known_hand_constant,
    quadratic_features,
    shipped,
)
from haptic_gym.tasks.contact.task import INFORMED_FEATURES

RANDOMIZED = "HapticGym/Randomized-v1"
D = len(INFORMED_FEATURES)


def test_the_quadratic_features_are_one_the_features_and_their_products() -> None:
    z = np.array([[2.0, 3.0]])
    np.testing.assert_array_equal(quadratic_features(z), [[1.0, 2.0, 3.0, 4.0, 6.0, 9.0]])
    assert quadratic_features(np.zeros((5, D))).shape == (5, 1 + D + D * (D + 1) // 2)


@pytest.fixture(scope="module")
def tiny_fit(request) -> tuple:
    """A fit on 12 training and 6 validation episodes, every split the fit asks to play
    recorded."""
    asked = []
    real_returns, real_features = episodes.constant_returns, known_hand.episode_features
    patch = pytest.MonkeyPatch()

    def returns(env_kwargs, actions, seeds):
        asked.append(("returns", env_kwargs["split"], tuple(seeds)))
        return real_returns(env_kwargs, actions, seeds)

    def features(env_id, split, seeds):
        asked.append(("features", split, tuple(seeds)))
        return real_features(env_id, split, seeds)

    patch.setattr(episodes, "constant_returns", returns)
    patch.setattr(known_hand, "episode_features", features)
    try:
        fit, selection = fit_known_hand_constant(RANDOMIZED, range(12), range(100, 106),
                                                 grid=(-1.0, -0.2, 0.2),
                                                 penalties=(0.01, 1.0))
    finally:
        patch.undo()
    return fit, selection, asked


def test_the_fit_plays_the_train_split_and_selects_on_validation_alone(tiny_fit) -> None:
    fit, selection, asked = tiny_fit
    assert {split for _, split, _ in asked} == {"train", "validation"}
    assert fit.split == "train" and fit.seeds == tuple(range(12))
    assert [p["penalty"] for p in selection["penalties"]] == [0.01, 1.0]
    assert fit.penalty == selection["chosen_penalty"] == max(
        selection["penalties"], key=lambda p: (p["iqm"], p["mean"]))["penalty"]
    # The weights are the ridge regression of the training episodes alone: refit from them.
    fast = env_kwargs_for(RANDOMIZED, "train", action_repeat=10)
    costs = np.log1p(-episodes.constant_returns(fast, fit.grid, list(range(12))).T)
    x = episode_features(RANDOMIZED, "train", range(12))
    phi = quadratic_features((x - fit.mean) / fit.scale)
    penalised = np.eye(phi.shape[1])
    penalised[0, 0] = 0.0
    again = np.linalg.solve(phi.T @ phi + fit.penalty * len(phi) * penalised, phi.T @ costs)
    np.testing.assert_allclose(fit.weights, again, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fit.mean, x.mean(axis=0))


def test_the_reference_reads_the_informed_block_and_nothing_else(tiny_fit) -> None:
    fit = tiny_fit[0]
    env = HapticEnv(**env_kwargs_for(RANDOMIZED, "test", informed=True))
    obs, _ = env.reset(seed=3)
    action, _ = fit.predict(obs)
    assert action.shape == (1,) and float(action[0]) in fit.grid
    shaken = obs.copy()
    shaken[:-D] = np.random.default_rng(0).uniform(-50, 50, len(obs) - D)
    assert fit.predict(shaken)[0] == action
    batch, _ = fit.predict(np.stack([obs, shaken]))
    assert batch.shape == (2, 1) and (batch == action).all()
    np.testing.assert_array_equal(fit.choose(obs[-D:][None]),
                                  fit.choose(episode_features(RANDOMIZED, "test", [3])))


def test_a_fit_from_another_split_or_of_the_wrong_shape_is_refused(tiny_fit) -> None:
    record = tiny_fit[0].to_dict()
    assert KnownHandConstant.from_dict(record).grid == tiny_fit[0].grid
    with pytest.raises(ValueError, match="train split"):
        KnownHandConstant.from_dict({**record, "split": "test"})
    with pytest.raises(ValueError, match="weights"):
        KnownHandConstant.from_dict({**record, "weights": [[0.0]]})
    with pytest.raises(ValueError, match="training and validation seeds"):
        fit_known_hand_constant(RANDOMIZED, [], [1])
    with pytest.raises(ValueError, match="penalties must be positive"):
        fit_known_hand_constant(RANDOMIZED, [1], [1], penalties=(0.0,))


def test_the_shipped_fit_is_of_the_train_split_and_chose_its_penalty_on_validation() -> None:
    record = json.loads(known_hand.SHIPPED_FIT.read_text())
    fit = shipped()
    assert fit.env_id == RANDOMIZED and fit.split == "train" and len(fit.seeds) >= 1000
    chosen = max(record["selection"]["penalties"], key=lambda p: (p["iqm"], p["mean"]))
    assert fit.penalty == chosen["penalty"] == record["selection"]["chosen_penalty"]
