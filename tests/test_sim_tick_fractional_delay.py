"""A computation delay of any length: closed forms of the sampled loop with a fractional delay,
the whole-sample special cases, the friction kernel's switch, single vs vector, bad values.

The reference is the modified z-transform of the sampled loop written here from Newton's
equations (a rigid mass ``m`` with physical damping ``b``, held into a spring-damper wall by a
weak hand spring, as in ``tests/test_sim_loop_closed_forms.py``): over each period the actuator
holds
the previous output over ``[t_k, t_k + phi T)`` and the new one over the rest. Its eigenvalues
decide stability; the stability boundary extends Gil, Avello, Rubio & Florez's (IEEE TCST 12(4)
2004) ``K < 2 (b + B) / (T + 2 tau)`` to fractional delays (the two whole-sample cases being
``tau = 0`` and ``tau = T``).
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg

import haptic_gym  # noqa: F401  (registers the ids)
from haptic_gym.sim.friction import FRICTION_LEVELS, friction_tables, step_env_switched
from haptic_gym.sim.loop import initial_state, step
from haptic_gym.sim.params import DELAY_SUBDIVISIONS, DeviceParams, HandParams, TimingParams
from haptic_gym.sim.plant import flexible_plant, split_transition_step
from haptic_gym.sim.tick import ServoConfig
from haptic_gym.sim.virtual_env import SpringDamperWall
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import make_scenario

T = 1e-3  # servo period [s]
MASS = 0.1  # [kg]
HAND_STIFFNESS = 20.0  # the hand spring that holds the device in the wall [N/m]
PUSH = 0.5  # how deep the hand's intention sits behind the wall [m]


def _held(a: np.ndarray, time: float) -> tuple[np.ndarray, np.ndarray]:
    """``Phi(t) = e^(A t)`` and ``Gamma(t)`` of the mass-damper-hand spring, force input."""
    aug = np.zeros((3, 3))
    aug[:2, :2] = a
    aug[1, 2] = 1.0 / MASS
    full = scipy.linalg.expm(aug * time)
    return full[:2, :2], full[:2, 2]


def _loop_spectral_radius(b: float, stiffness: float, damping: float, delay: float) -> float:
    """Largest |eigenvalue| of the sampled loop with a delay of ``delay`` samples, any value:
    ``n = floor(delay)`` whole samples and ``phi = delay - n``; wall force ``f_k = K x_k + B (x_k -
    x_k-1) / T``, applied as ``-f_k-n-1`` over the first ``phi T`` and ``-f_k-n`` over the rest."""
    whole = int(np.floor(delay))
    phi = delay - whole
    a = np.array([[0.0, 1.0], [-HAND_STIFFNESS / MASS, -b / MASS]])
    phi_period, _ = _held(a, T)
    _, gamma_head = _held(a, phi * T)
    phi_tail, gamma_tail = _held(a, T - phi * T)
    gamma_previous, gamma_new = phi_tail @ gamma_head, gamma_tail
    queue = whole + (1 if phi > 0 else 0)
    n = 3 + queue  # [x_k, v_k, x_k-1, f_k-1 .. f_k-queue]
    e = np.eye(n)
    force = (stiffness + damping / T) * e[0] - damping / T * e[2]
    new = force if whole == 0 else e[3 + whole - 1]
    previous = e[3 + whole] if phi > 0 else np.zeros(n)
    loop = np.zeros((n, n))
    for row in range(2):
        loop[row] = (phi_period[row, 0] * e[0] + phi_period[row, 1] * e[1]
                     - gamma_new[row] * new - gamma_previous[row] * previous)
    loop[2] = e[0]
    if queue:
        loop[3] = force
        for j in range(1, queue):
            loop[3 + j] = e[2 + j]
    return float(np.max(np.abs(np.linalg.eigvals(loop))))


def _critical_stiffness(b: float, damping: float, delay: float) -> float:
    """The wall stiffness where the loop's spectral radius crosses 1 [N/m] (bisection)."""
    low, high = 1.0, 2e4
    for _ in range(60):
        mid = 0.5 * (low + high)
        stable = _loop_spectral_radius(b, mid, damping, delay) < 1
        low, high = (mid, high) if stable else (low, mid)
    return 0.5 * (low + high)


def _config(b: float, stiffness: float, damping: float, delay: float,
            friction: float = 0.0) -> ServoConfig:
    whole, switch = TimingParams(servo_dt=T, computation_delay=delay * T).delay_split
    device = DeviceParams(masses=(MASS,), link_stiffnesses=(), link_dampings=(),
                          ground_dampings=(b,), max_force=1e9, encoder_resolution=0.0,
                          coulomb_friction=friction)
    hand = HandParams(mass=0.0, stiffness=HAND_STIFFNESS, damping=0.0)
    return ServoConfig(
        plant=flexible_plant(device, hand, T, switch / DELAY_SUBDIVISIONS), servo_dt=T,
        delay_steps=whole, delay_switch=switch, max_force=1e9,
        ve=SpringDamperWall(stiffness=stiffness, damping=damping), coulomb_friction=friction,
        friction_plant=friction_tables([device], [hand], T,
                                       delay_fraction=switch / DELAY_SUBDIVISIONS)
        if friction > 0 else None)


def _rollout(config: ServoConfig, steps: int) -> np.ndarray:
    """True actuator position less its equilibrium over ``steps`` samples [m]."""
    stiffness = float(np.ravel(config.ve.design_stiffness())[0])
    rest = -HAND_STIFFNESS * PUSH / (stiffness + HAND_STIFFNESS)
    state = initial_state(config, np.array([[rest + 2e-3, 0.0, -PUSH]]))
    x = np.empty(steps)
    for k in range(steps):
        state, _ = step(config, state, np.zeros(1))
        x[k] = state.plant[0, 0] - rest
    return x


@pytest.mark.parametrize("delay", [0.25, 0.5, 0.75, 1.5])
@pytest.mark.parametrize(("b", "damping"), [(0.5, 0.0), (2.0, 0.5)])
def test_the_fractional_boundary_is_2b_over_t_plus_2_tau(delay: float, b: float,
                                                          damping: float) -> None:
    assert _critical_stiffness(b, damping, delay) == pytest.approx(
        2 * (b + damping) / (T + 2 * delay * T), rel=0.03)


@pytest.mark.parametrize("whole", [0, 1])
def test_the_fractional_loop_tends_to_the_whole_sample_loops(whole: int) -> None:
    for stiffness in (200.0, 900.0, 1500.0):
        exact = _loop_spectral_radius(0.5, stiffness, 0.0, whole)
        assert _loop_spectral_radius(0.5, stiffness, 0.0, whole + 1e-9) == pytest.approx(
            exact, rel=1e-6)
        following = _loop_spectral_radius(0.5, stiffness, 0.0, whole + 1)
        assert _loop_spectral_radius(0.5, stiffness, 0.0, whole + 1 - 1e-9) == pytest.approx(
            following, rel=1e-6)


@pytest.mark.parametrize("delay", [0.5, 1.25])
@pytest.mark.parametrize("side", [0.9, 1.1])
def test_simulator_grows_exactly_where_the_fractional_loop_is_unstable(delay: float,
                                                                       side: float) -> None:
    b = 0.5
    stiffness = side * _critical_stiffness(b, 0.0, delay)
    x = _rollout(_config(b, stiffness, 0.0, delay), steps=3000)
    early, late = np.abs(x[:300]).max(), np.abs(x[-300:]).max()
    radius = _loop_spectral_radius(b, stiffness, 0.0, delay)
    # The envelope over 2700 samples changes by radius^2700, the same on both sides.
    assert late / early == pytest.approx(radius ** 2700, rel=0.1)
    assert (late > early) == (side > 1)


def test_the_friction_kernel_switches_where_the_split_transition_does() -> None:
    # With friction too small to matter (the actuator slips one way throughout), the friction
    # kernel's switched period is the split transition's, to rounding.
    device = DeviceParams(masses=(MASS,), link_stiffnesses=(), link_dampings=(),
                          ground_dampings=(0.5,), max_force=1e9, encoder_resolution=0.0,
                          coulomb_friction=1e-12)
    hand = HandParams(mass=0.0, stiffness=HAND_STIFFNESS, damping=0.0)
    for switch in (1, DELAY_SUBDIVISIONS // 3, DELAY_SUBDIVISIONS - 1):
        phi = switch / DELAY_SUBDIVISIONS
        tables = friction_tables([device], [hand], T, delay_fraction=phi)
        plant = flexible_plant(device, hand, T, phi)
        m = plant.state_dim
        transition = plant.transitions(1)[0].copy()
        transition[:, m] = plant.split_force[:, 1]
        z0 = np.array([0.01, 0.3, -PUSH])
        expected = np.empty(m)
        split_transition_step(transition, plant.split_force[:, 0], z0, -2.0, 3.0, 0.1,
                              expected)
        z = z0.copy()
        step_env_switched(tables.slip[0], tables.stick[0], tables.part_slip[0],
                          tables.part_stick[0], tables.holding_row[0], z, -2.0, 3.0, switch,
                          0.1, 1e-12, tables.velocity_index, 0, np.empty(m))
        np.testing.assert_allclose(z, expected, rtol=1e-9, atol=1e-15)
    assert 1 << (FRICTION_LEVELS - 1) == DELAY_SUBDIVISIONS


def _preset(delay: TimingParams):
    return dataclasses.replace(make_scenario("wall-contact"), timing=delay)


def test_whole_sample_delays_given_in_seconds_are_today_s_loop_bit_for_bit() -> None:
    dt = make_scenario("wall-contact").timing.servo_dt
    for steps in (0, 1, 2):
        whole = rollout(_preset(TimingParams(servo_dt=dt, delay_steps=steps)), pc="zero")
        seconds = rollout(_preset(TimingParams(servo_dt=dt, computation_delay=steps * dt)),
                          pc="zero")
        for key in whole:
            np.testing.assert_array_equal(seconds[key], whole[key], err_msg=key)


def test_the_smallest_fractions_approach_the_whole_sample_loops() -> None:
    # The split path itself (friction and encoder of the preset), one grid unit (60 ps) from a
    # whole sample: over the approach and the first contact the trajectory stays within what
    # that sliver can change, a force step of a few N held 60 ps longer or shorter moving the
    # 70 g device's velocity by a few nm/s (the delays 0 and T differ by mm/s).
    # (Delays under one sample: one delay line, one compiled variant; the line of two is the
    # closed-form growth test's.)
    dt = make_scenario("wall-contact").timing.servo_dt
    unit = dt / DELAY_SUBDIVISIONS
    for delay, reference in ((unit, 0), (dt - unit, 1)):
        split = rollout(_preset(TimingParams(servo_dt=dt, computation_delay=delay)), pc="none")
        exact = rollout(_preset(TimingParams(servo_dt=dt, delay_steps=reference)), pc="none")
        first = slice(0, 1500)
        np.testing.assert_allclose(split["plant"][first], exact["plant"][first], rtol=0,
                                   atol=1e-7)


def test_a_fractional_delay_sits_between_its_whole_samples() -> None:
    # Wall contact without a PC: the longer the delay, the more energy the sampled wall
    # generates; the deepest observed energy over the first second is ordered with tau.
    dt = make_scenario("wall-contact").timing.servo_dt
    generated = []
    for delay in (0.0, 0.5 * dt, dt):
        out = rollout(_preset(TimingParams(servo_dt=dt, computation_delay=delay)), pc="none")
        generated.append(-float(out["observed_energy"][:2000].min()))
    assert generated[0] < generated[1] < generated[2]


def test_fractional_delay_vector_env_is_bit_identical_to_single_envs() -> None:
    env_id, num_envs, seed, steps = "HapticGym/Randomized-v0", 3, 7, 5200
    tau = 0.3 * 5e-4
    actions = np.random.default_rng(3).uniform(-1, 0.2, (steps, num_envs, 1)).astype(np.float32)
    venv = gym.make_vec(env_id, num_envs=num_envs, computation_delay=tau,
                        autoreset_mode="SameStep")
    v_obs, _ = venv.reset(seed=seed)
    history, rewards, ended = [v_obs], [], False
    for t in range(steps):
        v_obs, r, term, trunc, _ = venv.step(actions[t])
        history.append(v_obs)
        rewards.append(r)
        ended |= bool(np.any(term | trunc))
    assert ended
    for i in range(num_envs):
        env = gym.make(env_id, computation_delay=tau)
        obs, _ = env.reset(seed=seed + i)
        assert env.unwrapped.scenario.timing.delay == tau
        np.testing.assert_array_equal(obs, history[0][i])
        for t in range(steps):
            obs, r, term, trunc, _ = env.step(actions[t, i])
            assert r == rewards[t][i]
            if term or trunc:
                obs, _ = env.reset()
            np.testing.assert_array_equal(obs, history[t + 1][i])


@pytest.mark.parametrize("value", [-1e-4, float("nan"), float("inf")])
def test_bad_delays_raise_naming_the_field(value: float) -> None:
    with pytest.raises(ValueError, match=r"TimingParams\.computation_delay"):
        TimingParams(computation_delay=value)
    with pytest.raises(ValueError, match="computation_delay"):
        gym.make("HapticGym/WallContact-v0", computation_delay=value)


def test_a_delay_given_twice_or_a_plant_not_split_is_refused() -> None:
    with pytest.raises(ValueError, match="not both"):
        TimingParams(delay_steps=1, computation_delay=5e-4)
    device = DeviceParams(masses=(MASS,), link_stiffnesses=(), link_dampings=(),
                          ground_dampings=(0.5,), encoder_resolution=0.0, coulomb_friction=0.0)
    hand = HandParams(mass=0.0, stiffness=HAND_STIFFNESS, damping=0.0)
    wall = SpringDamperWall(stiffness=100.0, damping=0.0)
    with pytest.raises(ValueError, match="discretised for it"):
        ServoConfig(plant=flexible_plant(device, hand, T), servo_dt=T, ve=wall,
                    delay_switch=DELAY_SUBDIVISIONS // 2)
    with pytest.raises(ValueError, match="delay_switch must be below"):
        ServoConfig(plant=flexible_plant(device, hand, T), servo_dt=T, ve=wall,
                    delay_switch=DELAY_SUBDIVISIONS)


def test_with_delay_gives_whole_samples_as_steps_and_fractions_as_seconds() -> None:
    timing = TimingParams(servo_dt=T)
    assert timing.with_delay(1) == TimingParams(servo_dt=T, delay_steps=1)
    assert timing.with_delay(2.0).delay_steps == 2
    half = timing.with_delay(0.5)
    assert half.delay_steps == 0 and half.computation_delay == pytest.approx(0.5 * T)
    assert half.delay_split == (0, DELAY_SUBDIVISIONS // 2)
    for bad in (-0.5, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="delay samples"):
            timing.with_delay(bad)


def test_the_claims_take_a_delay_for_the_device_scenarios_only() -> None:
    from haptic_gym.tasks.contact.claims import randomized_batch

    preset = randomized_batch("wall-contact", [0, 1])
    assert randomized_batch("wall-contact", [0, 1], delay_samples=1.0) == preset
    half = randomized_batch("resetting", [0], delay_samples=0.5)[0]
    assert half.timing.computation_delay == pytest.approx(0.5 * half.timing.servo_dt)
    # The kinematic probe of Fig. 7 (C5) has no device and no delay to change.
    probe = randomized_batch("active-wall", [0])[0]
    assert probe.timing.delay == 0.0
