"""Six edits that once passed the whole suite, each one textual change, and the checks that now
catch them: the virtual coupling's proxy velocity on a damped wall, the observation history's
frame order on a moving device, the vector env's force-action clip, the score's mean (not its
IQM), the overall interval's 95% percentiles, and the kinematic probe's fingerprint of its
timing. Each check is independent of the code it checks (a closed form, the single env, a
normal approximation)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import haptic_gym
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import env_kwargs_for, episode_fingerprint
from haptic_gym.evaluation.statistics import stratified_mean_interval
from haptic_gym.score import ScoreProtocol, score

DT = 5e-4
#: A card keeps 12 significant digits (``haptic_gym.score.CARD_DIGITS``): what a number
#: recomputed from its rounded episodes agrees with it to.
CARD_PRECISION = 1e-11


@settings(max_examples=300, deadline=None)
@given(position=st.floats(-0.02, -1e-4), previous_proxy=st.floats(-0.02, -1e-4),
       stiffness=st.floats(500.0, 2e4), damping=st.floats(0.5, 40.0),
       k_c=st.floats(10.0, 2000.0))
def test_the_coupling_proxy_moves_against_a_damped_wall_by_its_own_velocity(
        position, previous_proxy, stiffness, damping, k_c) -> None:
    # Closed form for a proxy inside a spring-damper wall f_VE(y, v) = K y + B v (y < 0),
    # v = (y - y_prev) / dT: K_c (x - y) = K y + B (y - y_prev) / dT, so
    # y = (K_c x + B y_prev / dT) / (K + K_c + B / dT). (Reading the velocity from the
    # device's step, x - y_prev, gives another proxy; only a damped wall tells them apart.)
    from haptic_gym.sim.passivity import virtual_coupling_force
    from haptic_gym.sim.virtual_env import SpringDamperWall

    wall = SpringDamperWall(stiffness=stiffness, damping=damping)
    force, proxy = virtual_coupling_force(wall.KIND, wall.packed(1)[0], np.zeros(3), position,
                                          previous_proxy, k_c, DT)
    expected = (k_c * position + damping * previous_proxy / DT) / (stiffness + k_c + damping / DT)
    assert proxy == pytest.approx(expected, rel=1e-9, abs=1e-15)
    assert force == pytest.approx(k_c * (position - expected), rel=1e-7, abs=1e-12)


def test_the_issue_s_example_of_the_coupling_on_a_damped_wall() -> None:
    from haptic_gym.sim.passivity import virtual_coupling_force
    from haptic_gym.sim.virtual_env import SpringDamperWall

    wall = SpringDamperWall(stiffness=5000.0, damping=5.0)
    force, _ = virtual_coupling_force(wall.KIND, wall.packed(1)[0], np.zeros(3), -0.004,
                                      -0.002, 180.0, DT)
    k, b, k_c = 5000.0, 5.0 / DT, 180.0
    assert force == pytest.approx(k_c * (-0.004 - (k_c * -0.004 + b * -0.002) / (k + k_c + b)))


def test_the_history_holds_the_previous_frames_oldest_last_on_a_moving_device() -> None:
    history = 4
    env = gym.make("HapticGym/Randomized-v0", history=history, action_repeat=25).unwrapped
    d = env.env_config.frame_dim
    obs, _ = env.reset(seed=3)
    frames = [obs[:d].copy()]
    for _ in range(60):
        obs, *_ = env.step(np.array([-0.2], dtype=np.float32))
        frames.append(obs[:d].copy())
        for lag in range(1, min(history, len(frames))):
            np.testing.assert_array_equal(obs[lag * d:(lag + 1) * d], frames[-1 - lag])
    # Non-vacuous: the device moves, so consecutive frames differ.
    assert not np.array_equal(frames[-1], frames[-2])
    assert not np.array_equal(obs[:d], obs[d:2 * d])


@pytest.mark.parametrize("action", [3.0, -3.0, 1.0, -1.0, 0.4])
def test_the_vector_env_clips_a_force_action_to_the_box_as_the_single_env_does(action) -> None:
    # Free space at the start: the commanded PC force (the servo record's, before the
    # actuator saturates it) is a F_max with a clipped to [-1, 1]; the vector env leaves the
    # clip to the compiled step, the single env clips before it.
    venv = gym.make_vec("HapticGym/WallContact-v0", num_envs=2, action_type="force").unwrapped
    env = gym.make("HapticGym/WallContact-v0", action_type="force").unwrapped
    venv.reset(seed=0)
    env.reset(seed=0)
    max_force = float(venv.core.params["max_force"][0])
    venv.step(np.full((2, 1), action, dtype=np.float32))
    env.step(np.array([action], dtype=np.float32))
    expected = float(np.clip(np.float32(action), -1.0, 1.0)) * max_force
    np.testing.assert_array_equal(venv.core.records["pc_force"][0], expected)
    assert env.core.records["pc_force"][0, 0] == expected


@pytest.fixture(scope="module")
def four_episode_card() -> dict:
    protocol = ScoreProtocol("four", ("HapticGym/WallContact-v0",), episodes=4,
                             tuning_episodes=2, bootstrap_reps=200)
    return score("constant:0.05", protocol)


def test_the_normalised_score_is_of_the_mean_return_not_the_iqm(four_episode_card) -> None:
    card = four_episode_card
    entry = card["scenarios"]["HapticGym/WallContact-v0"]
    returns = np.array([e["return"] for e in card["episodes"]])
    lower, upper = entry["references"]["random"], entry["references"]["tuned-constant"]
    expected = 100.0 * (returns.mean() - lower) / (upper - lower)
    # Non-vacuous: on these four episodes the IQM (the middle two) is not the mean.
    assert abs(entry["iqm"]["return"][0] - returns.mean()) > 1.0
    assert entry["normalized_score"][0] == pytest.approx(expected, rel=CARD_PRECISION)
    assert card["normalized_score"][0] == pytest.approx(expected, rel=CARD_PRECISION)


def test_the_overall_interval_is_a_95_percent_interval() -> None:
    # Against the normal approximation of the mean of two strata's means: the bootstrap's
    # 2.5-97.5 percentiles span 2 x 1.96 standard errors (a 90% interval, 2 x 1.645: 16% less).
    rng = np.random.default_rng(4)
    samples = [rng.normal(10.0, 3.0, 300), rng.normal(-5.0, 1.0, 200)]
    low, high = stratified_mean_interval(samples, reps=20_000)
    standard_error = 0.5 * np.sqrt(sum(s.var() / s.size for s in samples))
    center = 0.5 * sum(s.mean() for s in samples)
    assert (high - low) / (2 * 1.959964 * standard_error) == pytest.approx(1.0, abs=0.04)
    assert low < center < high
    assert (center - low) == pytest.approx(high - center, rel=0.1)


def test_the_kinematic_probe_s_fingerprint_tells_its_timings_apart() -> None:
    probe = next(env_id for env_id, kwargs in haptic_gym.ENV_IDS.items()
                 if kwargs["scenario"] == "active-wall")
    prints = {}
    for delay in (None, 2.5e-4, 5e-4):
        kwargs = env_kwargs_for(probe, "test", privileged=True)
        if delay is not None:
            kwargs["computation_delay"] = delay
        env = HapticEnv(**kwargs)
        env.reset(seed=0)
        assert env.scenario.kinematic
        prints[delay] = episode_fingerprint(env, 0)
        # The same episode twice, the same fingerprint; another hand, the same too (the probe
        # imposes its motion, so a drawn hand plays no part).
        assert episode_fingerprint(env, 0) == prints[delay] == episode_fingerprint(env, 5)
    assert len(set(prints.values())) == 3
