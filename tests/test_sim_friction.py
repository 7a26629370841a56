"""Exact stick-slip Coulomb friction on the actuator mass (haptic_gym.sim.friction).

The references here are written from Newton's equations in the test, not from the project's
matrices: a block under a held force in closed form, and an event-located fine ODE solution of
the two-mass chain held by a hand.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from haptic_gym.sim.friction import (
    FRICTION_LEVELS,
    _stuck_step,
    clamped_tables,
    friction_step,
    friction_tables,
    stuck_part,
)
from haptic_gym.sim.params import FIRM_HAND, LIGHT_HAND, PHANTOM, DeviceParams, HandParams
from haptic_gym.sim.plant import (
    continuous_matrices,
    flexible_plant,
    mechanical_energy,
    transition_step,
)

DT = 5e-4
BLOCK = DeviceParams(masses=(0.07,), link_stiffnesses=(), link_dampings=(),
                     ground_dampings=(0.0,), coulomb_friction=0.04)


def _run(device: DeviceParams, hand: HandParams | None, z0: np.ndarray, forces: np.ndarray,
         intent_velocity: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    tables = friction_tables([device], [hand], DT)
    z = np.array([z0], dtype=float)
    states, work = [z[0].copy()], []
    for f in forces:
        z, w = friction_step(tables, z, np.array([f]), np.array([intent_velocity]),
                             device.coulomb_friction, return_work=True)
        states.append(z[0].copy())
        work.append(w[0])
    return np.array(states), np.array(work)


@pytest.mark.parametrize("force", [0.0, 0.02, 0.0399, -0.0399])
def test_block_held_below_the_friction_level_stays_exactly_at_rest(force: float) -> None:
    states, work = _run(BLOCK, None, np.array([0.003, 0.0, 0.0]), np.full(200, force))
    np.testing.assert_array_equal(states[:, :2], np.tile([0.003, 0.0], (201, 1)))
    assert np.all(work == 0.0)


@pytest.mark.parametrize("force", [0.05, 0.3, -1.0])
def test_block_pushed_above_the_friction_level_slides_as_the_closed_form(force: float) -> None:
    # m x'' = F - f_c sign(F) from rest: x = (|F| - f_c) sign(F) t^2 / (2 m).
    states, work = _run(BLOCK, None, np.zeros(3), np.full(100, force))
    t = np.arange(101) * DT
    accel = np.sign(force) * (abs(force) - 0.04) / 0.07
    np.testing.assert_allclose(states[:, 0], 0.5 * accel * t * t, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(states[:, 1], accel * t, rtol=1e-9, atol=1e-15)
    # Friction absorbed f_c times the path length.
    assert work.sum() == pytest.approx(0.04 * abs(states[-1, 0]), rel=1e-9)


def test_block_coasting_stops_at_the_closed_form_time_and_stays() -> None:
    # From v0 = 0.01 m/s with no force: it stops at t* = m v0 / f_c after x* = m v0^2 / (2 f_c).
    v0 = 0.01
    states, work = _run(BLOCK, None, np.array([0.0, v0, 0.0]), np.zeros(100))
    t_stop = 0.07 * v0 / 0.04
    x_stop = 0.07 * v0**2 / (2 * 0.04)
    stopped = np.arange(101) * DT > t_stop
    np.testing.assert_allclose(states[stopped, 0], x_stop, rtol=1e-9)
    assert np.all(states[stopped, 1] == 0.0)  # at rest exactly, not creeping
    assert work.sum() == pytest.approx(0.5 * 0.07 * v0**2, rel=1e-9)  # all of it, to friction


def _newton_reference(device: DeviceParams, hand: HandParams, z0: np.ndarray,
                      forces: np.ndarray, intent_velocity: float) -> tuple[np.ndarray, float]:
    """The chain's Newton equations, integrated by DOP853 with friction events located."""
    m0, m1 = device.masses
    k, b = device.link_stiffnesses[0], device.link_dampings[0]
    c0, c1 = device.ground_dampings
    fc = device.coulomb_friction
    mh, kh, bh = hand.mass, hand.stiffness, hand.damping

    def holding(y, fa):  # what static friction must supply to keep mass 0 still
        x0, x1, _, v1, _ = y
        return fa - k * (x0 - x1) + b * v1

    def rhs(t, y, fa, mode):
        x0, x1, v0, v1, xh = y
        gripper = (-c1 * v1 + k * (x0 - x1) + b * (v0 - v1) + kh * (xh - x1)
                   + bh * (intent_velocity - v1)) / (m1 + mh)
        if mode == 0:
            return [0.0, v1, 0.0, gripper, intent_velocity]
        a0 = (fa - c0 * v0 - k * (x0 - x1) - b * (v0 - v1) - mode * fc) / m0
        return [v0, v1, a0, gripper, intent_velocity]

    y = np.array(z0, dtype=float)
    path = 0.0
    for fa in forces:
        t, t_end = 0.0, DT
        breaking = 0  # after a stick-breaking event: slip in the holding force's direction
        while t < t_end - 1e-15:
            if y[2] != 0.0:
                mode = 1 if y[2] > 0 else -1
            elif breaking:
                mode, breaking = breaking, 0
            else:
                held = holding(y, fa)
                mode = 0 if abs(held) <= fc else (1 if held > 0 else -1)

            def slip_stops(t, y, fa, mode):
                return y[2]

            def stick_breaks(t, y, fa, mode):
                return abs(holding(y, fa)) - fc

            event = slip_stops if mode != 0 else stick_breaks
            event.terminal = True
            # Only the crossing that ends the regime (a slip that starts at v0 = 0 must not end
            # at once).
            event.direction = -mode if mode != 0 else 1
            sol = solve_ivp(rhs, (t, t_end), y, method="DOP853", args=(fa, mode),
                            events=event, rtol=1e-12, atol=1e-15)
            x_before = y[0]
            y = sol.y[:, -1].copy()
            if mode != 0:
                path += abs(y[0] - x_before)
            t = sol.t[-1]
            if sol.status == 1 and mode != 0:
                y[2] = 0.0
            elif sol.status == 1:
                breaking = 1 if holding(y, fa) > 0 else -1
    return y, path


def test_stick_slip_chain_agrees_with_an_event_located_newton_solution() -> None:
    device = dataclasses.replace(PHANTOM, coulomb_friction=0.3)
    hand = HandParams(mass=0.2, stiffness=150.0, damping=1.5)
    # A force that swings through the friction band, so the actuator sticks and slips.
    forces = 0.6 * np.sin(2 * np.pi * 30.0 * np.arange(80) * DT)
    z0 = np.zeros(5)
    states, work = _run(device, hand, z0, forces, intent_velocity=0.0)
    reference, path = _newton_reference(device, hand, z0, forces, 0.0)
    stuck = np.sum(states[1:, 2] == 0.0)
    assert stuck > 5  # the case is exercised: the actuator was at rest at several samples
    np.testing.assert_allclose(states[-1, :2], reference[:2], atol=1e-10)
    np.testing.assert_allclose(states[-1, 2:4], reference[2:4], atol=1e-7)
    assert work.sum() == pytest.approx(0.3 * path, rel=1e-6)


def test_friction_work_closes_the_energy_balance_of_an_undamped_chain() -> None:
    device = dataclasses.replace(PHANTOM, ground_dampings=(0.0, 0.0), link_dampings=(0.0,),
                                 coulomb_friction=0.05)
    z0 = np.array([0.0, 0.0, 0.05, -0.05, 0.0])
    states, work = _run(device, None, z0, np.zeros(300))
    e = mechanical_energy(states, device, None)
    np.testing.assert_allclose(e[0] - e, np.concatenate([[0.0], np.cumsum(work)]),
                               rtol=1e-8, atol=1e-12)
    assert work.sum() > 0.5 * e[0]  # most of the energy went to friction


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=5, max_size=5),
       st.floats(-3.0, 3.0), st.floats(-0.1, 0.1))
def test_zero_friction_gives_the_plants_own_step_bit_for_bit(state, force, intent) -> None:
    z = np.array([state]) * np.array([1e-2, 1e-2, 0.3, 0.3, 1e-2])
    hand = HandParams()
    plant = flexible_plant(PHANTOM, hand, DT)
    tables = friction_tables([PHANTOM], [hand], DT)
    expected = plant.step(z, np.array([force]), np.array([intent]))
    got = friction_step(tables, z, np.array([force]), np.array([intent]), 0.0)
    assert np.array_equal(got, expected)


@pytest.mark.parametrize(("device", "hand"), [(PHANTOM, HandParams()), (PHANTOM, LIGHT_HAND),
                                            (PHANTOM, FIRM_HAND), (BLOCK, None)])
def test_the_stuck_table_steps_as_the_full_clamped_table(device, hand) -> None:
    # The full clamped [A_d | B_d]: a stuck actuator stays exactly (x_0 row e_x0 but for its v_0
    # column, which multiplies v_0 = 0; v_0 row e_v0), and f_a, acting on the stuck mass only,
    # enters no row.
    n = device.num_masses
    a, b = continuous_matrices(device, hand)
    periods = DT / 2.0 ** np.arange(FRICTION_LEVELS)
    full = clamped_tables(a, b, n, periods)
    m = a.shape[0]
    assert np.all(full[:, :, m] == 0.0)
    unit = np.eye(m + 2)
    assert np.array_equal(full[:, n], np.broadcast_to(unit[n], full[:, n].shape))
    position_row = full[:, 0, :].copy()
    position_row[:, n] = 0.0
    assert np.array_equal(position_row, np.broadcast_to(unit[0], position_row.shape))
    stick = stuck_part(full, n, 0)
    assert stick.shape == (FRICTION_LEVELS, m - 2, m)
    assert np.array_equal(friction_tables([device], [hand], DT).stick[0], stick)
    rng = np.random.default_rng(11)
    for _ in range(200):
        z = rng.normal(0.0, 1.0, m) * 10.0 ** rng.uniform(-6, 0, m)
        z[n] = 0.0  # stuck
        force, intent = rng.normal(0.0, 2.0), rng.normal(0.0, 0.1)
        level = int(rng.integers(FRICTION_LEVELS))
        expected, got = np.empty(m), np.empty(m)
        transition_step(full[level], z, force, intent, expected)
        _stuck_step(stick[level], z, intent, n, 0, got)
        assert got.tolist() == expected.tolist()  # the same numbers (0.0 == -0.0)


def test_one_env_alone_gives_the_batch_row_bit_for_bit() -> None:
    device = dataclasses.replace(PHANTOM, coulomb_friction=0.04)
    hands = [HandParams(), HandParams(mass=0.1, stiffness=60.0, damping=0.6)]
    tables = friction_tables([device, device], hands, DT)
    rng = np.random.default_rng(3)
    z = rng.normal(0, 1e-3, (2, 5))
    z[:, 2] = [0.0, 1e-4]
    forces, intents = np.array([0.03, -0.5]), np.array([0.0, 0.01])
    batch = friction_step(tables, z, forces, intents, 0.04)
    for env in range(2):
        alone = friction_step(tables.single(env), z[env : env + 1], forces[env : env + 1],
                              intents[env : env + 1], 0.04)
        assert alone.tolist() == batch[env : env + 1].tolist()


def test_bad_table_arguments_are_rejected() -> None:
    with pytest.raises(ValueError, match="one hand per device"):
        friction_tables([PHANTOM], [], DT)
    with pytest.raises(ValueError, match="levels >= 2"):
        friction_tables([PHANTOM], [None], DT, levels=1)
