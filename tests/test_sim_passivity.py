"""PO/PC laws: closed forms and properties (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.sim.loop import initial_state, step
from haptic_gym.sim.passivity import (
    MIN_DISPLACEMENT,
    colgate_schenkel_damping,
    damping_force,
    equivalent_damping,
    model_free_reference_step,
    observed_energy_eqn2_step,
    observed_energy_step,
    pc_damping_limited,
    pc_reference_following,
    pc_zero_threshold,
)
from haptic_gym.sim.plant import kinematic_probe
from haptic_gym.sim.tick import ServoConfig
from haptic_gym.sim.virtual_env import HeldMass, HuntCrossleyWall, SpringDamperWall
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import SinusoidalIntent, make_scenario

energies = st.floats(-10.0, 10.0, allow_nan=False)
forces = st.floats(-50.0, 50.0, allow_nan=False)
displacements = st.one_of(st.just(0.0), st.floats(-1e-2, 1e-2, allow_nan=False),
                          st.sampled_from([3e-5, -3e-5, 1e-9, -1e-9]))


@settings(max_examples=300, deadline=None)
@given(energy=energies, ve_force=forces, dx=displacements)
def test_zero_threshold_pc_only_absorbs_and_restores_zero(energy, ve_force, dx) -> None:
    f_pc = float(pc_zero_threshold(np.array([energy]), np.array([ve_force]), np.array([dx]))[0])
    assert np.isfinite(f_pc)
    assert f_pc * dx >= 0.0
    predicted = energy + ve_force * dx
    if predicted < 0 and abs(dx) >= MIN_DISPLACEMENT:
        assert f_pc * dx == pytest.approx(-predicted, rel=1e-9, abs=1e-15)
    else:
        assert f_pc == 0.0


@settings(max_examples=300, deadline=None)
@given(energy=energies, reference=energies, dx=displacements)
def test_reference_following_pc_work_equals_the_deficit(energy, reference, dx) -> None:
    f_pc = float(pc_reference_following(np.array([energy]), np.array([reference]),
                                        np.array([dx]))[0])
    assert np.isfinite(f_pc)
    assert f_pc * dx >= 0.0
    deficit = energy - reference  # W(k) of Eqn. 5
    if deficit < 0 and abs(dx) >= MIN_DISPLACEMENT:
        assert f_pc * dx == pytest.approx(-deficit, rel=1e-9, abs=1e-15)
    else:
        assert f_pc == 0.0


@settings(max_examples=200, deadline=None)
@given(alpha=st.floats(0.0, 500.0), dx=displacements)
def test_damping_pc_is_dissipative_and_invertible(alpha, dx) -> None:
    dt = 5e-4
    f = damping_force(alpha, np.array([dx]), dt)
    assert f[0] * dx >= 0.0
    if abs(dx) >= MIN_DISPLACEMENT:
        assert equivalent_damping(f, np.array([dx]), dt)[0] == pytest.approx(alpha, rel=1e-9,
                                                                               abs=1e-12)


def test_observers_eqn2_and_eqn3_agree_for_constant_force_and_velocity() -> None:
    e2 = observed_energy_eqn2_step(np.zeros(1), np.array([2.0]), np.array([0.1]), 1e-3)
    e3 = observed_energy_step(np.zeros(1), np.array([2.0]), np.array([0.1 * 1e-3]))
    np.testing.assert_allclose(e2, e3)


def test_model_free_reference_exceeds_spring_energy_by_half_k_sum_dx_squared() -> None:
    k = 5000.0
    rng = np.random.default_rng(0)
    x = -np.abs(np.cumsum(rng.normal(scale=1e-4, size=400)))
    x = np.concatenate([[0.0], x])
    ref = np.zeros(1)
    for j in range(1, x.size):
        ref = model_free_reference_step(ref, np.array([k * x[j]]), np.array([x[j] - x[j - 1]]))
    ideal = 0.5 * k * x[-1] ** 2
    excess = 0.5 * k * np.sum(np.diff(x) ** 2)
    assert ref[0] == pytest.approx(ideal + excess, rel=1e-10)
    assert ref[0] > ideal


def test_coupling_follows_colgate_schenkel_bound() -> None:
    assert colgate_schenkel_damping(5000.0, 0.0, 5e-4, margin=1.0) == pytest.approx(1.25)
    assert colgate_schenkel_damping(710.0, -50.0, 1e-3, margin=2.0) == pytest.approx(
        2 * (0.355 + 50))
    with pytest.raises(ValueError, match="margin"):
        colgate_schenkel_damping(1.0, 0.0, 1e-3, margin=0.0)
    # The documented default margin is 1.5 over the bound.
    assert colgate_schenkel_damping(5000.0, 0.0, 5e-4) == pytest.approx(1.5 * 1.25)


def test_equivalent_damping_is_zero_where_the_device_did_not_move() -> None:
    force = np.array([2.0, -1.0, 3.0])
    dx = np.array([1e-4, -5e-5, 0.0])
    alpha = equivalent_damping(force, dx, 5e-4)
    assert alpha.dtype == np.float64
    np.testing.assert_allclose(alpha, [2.0 * 5e-4 / 1e-4, 1.0 * 5e-4 / 5e-5, 0.0])


def test_model_pc_deficit_is_amplified_by_a_velocity_reversal() -> None:
    """Eqn. 5 applies f_PC(k) = -W(k)/dx(k) over the *next* displacement, so for a spring
    W(k+1) = W(k) (1 - dx(k+1)/dx(k)) - K dx(k+1)^2 / 2: a reversal (ratio < 0) multiplies the
    carried deficit. This is the mechanism behind the model PC's impulses at turning points."""
    k = 710.0
    config = ServoConfig(plant=kinematic_probe(1e-3), ve=SpringDamperWall(stiffness=k),
                         servo_dt=1e-3, max_force=np.inf, pc="model")
    intent = SinusoidalIntent(amplitude=0.01, angular_frequency=40.0, offset=-0.012)
    x = intent.position(np.arange(400) * 1e-3)
    state = initial_state(config, np.array([[x[0]]]))
    recs = []
    for j in range(399):
        state, rec = step(config, state, np.array([(x[j + 1] - x[j]) / 1e-3]))
        recs.append(rec)
    w = np.array([r["observed_energy"][0] - r["model_reference"][0] for r in recs])
    dx = np.array([r["displacement"][0] for r in recs])
    checked = reversals = 0
    for j in range(2, 398):
        if w[j] < 0 and dx[j] != 0:
            predicted = w[j] * (1 - dx[j + 1] / dx[j]) - 0.5 * k * dx[j + 1] ** 2
            assert w[j + 1] == pytest.approx(predicted, rel=1e-6, abs=1e-12)
            checked += 1
            reversals += dx[j + 1] * dx[j] < 0
    assert checked > 100 and reversals >= 4


@pytest.mark.parametrize("ve", [SpringDamperWall(), HuntCrossleyWall(), HeldMass()])
def test_ve_forces_are_finite_and_walls_never_pull(ve) -> None:
    x = np.linspace(-5e-3, 5e-3, 101)
    v = np.linspace(-0.5, 0.5, 101)
    state = ve.initial_state(x)
    out, _ = ve.evaluate(x, v, v * 5e-4, state, 5e-4)
    assert np.all(np.isfinite(out.force))
    if isinstance(ve, HuntCrossleyWall):
        assert np.all(out.force <= 0.0)  # port force <= 0: the wall only pushes out
    if not isinstance(ve, HeldMass):
        assert np.all(out.force[x > 0] == 0.0)
        assert np.all(out.stored_energy >= 0.0)


def test_spring_wall_stores_half_k_x_squared() -> None:
    wall = SpringDamperWall(stiffness=5000.0)
    out, _ = wall.evaluate(np.array([-2e-3, 1e-3]), np.zeros(2), np.zeros(2), {}, 5e-4)
    np.testing.assert_allclose(out.stored_energy, [0.5 * 5000 * 4e-6, 0.0])
    np.testing.assert_allclose(out.force, [-10.0, 0.0])


def test_held_mass_model_reference_tracks_the_observed_energy_without_pc() -> None:
    """For the held mass (a passive model driven by an active gravity field), S + D follows
    E_obsv closely: the model reference is a faithful account of the VE's energy."""
    out = rollout(make_scenario("active-display"), "none")
    gap = out["observed_energy"][:, 0] - out["model_reference"][:, 0]
    released = 0.4 * 9.81 * 0.15
    assert np.max(np.abs(gap)) < 0.05 * released


@pytest.mark.parametrize("bad", [dict(stiffness=-1.0), dict(damping=float("nan"))])
def test_bad_ve_parameters_raise(bad) -> None:
    with pytest.raises(ValueError, match="SpringDamperWall"):
        SpringDamperWall(**bad)


def test_non_finite_inputs_raise_clear_errors() -> None:
    config = ServoConfig(plant=kinematic_probe(1e-3), ve=SpringDamperWall(), servo_dt=1e-3)
    with pytest.raises(ValueError, match="non-finite"):
        initial_state(config, np.array([[np.nan]]))
    state = initial_state(config, np.array([[0.0]]))
    with pytest.raises(ValueError, match="intent_velocity"):
        step(config, state, np.array([np.inf]))
    with pytest.raises(ValueError, match="agent_damping"):
        step(config, state, np.array([0.0]), np.array([np.nan]))
    with pytest.raises(ValueError, match="unknown scenario"):
        make_scenario("wal-contact")
    with pytest.raises(TypeError, match="wall_stifness"):
        make_scenario("wall-contact", wall_stifness=1.0)


def test_model_free_reference_stays_positive_on_a_passive_nonlinear_contact() -> None:
    """Eqn. 6 "stays positive if the VE is composed of physically passive elements": an ideal
    probe pressing a Hunt-Crossley contact in and out, several times, never drives it below 0,
    and it stays above the contact's stored energy (the excess acts like added damping)."""
    wall = HuntCrossleyWall()
    config = ServoConfig(plant=kinematic_probe(5e-4), ve=wall, servo_dt=5e-4, max_force=np.inf)
    intent = SinusoidalIntent(amplitude=2e-3, angular_frequency=2 * np.pi * 3, offset=0.0)
    x = intent.position(np.arange(4001) * 5e-4)
    state = initial_state(config, np.array([[x[0]]]))
    free, stored = [], []
    for j in range(4000):
        state, rec = step(config, state, np.array([(x[j + 1] - x[j]) / 5e-4]))
        free.append(rec["model_free_reference"][0])
        out, _ = wall.evaluate(rec["position"], rec["velocity"], rec["displacement"], {}, 5e-4)
        stored.append(out.stored_energy[0])
    free, stored = np.array(free), np.array(stored)
    assert np.all(free >= -1e-12)
    assert np.all(free >= stored - 1e-9)
    assert free.max() > 1e-4


@settings(max_examples=1000, deadline=None)
@given(energy=energies, ve_force=forces, dx=displacements, cap=st.floats(1.0, 1000.0))
def test_damping_limited_pc_absorbs_within_its_cap_and_carries_the_rest(energy, ve_force, dx,
                                                                        cap) -> None:
    dt = 5e-4
    zero = pc_zero_threshold(np.array([energy]), np.array([ve_force]), np.array([dx]))
    f_pc = float(pc_damping_limited(zero, np.array([dx]), dt, cap)[0])
    assert np.isfinite(f_pc) and f_pc * dx >= 0.0
    assert abs(f_pc) <= cap * abs(dx) / dt * (1 + 1e-12)
    predicted = energy + ve_force * dx
    if abs(float(zero[0])) <= cap * abs(dx) / dt:
        assert f_pc == float(zero[0])  # under the cap it is the zero-threshold PC itself
    else:
        # Capped: it absorbs alpha_max dx^2 / dT and the rest of the deficit stays observed.
        assert f_pc * dx == pytest.approx(cap * dx * dx / dt, rel=1e-9)
        assert predicted + f_pc * dx < 0.0


def test_damping_limited_pc_without_a_cap_is_the_zero_pc_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    energy, force = rng.normal(0, 1e-2, 1000), rng.normal(0, 5, 1000)
    dx = rng.choice([0.0, 3e-5, -3e-5, 6e-5], 1000)
    zero = pc_zero_threshold(energy, force, dx)
    no_cap = float(np.finfo(float).max)
    np.testing.assert_array_equal(pc_damping_limited(zero, dx, 5e-4, no_cap), zero)
    # At rest the cap is zero and so is the force, never NaN.
    assert pc_damping_limited(np.zeros(1), np.zeros(1), 5e-4, no_cap)[0] == 0.0


def test_pc_limited_cap_is_the_damping_a_one_count_move_saturates() -> None:
    scenario = make_scenario("wall-contact")
    config = ServoConfig(plant=kinematic_probe(5e-4), ve=scenario.ve, servo_dt=5e-4,
                         max_force=8.5, encoder_resolution=3e-5, pc="pc-limited")
    assert config.law_parameter("pc_damping_limit") == pytest.approx(8.5 * 5e-4 / 3e-5)
    # One count in one sample at that damping asks exactly the actuator's limit.
    cap = config.law_parameter("pc_damping_limit")
    assert float(damping_force(cap, 3e-5, 5e-4)) == pytest.approx(8.5)
    ideal = ServoConfig(plant=kinematic_probe(5e-4), ve=scenario.ve, servo_dt=5e-4,
                        max_force=np.inf, encoder_resolution=0.0, pc="pc-limited")
    assert ideal.law_parameter("pc_damping_limit") == np.finfo(float).max


def test_pc_limited_baseline_policy_caps_the_zero_policy_damping() -> None:
    from haptic_gym.controllers.policies import BaselinePolicy
    from haptic_gym.envs.haptic_env import HapticEnv

    env = HapticEnv(scenario="wall-contact", pc="none", privileged=True)
    zero, limited = BaselinePolicy("zero", env), BaselinePolicy("pc-limited", env)
    assert limited.parameters["pc_damping_limit"] == pytest.approx(8.5 * 5e-4 / 3e-5)
    obs, _ = env.reset(seed=0)
    frames = []
    for _ in range(1500):  # through the impact, no PC acting
        obs, *_ = env.step(np.array([-1.0], dtype=np.float32))
        frames.append(obs)
    frames = np.array(frames)
    a_zero, a_limited = zero.damping(frames), limited.damping(frames)
    cap = limited.parameters["pc_damping_limit"]
    np.testing.assert_allclose(a_limited, np.minimum(a_zero, cap), rtol=1e-9, atol=1e-12)
    assert np.any(a_zero > cap)  # the cap was exercised
    assert np.any((a_zero > 0) & (a_zero < cap))


def test_capping_the_zero_pc_spreads_its_action_over_many_more_samples() -> None:
    # The baselines page on the pc-limited rows: what the cap leaves undissipated stays in the
    # observer, so the PC keeps acting sample after sample instead of in a few impulses.
    scenario = make_scenario("wall-contact")
    zero = rollout([scenario], "zero")
    limited = rollout([scenario], "pc-limited")
    cap = 8.5 * scenario.timing.servo_dt / scenario.device.encoder_resolution
    limited_force = limited["pc_force"][:, 0]
    assert np.all(np.abs(limited_force) <= cap * np.abs(limited["displacement"][:, 0])
                  / scenario.timing.servo_dt * (1 + 1e-12))
    acting_zero = int(np.count_nonzero(zero["pc_force"][:, 0]))
    acting_limited = int(np.count_nonzero(limited_force))
    assert acting_zero > 0 and acting_limited > 5 * acting_zero
