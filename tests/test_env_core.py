"""The env core's array path (vector env) against its float path (single env), on short episodes.

``tests/test_metrics.py`` recomputes every reward term of the float path from its info and state;
these tests hold the array path, row by row, to the float path's bits, across partial resets,
episodes of different lengths, runaway termination and a non-finite env. They are cheap enough for
the mutation-testing subset (``[tool.mutmut]`` in ``pyproject.toml``), which the slow whole-episode
tests in ``tests/test_envs.py`` are not.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from haptic_gym.envs.core import REWARD_TERMS, RUNAWAY_DISTANCE, HapticCore
from haptic_gym.scenarios import Scenario, make_scenario, randomize
from haptic_gym.task import RandomizedWallSampler, RewardWeights, action_to_damping

# Weights with every reward term on, so a mistake in any of them moves the reward.
WEIGHTS = RewardWeights(active_energy=1.0, pc_impulse=0.3, pc_magnitude=0.2, pc_rate=0.1,
                        mode_vibration=0.4, transparency=0.05)
INFO_KEYS = (*REWARD_TERMS, "cost", "unstable", "pc_force", "applied_force", "observed_energy",
             "model_reference", "position")


class ShortEpisodes:
    """Draws ``base`` (randomised, if asked) with a random short duration, so envs' clocks part
    and episodes end often; ``runaway_every`` makes every so many episodes a strongly active
    wall (B = -1000 N s/m) that throws the device off."""

    def __init__(self, base, durations: tuple[float, ...], runaway_every: int = 0) -> None:
        self.base, self.durations, self.runaway_every = base, durations, runaway_every

    def sample(self, rng: np.random.Generator) -> Scenario:
        scenario = (self.base.sample(rng) if hasattr(self.base, "sample")
                    else randomize(self.base, rng))
        if self.runaway_every and rng.integers(self.runaway_every) == 0:
            scenario = dataclasses.replace(
                scenario, ve=dataclasses.replace(scenario.ve, damping=-1000.0))
        return dataclasses.replace(scenario, duration=float(rng.choice(self.durations)))


def _cores(sampler, num_envs: int, **options) -> tuple[HapticCore, list[HapticCore]]:
    def core(n: int, scalar: bool) -> HapticCore:
        return HapticCore(n, sampler, options.get("pc", "none"), WEIGHTS,
                          options.get("privileged", True), options.get("history", 2),
                          1000.0, probe_rng=np.random.default_rng(0), scalar=scalar,
                          observer=options.get("observer", "commanded"))

    return core(num_envs, False), [core(1, True) for _ in range(num_envs)]


def _same(a, b) -> None:
    np.testing.assert_array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


def _run_side_by_side(sampler, num_envs: int, steps: int, seed: int = 0,
                      action_high: float = 0.5, **options) -> dict[str, int]:
    """Step a batch and one float-path core per row with the same draws and actions; every
    output must agree bit for bit. Returns how many episodes ended each way."""
    batch, singles = _cores(sampler, num_envs, **options)
    batch_rngs = [np.random.default_rng(seed + i) for i in range(num_envs)]
    single_rngs = [np.random.default_rng(seed + i) for i in range(num_envs)]
    batch.reset_envs(np.arange(num_envs), batch_rngs)
    for i, core in enumerate(singles):
        core.reset_envs(np.array([0]), [single_rngs[i]])
    _same(batch.observation(), np.concatenate([c.observation() for c in singles]))
    actions = np.random.default_rng(seed).uniform(-1.0, action_high, (steps, num_envs))
    ended = {"terminated": 0, "truncated": 0}
    for t in range(steps):
        rewards, terminated, truncated, info = batch.step(action_to_damping(actions[t], 1000.0))
        for i, core in enumerate(singles):
            r, term, trunc, single_info = core.step(action_to_damping(float(actions[t, i]),
                                                                      1000.0))
            assert (rewards[i], terminated[i], truncated[i]) == (r, term, trunc), (t, i)
            for key in INFO_KEYS:
                assert np.asarray(info[key])[i] == single_info[key], (t, i, key)
        _same(batch.observation(), np.concatenate([c.observation() for c in singles]))
        done = np.nonzero(terminated | truncated)[0]
        ended["terminated"] += int(terminated.sum())
        ended["truncated"] += int(truncated.sum())
        if done.size:
            batch.reset_envs(done, [batch_rngs[i] for i in done])
            for i in done:
                singles[i].reset_envs(np.array([0]), [single_rngs[i]])
            _same(batch.observation(), np.concatenate([c.observation() for c in singles]))
    return ended


@pytest.mark.parametrize("options", [
    {"pc": "zero"},
    {"pc": "model", "history": 1, "privileged": False},
    {"pc": "coupling", "observer": "delivered"},
])
def test_array_path_matches_float_path_across_partial_resets(options: dict) -> None:
    # Randomised walls of 0.2-0.35 s: the impact (at about 0.12 s), episodes of unequal length
    # (the intention table grows on reset), resets of some rows only.
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.2, 0.27, 0.35))
    ended = _run_side_by_side(sampler, 3, 1500, **options)
    assert ended["truncated"] >= 6


@pytest.mark.parametrize("name", ["resetting", "active-display", "nonlinear-wall"])
def test_array_path_matches_float_path_for_every_ve(name: str) -> None:
    base = make_scenario(name)
    start = base.contact_window[0]
    sampler = ShortEpisodes(base, (start + 0.08, start + 0.12))
    ended = _run_side_by_side(sampler, 2, round((start + 0.25) / base.timing.servo_dt),
                              pc="model-free")
    assert ended["truncated"] >= 2


def test_array_path_matches_float_path_through_runaway_terminations() -> None:
    # Some episodes are violently active walls: their envs end as unstable while the others
    # run on, so the per-env termination selections and the penalty are exercised.
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.45, 0.6), runaway_every=2)
    # Below 1 N s/m of agent damping, which cannot hold such a wall.
    ended = _run_side_by_side(sampler, 3, 2500, seed=3, action_high=-0.5, pc="none")
    assert ended["terminated"] >= 2 and ended["truncated"] >= 2


def test_runaway_reward_is_the_cost_plus_the_remaining_steps_penalty() -> None:
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.6,), runaway_every=1)
    batch, _ = _cores(sampler, 2, pc="none")
    batch.reset_envs(np.arange(2), [np.random.default_rng(i) for i in range(2)])
    rate = WEIGHTS.termination * WEIGHTS.per_step_bound
    for _ in range(batch.episode_steps[0]):
        rewards, terminated, truncated, info = batch.step(np.zeros(2))
        if terminated.any():
            break
    assert terminated.any() and not truncated.any()
    assert np.array_equal(info["unstable"], terminated)
    cost = sum(w * info[t] for w, t in zip(batch._term_weights, REWARD_TERMS, strict=True))
    remaining = batch.episode_steps - batch.steps
    expected = -cost - np.where(terminated, rate * (remaining + 1), 0.0)
    np.testing.assert_allclose(rewards, expected, rtol=1e-12)
    i = int(np.argmax(terminated))
    # It ended because the device left the wall it was pushed against (or flew off at speed).
    runaway_distance = abs(batch.state.plant[i, 0] - batch._intent_by_step[batch.steps[i], i]
                           - batch.rest_offset[i])
    assert runaway_distance > RUNAWAY_DISTANCE or abs(batch.sensed.velocity[i]) > 5.0


@pytest.mark.parametrize("scalar", [False, True])
def test_a_non_finite_env_ends_alone_with_a_finite_observation(scalar: bool) -> None:
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.3,))
    batch, singles = _cores(sampler, 2, pc="zero")
    core = singles[0] if scalar else batch
    n = 1 if scalar else 2
    core.reset_envs(np.arange(n), [np.random.default_rng(i) for i in range(n)])
    for _ in range(50):
        core.step(0.0 if scalar else np.zeros(n))
    if scalar:
        core.state.plant = [float("nan"), *core.state.plant[1:]]
    else:
        core.state.plant[0, 0] = np.nan
    rewards, terminated, truncated, info = core.step(0.0 if scalar else np.zeros(n))
    assert np.all(np.isfinite(rewards)) and np.all(np.isfinite(core.observation()))
    # The bad env's state and sensed values are zeroed: its frame reads position, velocity,
    # VE force and every energy feature as 0 (the last PC force and contact flag are the step's).
    frame = core.observation()[0, : core.frame_dim]
    np.testing.assert_array_equal(frame[[0, 1, 2, 3, 4, 5, 6, 9, 10]], 0.0)
    assert np.all(np.atleast_2d(np.asarray(core.state.plant, dtype=float))[0] == 0.0)
    terminated = np.atleast_1d(terminated)
    assert terminated[0] and not np.atleast_1d(truncated)[0]
    assert np.atleast_1d(info["unstable"])[0]
    if not scalar:
        assert not terminated[1] and np.isfinite(batch.state.plant[1]).all()
        assert rewards[0] < rewards[1]  # the cut-short episode pays the penalty


def test_sb3_adapter_answers_per_env_queries_for_every_index_form() -> None:
    from haptic_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("HapticGym/WallContact-v0", num_envs=3, seed=0)
    assert venv.get_attr("servo_dt") == [venv.venv.servo_dt] * 3
    assert venv.get_attr("servo_dt", indices=1) == [venv.venv.servo_dt]
    assert venv.env_is_wrapped(object, indices=[0, 2]) == [False, False]
    venv.close()


@pytest.mark.parametrize(("name", "pc", "observer"), [
    ("wall-contact", "zero", "commanded"), ("wall-contact", "coupling", "delivered"),
    ("active-wall", "zero", "commanded"), ("resetting", "model", "commanded"),
    ("active-display", "model-free", "commanded"), ("active-display", "none", "delivered"),
    ("nonlinear-wall", "pc-limited", "commanded"),
])
@pytest.mark.parametrize("scalar", [False, True])
def test_env_core_reproduces_the_rollout_of_its_own_scenarios(name: str, pc: str,
                                                              observer: str,
                                                              scalar: bool) -> None:
    # The env core builds its loop configuration itself (per-env matrix layout, limits,
    # friction tables, the PC and observer options); with no agent damping it must give the
    # very trajectory haptic_gym.scenarios.rollout gives for the scenarios it drew.
    from haptic_gym.scenarios import rollout
    from haptic_gym.task import FixedSampler

    base = make_scenario(name)
    short = dataclasses.replace(base, duration=min(base.duration, base.contact_window[0] + 0.15))
    sampler = FixedSampler(short, randomize_hand=not short.kinematic)
    n = 1 if scalar else 2
    core = HapticCore(n, sampler, pc, WEIGHTS, True, 1, 1000.0,
                      probe_rng=np.random.default_rng(0), scalar=scalar, observer=observer)
    core.reset_envs(np.arange(n), [np.random.default_rng(10 + i) for i in range(n)])
    core.recorder = []
    for _ in range(short.num_steps):
        *_, truncated, _ = core.step(0.0 if scalar else np.zeros(n))
    assert np.all(truncated)
    expected = rollout(core.scenarios, pc, observer=observer)
    for key, value in expected.items():
        if key in ("time", "intent"):
            continue
        got = np.stack([r[key] for r in core.recorder])
        np.testing.assert_array_equal(got.reshape(value.shape), value, err_msg=key)


class _Alternating:
    """Draws ``first`` for the batch's layout, then ``then`` for every episode."""

    def __init__(self, first: Scenario, then: Scenario) -> None:
        self.scenarios, self.calls = (first, then), 0

    def sample(self, rng: np.random.Generator) -> Scenario:
        self.calls += 1
        return self.scenarios[0] if self.calls == 1 else self.scenarios[1]


@pytest.mark.parametrize("change", ["timing", "ve", "chain", "encoder"])
def test_a_sampler_drawing_an_incompatible_scenario_is_a_value_error(change: str) -> None:
    from haptic_gym.params import TimingParams
    from haptic_gym.virtual_env import HuntCrossleyWall

    base = make_scenario("wall-contact")
    device = base.device
    other = {
        "timing": dataclasses.replace(base, timing=TimingParams(servo_dt=1e-3, delay_steps=1)),
        "ve": dataclasses.replace(base, ve=HuntCrossleyWall()),
        "chain": dataclasses.replace(base, device=dataclasses.replace(
            device, masses=(sum(device.masses),), link_stiffnesses=(), link_dampings=(),
            ground_dampings=device.ground_dampings[:1])),
        "encoder": dataclasses.replace(base, device=dataclasses.replace(
            device, encoder_resolution=1e-5)),
    }[change]
    core = HapticCore(1, _Alternating(base, other), "none", WEIGHTS, False, 1, 1000.0,
                      probe_rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="sharing servo period, delay, encoder, VE type and "
                                         "device chain length"):
        core.reset_envs(np.array([0]), [np.random.default_rng(0)])


def test_friction_drawn_into_a_batch_built_without_it_is_a_value_error() -> None:
    base = make_scenario("wall-contact")
    smooth = dataclasses.replace(base, device=dataclasses.replace(base.device,
                                                                  coulomb_friction=0.0))
    core = HapticCore(1, _Alternating(smooth, base), "none", WEIGHTS, False, 1, 1000.0,
                      probe_rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="Coulomb friction into a batch built without it"):
        core.reset_envs(np.array([0]), [np.random.default_rng(0)])


@pytest.mark.parametrize("scalar", [False, True])
def test_a_device_without_an_internal_mode_pays_no_mode_vibration(scalar: bool) -> None:
    from haptic_gym.params import RIGID_PHANTOM
    from haptic_gym.task import FixedSampler

    rigid = dataclasses.replace(make_scenario("wall-contact"), device=RIGID_PHANTOM,
                                duration=0.3)
    n = 1 if scalar else 2
    core = HapticCore(n, FixedSampler(rigid, randomize_hand=True), "zero", WEIGHTS, False, 1,
                      1000.0, probe_rng=np.random.default_rng(0), scalar=scalar)
    core.reset_envs(np.arange(n), [np.random.default_rng(i) for i in range(n)])
    transparency = 0.0
    for _ in range(rigid.num_steps):
        *_, info = core.step(0.0 if scalar else np.zeros(n))
        assert np.all(np.asarray(info["mode_vibration"]) == 0.0)
        transparency += float(np.sum(info["transparency"]))
    assert transparency > 0.0  # the other terms still count


@pytest.mark.parametrize("scalar", [False, True])
def test_the_agent_damping_acts_as_a_series_pc(scalar: bool) -> None:
    # With no baseline PC the commanded PC force is the agent's damper alone,
    # f_PC = alpha dx / dT, on every step (haptic_gym.passivity.damping_force).
    from haptic_gym.passivity import damping_force

    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.3,))
    n = 1 if scalar else 2
    core = HapticCore(n, sampler, "none", WEIGHTS, False, 1, 1000.0,
                      probe_rng=np.random.default_rng(0), scalar=scalar)
    core.reset_envs(np.arange(n), [np.random.default_rng(i) for i in range(n)])
    core.recorder = []
    alpha = np.array([20.0, 60.0])[:n]
    for _ in range(500):
        core.step(float(alpha[0]) if scalar else alpha)
    dt = core.config.servo_dt
    pc = np.stack([r["pc_force"] for r in core.recorder])
    dx = np.stack([r["displacement"] for r in core.recorder])
    np.testing.assert_array_equal(pc, damping_force(alpha, dx, dt))
    assert np.count_nonzero(pc) > 50  # it moved, so the damper pushed back
