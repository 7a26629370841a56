"""The trivial policies every learned result is compared with: a constant damper tuned on the
validation split, a uniformly random policy, and the hindsight oracle (the best constant of
each episode, chosen after seeing it: not a controller, and never used to choose anything)."""

from __future__ import annotations

import numpy as np
import pytest

from haptic_gym.controllers.policies import CONSTANT_GRID, ConstantPolicy, RandomPolicy
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import (
    constant_returns,
    hindsight_constants,
    run_episode,
    tune_constant,
)
from haptic_gym.tasks.contact.task import action_to_damping

VALIDATION = {"scenario": "randomized", "split": "validation"}
TEST = {"scenario": "randomized", "split": "test"}


def test_the_constant_policy_holds_its_damping_on_every_step() -> None:
    policy = ConstantPolicy(0.1)
    assert policy.damping == pytest.approx(float(action_to_damping(0.1, 1000.0)))
    single, _ = policy.predict(np.zeros(9, np.float32))
    batch, _ = policy.predict(np.zeros((4, 9), np.float32))
    assert single.shape == (1,) and batch.shape == (4, 1)
    assert np.all(batch == np.float32(0.1)) and single[0] == np.float32(0.1)
    env = HapticEnv(scenario="wall-contact")
    env.reset(seed=0)
    dampings = {env.step(policy.predict(np.zeros(9))[0])[-1]["agent_damping"]
                for _ in range(200)}
    assert dampings == {float(action_to_damping(np.float32(0.1), 1000.0))}


def test_a_constant_from_a_damping_maps_back_to_it() -> None:
    assert ConstantPolicy.from_damping(9.9).damping == pytest.approx(9.9, rel=1e-9)
    assert ConstantPolicy.from_damping(0.0).action == -1.0


@pytest.mark.parametrize("action", [1.5, -2.0, float("nan"), float("inf"), "0"])
def test_a_bad_constant_is_a_value_error(action) -> None:
    with pytest.raises(ValueError, match="constant action"):
        ConstantPolicy(action)


def test_the_random_policy_is_uniform_and_repeats_under_its_seed() -> None:
    draws = RandomPolicy(3).predict(np.zeros((500, 9)))[0][:, 0]
    again = RandomPolicy(3).predict(np.zeros((500, 9)))[0][:, 0]
    np.testing.assert_array_equal(draws, again)
    assert draws.min() >= -1.0 and draws.max() <= 1.0
    # A uniform on [-1, 1]: mean 0 and variance 1/3, within sampling error of 500 draws.
    assert abs(draws.mean()) < 0.1 and abs(draws.var() - 1.0 / 3.0) < 0.05


def test_the_fast_constant_returns_are_the_evaluation_loops_to_the_bit() -> None:
    seeds, actions = [0, 1, 2], [-1.0, 0.0, 0.2]
    fast = constant_returns(TEST, actions, seeds)
    env = HapticEnv(**TEST)
    slow = np.array([[run_episode(env, ConstantPolicy(a), s)["return"] for s in seeds]
                     for a in actions])
    np.testing.assert_array_equal(fast, slow)


def test_the_constant_is_the_grids_best_on_validation_and_never_chosen_on_test() -> None:
    seeds, grid = [20000, 20001, 20002, 20003], (-1.0, -0.3, 0.0, 0.2)
    choice = tune_constant(VALIDATION, seeds, grid)
    # The choice, recomputed episode by episode through the evaluation loop.
    env = HapticEnv(**VALIDATION)
    means = [np.mean([run_episode(env, ConstantPolicy(a), s)["return"] for s in seeds])
             for a in grid]
    assert choice["action"] == grid[int(np.argmax(means))]
    np.testing.assert_array_equal(choice["mean_returns"], means)
    assert choice["grid"] == list(grid) and choice["split"] == "validation"
    assert choice["damping"] == pytest.approx(float(action_to_damping(choice["action"], 1e3)))
    for split in ("test", "train", None):
        with pytest.raises(ValueError, match="tuned on the validation split"):
            tune_constant({**VALIDATION, "split": split}, seeds, grid)


def test_the_oracle_takes_each_episodes_own_best() -> None:
    seeds, grid = [0, 1, 2, 3], (-1.0, -0.3, 0.0, 0.2)
    oracle = hindsight_constants(TEST, seeds, grid)
    returns = constant_returns(TEST, grid, seeds)
    for j, seed in enumerate(seeds):
        assert returns[grid.index(oracle[seed]), j] == returns[:, j].max()
    # At least as good as every constant on every episode, so on the mean too.
    assert np.mean(returns.max(axis=0)) >= returns.mean(axis=1).max()


def test_the_grid_ascends_in_damping_from_none() -> None:
    dampings = action_to_damping(np.array(CONSTANT_GRID), 1000.0)
    assert dampings[0] == 0.0 and np.all(np.diff(dampings) > 0)
