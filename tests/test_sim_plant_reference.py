"""The plant and the VEs against references written here from Newton's equations and closed
forms, not from the project's matrices (``continuous_matrices``) or its integrators."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from haptic_gym.sim.params import NOMINAL_HAND, PHANTOM, HandParams
from haptic_gym.sim.plant import flexible_plant, internal_mode_frequency
from haptic_gym.sim.virtual_env import GRAVITY, HeldMass, SpringDamperWall
from haptic_gym.tasks.contact.scenarios import make_scenario

DT = 5e-4


def _newton(device, hand: HandParams):
    """``y' = f(y, f_a, v_h)`` of the two-mass chain held by the hand, from Newton's laws."""
    m0, m1 = device.masses
    k, b = device.link_stiffnesses[0], device.link_dampings[0]
    c0, c1 = device.ground_dampings

    def rhs(_t, y, force, intent_velocity):
        x0, x1, v0, v1, xh = y
        link = k * (x0 - x1) + b * (v0 - v1)
        arm = hand.stiffness * (xh - x1) + hand.damping * (intent_velocity - v1)
        return [v0, v1, (force - c0 * v0 - link) / m0,
                (link - c1 * v1 + arm) / (m1 + hand.mass), intent_velocity]

    return rhs


@pytest.mark.parametrize("hand", [NOMINAL_HAND, HandParams(mass=0.05, stiffness=900.0,
                                                           damping=0.5)])
def test_plant_step_follows_newtons_equations(hand: HandParams) -> None:
    plant = flexible_plant(PHANTOM, hand, DT)
    rhs = _newton(PHANTOM, hand)
    rng = np.random.default_rng(1)
    z = np.array([[1e-3, 1.2e-3, -0.1, 0.05, 0.0]])
    y = z[0].copy()
    for _ in range(200):
        force, intent = rng.uniform(-8.5, 8.5), rng.uniform(-0.3, 0.3)
        z = plant.step(z, np.array([force]), np.array([intent]))
        y = solve_ivp(rhs, (0.0, DT), y, args=(force, intent), method="DOP853",
                      rtol=1e-12, atol=1e-15).y[:, -1]
        np.testing.assert_allclose(z[0, :2], y[:2], atol=1e-11)
        np.testing.assert_allclose(z[0, 2:4], y[2:4], atol=1e-8)
        assert z[0, 4] == pytest.approx(y[4], abs=1e-14)


def test_hand_damping_alone_pulls_the_gripper_along_with_the_intention() -> None:
    # A hand of damping only (no stiffness, no mass) on a free device: the intention moving at
    # v_h drags the chain, whose common velocity tends to b_h v_h / (b_h + c0 + c1).
    device = dataclasses.replace(PHANTOM, coulomb_friction=0.0)
    hand = HandParams(mass=0.0, stiffness=0.0, damping=5.0)
    plant = flexible_plant(device, hand, DT)
    z = np.zeros((1, 5))
    for _ in range(40_000):
        z = plant.step(z, np.zeros(1), np.array([0.1]))
    c = sum(device.ground_dampings)
    assert z[0, 2] == pytest.approx(5.0 * 0.1 / (5.0 + c), rel=1e-6)
    assert z[0, 3] == pytest.approx(z[0, 2], rel=1e-6)


def test_static_deflection_under_a_held_force() -> None:
    # Force f on the actuator, the hand spring anchored: x0 - x1 = f / k and x1 - x_h = f / k_h.
    hand = HandParams(mass=0.3, stiffness=200.0, damping=2.0)
    plant = flexible_plant(PHANTOM, hand, DT)
    z = np.zeros((1, 5))
    for _ in range(40_000):  # 20 s: every mode has died out
        z = plant.step(z, np.array([1.5]), np.zeros(1))
    k = PHANTOM.link_stiffnesses[0]
    assert z[0, 0] - z[0, 1] == pytest.approx(1.5 / k, rel=1e-6)
    assert z[0, 1] - z[0, 4] == pytest.approx(1.5 / 200.0, rel=1e-6)


def test_two_mass_mode_frequency_closed_form() -> None:
    # Free, undamped: omega^2 = k (1/m0 + 1/m1); with a hand of mass m_h and no arm spring the
    # gripper side weighs m1 + m_h.
    free = dataclasses.replace(PHANTOM, link_dampings=(0.0,), ground_dampings=(0.0, 0.0))
    m0, m1 = free.masses
    k = free.link_stiffnesses[0]
    expected = math.sqrt(k * (1 / m0 + 1 / m1)) / (2 * math.pi)
    assert internal_mode_frequency(free) == pytest.approx(expected, rel=1e-9)
    held = HandParams(mass=0.3, stiffness=0.0, damping=0.0)
    expected_held = math.sqrt(k * (1 / m0 + 1 / (m1 + 0.3))) / (2 * math.pi)
    assert internal_mode_frequency(free, held) == pytest.approx(expected_held, rel=1e-9)


def test_wall_damping_term_alone_and_stiffness_alone() -> None:
    x, v = np.array([-2e-3, -2e-3, 1e-3]), np.array([0.0, 0.3, 0.3])
    damper = SpringDamperWall(stiffness=1e-9, damping=4.0)
    out, _ = damper.evaluate(x, v, v * DT, {}, DT)
    np.testing.assert_allclose(out.force, [0.0, 1.2, 0.0], atol=1e-11)  # B v inside only
    np.testing.assert_allclose(out.dissipation_increment, [0.0, 4.0 * 0.3 * 0.3 * DT, 0.0])
    spring = SpringDamperWall(stiffness=5000.0, damping=0.0)
    out, _ = spring.evaluate(x, v, v * DT, {}, DT)
    np.testing.assert_allclose(out.force, [-10.0, -10.0, 0.0])
    np.testing.assert_allclose(out.stored_energy, [0.01, 0.01, 0.0])


def test_held_mass_holds_still_at_its_static_sag() -> None:
    ve = HeldMass()
    x = np.array([0.0])
    state = ve.initial_state(x)
    for _ in range(2000):
        out, state = ve.evaluate(x, np.zeros(1), np.zeros(1), state, DT)
        assert out.force[0] == pytest.approx(ve.mass * GRAVITY, rel=1e-12)
    assert state["mass_position"][0] == pytest.approx(-ve.static_sag(), abs=1e-15)
    assert state["mass_velocity"][0] == pytest.approx(0.0, abs=1e-12)


def test_held_mass_falls_freely_as_semi_implicit_euler() -> None:
    # Coupling cut (k_c -> 0, b_c = 0): w_n = -g n dT, y_n = y_0 - g dT^2 n (n + 1) / 2, the
    # semi-implicit (symplectic) Euler solution; explicit Euler would give n (n - 1) / 2.
    ve = HeldMass(coupling_stiffness=1e-12, coupling_damping=0.0)
    state = {"mass_position": np.zeros(1), "mass_velocity": np.zeros(1),
             "energy0": np.zeros(1)}
    steps = 400
    for _ in range(steps):
        _, state = ve.evaluate(np.zeros(1), np.zeros(1), np.zeros(1), state, DT)
    n = steps
    assert state["mass_velocity"][0] == pytest.approx(-GRAVITY * n * DT, rel=1e-9)
    assert state["mass_position"][0] == pytest.approx(-GRAVITY * DT**2 * n * (n + 1) / 2,
                                                      rel=1e-9)
    # and within g dT t / 2 of the continuous fall
    t = n * DT
    assert abs(state["mass_position"][0] + GRAVITY * t * t / 2) <= GRAVITY * DT * t / 2 + 1e-15


def test_initial_state_is_the_static_equilibrium_of_the_held_mass_scenario() -> None:
    scenario = make_scenario("active-display")
    z0 = scenario.initial_plant_state()
    weight = float(scenario.ve.mass) * GRAVITY  # pulls the device down through the coupling
    k = scenario.device.link_stiffnesses[0]
    assert z0[0] - z0[1] == pytest.approx(-weight / k, rel=1e-9)
    assert z0[1] - z0[4] == pytest.approx(-weight / scenario.hand.stiffness, rel=1e-9)
