"""The env core: a batch against cores of one env, and against the scenarios' rollout.

``tests/test_metrics.py`` recomputes every reward term of a one-env core from its info and state;
these tests hold a batch, row by row, to one-env cores' bits, across partial resets, episodes of
different lengths, runaway termination and a non-finite env, and the core's servo records to
:func:`haptic_gym.tasks.contact.rollout.rollout`. They are cheap enough for the mutation-testing
subset
(``[tool.mutmut]`` in ``pyproject.toml``), which the slow whole-episode tests in
``tests/test_envs_haptic_env.py`` are not.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from haptic_gym.tasks.contact.core import HapticCore
from haptic_gym.tasks.contact.options import EnvConfig
from haptic_gym.tasks.contact.scenarios import Scenario, make_scenario, randomize
from haptic_gym.tasks.contact.splits import RandomizedWallSampler
from haptic_gym.tasks.contact.task import (
    INFO_KEYS,
    REWARD_TERMS,
    RUNAWAY_DISTANCE,
    RewardWeights,
    damping_to_action,
)

# Weights with every reward term on, so a mistake in any of them moves the reward.
WEIGHTS = RewardWeights(active_energy=1.0, pc_impulse=0.3, pc_magnitude=0.2, pc_rate=0.1,
                        mode_vibration=0.4, transparency=0.05)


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


def _core(sampler, num_envs: int, **options) -> HapticCore:
    config = EnvConfig(pc=options.get("pc", "none"), weights=WEIGHTS,
                       privileged=options.get("privileged", True),
                       history=options.get("history", 2),
                       observer=options.get("observer", "commanded"))
    return HapticCore(num_envs, config, probe_rng=np.random.default_rng(0), sampler=sampler)


def _cores(sampler, num_envs: int, **options) -> tuple[HapticCore, list[HapticCore]]:
    return _core(sampler, num_envs, **options), [_core(sampler, 1, **options)
                                                 for _ in range(num_envs)]


def _same(a, b) -> None:
    np.testing.assert_array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


def assert_same_record(batch_row: np.record, single: np.record, where: str = "") -> None:
    """Two servo records bit for bit (one comparison of their bytes; the fields compared one
    by one only to name the first that differs)."""
    if batch_row.tobytes() != single.tobytes():
        for name in single.dtype.names:
            np.testing.assert_array_equal(batch_row[name], single[name],
                                          err_msg=f"{name} {where}")
        raise AssertionError(f"the records differ in bits their values do not show {where}")


def _run_side_by_side(sampler, num_envs: int, steps: int, seed: int = 0,
                      action_high: float = 0.5, **options) -> dict[str, int]:
    """Step a batch and one one-env core per row with the same draws and actions; every
    output must agree bit for bit. Returns how many episodes ended each way."""
    batch, singles = _cores(sampler, num_envs, **options)
    batch_rngs = [np.random.default_rng(seed + i) for i in range(num_envs)]
    single_rngs = [np.random.default_rng(seed + i) for i in range(num_envs)]
    batch.reset_envs(np.arange(num_envs), batch_rngs)
    for i, core in enumerate(singles):
        core.reset_envs(np.array([0]), [single_rngs[i]])
    _same(batch.observation, np.concatenate([c.observation for c in singles]))
    actions = np.random.default_rng(seed).uniform(-1.0, action_high, (steps, num_envs))
    ended = {"terminated": 0, "truncated": 0}
    for t in range(steps):
        batch.step(actions[t])
        batch_record = batch.last_tick_records
        for i, core in enumerate(singles):
            core.step(actions[t, i : i + 1])
            assert (batch.rewards[i], batch.terminated[i], batch.truncated[i]) == (
                core.rewards[0], core.terminated[0], core.truncated[0]), (t, i)
            _same(batch.info[i], core.info[0])
            assert_same_record(batch_record[i], core.last_tick_records[0], f"step {t} env {i}")
        _same(batch.observation, np.concatenate([c.observation for c in singles]))
        terminated, truncated = batch.terminated.copy(), batch.truncated.copy()
        done = np.nonzero(terminated | truncated)[0]
        ended["terminated"] += int(terminated.sum())
        ended["truncated"] += int(truncated.sum())
        if done.size:
            batch.reset_envs(done, [batch_rngs[i] for i in done])
            for i in done:
                singles[i].reset_envs(np.array([0]), [single_rngs[i]])
            _same(batch.observation, np.concatenate([c.observation for c in singles]))
    return ended


def _info(core: HapticCore) -> dict[str, np.ndarray]:
    return dict(zip(INFO_KEYS, core.info.T, strict=True))


@pytest.mark.parametrize("options", [
    {"pc": "zero"},
    {"pc": "model", "history": 1, "privileged": False},
    {"pc": "coupling", "observer": "delivered"},
])
def test_a_batch_matches_one_env_cores_across_partial_resets(options: dict) -> None:
    # Randomised walls of 0.2-0.35 s: the impact (at about 0.12 s), episodes of unequal length
    # (each with its own waypoints), resets of some rows only.
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.2, 0.27, 0.35))
    ended = _run_side_by_side(sampler, 3, 1500, **options)
    assert ended["truncated"] >= 6


@pytest.mark.parametrize("name", ["resetting", "active-display", "nonlinear-wall"])
def test_a_batch_matches_one_env_cores_for_every_ve(name: str) -> None:
    base = make_scenario(name)
    start = base.contact_window[0]
    sampler = ShortEpisodes(base, (start + 0.08, start + 0.12))
    ended = _run_side_by_side(sampler, 2, round((start + 0.25) / base.timing.servo_dt),
                              pc="model-free")
    assert ended["truncated"] >= 2


def test_a_batch_matches_one_env_cores_through_runaway_terminations() -> None:
    # Some episodes are violently active walls: their envs end as unstable while the others
    # run on, so the per-env termination selections and the penalty are exercised.
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.45, 0.6), runaway_every=2)
    # Below 1 N s/m of agent damping, which cannot hold such a wall.
    ended = _run_side_by_side(sampler, 3, 2500, seed=3, action_high=-0.5, pc="none")
    assert ended["terminated"] >= 2 and ended["truncated"] >= 2


def test_runaway_reward_is_the_cost_plus_the_remaining_steps_penalty() -> None:
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.6,), runaway_every=1)
    batch = _core(sampler, 2, pc="none")
    batch.reset_envs(np.arange(2), [np.random.default_rng(i) for i in range(2)])
    rate = WEIGHTS.termination * WEIGHTS.per_step_bound
    for _ in range(int(batch.episodes["num_steps"][0])):
        batch.step(-np.ones(2))
        if batch.terminated.any():
            break
    terminated, truncated, info = batch.terminated, batch.truncated, _info(batch)
    assert terminated.any() and not truncated.any()
    assert np.array_equal(info["unstable"], terminated)
    weights = [getattr(WEIGHTS, t) for t in REWARD_TERMS]
    cost = sum(w * info[t] for w, t in zip(weights, REWARD_TERMS, strict=True))
    remaining = batch.episodes["num_steps"] - batch.episodes["step"]
    expected = -cost - np.where(terminated, rate * (remaining + 1), 0.0)
    np.testing.assert_allclose(batch.rewards, expected, rtol=1e-12)
    i = int(np.argmax(terminated))
    # It ended because the device left the wall it was pushed against (or flew off at speed).
    scenario = batch.scenarios[i]
    step = int(batch.episodes["step"][i])
    intent = scenario.intent_positions()[step]
    runaway_distance = abs(batch.state["plant"][i, 0] - intent
                           - batch.episodes["rest_offset"][i])
    assert runaway_distance > RUNAWAY_DISTANCE or abs(batch.state["velocity"][i]) > 5.0


@pytest.mark.parametrize("num_envs", [1, 2])
def test_a_non_finite_env_ends_alone_with_a_finite_observation(num_envs: int) -> None:
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.3,))
    core = _core(sampler, num_envs, pc="zero")
    n = num_envs
    core.reset_envs(np.arange(n), [np.random.default_rng(i) for i in range(n)])
    for _ in range(50):
        core.step(-np.ones(n))
    core.state["plant"][0, 0] = np.nan
    core.step(-np.ones(n))
    assert np.all(np.isfinite(core.rewards)) and np.all(np.isfinite(core.observation))
    # The bad env's state and sensed values are zeroed: its frame reads position, velocity,
    # VE force, every energy feature and the last PC force as 0 (the contact flag is the
    # step's).
    frame = core.observation[0, : core.config.frame_dim]
    np.testing.assert_array_equal(frame[[0, 1, 2, 3, 4, 5, 6, 7, 9, 10]], 0.0)
    assert np.all(core.state["plant"][0] == 0.0)
    assert core.terminated[0] and not core.truncated[0]
    assert _info(core)["unstable"][0] == 1.0
    if n > 1:
        assert not core.terminated[1] and np.isfinite(core.state["plant"][1]).all()
        assert core.rewards[0] < core.rewards[1]  # the cut-short episode pays the penalty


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
@pytest.mark.parametrize("num_envs", [1, 2])
def test_env_core_reproduces_the_rollout_of_its_own_scenarios(name: str, pc: str,
                                                              observer: str,
                                                              num_envs: int) -> None:
    # The env core builds its loop configuration itself (per-env parameters, limits,
    # friction tables, the PC and observer options, the intention from waypoints); with no agent
    # damping it must give the very trajectory haptic_gym.tasks.contact.rollout.rollout gives for
    # the
    # scenarios it drew.
    from haptic_gym.tasks.contact.rollout import rollout
    from haptic_gym.tasks.contact.splits import FixedSampler

    base = make_scenario(name)
    short = dataclasses.replace(base, duration=min(base.duration, base.contact_window[0] + 0.15))
    sampler = FixedSampler(short, randomize_hand=not short.kinematic)
    n = num_envs
    core = _core(sampler, n, pc=pc, observer=observer, history=1)
    core.reset_envs(np.arange(n), [np.random.default_rng(10 + i) for i in range(n)])
    core.tick_log = []
    for _ in range(short.num_steps):
        core.step(-np.ones(n))
    assert np.all(core.truncated)
    expected = rollout(core.scenarios, pc, observer=observer)
    got = core.logged_rollout()
    for key, value in expected.items():
        np.testing.assert_array_equal(got[key], value, err_msg=key)


class _Alternating:
    """Draws ``first`` for the batch's layout, then ``then`` for every episode."""

    def __init__(self, first: Scenario, then: Scenario) -> None:
        self.scenarios, self.calls = (first, then), 0

    def sample(self, rng: np.random.Generator) -> Scenario:
        self.calls += 1
        return self.scenarios[0] if self.calls == 1 else self.scenarios[1]


@pytest.mark.parametrize("change", ["timing", "ve", "chain", "encoder"])
def test_a_sampler_drawing_an_incompatible_scenario_is_a_value_error(change: str) -> None:
    from haptic_gym.sim.params import TimingParams
    from haptic_gym.sim.virtual_env import HuntCrossleyWall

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
    core = _core(_Alternating(base, other), 1)
    with pytest.raises(ValueError, match="must share servo period, delay, encoder, VE type and "
                                         "device chain length"):
        core.reset_envs(np.array([0]), [np.random.default_rng(0)])


def test_friction_drawn_into_a_batch_built_without_it_is_a_value_error() -> None:
    base = make_scenario("wall-contact")
    smooth = dataclasses.replace(base, device=dataclasses.replace(base.device,
                                                                  coulomb_friction=0.0))
    core = _core(_Alternating(smooth, base), 1)
    with pytest.raises(ValueError, match="Coulomb friction into a batch built without it"):
        core.reset_envs(np.array([0]), [np.random.default_rng(0)])


@pytest.mark.parametrize("num_envs", [1, 2])
def test_a_device_without_an_internal_mode_pays_no_mode_vibration(num_envs: int) -> None:
    from haptic_gym.sim.params import RIGID_PHANTOM
    from haptic_gym.tasks.contact.splits import FixedSampler

    rigid = dataclasses.replace(make_scenario("wall-contact"), device=RIGID_PHANTOM,
                                duration=0.3)
    n = num_envs
    core = _core(FixedSampler(rigid, randomize_hand=True), n, pc="zero")
    core.reset_envs(np.arange(n), [np.random.default_rng(i) for i in range(n)])
    transparency = 0.0
    for _ in range(rigid.num_steps):
        core.step(-np.ones(n))
        info = _info(core)
        assert np.all(info["mode_vibration"] == 0.0)
        transparency += float(np.sum(info["transparency"]))
    assert transparency > 0.0  # the other terms still count


@pytest.mark.parametrize("num_envs", [1, 2])
def test_the_agent_damping_acts_as_a_series_pc(num_envs: int) -> None:
    # With no baseline PC the commanded PC force is the agent's damper alone,
    # f_PC = alpha dx / dT, on every step (haptic_gym.sim.passivity.damping_force), with alpha the
    # action's damping (reported in info).
    from haptic_gym.sim.passivity import damping_force

    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.3,))
    n = num_envs
    core = _core(sampler, n, pc="none")
    core.reset_envs(np.arange(n), [np.random.default_rng(i) for i in range(n)])
    core.tick_log = []
    actions = damping_to_action(np.array([20.0, 60.0])[:n])
    dampings = []
    for _ in range(500):
        core.step(actions)
        dampings.append(_info(core)["agent_damping"].copy())
    alpha = np.stack(dampings)
    np.testing.assert_allclose(alpha[0], [20.0, 60.0][:n], rtol=1e-12)
    recorded = core.logged_rollout()
    pc, dx = recorded["pc_force"], recorded["displacement"]
    np.testing.assert_array_equal(pc, damping_force(alpha, dx, core.servo_dt))
    assert np.count_nonzero(pc) > 50  # it moved, so the damper pushed back
