"""The stabilisers that came after the paper, each against the property it claims, its closed
form and its plug in the loop: the Energy Bounding Algorithm (Kim & Ryu 2004, 2010), the
two-layer energy tank (Franken et al. 2011) and the virtual coupling (Colgate, Stanley & Brown
1995; Adams & Hannaford 1999)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import haptic_gym  # noqa: F401
from haptic_gym.controllers.policies import BaselinePolicy, env_pc_for
from haptic_gym.sim.passivity import (
    energy_bounding_force_limit,
    energy_bounding_reservoir_step,
    pc_energy_bounding,
)
from haptic_gym.tasks.contact.rollout import batch_config, rollout
from haptic_gym.tasks.contact.scenarios import make_scenario

DT = 5e-4

reservoirs = st.floats(0.0, 1.0)
dampings = st.floats(1e-3, 10.0)
forces = st.floats(-50.0, 50.0)
displacements = st.floats(-1e-3, 1e-3)


@settings(max_examples=2000, deadline=None)
@given(reservoir=reservoirs, damping=dampings, ve_force=forces, dx=displacements)
def test_the_bounded_force_never_delivers_more_than_the_reservoir_holds(
        reservoir: float, damping: float, ve_force: float, dx: float) -> None:
    # Held over the next sample, the port force f = f_2 + f_PC gives the hand -f dx, of which
    # the device's damping takes b dx^2 / dT back: whatever the hand does, the rest is at most
    # the reservoir (the f^2 dT / 4b bound).
    f_pc = float(pc_energy_bounding(ve_force, reservoir, damping, DT))
    port = ve_force + f_pc
    limit = float(energy_bounding_force_limit(reservoir, damping, DT))
    # f_2 + (clip(f_2) - f_2) rounds to clip(f_2) within a few ulps of f_2.
    rounding = 4 * np.finfo(float).eps * abs(ve_force)
    assert abs(port) <= limit * (1 + 1e-12) + rounding
    delivered = -port * dx - damping * dx * dx / DT
    assert delivered <= reservoir * (1 + 1e-9) + rounding * abs(dx) + 1e-18
    if abs(ve_force) <= limit:
        assert f_pc == 0.0  # within the bound the VE's force passes untouched
    else:
        assert abs(port) == pytest.approx(limit, rel=1e-12, abs=rounding)  # clipped, sign kept
        assert port == 0.0 or np.sign(port) == np.sign(ve_force)


def test_an_empty_reservoir_lets_no_force_through() -> None:
    f_ve = np.array([-3.0, 0.0, 2.0])
    np.testing.assert_array_equal(f_ve + pc_energy_bounding(f_ve, 0.0, 0.07, DT), 0.0)
    assert energy_bounding_force_limit(-1e-3, 0.07, DT) == 0.0  # nor an overdrawn one


@given(dx=st.floats(-1e-3, 1e-3), q=st.floats(0.0, 1e-4), force=forces)
def test_the_reservoir_credits_the_damping_on_the_shortest_true_motion(dx, q, force) -> None:
    b = 0.07
    got = float(energy_bounding_reservoir_step(1e-3, force, dx, b, q, DT))
    moved = max(abs(dx) - q, 0.0)
    assert got == pytest.approx(1e-3 + b * moved**2 / DT + force * dx, rel=1e-12, abs=1e-18)


@settings(max_examples=100, deadline=None)
@given(steps=st.lists(st.floats(-2e-5, 2e-5), min_size=20, max_size=200),
       ratio=st.floats(0.05, 1.0))
def test_a_spring_within_k_2b_over_t_passes_untouched_and_a_stiffer_one_is_bounded(
        steps: list[float], ratio: float) -> None:
    # Closed form (ideal encoder): a spring K x from rest at x = 0, held by the ZOH, leaves the
    # reservoir at E(k) = K x(k)^2 / 2 + (b / dT - K / 2) sum dx^2 >= K x^2 / 2 when
    # K <= 2 b / dT, so |K x| <= sqrt(4 b E / dT): the bound never acts. Past 2 b / dT it does.
    b = 0.07
    x = np.concatenate([[0.0], np.cumsum(steps)])
    for stiffness, acts in ((ratio * 2 * b / DT, False), (50 * 2 * b / DT, True)):
        reservoir, held, clipped = 0.0, 0.0, False
        for k in range(1, len(x)):
            dx = x[k] - x[k - 1]
            reservoir = float(energy_bounding_reservoir_step(reservoir, held, dx, b, 0.0, DT))
            f_ve = stiffness * x[k]
            f_pc = float(pc_energy_bounding(f_ve, reservoir, b, DT))
            if abs(f_pc) > 1e-9 * max(abs(f_ve), 1e-12):
                clipped = True
            held = f_ve + f_pc
        if not acts:
            assert not clipped
        elif np.max(np.abs(np.diff(x))) > 1e-6:  # a stiff spring that moved is bounded
            assert clipped


def test_the_plug_credits_the_nominal_devices_own_damping() -> None:
    scenario = make_scenario("wall-contact")
    config = batch_config([scenario], pc="energy-bounding")
    assert float(np.asarray(config.physical_damping)[0]) == scenario.device.ground_dampings[0]
    probe = batch_config([make_scenario("active-wall")], pc="energy-bounding")
    assert probe.physical_damping == 0.0  # the ideal probe has none: the law renders nothing


def test_in_the_loop_the_wall_is_softer_but_the_bound_holds_on_the_applied_force() -> None:
    scenario = dataclasses.replace(make_scenario("wall-contact"), duration=1.0)
    bounded, plain = rollout([scenario], "energy-bounding"), rollout([scenario], "none")
    assert np.any(bounded["pc_force"] != 0.0)  # it acted
    # It clips the VE's force toward zero (it never adds to it): the wall renders less force.
    f_ve, f_pc = bounded["ve_force"][:, 0], bounded["pc_force"][:, 0]
    assert np.all(np.abs(f_ve + f_pc) <= np.abs(f_ve) + 1e-12)
    assert np.max(np.abs(bounded["applied_force"])) <= np.max(np.abs(plain["applied_force"]))


def test_the_baseline_policy_runs_it_as_the_plug() -> None:
    with pytest.raises(ValueError, match="pc='energy-bounding'"):
        BaselinePolicy("energy-bounding", gym.make("HapticGym/WallContact-v0"))
    env = gym.make("HapticGym/WallContact-v0", pc=env_pc_for("energy-bounding"))
    policy = BaselinePolicy("energy-bounding", env)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    assert action[0] == -1.0  # no damping on top: the law acts inside the loop
    assert env_pc_for("zero") == "none"


# The energy tank of the two-layer approach (Franken, Stramigioli, Misra, Secchi & Macchelli,
# IEEE T-RO 27(4) 2011).
tanks = st.floats(-1e-3, 1e-2)


@settings(max_examples=2000, deadline=None)
@given(tank=tanks, ve_force=forces, dx=displacements)
def test_the_tank_pays_for_no_more_than_it_holds_and_only_absorbs(tank, ve_force, dx) -> None:
    from haptic_gym.sim.passivity import pc_energy_tank

    f_pc = float(pc_energy_tank(ve_force, tank, dx))
    port = ve_force + f_pc
    assert f_pc * dx >= 0.0  # a series PC: it only absorbs
    # The release the force would give the hand at this motion is within what the tank holds.
    rounding = 4 * np.finfo(float).eps * abs(ve_force * dx)
    assert -port * dx <= max(tank, 0.0) + rounding
    if -ve_force * dx <= max(tank, 0.0):
        assert f_pc == 0.0  # a tank that can pay lets the VE's force through untouched


@given(tank=tanks, force=forces, dx=displacements, capacity=st.floats(1e-4, 1e-2))
def test_the_tank_never_holds_more_than_its_capacity(tank, force, dx, capacity) -> None:
    from haptic_gym.sim.passivity import energy_tank_step

    got = float(energy_tank_step(min(tank, capacity), force, dx, capacity))
    assert got <= capacity
    assert got == pytest.approx(min(min(tank, capacity) + force * dx, capacity), abs=1e-18)


def test_the_tanks_capacity_is_the_wall_loaded_to_the_actuators_force() -> None:
    config = batch_config([make_scenario("wall-contact")], pc="energy-tank")
    capacity = float(np.asarray(config.law_parameter("tank_capacity"))[0])
    assert capacity == pytest.approx(8.5**2 / (2 * 5000.0))


def test_in_the_loop_the_tank_stays_within_its_capacity_and_holds_the_resetting_wall() -> None:
    from haptic_gym.sim.loop import initial_state, step
    from haptic_gym.tasks.contact.metrics import episode_metrics

    scenario = make_scenario("resetting")
    config = batch_config([scenario], pc="energy-tank")
    state = initial_state(config, scenario.initial_plant_state()[None])
    velocity = np.diff(scenario.intent_positions()) / config.servo_dt
    levels = []
    for k in range(scenario.num_steps):
        state, _ = step(config, state, velocity[k : k + 1])
        levels.append(float(state.pc_energy[0]))
    assert max(levels) <= float(np.asarray(config.law_parameter("tank_capacity"))[0])
    # The strokes in the damped field fill the tank only to its capacity, so the wall cannot
    # draw a burst from them (the resetting problem, Figs. 11-12): it settles.
    metrics = episode_metrics(rollout([scenario], "energy-tank"), [scenario])[0]
    assert metrics["stability"] != "unstable"


# The virtual coupling (Colgate, Stanley & Brown, IROS 1995; Adams & Hannaford, IEEE T-RA 1999).
def test_the_coupling_follows_the_design_rule_with_its_margin() -> None:
    from haptic_gym.sim.passivity import virtual_coupling_stiffness

    b = 0.067
    k_c = float(virtual_coupling_stiffness(b, DT, 1.5))
    assert k_c == pytest.approx(2 * b / (1.5 * DT))
    assert k_c * DT / 2 < b  # b > K_c T / 2 + |B_c| with B_c = 0
    with pytest.raises(ValueError, match="margin"):
        virtual_coupling_stiffness(b, DT, 0.5)
    config = batch_config([make_scenario("wall-contact")], pc="virtual-coupling")
    stiffness = float(np.asarray(config.law_parameter("virtual_coupling_stiffness"))[0])
    assert stiffness == pytest.approx(
        2 * make_scenario("wall-contact").device.ground_dampings[0] / (1.5 * DT))


@settings(max_examples=300, deadline=None)
@given(position=st.floats(-0.02, 0.02), stiffness=st.floats(500.0, 2e4),
       k_c=st.floats(10.0, 2000.0))
def test_at_rest_the_coupling_renders_the_wall_and_spring_in_series(position, stiffness,
                                                                   k_c) -> None:
    # Closed form: a device held at x against a spring wall K through a coupling spring K_c,
    # the proxy at rest (at its balance): f_1 = K K_c / (K + K_c) min(x, 0).
    from haptic_gym.sim.passivity import virtual_coupling_force
    from haptic_gym.sim.virtual_env import SpringDamperWall

    wall = SpringDamperWall(stiffness=stiffness)
    balance = k_c * min(position, 0.0) / (stiffness + k_c) if position < 0 else position
    force, proxy = virtual_coupling_force(wall.KIND, wall.packed(1)[0], np.zeros(3), position,
                                          balance, k_c, DT)
    expected = stiffness * k_c / (stiffness + k_c) * min(position, 0.0)
    assert force == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert proxy == pytest.approx(balance, abs=1e-12)
    assert force == pytest.approx(k_c * (position - proxy), rel=1e-12, abs=1e-15)


def test_in_the_loop_the_coupled_wall_is_soft_and_the_held_mass_is_rendered_as_it_is() -> None:
    from haptic_gym.tasks.contact.metrics import episode_metrics

    wall = make_scenario("wall-contact")
    coupled, plain = rollout([wall], "virtual-coupling"), rollout([wall], "none")
    pen = episode_metrics(coupled, [wall])[0]["max_penetration"]
    # K_c = 180 N/m in series with the 5000 N/m wall: the hand goes in far deeper.
    assert pen > 1.5 * episode_metrics(plain, [wall])[0]["max_penetration"]
    held = dataclasses.replace(make_scenario("active-display"), duration=0.5)
    np.testing.assert_array_equal(rollout([held], "virtual-coupling")["pc_force"], 0.0)


# Passive Set-Position Modulation (Lee & Huang, IEEE T-RO 26(2) 2010).
@settings(max_examples=2000, deadline=None)
@given(reservoir=st.floats(-1e-3, 1.0), stiffness=st.floats(100.0, 2e4), ve_force=forces)
def test_the_set_position_spring_holds_no_more_energy_than_the_port_took_in(
        reservoir, stiffness, ve_force) -> None:
    from haptic_gym.sim.passivity import pc_pspm

    port = ve_force + float(pc_pspm(ve_force, reservoir, stiffness))
    rounding = 4 * np.finfo(float).eps * abs(ve_force)
    # The spring's energy at the set position, f_1^2 / 2K, is within the reservoir.
    stored = (abs(port) - rounding) ** 2 / (2 * stiffness) if abs(port) > rounding else 0.0
    assert stored <= max(reservoir, 0.0) * (1 + 1e-9) + 1e-18
    if abs(ve_force) <= np.sqrt(2 * stiffness * max(reservoir, 0.0)):
        assert port == ve_force  # the VE's request is feasible: its force passes untouched
    else:
        assert port == 0.0 or np.sign(port) == np.sign(ve_force)  # clipped, never reversed


def test_pspm_shares_the_ebas_reservoir_and_uses_the_ves_design_stiffness() -> None:
    config = batch_config([make_scenario("wall-contact")], pc="pspm")
    params = config.pack(1).params
    assert params["pspm_stiffness"][0] == 5000.0
    state = rollout([dataclasses.replace(make_scenario("wall-contact"), duration=0.6)], "pspm")
    assert np.any(state["pc_force"] != 0.0)


def test_pspms_port_reservoir_runs_dry_in_contact_and_the_force_falls_away() -> None:
    # The baselines page on the pspm rows: the sampled 5000 N/m spring generates energy the
    # PHANToM's damping does not pay for, so the reservoir kept at the port empties in contact
    # and the wall's force is gone at the deepest point.
    from haptic_gym.sim.loop import initial_state, step

    scenario = make_scenario("wall-contact")
    config = batch_config([scenario], pc="pspm")
    state = initial_state(config, scenario.initial_plant_state()[None])
    velocity = np.diff(scenario.intent_positions()) / config.servo_dt
    reservoir, position, port = [], [], []
    for k in range(scenario.num_steps):
        state, record = step(config, state, velocity[k : k + 1])
        reservoir.append(float(state.pc_energy[0]))
        position.append(float(record["position"][0]))
        port.append(float(record["ve_force"][0] + record["pc_force"][0]))
    deepest = int(np.argmin(position))
    assert min(reservoir) <= 0.0
    assert abs(port[deepest]) < 0.1 < abs(float(5000.0 * position[deepest]))
