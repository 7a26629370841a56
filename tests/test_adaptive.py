"""The identify-then-damp controller: causal, fit on the training split only, its choice the
table's nearest neighbours' best damping, the same episodes batched or alone."""

from __future__ import annotations

import json

import numpy as np
import pytest

from haptic_gym.adaptive import (
    SHIPPED_TABLE,
    SIGNATURE,
    IdentifyThenDamp,
    KnownHandThenDamp,
    SignatureTable,
    contact_signature,
    fit_identify_then_damp,
    shipped,
)
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import env_kwargs_for, run_episode, run_episodes
from haptic_gym.tasks.contact.task import FEATURES, INFORMED_FEATURES

TEST = env_kwargs_for("HapticGym/Randomized-v0", "test")
CONTACT = [name for name, _, _ in FEATURES].index("in_contact")


def _table(window: int = 20) -> SignatureTable:
    rng = np.random.default_rng(0)
    return SignatureTable(identification_action=-0.2, window=window, neighbours=2,
                          grid=(-1.0, 0.0, 0.3), signatures=rng.normal(size=(6, len(SIGNATURE))),
                          returns=rng.normal(size=(6, 3)))


def _observations(seed: int, steps: int = 1500) -> np.ndarray:
    env = HapticEnv(**TEST)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps - 1):
        obs, *_ = env.step(np.array([-0.2], dtype=np.float32))
        out.append(obs)
    return np.array(out)


def _actions(policy: IdentifyThenDamp, observations: np.ndarray) -> np.ndarray:
    actions = []
    for k, obs in enumerate(observations):
        action, _ = policy.predict(obs, episode_start=np.array([k == 0]))
        actions.append(float(action[0]))
    return np.array(actions)


def test_the_controller_is_causal() -> None:
    observations = _observations(seed=2)
    onset = int(np.argmax(observations[:, CONTACT] > 0.5))
    assert onset > 0  # the episode touches the wall
    table = _table()
    base = _actions(IdentifyThenDamp(table), observations)
    rng = np.random.default_rng(1)
    for k in (onset - 1, onset + 5, onset + table.window - 1, onset + table.window + 30):
        perturbed = observations.copy()
        perturbed[k + 1:] += rng.normal(0.0, 1.0, perturbed[k + 1:].shape).astype(np.float32)
        perturbed[k + 1:, CONTACT] = 1.0
        changed = _actions(IdentifyThenDamp(table), perturbed)
        np.testing.assert_array_equal(changed[:k + 1], base[:k + 1])  # samples <= k only
    # Before the window ends it holds a_id; after, the table's choice for what it saw.
    assert (base[:onset + table.window - 1] == np.float32(table.identification_action)).all()
    end = onset + table.window - 1
    seen = observations[onset:end + 1]
    names = [name for name, _, _ in FEATURES]
    signature = contact_signature(seen[:, names.index("velocity")].astype(float),
                                  seen[:, names.index("ve_force")].astype(float),
                                  seen[:, names.index("observed_energy")].astype(float))
    assert (base[end:] == np.float32(table.choose(signature))).all()


def test_the_choice_is_the_nearest_training_episodes_best_damping() -> None:
    signatures = np.array([[0.0] * 5, [0.1] * 5, [5.0] * 5, [5.1] * 5])
    returns = np.array([[-1.0, -5.0], [-2.0, -6.0], [-9.0, -1.0], [-8.0, -2.0]])
    table = SignatureTable(0.0, 10, 2, (-1.0, 0.2), signatures, returns)
    assert table.choose(np.array([0.05] * 5)) == -1.0
    assert table.choose(np.array([4.9] * 5)) == 0.2


def test_it_is_fit_on_the_training_split_only() -> None:
    for split in ("validation", "test"):
        with pytest.raises(ValueError, match="train split only"):
            fit_identify_then_damp(env_kwargs_for("HapticGym/Randomized-v0", split), [0])
    with pytest.raises(ValueError, match="every servo tick"):
        fit_identify_then_damp({**env_kwargs_for("HapticGym/Randomized-v0", "train"),
                                "action_repeat": 10}, [0])
    record = json.loads(SHIPPED_TABLE.read_text())
    assert record["split"] == "train" and record["env_id"] == "HapticGym/Randomized-v0"
    assert len(record["seeds"]) == len(record["signatures"]) == len(record["returns"])


def test_a_tiny_fit_records_what_the_forced_controller_earned() -> None:
    train = env_kwargs_for("HapticGym/Randomized-v0", "train")
    grid = (-1.0, 0.0)
    table = fit_identify_then_damp(train, [50_000, 50_001], grid=grid, window=20, neighbours=1)
    for j, seed in enumerate(table.seeds):
        for c, action in enumerate(grid):
            played = run_episodes(train, lambda venv, a=action: IdentifyThenDamp(
                table, forced=[a]), [seed])[0]
            assert played["return"] == table.returns[j, c]


def test_batched_episodes_are_the_single_env_s() -> None:
    seeds = [1, 4, 8]
    batched = run_episodes(TEST, lambda venv: shipped(), seeds)
    for seed, record in zip(seeds, batched, strict=True):
        assert record["return"] == run_episode(HapticEnv(**TEST), shipped(), seed)["return"]


def test_bad_tables_are_refused() -> None:
    with pytest.raises(ValueError, match="signature table needs"):
        SignatureTable(0.0, 10, 1, (0.0,), np.zeros((2, 3)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="neighbours"):
        SignatureTable(0.0, 10, 5, (0.0,), np.zeros((2, 5)), np.zeros((2, 1)))


def test_the_known_hand_reference_queries_by_the_true_parameters() -> None:
    """Told a training episode's own parameters, it holds that episode's best damping (one
    neighbour), whatever the sensed signature; a features array of the wrong shape is refused."""
    table = SignatureTable(identification_action=-0.2, window=5, neighbours=1,
                           grid=(-1.0, 0.0, 0.3), signatures=np.zeros((3, len(SIGNATURE))),
                           returns=np.array([[-1.0, -5.0, -9.0], [-9.0, -1.0, -5.0],
                                             [-5.0, -9.0, -1.0]]))
    features = np.arange(3 * len(INFORMED_FEATURES), dtype=float).reshape(3, -1)
    policy = KnownHandThenDamp(table, features)
    for episode, best in enumerate(table.grid):
        observation = np.concatenate([np.zeros(len(FEATURES)), features[episode]])
        assert policy._choose(observation, np.zeros(len(SIGNATURE))) == best
    with pytest.raises(ValueError, match="features must be"):
        KnownHandThenDamp(table, features[:2])
