"""The force action and the plain-Python controller path: checkers, single vs vector, the
force's place in the loop, bad input, and two built-in laws written again in Python agreeing
with their compiled selves bit for bit."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import haptic_gym  # noqa: F401  (registers the ids)
from haptic_gym.controllers.classical import (
    ControllerPolicy,
    EnergyTankController,
    ZeroThresholdController,
)
from haptic_gym.controllers.policies import ConstantPolicy
from haptic_gym.envs.haptic_env import HapticEnv


@pytest.mark.parametrize("env_id", ["HapticGym/WallContact-v0", "HapticGym/Randomized-v0"])
def test_the_force_action_env_passes_gymnasium_and_sb3_checkers(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium warns at make that a newer version of a frozen -v0 id exists: true, and
        # not the checkers' business (the -v0 ids are kept on purpose).
        warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
        gym_check_env(gym.make(env_id, action_type="force").unwrapped)
        sb3_check_env(gym.make(env_id, action_type="force").unwrapped, warn=True)


def test_force_action_vector_env_is_bit_identical_to_single_envs() -> None:
    env_id, num_envs, seed, steps = "HapticGym/Randomized-v0", 3, 5, 5200
    actions = np.random.default_rng(2).uniform(-0.3, 0.6, (steps, num_envs, 1)).astype(np.float32)
    venv = gym.make_vec(env_id, num_envs=num_envs, action_type="force",
                        autoreset_mode="SameStep")
    v_obs, _ = venv.reset(seed=seed)
    history, rewards, ended = [v_obs], [], False
    for t in range(steps):
        v_obs, r, term, trunc, _ = venv.step(actions[t])
        history.append(v_obs)
        rewards.append(r)
        ended |= bool(np.any(term | trunc))
    assert ended  # the comparison crosses an autoreset
    for i in range(num_envs):
        env = gym.make(env_id, action_type="force")
        obs, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs, history[0][i])
        for t in range(steps):
            obs, r, term, trunc, _ = env.step(actions[t, i])
            assert r == rewards[t][i]
            if term or trunc:
                obs, _ = env.reset()
            np.testing.assert_array_equal(obs, history[t + 1][i])


def _first_ticks(action: float, action_type: str, steps: int = 5) -> dict[str, np.ndarray]:
    env = HapticEnv(action_type=action_type)
    env.log_ticks(True)
    env.reset(seed=0)
    for _ in range(steps):
        env.step(np.array([action]))
    return env.logged_rollout()


def test_the_force_action_is_a_pc_force_in_units_of_the_actuator_limit() -> None:
    # Free space at the start (no VE force, no baseline PC): f_PC = a F_max, and the network's
    # output f_1 = f_2 + f_PC reaches the port one sample late (the preset's delay).
    env = HapticEnv(action_type="force")
    env.reset(seed=0)
    max_force = float(env.core.params["max_force"][0])
    ticks = _first_ticks(0.25, "force")
    assert np.all(ticks["ve_force"] == 0.0)
    np.testing.assert_array_equal(ticks["pc_force"][:, 0], 0.25 * max_force)
    np.testing.assert_array_equal(ticks["port_force"][1:, 0], 0.25 * max_force)
    assert ticks["port_force"][0, 0] == 0.0  # the delay line's first output
    # The box is [-1, 1]: a larger action is clipped to the limit, as a damping action is.
    np.testing.assert_array_equal(_first_ticks(3.0, "force")["pc_force"],
                                  _first_ticks(1.0, "force")["pc_force"])


def test_newtons_pass_unclipped_and_the_device_saturates_the_output() -> None:
    ticks = _first_ticks(100.0, "newtons")
    env = HapticEnv(action_type="newtons")
    env.reset(seed=0)
    max_force = float(env.core.params["max_force"][0])
    np.testing.assert_array_equal(ticks["pc_force"][:, 0], 100.0)
    np.testing.assert_array_equal(ticks["applied_force"][1:, 0], max_force)
    assert env.action_space.dtype == np.float64 and np.isinf(env.action_space.high).all()


@pytest.mark.parametrize("action_type", ["force", "newtons"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_force_actions_raise(action_type: str, bad: float) -> None:
    env = HapticEnv(action_type=action_type)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([bad]))


def test_an_unknown_action_type_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="action_type"):
        HapticEnv(action_type="torque")


def _episode(env: HapticEnv, policy, seed: int) -> tuple[dict[str, np.ndarray], float]:
    env.log_ticks(True)
    obs, _ = env.reset(seed=seed)
    start, total = np.ones(1, dtype=bool), 0.0
    while True:
        action, _ = policy.predict(obs, episode_start=start)
        start = np.zeros(1, dtype=bool)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            return env.logged_rollout(), total


@pytest.mark.parametrize(("pc", "controller"), [("zero", ZeroThresholdController),
                                                ("energy-tank", EnergyTankController)])
@pytest.mark.parametrize(("kwargs", "seed"), [
    ({"scenario": "wall-contact"}, 0),
    ({"scenario": "randomized", "split": "test"}, 2),
    ({"scenario": "active-display", "randomize_hand": True}, 0),
    ({"scenario": "wall-contact", "observer": "delivered"}, 0),
])
def test_a_law_in_python_agrees_bit_for_bit_with_its_built_in(pc: str, controller, kwargs: dict,
                                                             seed: int) -> None:
    # The built-in runs as the env's plug under a zero damping action; the Python law through
    # the newtons action of an env without a plug. Every record of the episode, and its return,
    # must be the same numbers (np.array_equal: +0.0 and -0.0 count as one, the only freedom
    # the two sums f_PC + 0 have).
    built_in, built_in_return = _episode(HapticEnv(pc=pc, **kwargs), ConstantPolicy(-1.0), seed)
    env = HapticEnv(action_type="newtons", **kwargs)
    python, python_return = _episode(env, ControllerPolicy(controller(), env), seed)
    assert python_return == built_in_return
    assert set(python) == set(built_in)
    for key in built_in:
        np.testing.assert_array_equal(python[key], built_in[key], err_msg=key)
    assert np.any(built_in["pc_force"] != 0.0)  # the law acted in the episode compared


class _Returns:
    def __init__(self, value) -> None:
        self.value = value

    def reset(self, context) -> None:
        self.context = context

    def force(self, signals):
        return self.value


@pytest.mark.parametrize(("value", "match"), [(np.nan, "finite"), (np.inf, "finite"),
                                              ([1.0, 2.0], "one number"), ("x", "one number")])
def test_a_controller_returning_a_bad_force_is_refused(value, match: str) -> None:
    env = HapticEnv(action_type="newtons")
    policy = ControllerPolicy(_Returns(value), env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        policy.predict(obs)


def test_the_adapter_refuses_the_wrong_env_or_object() -> None:
    with pytest.raises(ValueError, match="action_type='newtons'"):
        ControllerPolicy(ZeroThresholdController(), HapticEnv())
    with pytest.raises(ValueError, match="action_repeat=1"):
        ControllerPolicy(ZeroThresholdController(),
                         HapticEnv(action_type="newtons", action_repeat=4))
    with pytest.raises(ValueError, match="not a controller"):
        ControllerPolicy(object(), HapticEnv(action_type="newtons"))


def test_the_context_holds_the_episode_s_device_and_law_parameters() -> None:
    env = HapticEnv(action_type="newtons", pc="none")
    controller = _Returns(0.0)
    policy = ControllerPolicy(controller, env)
    obs, _ = env.reset(seed=0)
    policy.predict(obs, episode_start=np.ones(1, dtype=bool))
    context = controller.context
    assert context.max_force == float(env.core.params["max_force"][0])
    assert context.servo_dt == env.servo_dt
    stiffness = context.design_stiffness
    assert context.law_parameters["tank_capacity"] == pytest.approx(
        context.max_force ** 2 / (2 * stiffness), rel=1e-15)
