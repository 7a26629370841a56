"""The damped-field wall region by region, the parameter checks of the VEs and the task, the
hand checkerboard of the train/test split, the samplers, and the device's stored energy with a
hand, each against values worked out by hand."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.sim.params import HAND_RANGES, NOMINAL_HAND, PHANTOM, HandParams
from haptic_gym.sim.plant import internal_mode_frequency, mechanical_energy
from haptic_gym.sim.virtual_env import DampedFieldWall
from haptic_gym.tasks.contact.scenarios import make_scenario
from haptic_gym.tasks.contact.splits import (
    SPLIT_CELLS,
    FixedSampler,
    RandomizedWallSampler,
    split_of,
)
from haptic_gym.tasks.contact.task import RewardWeights

DT = 5e-4
FIELD = DampedFieldWall(stiffness=5000.0, damping=2.0, field_damping=15.0, field_start=0.02,
                        field_end=0.08)


def _evaluate(ve, position: float, velocity: float):
    out, _ = ve.evaluate(np.array([position]), np.array([velocity]),
                         np.array([velocity * DT]), {}, DT)
    return tuple(float(np.asarray(value)[0]) for value in out)


@pytest.mark.parametrize(("position", "velocity", "force", "stored", "dissipated", "contact"), [
    # Inside the wall: f = K x + B v, S = K x^2 / 2, dD = B v dx.
    (-1e-3, -0.1, 5000.0 * -1e-3 + 2.0 * -0.1, 0.5 * 5000.0 * 1e-6, 2.0 * 0.01 * DT, True),
    # In the field, both edges included: f = B_f v, dD = B_f v dx, nothing stored.
    (0.05, 0.2, 15.0 * 0.2, 0.0, 15.0 * 0.04 * DT, False),
    (0.02, -0.2, 15.0 * -0.2, 0.0, 15.0 * 0.04 * DT, False),
    (0.08, 0.2, 15.0 * 0.2, 0.0, 15.0 * 0.04 * DT, False),
    # Free space, between the wall and the field, and beyond the field.
    (0.01, 0.3, 0.0, 0.0, 0.0, False),
    (0.09, 0.3, 0.0, 0.0, 0.0, False),
    # The wall's surface itself is outside it (x < 0 is inside).
    (0.0, -0.3, 0.0, 0.0, 0.0, False),
])
def test_damped_field_wall_region_by_region(position: float, velocity: float, force: float,
                                            stored: float, dissipated: float,
                                            contact: bool) -> None:
    got = _evaluate(FIELD, position, velocity)
    assert got[0] == pytest.approx(force, rel=1e-12, abs=0.0)
    assert got[1] == pytest.approx(stored, rel=1e-12, abs=0.0)
    assert got[2] == pytest.approx(dissipated, rel=1e-12, abs=0.0)
    assert got[3] == contact


def test_damped_field_wall_credits_only_its_passive_damping() -> None:
    active = dataclasses.replace(FIELD, damping=-2.0)
    force, _, dissipated, _ = _evaluate(active, -1e-3, -0.1)
    assert force == pytest.approx(-5.0 + 0.2) and dissipated == 0.0


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"stiffness": 0.0}, "stiffness"), ({"field_damping": -1.0}, "field_damping"),
    ({"field_start": 0.0}, "field_start"), ({"field_end": -0.1}, "field_end"),
    ({"damping": math.nan}, "damping"),
])
def test_damped_field_wall_rejects_bad_parameters_naming_the_field(kwargs: dict,
                                                                   field: str) -> None:
    with pytest.raises(ValueError, match=rf"DampedFieldWall\.{field} must be"):
        dataclasses.replace(FIELD, **kwargs)


@pytest.mark.parametrize("end", [0.02, 0.01])
def test_damped_field_must_end_above_where_it_starts(end: float) -> None:
    with pytest.raises(ValueError, match=r"DampedFieldWall\.field_end must be above field_start"):
        dataclasses.replace(FIELD, field_start=0.02, field_end=end)


@pytest.mark.parametrize("value", [-1.0, math.nan, math.inf, "1"])
def test_reward_weights_reject_what_is_not_a_finite_non_negative_number(value) -> None:
    with pytest.raises(ValueError, match=r"RewardWeights\.pc_rate must be a finite number >= 0"):
        RewardWeights(pc_rate=value)


def test_reward_weights_accept_zero_and_fractions() -> None:
    weights = RewardWeights(active_energy=0.0, pc_rate=0.5)
    assert weights.per_step_bound == pytest.approx(4.5)


def _hand(mass_cell: float, damping_cell: float) -> HandParams:
    """A hand at fractional checkerboard coordinates (0..SPLIT_CELLS) of log mass, log damping."""
    def at(key: str, u: float) -> float:
        lo, hi = HAND_RANGES[key]
        return math.exp(math.log(lo) + u / SPLIT_CELLS * (math.log(hi) - math.log(lo)))

    return dataclasses.replace(NOMINAL_HAND, mass=at("mass", mass_cell),
                               damping=at("damping", damping_cell))


@pytest.mark.parametrize(("cell", "split"), [
    ((0.5, 0.5), "train"), ((1.5, 0.5), "test"), ((0.5, 1.5), "test"), ((1.5, 1.5), "train"),
    ((3.5, 0.5), "test"), ((3.5, 3.5), "train"), ((2.5, 1.5), "test"), ((0.5, 3.5), "test"),
    # The range's ends belong to the edge cells, and a hand beyond them to the nearest cell.
    ((0.0, 0.0), "train"), ((4.0, 4.0), "train"), ((4.0, 0.0), "test"), ((-1.0, 5.0), "test"),
])
def test_split_is_a_checkerboard_over_log_mass_and_log_damping(cell: tuple, split: str) -> None:
    assert split_of(_hand(*cell)) == split


@settings(max_examples=200, deadline=None)
@given(i=st.integers(0, SPLIT_CELLS - 1), j=st.integers(0, SPLIT_CELLS - 1),
       du=st.floats(0.05, 0.95), dv=st.floats(0.05, 0.95))
def test_crossing_one_cell_boundary_changes_the_split(i: int, j: int, du: float,
                                                      dv: float) -> None:
    # Inside a cell (away from its edges, which a log-exp round trip can move by one ulp).
    here = split_of(_hand(i + du, j + dv))
    assert here == ("train" if (i + j) % 2 == 0 else "test")
    neighbour = i + 1 if i < SPLIT_CELLS - 1 else i - 1
    assert split_of(_hand(neighbour + du, j + dv)) != here
    assert split_of(_hand(i + du, j + dv + (1 if j < SPLIT_CELLS - 1 else -1))) != here


@pytest.mark.parametrize("split", ["train", "test"])
def test_randomized_sampler_draws_only_its_split_on_the_given_device(split: str) -> None:
    device = dataclasses.replace(PHANTOM, max_force=6.0)
    sampler = RandomizedWallSampler(split, device=device)
    rng = np.random.default_rng(0)
    draws = [sampler.sample(rng) for _ in range(20)]
    assert all(split_of(s.hand) == split for s in draws)
    assert all(s.device.max_force == 6.0 for s in draws)  # scale factors act on this device
    assert len({s.hand.mass for s in draws}) == 20


def test_samplers_reject_an_unknown_split() -> None:
    with pytest.raises(ValueError, match="split must be one of train, validation, test; got 'val'"):
        RandomizedWallSampler("val")
    with pytest.raises(ValueError, match="got 'held-out'"):
        FixedSampler(make_scenario("resetting"), randomize_hand=True, split="held-out")


def _band(key: str, value: float, bands: int) -> int:
    """The band of ``value`` in ``bands`` equal log bands of its range, written here apart
    from :func:`split_of` so that the test does not reuse what it checks."""
    lo, hi = HAND_RANGES[key]
    return int(np.clip(np.floor(bands * np.log(value / lo) / np.log(hi / lo)), 0, bands - 1))


@pytest.mark.parametrize(("stiffness_band", "split"), [
    (0.5, "train"), (1.5, "train"), (2.5, "validation"), (3.5, "train"), (4.5, "train"),
    (5.5, "validation"), (6.5, "train"), (7.5, "train"),
])
def test_validation_is_two_interior_stiffness_bands_of_the_training_cells(stiffness_band: float,
                                                                          split: str) -> None:
    # Bands 2 and 5 of 8: each has training bands on both sides (the stiffest and the softest
    # hands are trained on, so validation never asks for a hand outside the training range).
    lo, hi = HAND_RANGES["stiffness"]
    stiffness = math.exp(math.log(lo) + stiffness_band / 8 * (math.log(hi) - math.log(lo)))
    assert split_of(dataclasses.replace(_hand(0.5, 0.5), stiffness=stiffness)) == split
    # A test cell stays test whatever the stiffness.
    assert split_of(dataclasses.replace(_hand(1.5, 0.5), stiffness=stiffness)) == "test"


@pytest.mark.parametrize("scenario", ["randomized", "resetting", "active-display"])
def test_the_three_splits_draw_disjoint_regions_of_hands(scenario: str) -> None:
    """Each split's sampler (the randomised mix's, and a preset's random hands) draws only its
    own region: test hands in odd (log mass, log damping) cells, validation hands in even cells
    and stiffness bands 2 and 5 of 8, training hands in the rest; so no hand is in two."""
    regions = {}
    for split in ("train", "validation", "test"):
        sampler = (RandomizedWallSampler(split) if scenario == "randomized"
                   else FixedSampler(make_scenario(scenario), randomize_hand=True, split=split))
        rng = np.random.default_rng(7)
        hands = [sampler.sample(rng).hand for _ in range(40)]
        parity = {(_band("mass", h.mass, 4) + _band("damping", h.damping, 4)) % 2 for h in hands}
        bands = {_band("stiffness", h.stiffness, 8) in (2, 5) for h in hands}
        regions[split] = (parity, bands if split != "test" else None)
        assert all(split_of(h) == split for h in hands)
        assert len({(h.mass, h.stiffness, h.damping) for h in hands}) == 40
    assert regions == {"train": ({0}, {False}), "validation": ({0}, {True}), "test": ({1}, None)}


def test_fixed_sampler_randomises_the_hand_only_when_asked() -> None:
    preset = make_scenario("resetting")
    fixed = FixedSampler(preset)
    assert fixed.sample(np.random.default_rng(0)) is preset
    varied = FixedSampler(preset, randomize_hand=True)
    a, b = (varied.sample(np.random.default_rng(seed)) for seed in (0, 1))
    assert a.hand != preset.hand and a.hand != b.hand
    assert a.ve == preset.ve and a.intent == preset.intent


def test_stored_energy_of_the_device_and_the_hand_by_hand() -> None:
    # Two masses with the hand on the gripper: kinetic energy with the hand's mass added to the
    # gripper's, the link spring's, and the arm spring's to the intention point.
    z = np.array([1e-3, -2e-3, 0.1, -0.3, 5e-3])
    m0, m1 = PHANTOM.masses
    k = PHANTOM.link_stiffnesses[0]
    expected = (0.5 * m0 * 0.1**2 + 0.5 * (m1 + NOMINAL_HAND.mass) * 0.3**2
                + 0.5 * k * (3e-3) ** 2 + 0.5 * NOMINAL_HAND.stiffness * (7e-3) ** 2)
    assert float(mechanical_energy(z, PHANTOM, NOMINAL_HAND)[0]) == pytest.approx(expected,
                                                                                  rel=1e-12)
    free = 0.5 * m0 * 0.1**2 + 0.5 * m1 * 0.3**2 + 0.5 * k * (3e-3) ** 2
    assert float(mechanical_energy(z[:4], PHANTOM, None)[0]) == pytest.approx(free, rel=1e-12)


def test_stored_energy_of_a_three_mass_chain_counts_each_link_once() -> None:
    chain = dataclasses.replace(PHANTOM, masses=(0.02, 0.03, 0.04),
                                link_stiffnesses=(1e4, 2e4), link_dampings=(1.0, 1.0),
                                ground_dampings=(0.1, 0.0, 0.0))
    z = np.array([1e-3, -1e-3, 4e-3, 0.0, 0.0, 0.0])
    expected = 0.5 * 1e4 * (2e-3) ** 2 + 0.5 * 2e4 * (5e-3) ** 2
    assert float(mechanical_energy(z, chain, None)[0]) == pytest.approx(expected, rel=1e-12)


def test_a_rigid_device_has_no_internal_mode() -> None:
    rigid = dataclasses.replace(PHANTOM, masses=(sum(PHANTOM.masses),), link_stiffnesses=(),
                                link_dampings=(), ground_dampings=PHANTOM.ground_dampings[:1])
    assert math.isnan(internal_mode_frequency(rigid))
    assert math.isnan(internal_mode_frequency(rigid, NOMINAL_HAND))


def test_hunt_crossley_force_energy_and_dissipation_by_hand() -> None:
    from haptic_gym.sim.virtual_env import HuntCrossleyWall

    k, n, lam = 1.58e5, 1.5, 0.2
    wall = HuntCrossleyWall(stiffness=k, exponent=n, damping_ratio=lam)
    p, v = 1e-3, -0.1  # 1 mm in, pressing further in
    force, stored, dissipated, contact = _evaluate(wall, -p, v)
    push = k * p**n * (1.0 + lam * 0.1)  # K p^n + lambda K p^n p', with p' = -v
    assert force == pytest.approx(-push, rel=1e-12)
    assert stored == pytest.approx(k * p ** (n + 1) / (n + 1), rel=1e-12)
    assert dissipated == pytest.approx(lam * k * p**n * v * v * DT, rel=1e-12)
    assert contact
    # Pulling out fast enough, the clamped wall does not pull back and dissipates nothing.
    force, stored, dissipated, contact = _evaluate(wall, -p, 1.0 / lam + 1.0)
    assert force == 0.0 and dissipated == 0.0 and contact
    # Outside the wall: no force, nothing stored, no contact (the surface itself is outside).
    assert _evaluate(wall, 0.0, -0.1) == (0.0, 0.0, 0.0, False)


@pytest.mark.parametrize(("cls", "kwargs", "field"), [
    ("HuntCrossleyWall", {"stiffness": -1.0}, "stiffness"),
    ("HuntCrossleyWall", {"exponent": 0.0}, "exponent"),
    ("HuntCrossleyWall", {"damping_ratio": math.inf}, "damping_ratio"),
    ("HeldMass", {"mass": 0.0}, "mass"),
    ("HeldMass", {"coupling_stiffness": -5.0}, "coupling_stiffness"),
    ("HeldMass", {"coupling_damping": math.nan}, "coupling_damping"),
])
def test_ve_parameters_are_checked_naming_the_field(cls: str, kwargs: dict, field: str) -> None:
    import haptic_gym.sim.virtual_env as ve

    with pytest.raises(ValueError, match=rf"{cls}\.{field} must be"):
        getattr(ve, cls)(**kwargs)


def test_held_mass_energy_and_dissipation_by_hand() -> None:
    from haptic_gym.sim.virtual_env import GRAVITY, HeldMass

    held = HeldMass(mass=0.4, coupling_stiffness=800.0, coupling_damping=2.0)
    x0 = np.array([0.1])
    state = held.initial_state(x0)
    sag = 0.4 * GRAVITY / 800.0
    assert float(state["mass_position"][0]) == pytest.approx(0.1 - sag, rel=1e-12)
    # Move the mass and the device by hand: S is the change of kinetic, potential and spring
    # energy from the initial state, dD the coupling damper's dissipation over one sample.
    state = {"mass_position": np.array([0.09]), "mass_velocity": np.array([0.2]),
             "energy0": state["energy0"]}
    out, _ = held.evaluate(np.array([0.1]), np.array([-0.3]), np.array([-0.3 * DT]), state, DT)
    e0 = 0.4 * GRAVITY * (0.1 - sag) + 0.5 * 800.0 * sag**2
    e1 = 0.5 * 0.4 * 0.2**2 + 0.4 * GRAVITY * 0.09 + 0.5 * 800.0 * 0.01**2
    assert float(out.stored_energy[0]) == pytest.approx(e1 - e0, rel=1e-9)
    assert float(out.dissipation_increment[0]) == pytest.approx(2.0 * 0.5**2 * DT, rel=1e-12)
    assert float(out.force[0]) == pytest.approx(800.0 * 0.01 + 2.0 * -0.5, rel=1e-12)
    active = HeldMass(coupling_damping=-2.0)
    out, _ = active.evaluate(np.array([0.1]), np.array([-0.3]), np.array([-0.3 * DT]), state,
                             DT)
    assert float(out.dissipation_increment[0]) == 0.0  # an active damper dissipates nothing


def test_spring_damper_wall_surface_is_outside() -> None:
    from haptic_gym.sim.virtual_env import SpringDamperWall

    wall = SpringDamperWall(stiffness=5000.0, damping=2.0)
    assert _evaluate(wall, 0.0, -0.3) == (0.0, 0.0, 0.0, False)
    force, stored, dissipated, contact = _evaluate(wall, -1e-3, -0.1)
    assert (force, contact) == (pytest.approx(-5.0 - 0.2), True)
    assert stored == pytest.approx(2.5e-3) and dissipated == pytest.approx(2.0 * 0.01 * DT)


def test_a_zero_period_is_refused_when_discretising() -> None:
    from haptic_gym.sim.plant import flexible_plant

    for period in (0.0, -1e-3, math.nan):
        with pytest.raises(ValueError, match=r"servo_dt must be finite and > 0 \[s\]"):
            flexible_plant(PHANTOM, NOMINAL_HAND, period)


def test_the_loop_accepts_zero_agent_damping_and_refuses_negative() -> None:
    from haptic_gym.sim.loop import initial_state, step
    from haptic_gym.tasks.contact.rollout import batch_config

    scenario = make_scenario("wall-contact")
    config = batch_config([scenario])
    state = initial_state(config, scenario.initial_plant_state()[None])
    step(config, state, np.zeros(1), np.zeros(1))  # alpha = 0: no PC, not an error
    with pytest.raises(ValueError, match="agent_damping must be finite and >= 0"):
        step(config, state, np.zeros(1), np.array([-1.0]))


def test_reward_units_are_the_actuator_limit_and_the_walls_energy_at_it() -> None:
    from haptic_gym.tasks.contact.task import energy_scale, force_scale

    wall = make_scenario("wall-contact")
    assert force_scale(wall) == wall.device.max_force == 8.5
    assert energy_scale(wall) == pytest.approx(8.5**2 / (2 * 5000.0))  # 7.2 mJ, as documented
    probe = make_scenario("active-wall")  # no actuator: the wall force at the probe's amplitude
    amplitude = probe.intent.amplitude
    assert force_scale(probe) == pytest.approx(float(probe.ve.stiffness) * amplitude)
    assert energy_scale(probe) == pytest.approx(float(probe.ve.stiffness) * amplitude**2 / 2)


def test_loop_option_errors_name_the_option_and_its_choices() -> None:
    from haptic_gym.sim.plant import kinematic_probe
    from haptic_gym.sim.tick import ServoConfig
    from haptic_gym.sim.virtual_env import SpringDamperWall

    def config(**kwargs) -> ServoConfig:
        return ServoConfig(plant=kinematic_probe(1e-3), ve=SpringDamperWall(), servo_dt=1e-3,
                           **kwargs)

    with pytest.raises(ValueError, match="unknown observer 'port'; choose one of commanded, "
                                         "delivered"):
        config(observer="port")
    with pytest.raises(ValueError, match=r"delay_steps must be a whole number >= 0, got 1\.5"):
        config(delay_steps=1.5)
