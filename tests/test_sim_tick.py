"""The compiled tick: its plain-Python source gives its bits, its pieces their closed forms, and
an env's memory does not grow with its episode's length."""

from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.sim.loop import ServoState, initial_state, step
from haptic_gym.tasks.contact.core import HapticCore
from haptic_gym.tasks.contact.options import EnvConfig
from haptic_gym.tasks.contact.scenarios import (
    MAX_WAYPOINTS,
    PiecewiseLinearIntent,
    make_scenario,
    piecewise_linear_position,
)
from haptic_gym.tasks.contact.splits import FixedSampler

ROOT = Path(__file__).resolve().parents[1]

_RUN = textwrap.dedent("""
    import dataclasses, pickle, sys
    import numpy as np
    import gymnasium as gym
    import haptic_gym
    from haptic_gym.tasks.contact.scenarios import make_scenario
    from haptic_gym.tasks.contact.rollout import rollout
    # Through the impact (at about 0.12 s) and the zero PC's first acts after it.
    short = dataclasses.replace(make_scenario("wall-contact"), duration=0.25)
    out = rollout([short], pc="zero")
    env = gym.make("HapticGym/Randomized-v0", pc="pc-limited", history=2).unwrapped
    obs, _ = env.reset(seed=1)
    frames, rewards = [obs], []
    for k in range(60):
        obs, reward, *_ = env.step(np.array([0.2 if k % 3 else -1.0], dtype=np.float32))
        frames.append(obs)
        rewards.append(reward)
    with open(sys.argv[1], "wb") as f:
        pickle.dump((out, np.array(frames), np.array(rewards)), f)
""")


def _run(tmp_path: Path, name: str, disable_jit: bool) -> tuple:
    script, result = tmp_path / "run.py", tmp_path / f"{name}.pkl"
    script.write_text(_RUN)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("NUMBA_DISABLE_JIT", None)
    if disable_jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    subprocess.run([sys.executable, str(script), str(result)], check=True, env=env, cwd=ROOT,
                   timeout=600)
    with result.open("rb") as f:
        return pickle.load(f)


def test_the_plain_python_source_gives_the_compiled_bits(tmp_path: Path) -> None:
    # NUMBA_DISABLE_JIT=1 runs every law as the Python it is written in (for a debugger):
    # the rollout's records, the env's observations and rewards must be the compiled ones.
    compiled = _run(tmp_path, "compiled", disable_jit=False)
    plain = _run(tmp_path, "plain", disable_jit=True)
    assert np.count_nonzero(compiled[0]["pc_force"]) > 10  # the PC law acted: it is covered
    for key, value in compiled[0].items():
        np.testing.assert_array_equal(plain[0][key], value, err_msg=key)
    np.testing.assert_array_equal(plain[1], compiled[1])
    np.testing.assert_array_equal(plain[2], compiled[2])


@settings(max_examples=200, deadline=None)
@given(gaps=st.lists(st.floats(1e-4, 2.0), min_size=1, max_size=MAX_WAYPOINTS - 1),
       data=st.data())
def test_the_intention_between_waypoints_is_numpys_interpolation(gaps, data) -> None:
    times = np.concatenate([[0.0], np.cumsum(gaps)])
    positions = np.array(data.draw(st.lists(st.floats(-0.1, 0.1), min_size=len(times),
                                            max_size=len(times))))
    at = np.concatenate([times, data.draw(st.lists(st.floats(-1.0, times[-1] + 1.0),
                                                   min_size=1, max_size=20))])
    got = [piecewise_linear_position(times, positions, len(times), t) for t in at]
    np.testing.assert_array_equal(got, np.interp(at, times, positions))


def test_too_many_waypoints_are_a_value_error() -> None:
    times = tuple(float(t) for t in range(MAX_WAYPOINTS + 1))
    with pytest.raises(ValueError, match="waypoints"):
        PiecewiseLinearIntent(times, (0.0,) * len(times))


@pytest.mark.parametrize("name", ["wall-contact", "active-wall"])
def test_an_envs_memory_does_not_grow_with_its_episode(name: str) -> None:
    # The intention is computed from its waypoints (or sinusoid) each tick, not tabulated per
    # step: a hundred times longer episodes take the same arrays.
    def core_bytes(duration: float) -> int:
        scenario = dataclasses.replace(make_scenario(name), duration=duration)
        core = HapticCore(4, EnvConfig(scenario=name), np.random.default_rng(0),
                          sampler=FixedSampler(scenario))
        core.reset_envs(np.arange(4), [np.random.default_rng(i) for i in range(4)])
        return sum(value.nbytes for value in vars(core).values()
                   if isinstance(value, np.ndarray))

    assert core_bytes(0.5) == core_bytes(50.0)


def test_step_leaves_its_input_state_alone_and_names_a_missing_field() -> None:
    from haptic_gym.tasks.contact.rollout import batch_config

    scenario = make_scenario("wall-contact")
    config = batch_config([scenario], pc="zero")
    state = initial_state(config, scenario.initial_plant_state()[None])
    before = state.data.copy()
    new, record = step(config, state, np.array([-0.28]))
    for name in before.dtype.names:  # field by field (a copy need not copy the padding)
        np.testing.assert_array_equal(state.data[name], before[name], err_msg=name)
    assert isinstance(new, ServoState) and np.array_equal(record["plant"], before["plant"])
    assert not np.array_equal(new.plant, state.plant)
    with pytest.raises(AttributeError, match="no field 'plantt'"):
        _ = state.plantt
