"""Closed-form and high-accuracy checks of the plant (issue: foundation)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from haptic_gym.sim.params import (
    FIRM_HAND,
    LIGHT_HAND,
    NOMINAL_HAND,
    PHANTOM,
    RIGID_PHANTOM,
    DeviceParams,
    HandParams,
    TimingParams,
)
from haptic_gym.sim.plant import (
    continuous_matrices,
    flexible_plant,
    internal_mode_frequency,
    kinematic_probe,
    mechanical_energy,
    quantize,
)


def _contact_like_inputs(steps: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """A wall-contact-like force history (spring force while 'in contact', noise, saturation
    steps) and an approach-hold-withdraw intention velocity."""
    t = np.arange(steps) * dt
    force = np.where((t > 0.2) & (t < 0.8), 3.0 + 2.0 * np.sin(2 * np.pi * 18 * t), 0.0)
    force = force + 0.5 * rng.standard_normal(steps)
    force[::97] = 8.5  # impulsive steps, the PC's signature
    intent_v = np.where(t < 0.3, -0.28, np.where(t > 0.7, 0.28, 0.0))
    return np.stack([force, intent_v], axis=1)


def test_zoh_step_matches_tight_ode_solution() -> None:
    dt = TimingParams().servo_dt
    a, b = continuous_matrices(PHANTOM, NOMINAL_HAND)
    plant = flexible_plant(PHANTOM, NOMINAL_HAND, dt)
    steps = round(1.0 / dt)
    u = _contact_like_inputs(steps, dt, np.random.default_rng(0))
    z0 = np.array([0.01, 0.0101, -0.2, -0.25, 0.0])
    z = z0[None, :].copy()
    z_ode = z0.copy()
    worst = 0.0
    for k in range(steps):
        z = plant.step(z, u[k : k + 1, 0], u[k : k + 1, 1])
        sol = solve_ivp(lambda _t, y, uk=u[k]: a @ y + b @ uk, (0.0, dt), z_ode,
                        method="DOP853", rtol=1e-13, atol=1e-15)
        z_ode = sol.y[:, -1]
        worst = max(worst, float(np.max(np.abs(z[0] - z_ode)) / np.max(np.abs(z_ode))))
    assert worst < 1e-8, worst


@pytest.mark.parametrize("hand", [NOMINAL_HAND, LIGHT_HAND, FIRM_HAND])
def test_phantom_internal_mode_is_near_200_hz_in_contact_with_the_hand_holding(
        hand: HandParams) -> None:
    # The paper reports ~200 Hz during contact, with the operator holding the stylus (Fig. 4);
    # nothing about the free device, whose mode is higher (the gripper side is lighter).
    freq = internal_mode_frequency(PHANTOM, hand)
    assert 180.0 <= freq <= 220.0, freq
    assert internal_mode_frequency(PHANTOM, None) > freq


def test_phantom_preset_matches_datasheet() -> None:
    assert PHANTOM.total_mass < 0.075
    assert PHANTOM.max_force == pytest.approx(8.5)
    assert PHANTOM.encoder_resolution == pytest.approx(3e-5, rel=0.2)


def _undamped(device: DeviceParams) -> DeviceParams:
    return dataclasses.replace(
        device,
        link_dampings=(0.0,) * (device.num_masses - 1),
        ground_dampings=(0.0,) * device.num_masses,
    )


def test_energy_conserved_without_damping_or_input() -> None:
    device = _undamped(PHANTOM)
    hand = HandParams(mass=0.3, stiffness=200.0, damping=0.0)
    plant = flexible_plant(device, hand, 5e-4)
    z = np.array([[0.002, -0.001, 0.3, -0.2, 0.0]])
    e0 = mechanical_energy(z, device, hand)[0]
    zeros = np.zeros(1)
    worst = 0.0
    for _ in range(100_000):
        z = plant.step(z, zeros, zeros)
    worst = abs(mechanical_energy(z, device, hand)[0] - e0) / e0
    assert worst < 1e-9, worst


def test_energy_never_increases_with_damping_and_no_input() -> None:
    hand = NOMINAL_HAND
    plant = flexible_plant(PHANTOM, hand, 5e-4)
    rng = np.random.default_rng(1)
    z = rng.normal(scale=[1e-3, 1e-3, 0.3, 0.3, 0.0], size=(16, 5))
    z[:, 4] = 0.0
    zeros = np.zeros(16)
    energy = mechanical_energy(z, PHANTOM, hand)
    for _ in range(4000):
        z = plant.step(z, zeros, zeros)
        new = mechanical_energy(z, PHANTOM, hand)
        assert np.all(new <= energy * (1 + 1e-12) + 1e-18)
        energy = new


def test_batch_and_single_runs_are_bit_identical() -> None:
    hands = [HandParams(mass=0.1 + 0.2 * i, stiffness=50.0 + 40 * i, damping=0.5 + i)
             for i in range(5)]
    batch = flexible_plant(PHANTOM, hands, 5e-4)
    singles = [flexible_plant(PHANTOM, h, 5e-4) for h in hands]
    rng = np.random.default_rng(2)
    z = rng.normal(size=(5, 5)) * 1e-3
    zs = [z[i : i + 1].copy() for i in range(5)]
    for _ in range(500):
        f = rng.normal(size=5)
        v = rng.normal(size=5) * 0.1
        z = batch.step(z, f, v)
        for i in range(5):
            zs[i] = singles[i].step(zs[i], f[i : i + 1], v[i : i + 1])
    for i in range(5):
        assert np.array_equal(z[i], zs[i][0])


def test_quantization_rounds_to_nearest_count() -> None:
    res = 3e-5
    x = np.array([0.0, 1.49e-5, 1.51e-5, -4.6e-5, 1e-3])
    q = quantize(x, res)
    np.testing.assert_allclose(q, [0.0, 0.0, res, -2 * res, round(1e-3 / res) * res])
    assert np.all(np.abs(q - x) <= res / 2 + 1e-18)
    np.testing.assert_array_equal(quantize(x, 0.0), x)


@pytest.mark.parametrize("device", [PHANTOM, RIGID_PHANTOM], ids=["flexible", "rigid"])
@pytest.mark.parametrize("hand", [NOMINAL_HAND, FIRM_HAND])
def test_the_plants_named_ends_are_where_the_motor_and_the_hand_act(device, hand) -> None:
    # Over one sample, the motor's force moves the actuator's mass most, and the arm (an
    # offset of the intention point, the last state) moves the gripper's mass most: the hand
    # holds the gripper (params.DeviceParams: the last mass).
    plant = flexible_plant(device, hand, 5e-4)
    n = plant.num_masses
    assert n == device.num_masses
    assert int(np.argmax(np.abs(plant.bd[:n, 0]))) == plant.actuator_index == 0
    assert int(np.argmax(np.abs(plant.ad[:n, 2 * n]))) == plant.gripper_index
    assert plant.ad[plant.gripper_index, 2 * n] > 0.0  # towards the intention


def test_kinematic_probe_follows_intention_exactly() -> None:
    probe = kinematic_probe(1e-3)
    z = np.zeros((1, 1))
    z = probe.step(z, np.array([100.0]), np.array([0.5]))
    assert z[0, 0] == pytest.approx(5e-4)
    # A point, not a device: no masses, so no internal mode, its one state read as both ends.
    assert (probe.num_masses, probe.actuator_index, probe.gripper_index) == (0, 0, 0)


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (DeviceParams, {"masses": (-1.0, 0.05)}, "masses[0]"),
        (DeviceParams, {"max_force": 0.0}, "max_force"),
        (DeviceParams, {"encoder_resolution": float("nan")}, "encoder_resolution"),
        (DeviceParams, {"link_stiffnesses": (1.0, 2.0)}, "link_stiffnesses"),
        (HandParams, {"damping": -0.1}, "damping"),
        (TimingParams, {"servo_dt": 0.0}, "servo_dt"),
        (TimingParams, {"delay_steps": 1.5}, "delay_steps"),
    ],
)
def test_bad_parameters_raise_naming_the_field(cls: type, kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        cls(**kwargs)


def test_unknown_keyword_raises() -> None:
    with pytest.raises(TypeError, match="stifness"):
        HandParams(stifness=100.0)  # type: ignore[call-arg]
