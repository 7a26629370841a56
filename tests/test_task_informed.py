"""The informed option: the episode's parameters appended to the observation, and nothing else
changed; refused by the score protocol."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from haptic_gym import score as scoring
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.envs.vector import HapticVectorEnv
from haptic_gym.sim.params import NOMINAL_HAND, PHANTOM
from haptic_gym.tasks.contact.task import INFORMED_FEATURES, informed_features

KWARGS = {"scenario": "randomized", "split": "test", "history": 2, "action_repeat": 10}


def _episode(informed: bool, seed: int, actions: np.ndarray):
    env = HapticEnv(**KWARGS, informed=informed)
    obs, _ = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return env, np.array(observations), rewards, infos


def test_informed_changes_only_the_observation_and_appends_the_episode_s_parameters() -> None:
    actions = np.random.default_rng(3).uniform(-1, 1, (300, 1)).astype(np.float32)
    for seed in (0, 7):
        _, blind, blind_rewards, blind_infos = _episode(False, seed, actions)
        env, informed, rewards, infos = _episode(True, seed, actions)
        assert rewards == blind_rewards and infos == blind_infos  # same episode, bit for bit
        d = len(INFORMED_FEATURES)
        assert informed.shape[1] == blind.shape[1] + d
        np.testing.assert_array_equal(informed[:, :-d], blind)
        expected = np.repeat(informed_features(env.scenario)[None], len(informed), axis=0)
        np.testing.assert_array_equal(informed[:, -d:], expected)
        assert env.observation_space.shape == (informed.shape[1],)
        assert env.env_config.observation_names[-d:] == tuple(n for n, _, _ in INFORMED_FEATURES)


def test_the_informed_features_are_the_parameters_meaning() -> None:
    env = HapticEnv(**KWARGS, informed=True)
    env.reset(seed=4)
    s = env.scenario
    features = dict(zip([n for n, _, _ in INFORMED_FEATURES], informed_features(s), strict=True))
    assert np.isclose(np.exp(features["hand_mass"]) * NOMINAL_HAND.mass, s.hand.mass, rtol=1e-6)
    assert np.isclose(np.exp(features["hand_damping"]) * NOMINAL_HAND.damping, s.hand.damping,
                      rtol=1e-6)
    assert np.isclose(np.exp(features["device_mass"]) * sum(PHANTOM.masses),
                      sum(s.device.masses), rtol=1e-6)
    assert np.isclose(np.exp(features["wall_stiffness"]) * 4000.0, s.ve.stiffness, rtol=1e-6)
    assert np.isclose(features["wall_damping"], s.ve.damping, rtol=1e-6)


def test_vector_rows_are_the_single_env_with_the_informed_block() -> None:
    venv = HapticVectorEnv(num_envs=3, **KWARGS, informed=True)
    obs, _ = venv.reset(seed=[0, 5, 9])
    actions = np.full((3, 1), -0.2, dtype=np.float32)
    for _ in range(20):
        obs, *_ = venv.step(actions)
    for row, seed in enumerate((0, 5, 9)):
        env = HapticEnv(**KWARGS, informed=True)
        single, _ = env.reset(seed=seed)
        for _ in range(20):
            single, *_ = env.step(actions[row])
        np.testing.assert_array_equal(obs[row], single)


def test_an_informed_env_passes_the_checkers() -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker's render-mode note: no spec here
        gym_check_env(HapticEnv(**KWARGS, informed=True))
        sb3_check_env(HapticEnv(**KWARGS, informed=True), warn=True)


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_a_flag_that_is_not_a_bool_is_refused(value) -> None:
    with pytest.raises(ValueError, match="informed must be True or False"):
        HapticEnv(informed=value)


def test_the_score_protocol_refuses_the_informed_option(tmp_path) -> None:
    with pytest.raises(ValueError, match="refuses it"):
        scoring.resolve("constant:0", {"informed": True})
    (tmp_path / "agent.json").write_text(json.dumps({"env_kwargs": {"informed": True}}))
    (tmp_path / "policy_numpy.npz").write_bytes(b"")
    with pytest.raises(ValueError, match="refuses it"):
        scoring.resolve(str(tmp_path))
