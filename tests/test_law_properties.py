"""Properties of the compiled laws that their other tests left open (each found by a mutant
that survived the whole suite): a spring wall is the same wall wherever it stands; the energy
tank scales the VE's force down and never turns it round; each observation feature is the
documented transform of the quantity it names."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.servo import records, state_dtype
from haptic_gym.task import (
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
    from haptic_gym.virtual_env import SpringDamperWall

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
    from haptic_gym.passivity import pc_energy_tank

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
