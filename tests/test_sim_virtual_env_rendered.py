"""Closed forms of the VEs as rendered through a saturating actuator, and the task's maps.

The delivered-port observer (``observer="delivered"``) compares the PO with the energy of the
VE as the actuator renders it, ``S = integral_0^d min(|f_el(s)|, F) ds``. Each wall's closed form
is checked here against that integral computed by quadrature from the elastic force written in
the test, not taken from the project.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from haptic_gym.sim.virtual_env import DampedFieldWall, HuntCrossleyWall, SpringDamperWall
from haptic_gym.tasks.contact.metrics import energy_after_bounces
from haptic_gym.tasks.contact.task import (
    action_to_damping,
    damping_to_action,
    signed_log,
    signed_log_inverse,
)

DEPTHS = st.floats(1e-6, 0.02)
MAX_FORCES = st.floats(0.5, 20.0)


def _rendered(ve, position: float, velocity: float, max_force: float):
    x, v = np.array([position]), np.array([velocity])
    dx = v * 5e-4
    out, _ = ve.evaluate(x, v, dx, {}, 5e-4)
    stored, dissipation = ve.rendered_energy(x, v, dx, out, max_force)
    return out, float(stored[0]), float(dissipation[0])


def _saturated_integral(elastic_force, depth: float, max_force: float) -> float:
    """``integral_0^depth min(f_el(s), F) ds`` by quadrature, split where the elastic force
    reaches F (found by bisection) so each piece is smooth."""
    low, high = 0.0, depth
    if elastic_force(depth) > max_force:
        for _ in range(200):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if elastic_force(mid) < max_force else (low, mid)
    knee = high if elastic_force(depth) > max_force else depth
    spring = quad(elastic_force, 0.0, knee, epsabs=1e-15, epsrel=1e-12)[0]
    return spring + max_force * (depth - knee)


@settings(max_examples=200, deadline=None)
@given(depth=DEPTHS, max_force=MAX_FORCES, stiffness=st.floats(500.0, 8000.0),
       damping=st.floats(-20.0, 20.0))
def test_spring_walls_render_the_saturated_spring_energy(depth: float, max_force: float,
                                                         stiffness: float, damping: float) -> None:
    expected = _saturated_integral(lambda s: stiffness * s, depth, max_force)
    for ve in (SpringDamperWall(stiffness=stiffness, damping=damping),
               DampedFieldWall(stiffness=stiffness, damping=damping)):
        _, stored, _ = _rendered(ve, -depth, 0.0, max_force)
        assert stored == pytest.approx(expected, rel=1e-9, abs=1e-15)
        # Outside the wall nothing is stored, whatever the saturation.
        assert _rendered(ve, depth, 0.0, max_force)[1] == 0.0
    # A wall whose surface is not at the origin measures the depth from its surface.
    moved = SpringDamperWall(stiffness=stiffness, damping=damping, wall_position=5e-3)
    assert _rendered(moved, 5e-3 - depth, 0.0, max_force)[1] == pytest.approx(
        expected, rel=1e-9, abs=1e-15)
    assert _rendered(moved, 5e-3 + depth, 0.0, max_force)[1] == 0.0


@settings(max_examples=200, deadline=None)
@given(depth=DEPTHS, max_force=MAX_FORCES, exponent=st.floats(1.0, 2.5),
       stiffness=st.floats(1e4, 5e5))
def test_hunt_crossley_renders_its_saturated_elastic_energy(depth: float, max_force: float,
                                                            exponent: float,
                                                            stiffness: float) -> None:
    ve = HuntCrossleyWall(stiffness=stiffness, exponent=exponent, damping_ratio=0.2)
    expected = _saturated_integral(lambda s: stiffness * s**exponent, depth, max_force)
    _, stored, _ = _rendered(ve, -depth, 0.0, max_force)
    assert stored == pytest.approx(expected, rel=1e-8, abs=1e-15)
    assert _rendered(ve, depth, 0.0, max_force)[1] == 0.0


@pytest.mark.parametrize("ve", [SpringDamperWall(stiffness=5000.0, damping=2.0),
                                DampedFieldWall(stiffness=5000.0, damping=2.0),
                                HuntCrossleyWall(damping_ratio=0.2)],
                         ids=["spring-damper", "damped-field", "hunt-crossley"])
def test_dissipation_is_credited_only_while_the_force_is_not_saturated(ve) -> None:
    velocity = -0.05  # pressing in: every wall's damping dissipates
    shallow, deep = -2e-4, -1.5e-2
    out, _, credited = _rendered(ve, shallow, velocity, 8.5)
    assert abs(float(out.force[0])) <= 8.5 and credited > 0.0
    assert credited == float(out.dissipation_increment[0])
    out, _, credited = _rendered(ve, deep, velocity, 8.5)
    assert abs(float(out.force[0])) > 8.5 and float(out.dissipation_increment[0]) > 0.0
    assert credited == 0.0


def test_the_field_dissipates_as_rendered_below_saturation() -> None:
    ve = DampedFieldWall(field_damping=15.0, field_start=0.02, field_end=0.08)
    out, stored, credited = _rendered(ve, 0.05, 0.1, 8.5)
    assert stored == 0.0 and credited == pytest.approx(15.0 * 0.1 * 0.1 * 5e-4, rel=1e-12)
    assert float(out.force[0]) == pytest.approx(1.5)


@settings(max_examples=200, deadline=None)
@given(action=st.floats(-1.0, 1.0), alpha_max=st.floats(1.0, 5000.0))
def test_damping_to_action_inverts_the_action_map(action: float, alpha_max: float) -> None:
    damping = action_to_damping(np.array([action]), alpha_max)
    assert float(damping_to_action(damping, alpha_max)[0]) == pytest.approx(action, abs=1e-9)
    # Beyond the map's range it clips to the ends instead of extrapolating.
    ends = damping_to_action(np.array([-1.0, 0.0, alpha_max, 2 * alpha_max]), alpha_max)
    np.testing.assert_allclose(ends, [-1.0, -1.0, 1.0, 1.0], atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(energy=st.floats(-1e3, 1e3))
def test_signed_log_inverse_recovers_the_energy(energy: float) -> None:
    feature = signed_log(np.array([energy]))
    assert float(signed_log_inverse(feature)[0]) == pytest.approx(energy, rel=1e-9, abs=1e-18)
    assert math.copysign(1.0, float(feature[0])) == math.copysign(1.0, energy) or energy == 0.0


def test_energy_after_bounces_reads_the_po_where_each_contact_ends() -> None:
    contact = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1], dtype=bool)
    energy = np.arange(9.0) * -1.0
    out = {"in_contact": np.stack([contact, ~contact], axis=1),
           "observed_energy": np.stack([energy, 10 * energy], axis=1)}
    np.testing.assert_array_equal(energy_after_bounces(out), [-3.0, -6.0])
    # A contact still going at the end is not a finished bounce; the env column is honoured.
    np.testing.assert_array_equal(energy_after_bounces(out, env=1), [-10.0, -50.0, -70.0])


@settings(max_examples=100, deadline=None)
@given(exponent=st.floats(1.0, 2.5), stiffness=st.floats(1e4, 5e5))
def test_hunt_crossley_design_stiffness_is_its_tangent_at_one_millimetre(exponent: float,
                                                                         stiffness: float) -> None:
    # The fixed coupling is designed for the contact's local stiffness at haptic depths: the
    # slope of the VE's own force at 1 mm penetration, by central difference.
    ve = HuntCrossleyWall(stiffness=stiffness, exponent=exponent, damping_ratio=0.2)
    h = 1e-8

    def force(position: float) -> float:
        out, _ = ve.evaluate(np.array([position]), np.zeros(1), np.zeros(1), {}, 5e-4)
        return float(out.force[0])

    slope = (force(-1e-3 + h) - force(-1e-3 - h)) / (2 * h)
    assert float(ve.design_stiffness()) == pytest.approx(slope, rel=1e-6)
    # Its damping vanishes at the surface, so the coupling condition sees none.
    assert ve.design_damping() == 0.0
