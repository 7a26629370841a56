"""The layout: the library holds the library, the repository's tools live beside it, and names
that moved still resolve (with a DeprecationWarning) where a user's code would otherwise break."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from haptic_gym import splits, task


def test_the_repository_tools_are_not_in_the_library():
    for module in ("haptic_gym.bench", "haptic_gym.reporting"):
        assert importlib.util.find_spec(module) is None, module
    assert importlib.util.find_spec("baselines.bench") is not None


@pytest.mark.parametrize("name", ["SPLITS", "FixedSampler", "RandomizedWallSampler",
                                  "RANDOMIZED_RANGES", "VALIDATION_BANDS", "check_split",
                                  "split_of"])
def test_the_splits_moved_out_of_the_task_and_still_resolve_with_a_warning(name):
    with pytest.warns(DeprecationWarning, match=f"haptic_gym.splits.{name}"):
        moved = getattr(task, name)
    assert moved is getattr(splits, name)


def test_the_registry_alias_of_the_law_names_still_resolves():
    from haptic_gym import passivity
    from haptic_gym.laws import pc_names

    with pytest.warns(DeprecationWarning, match="haptic_gym.laws.pc_names"):
        assert passivity.PC_NAMES == pc_names()
    with pytest.raises(AttributeError, match="no attribute"):
        _ = task.no_such_name


def test_the_two_coupling_laws_have_their_own_margins_and_the_shared_one_is_deprecated():
    from haptic_gym.batch import batch_config
    from haptic_gym.scenarios import make_scenario

    scenario = make_scenario("wall-contact")
    config = batch_config([scenario], colgate_schenkel_margin=3.0, virtual_coupling_margin=2.0)
    damping = float(np.asarray(config.law_parameter("colgate_schenkel_damping")).ravel()[0])
    stiffness = float(np.asarray(config.law_parameter("virtual_coupling_stiffness")).ravel()[0])
    assert damping == pytest.approx(3.0 * 5000.0 * scenario.timing.servo_dt / 2)
    b = scenario.device.ground_dampings[0]
    assert stiffness == pytest.approx(2 * b / (2.0 * scenario.timing.servo_dt))
    with pytest.raises(ValueError, match="virtual coupling margin must be >= 1"):
        batch_config([scenario], virtual_coupling_margin=0.5)
    with pytest.warns(DeprecationWarning, match="coupling_margin"):
        shared = batch_config([scenario], coupling_margin=0.8)
    assert shared.colgate_schenkel_margin == 0.8 and shared.virtual_coupling_margin == 1.0


def test_the_renamed_tick_log_keeps_the_old_env_methods_with_a_warning():
    import gymnasium as gym

    env = gym.make("HapticGym/WallContact-v0").unwrapped
    with pytest.warns(DeprecationWarning, match="log_ticks"):
        env.record(True)
    env.reset(seed=0)
    env.step(np.zeros(1, dtype=np.float32))
    with pytest.warns(DeprecationWarning, match="logged_rollout"):
        old = env.recording()
    assert np.array_equal(old["position"], env.logged_rollout()["position"])


def test_moved_loop_names_resolve_from_their_old_modules_with_a_warning():
    from haptic_gym import batch, kernel, physics, scenarios, servo

    for module, name, home in ((servo, "record_dtype", kernel), (servo, "step", batch),
                               (servo, "initial_state", batch), (scenarios, "rollout", batch),
                               (scenarios, "batch_config", batch), (physics, "fill", kernel)):
        with pytest.warns(DeprecationWarning, match=f"{home.__name__}.{name}"):
            assert getattr(module, name) is getattr(home, name)
