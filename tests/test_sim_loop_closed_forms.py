"""The simulator's own rollouts against the closed forms of sampled-data haptics.

A rigid device (mass ``m``, physical damping ``b``) held by a weak hand spring that pushes it
into a spring-damper wall (K, B) rendered at ``T = 1 ms``, with 0 or 1 sample of delay. The
reference is the exact sampled loop written here from Newton's equations (not from the
project's matrices), whose eigenvalues decide stability; then:

- the undelayed stability boundary ``K < 2 (b + B) / T`` and its delayed form
  ``K < 2 (b + B) / (3 T)`` (Gil, Avello, Rubio & Florez, IEEE TCST 12(4) 2004, small ``T b / m``);
- Colgate & Schenkel's passivity bound ``b > K T / 2 + |B|``, sufficient for stability;
- Abbott & Okamura's (IEEE T-RO 21(5) 2005) quantisation bound: with ``b > K T / 2``, Coulomb
  friction ``f_c > K q / 2`` brings the device to rest, where without it the encoder quantum
  ``q`` sustains a limit cycle.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from haptic_gym.sim.friction import friction_tables
from haptic_gym.sim.loop import initial_state, step
from haptic_gym.sim.params import DeviceParams, HandParams
from haptic_gym.sim.plant import flexible_plant
from haptic_gym.sim.tick import ServoConfig
from haptic_gym.sim.virtual_env import SpringDamperWall
from haptic_gym.tasks.contact.metrics import fast_motion, stability_class

T = 1e-3  # servo period [s]
MASS = 0.1  # [kg]
HAND_STIFFNESS = 20.0  # the hand spring that holds the device in the wall [N/m]
PUSH = 0.5  # how deep the hand's intention sits behind the wall [m]


def _loop_spectral_radius(b: float, stiffness: float, damping: float, delay: int) -> float:
    """Largest |eigenvalue| of the sampled loop: ZOH mass-damper-hand spring, wall force
    ``f_k = K x_k + B (x_k - x_k-1) / T`` applied as ``-f`` after ``delay`` samples."""
    a = np.array([[0.0, 1.0], [-HAND_STIFFNESS / MASS, -b / MASS]])
    aug = np.zeros((3, 3))
    aug[:2, :2] = a
    aug[1, 2] = 1.0 / MASS
    phi = scipy.linalg.expm(aug * T)
    n = 3 + delay  # [x_k, v_k, x_k-1, f_k-1 .. f_k-delay]
    e = np.eye(n)
    force = (stiffness + damping / T) * e[0] - damping / T * e[2]
    applied = -force if delay == 0 else -e[n - 1]
    loop = np.zeros((n, n))
    loop[0] = phi[0, 0] * e[0] + phi[0, 1] * e[1] + phi[0, 2] * applied
    loop[1] = phi[1, 0] * e[0] + phi[1, 1] * e[1] + phi[1, 2] * applied
    loop[2] = e[0]
    if delay:
        loop[3] = force
        for j in range(1, delay):
            loop[3 + j] = e[2 + j]
    return float(np.max(np.abs(np.linalg.eigvals(loop))))


def _critical_stiffness(b: float, damping: float, delay: int) -> float:
    """The wall stiffness where the loop's spectral radius crosses 1 [N/m] (bisection)."""
    low, high = 1.0, 2e4
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if _loop_spectral_radius(b, mid, damping, delay) < 1 else (low,
                                                                                            mid)
    return 0.5 * (low + high)


def _rollout(b: float, stiffness: float, damping: float, delay: int, steps: int,
             resolution: float = 0.0, friction: float = 0.0) -> np.ndarray:
    """True actuator position less its equilibrium over ``steps`` samples [m]."""
    device = DeviceParams(masses=(MASS,), link_stiffnesses=(), link_dampings=(),
                          ground_dampings=(b,), max_force=1e9,
                          encoder_resolution=resolution, coulomb_friction=friction)
    hand = HandParams(mass=0.0, stiffness=HAND_STIFFNESS, damping=0.0)
    config = ServoConfig(
        plant=flexible_plant(device, hand, T), servo_dt=T, delay_steps=delay, max_force=1e9,
        ve=SpringDamperWall(stiffness=stiffness, damping=damping),
        encoder_resolution=resolution, coulomb_friction=friction,
        friction_plant=friction_tables([device], [hand], T) if friction > 0 else None)
    rest = -HAND_STIFFNESS * PUSH / (stiffness + HAND_STIFFNESS)
    state = initial_state(config, np.array([[rest + 2e-3, 0.0, -PUSH]]))
    x = np.empty(steps)
    for k in range(steps):
        state, _ = step(config, state, np.zeros(1))
        x[k] = state.plant[0, 0] - rest
    return x


@pytest.mark.parametrize(("b", "damping"), [(0.5, 0.0), (2.0, 0.0), (2.0, 0.5), (2.0, -0.5)])
def test_stability_boundary_matches_the_closed_forms_with_and_without_a_delay(
        b: float, damping: float) -> None:
    undelayed = _critical_stiffness(b, damping, 0)
    delayed = _critical_stiffness(b, damping, 1)
    assert undelayed == pytest.approx(2 * (b + damping) / T, rel=0.03)
    assert delayed == pytest.approx(2 * (b + damping) / (3 * T), rel=0.03)


@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("side", [0.9, 1.1])
def test_simulator_grows_exactly_where_the_sampled_loop_is_unstable(delay: int,
                                                                    side: float) -> None:
    b = 0.5
    stiffness = side * _critical_stiffness(b, 0.0, delay)
    x = _rollout(b, stiffness, 0.0, delay, steps=3000)
    early, late = np.abs(x[:300]).max(), np.abs(x[-300:]).max()
    radius = _loop_spectral_radius(b, stiffness, 0.0, delay)
    # The envelope over 2700 samples changes by radius^2700, the same on both sides.
    assert late / early == pytest.approx(radius ** 2700, rel=0.1)
    assert (late > early) == (side > 1)


@pytest.mark.parametrize("damping", [0.5, -0.5])
def test_colgate_schenkel_passivity_bound_is_sufficient(damping: float) -> None:
    stiffness = 3000.0
    b = 1.05 * (stiffness * T / 2 + abs(damping))  # just inside b > K T / 2 + |B|
    radius = _loop_spectral_radius(b, stiffness, damping, 0)
    assert radius < 1.0
    x = _rollout(b, stiffness, damping, 0, steps=2000)
    early, late = np.abs(x[:200]).max(), np.abs(x[-200:]).max()
    assert late < early
    assert late / early == pytest.approx(radius ** 1800, rel=0.1)


@pytest.mark.parametrize(("friction", "expected"), [(0.0, "limit-cycle"), (0.15, "stable"),
                                                    (0.3, "stable")])
def test_abbott_okamura_friction_against_the_quantum_stops_the_buzz(friction: float,
                                                                    expected: str) -> None:
    stiffness, resolution = 2000.0, 1e-4  # K q / 2 = 0.1 N
    b = 1.2 * stiffness * T / 2  # the linear loop is passive
    x = _rollout(b, stiffness, 0.0, 0, steps=6000, resolution=resolution, friction=friction)
    tail = x[-1000:]
    assert stability_class(fast_motion(tail, T), resolution) == expected
    if friction > stiffness * resolution / 2:
        assert np.ptp(tail) == 0.0  # at rest exactly, stuck by static friction
