"""The teleoperation envs (:mod:`haptic_gym.envs.teleop`): both checkers, the env against the
simulation it runs, its termination, bad input, and the reward's agreement with the physical
metrics. (Single against vector, step for step in every autoreset mode:
``tests/test_envs_vector_autoreset.py``.)"""

from __future__ import annotations

import itertools
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import haptic_gym
from haptic_gym.envs.teleop import TeleopEnv, TeleopVectorEnv
from haptic_gym.sim.teleop import RECORD_FIELDS
from haptic_gym.tasks.contact.task import action_to_damping
from haptic_gym.tasks.teleop.task import episode_metrics, run_episode, teleop_wall_contact

TELEOP_IDS = tuple(haptic_gym.TELEOP_ENV_IDS)


@pytest.mark.parametrize("env_id", TELEOP_IDS)
def test_gymnasium_checker_passes_with_warnings_as_errors(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium warns at make that a newer version of a frozen -v0 id exists: true, and
        # not the checkers' business (the -v0 ids are kept on purpose).
        warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
        gym_check_env(gym.make(env_id).unwrapped)


@pytest.mark.parametrize("env_id", TELEOP_IDS)
def test_sb3_checker_passes(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium warns at make that a newer version of a frozen -v0 id exists: true, and
        # not the checkers' business (the -v0 ids are kept on purpose).
        warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
        sb3_check_env(gym.make(env_id).unwrapped, warn=True)


@pytest.mark.parametrize("env_id", TELEOP_IDS)
def test_make_vec_gives_the_native_vector_env(env_id: str) -> None:
    envs = gym.make_vec(env_id, num_envs=2)
    assert isinstance(envs.unwrapped, TeleopVectorEnv)
    obs, _ = envs.reset(seed=0)
    assert envs.single_observation_space.contains(obs[0])


@pytest.mark.parametrize(("stabiliser", "architecture"),
                         [("none", "position-force"), ("tdpn", "position-position")])
def test_the_env_runs_the_simulation_it_names(stabiliser: str, architecture: str) -> None:
    """A held action is the constant damping of :func:`haptic_gym.tasks.teleop.task.run_episode`:
    the
    env's logged samples are that episode's records, bit for bit."""
    action = np.array([-0.3, -0.6], dtype=np.float32)
    env = TeleopEnv(stabiliser=stabiliser, architecture=architecture)
    env.log_ticks()
    env.reset(seed=0)
    while True:
        *_, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    damping = tuple(action_to_damping(action.astype(float), env.core.alpha_max))
    expected = run_episode(teleop_wall_contact(), architecture, stabiliser, damping)
    np.testing.assert_array_equal(env.logged_records(), expected)


def test_an_unstable_end_pays_for_every_sample_it_cut_short() -> None:
    """With a runaway distance small enough that the approach itself crosses it, the episode
    terminates, and the step's reward is its cost minus the termination rate times the samples
    left."""
    env = TeleopEnv()
    env.core.runaway_distance = 0.005
    env.reset(seed=0)
    steps = 0
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([-1.0, -1.0]))
        steps += 1
        if terminated or truncated:
            break
    assert terminated and info["unstable"] and not truncated
    core = env.core
    left = core.num_steps[0] - core.samples[0]
    assert left > 0
    weights = core.weights
    cost = sum(getattr(weights, name) * info[name] for name in
               ("active_energy", "pc_impulse", "position_tracking", "force_tracking"))
    rate = weights.termination * weights.per_step_bound
    assert reward == pytest.approx(-cost - rate * left, rel=1e-12)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([-1.0, -1.0]))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"scenario": "moon-landing"}, "scenario 'moon-landing'"),
    ({"architecture": "force-force"}, "architecture 'force-force'"),
    ({"stabiliser": "magic"}, "stabiliser 'magic'"),
    ({"split": "holdout"}, "split"),
    ({"alpha_max": 0.0}, "alpha_max"),
    ({"action_repeat": 0}, "action_repeat"),
    ({"weights": {"active_energy": -1.0}}, "active_energy"),
    ({"weights": {"smoothness": 1.0}}, "smoothness"),
    ({"render_mode": "human"}, "render"),
])
def test_bad_arguments_raise_naming_them(kwargs: dict, match: str) -> None:
    with pytest.raises((ValueError, TypeError), match=match):
        TeleopEnv(**kwargs)


def test_bad_actions_and_vector_arguments_raise() -> None:
    env = TeleopEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    for action in (np.array([np.nan, 0.0]), np.zeros(3), np.array([np.inf, 0.0])):
        with pytest.raises(ValueError, match="action"):
            env.step(action)
    with pytest.raises(ValueError, match="num_envs"):
        TeleopVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        TeleopVectorEnv(num_envs=2, autoreset_mode="sometimes")
    envs = TeleopVectorEnv(num_envs=2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        envs.step(np.zeros((2, 1)))


def test_the_reward_never_inverts_an_ordering_of_the_physical_metrics() -> None:
    """Reward validity, the one-port check extended to the teleoperator: on 5 validation
    episodes of the randomised id, over each stabiliser with three constant dampings, whenever
    one run is at least as good as another on every physical metric the reward prices (the
    network's largest deficit, the correction's impulse, the RMS position error in free motion,
    the RMS force error in contact: :func:`haptic_gym.tasks.teleop.task.episode_metrics`, in SI
    units and
    none of the reward's scales) and better on one, its return is at least as high."""
    priced = ("active_energy", "pc_impulse", "position_rmse", "force_rmse")
    pairs = 0
    for seed in range(5):
        runs = []
        for stabiliser, level in itertools.product(("none", "wave", "tdpa", "tdpn"),
                                                   (-1.0, -0.4, 0.0)):
            env = TeleopEnv(scenario="randomized", split="validation", stabiliser=stabiliser)
            env.log_ticks()
            env.reset(seed=seed)
            total = 0.0
            while True:
                _, reward, terminated, truncated, _ = env.step(np.array([level, level]))
                total += reward
                if terminated or truncated:
                    break
            metrics = episode_metrics(env.logged_records(), env.scenario)
            runs.append((np.array([metrics[m] for m in priced]), total))
        for (a, ret_a), (b, ret_b) in itertools.permutations(runs, 2):
            if np.all(a <= b) and np.any(a < b):
                pairs += 1
                assert ret_a >= ret_b - 1e-9 * abs(ret_b)
    assert pairs >= 10  # the check has orderings to check


def test_record_fields_have_one_column_each() -> None:
    records = run_episode(teleop_wall_contact())
    assert records.shape == (teleop_wall_contact().num_steps, len(RECORD_FIELDS))
    assert np.isfinite(records).all()
