"""Properties of the compiled laws that their other tests left open (each found by a mutant
that survived the whole suite): a spring wall is the same wall wherever it stands; the energy
tank scales the VE's force down and never turns it round; each observation feature is the
documented transform of the quantity it names."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.sim.records import records, state_dtype
from haptic_gym.tasks.contact.task import (
    FEATURES,
    OBS_BOUND,
    PRIVILEGED_FEATURES,
    observation_frame,
)

DT = 5e-4
positions = st.floats(-0.05, 0.05)
walls = st.floats(-0.05, 0.05)
velocities = st.floats(-2.0, 2.0)


@settings(max_examples=300, deadline=None)
@given(position=positions, wall=walls, velocity=velocities,
       stiffness=st.floats(100.0, 1e4), damping=st.floats(-50.0, 50.0))
def test_a_spring_wall_is_the_same_wall_wherever_it_stands(position, wall, velocity,
                                                           stiffness, damping) -> None:
    # Moving the wall and the probe together changes nothing: f = K (x - x_w) + B v inside,
    # S = K (x - x_w)^2 / 2, the same contact, whether the wall is at x_w or at 0.
    from haptic_gym.sim.virtual_env import SpringDamperWall

    moved = SpringDamperWall(stiffness=stiffness, damping=damping, wall_position=wall)
    at_zero = SpringDamperWall(stiffness=stiffness, damping=damping)
    dx = velocity * DT
    here, _ = moved.evaluate(np.array([position]), np.array([velocity]), np.array([dx]), {},
                             DT)
    there, _ = at_zero.evaluate(np.array([position - wall]), np.array([velocity]),
                                np.array([dx]), {}, DT)
    assert bool(here.in_contact[0]) == bool(there.in_contact[0]) == (position - wall < 0.0)
    for got, expected in zip(here, there, strict=True):
        assert math.isclose(float(got[0]), float(expected[0]), rel_tol=1e-12, abs_tol=1e-15)
    if position < wall:
        depth = position - wall
        assert math.isclose(float(here.force[0]), stiffness * depth + damping * velocity,
                            rel_tol=1e-12, abs_tol=1e-12)


@settings(max_examples=2000, deadline=None)
@given(tank=st.floats(-1e-3, 1e-2), ve_force=st.floats(-30.0, 30.0),
       dx=st.floats(-1e-4, 1e-4))
def test_the_tank_scales_the_ve_force_down_and_never_turns_it_round(tank, ve_force, dx) -> None:
    # A tank drawn below zero (a hand that sped up within a sample) lets no force through; it
    # never pays a negative share, which would push the hand the other way.
    from haptic_gym.sim.passivity import pc_energy_tank

    port = ve_force + float(pc_energy_tank(ve_force, tank, dx))
    assert port * ve_force >= 0.0
    assert abs(port) <= abs(ve_force) * (1.0 + 1e-12)
    if tank <= 0.0 and -ve_force * dx > 0.0:
        assert port == 0.0


def _slog(energy: float) -> float:
    """``sign(E) log(1 + |E| / 1e-4 J)``, written here apart from the package's."""
    return math.copysign(math.log1p(abs(energy) / 1e-4), energy) if energy != 0.0 else 0.0


def _clip(value: float) -> float:
    return min(max(value, -OBS_BOUND), OBS_BOUND)


energies = st.floats(-1.0, 1.0)


@settings(max_examples=300, deadline=None)
@given(position=positions, velocity=velocities, ve_force=st.floats(-20.0, 20.0),
       reference_force=st.floats(-20.0, 20.0), displacement=st.floats(-1e-3, 1e-3),
       observed=energies, model_free=energies, model=energies,
       last_pc=st.floats(-20.0, 20.0), contact=st.booleans(), privileged=st.booleans())
def test_each_observation_feature_is_its_documented_transform(
        position, velocity, ve_force, reference_force, displacement, observed, model_free, model,
        last_pc, contact, privileged) -> None:
    state = records(1, state_dtype(5, 1))[0]
    state.position, state.velocity, state.ve_force = position, velocity, ve_force
    state.reference_force, state.displacement = reference_force, displacement
    state.observed_energy, state.model_free_reference = observed, model_free
    state.model_reference, state.in_contact = model, contact
    force_unit = 8.5
    frame = observation_frame(state, last_pc, force_unit, privileged)
    expected = {
        "position": position / 0.01,
        "velocity": velocity / 0.5,
        "ve_force": ve_force / force_unit,
        "observed_energy": _slog(observed),
        "model_free_reference": _slog(model_free),
        "deficit": _slog(observed - model_free),
        "predicted_energy": _slog(observed + reference_force * displacement),
        "last_pc_force": last_pc / force_unit,
        "in_contact": 1.0 if contact else 0.0,
        "model_reference": _slog(model) if privileged else 0.0,
        "model_deficit": _slog(observed - model) if privileged else 0.0,
    }
    names = [name for name, _, _ in FEATURES + PRIVILEGED_FEATURES]
    assert list(expected) == names and len(frame) == len(names)
    for name, value in zip(names, frame, strict=True):
        assert math.isclose(value, _clip(expected[name]), rel_tol=1e-12, abs_tol=1e-12), name


# What a sample of cosmic-ray's mutants showed untested (tools.mutation; the reproducing guide's
# mutation section lists each survivor and why it lived).

@settings(max_examples=200, deadline=None)
@given(x=positions, v=velocities, y=positions, w=velocities, mass=st.floats(0.05, 2.0),
       stiffness=st.floats(50.0, 2000.0), damping=st.floats(0.0, 10.0))
def test_the_held_mass_steps_as_semi_implicit_euler_from_any_state(x, v, y, w, mass, stiffness,
                                                                   damping) -> None:
    # f = k_c (x - y) + b_c (v - y'), y'_next = y' + dT (f / m - g), y_next = y + dT y'_next.
    from haptic_gym.sim.virtual_env import GRAVITY, HeldMass

    ve = HeldMass(mass=mass, coupling_stiffness=stiffness, coupling_damping=damping)
    state = {"mass_position": np.array([y]), "mass_velocity": np.array([w]),
             "energy0": np.zeros(1)}
    out, after = ve.evaluate(np.array([x]), np.array([v]), np.array([v * DT]), state, DT)
    force = stiffness * (x - y) + damping * (v - w)
    w_next = w + DT * (force / mass - GRAVITY)
    assert math.isclose(float(out.force[0]), force, rel_tol=1e-12, abs_tol=1e-12)
    assert math.isclose(float(after["mass_velocity"][0]), w_next, rel_tol=1e-12, abs_tol=1e-12)
    assert math.isclose(float(after["mass_position"][0]), y + DT * w_next, rel_tol=1e-12,
                        abs_tol=1e-15)


def test_a_three_mass_chain_held_by_a_hand_follows_newtons_equations() -> None:
    # The hand's spring and damper act on the last mass of any chain: here three masses.
    from scipy.integrate import solve_ivp

    from haptic_gym.sim.params import DeviceParams, HandParams
    from haptic_gym.sim.plant import flexible_plant

    masses, k, b, c = (0.03, 0.02, 0.025), (4e4, 3e4), (3.0, 2.0), (0.05, 0.02, 0.01)
    device = DeviceParams(masses=masses, link_stiffnesses=k, link_dampings=b,
                          ground_dampings=c, coulomb_friction=0.0)
    hand = HandParams(mass=0.3, stiffness=400.0, damping=3.0)

    def rhs(_t, s, force, v_h):
        x, v, x_h = s[:3], s[3:6], s[6]
        f = np.array([force, 0.0, 0.0]) - np.array(c) * v
        for i in range(2):
            link = k[i] * (x[i] - x[i + 1]) + b[i] * (v[i] - v[i + 1])
            f[i] -= link
            f[i + 1] += link
        f[2] += hand.stiffness * (x_h - x[2]) + hand.damping * (v_h - v[2])
        carried = np.array(masses) + np.array([0.0, 0.0, hand.mass])  # the hand on the last
        return [*v, *(f / carried), v_h]

    plant = flexible_plant(device, hand, DT)
    rng = np.random.default_rng(4)
    z = np.array([[1e-3, 1.1e-3, 1.3e-3, -0.1, 0.0, 0.05, 2e-3]])
    s = z[0].copy()
    for _ in range(100):
        force, v_h = rng.uniform(-5.0, 5.0), rng.uniform(-0.3, 0.3)
        z = plant.step(z, np.array([force]), np.array([v_h]))
        s = solve_ivp(rhs, (0.0, DT), s, args=(force, v_h), method="DOP853", rtol=1e-12,
                      atol=1e-15).y[:, -1]
        np.testing.assert_allclose(z[0, :3], s[:3], atol=1e-11)
        np.testing.assert_allclose(z[0, 3:6], s[3:6], atol=1e-8)


def test_an_empty_batch_of_plants_is_a_value_error() -> None:
    import pytest

    from haptic_gym.sim.plant import flexible_plant

    with pytest.raises(ValueError, match="at least one env"):
        flexible_plant([], [], DT)


def _rigid_block_with(hand) -> tuple:
    from haptic_gym.sim.friction import friction_step, friction_tables
    from haptic_gym.sim.params import DeviceParams

    block = DeviceParams(masses=(0.07,), link_stiffnesses=(), link_dampings=(),
                         ground_dampings=(0.0,), coulomb_friction=0.04)
    tables = friction_tables([block], [hand], DT)

    def run(force: float, v_h: float, steps: int) -> np.ndarray:
        z = np.zeros((1, 3))
        for _ in range(steps):
            z = friction_step(tables, z, np.array([force]), np.array([v_h]), 0.04)
        return z[0]

    return block, run


def test_a_rigid_device_and_the_hand_it_carries_slide_once_the_force_beats_friction() -> None:
    # One body (a rigid device with the hand's mass on it, no arm spring): m x'' = F - f_c
    # from rest for any F above f_c, whatever the hand's mass adds to m.
    from haptic_gym.sim.params import HandParams

    hand = HandParams(mass=0.5, stiffness=0.0, damping=0.0)
    block, run = _rigid_block_with(hand)
    total = block.masses[0] + hand.mass
    for force in (0.06, 0.2):
        steps = 100
        x = run(force, 0.0, steps)[0]
        t = steps * DT
        assert math.isclose(x, 0.5 * (force - 0.04) / total * t * t, rel_tol=1e-9)
    assert run(0.039, 0.0, 100)[0] == 0.0


def test_a_rigid_device_is_held_by_friction_exactly_while_the_hands_drag_is_below_it() -> None:
    # The hand's damper dragged along at v_h pulls with b_h v_h on a device at rest: static
    # friction holds it while b_h v_h <= f_c, and it slides once b_h v_h > f_c.
    from haptic_gym.sim.params import HandParams

    hand = HandParams(mass=0.0, stiffness=0.0, damping=1.0)
    _, run = _rigid_block_with(hand)
    held, dragged = run(0.0, 0.035, 200), run(0.0, 0.045, 200)
    assert held[0] == 0.0 and held[1] == 0.0
    assert dragged[0] > 0.0 and dragged[1] > 0.0
