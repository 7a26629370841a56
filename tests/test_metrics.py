"""Every episode metric against synthetic signals with known answers, and every reward term
against an independent recomputation from the step's info and state."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.sim.plant import internal_mode_frequency
from haptic_gym.sim.virtual_env import GRAVITY
from haptic_gym.tasks.contact.metrics import (
    LIMIT_CYCLE_COUNTS,
    STABILITY_WINDOW,
    episode_metrics,
    fast_motion,
    stability_class,
)
from haptic_gym.tasks.contact.scenarios import Scenario, make_scenario
from haptic_gym.tasks.contact.task import energy_scale, force_scale

DT = 5e-4
Q = 3e-5  # the preset's encoder quantum [m]


def _synthetic(scenario: Scenario, **signals: np.ndarray) -> dict[str, np.ndarray]:
    """A rollout of ``scenario``'s length: every record zero (the device at rest just inside
    the wall, in contact) unless given."""
    steps = scenario.num_steps
    out = {key: np.zeros((steps, 1)) for key in (
        "position", "displacement", "velocity", "ve_force", "pc_force", "port_force",
        "applied_force", "observed_energy", "model_reference", "model_free_reference",
        "predicted_energy", "intent")}
    out["position"][:] = -1e-3
    out["intent"][:] = -1e-2
    out["in_contact"] = np.ones((steps, 1), dtype=bool)
    out["plant"] = np.zeros((steps, 1, scenario.device.num_masses * 2 + 1))
    out["time"] = np.arange(steps) * scenario.timing.servo_dt
    for key, value in signals.items():
        out[key] = np.asarray(value, dtype=float).reshape(out[key].shape)
    return out


@pytest.fixture(scope="module")
def wall() -> Scenario:
    return make_scenario("wall-contact")


def _final_window(scenario: Scenario, time: np.ndarray) -> np.ndarray:
    end = scenario.contact_window[1]
    return (time >= end - STABILITY_WINDOW) & (time < end)


def test_oscillation_amplitude_and_counts_of_a_known_sinusoid(wall: Scenario) -> None:
    time = np.arange(wall.num_steps) * DT
    amplitude = 2.5 * Q  # 5 counts peak to peak
    # 250 Hz: eight samples a period, two of them on the peaks; 12.5 periods in the 50 ms
    # average, which therefore takes only a few percent of it.
    x = -1e-3 + amplitude * np.sin(2 * np.pi * 250.0 * time)
    m = episode_metrics(_synthetic(wall, position=x), [wall])[0]
    assert m["oscillation_amplitude"] == pytest.approx(amplitude, rel=0.05)
    assert m["oscillation_counts"] == pytest.approx(5.0, rel=0.05)
    assert m["stability"] == "limit-cycle" and not m["stable"]


@pytest.mark.parametrize(("counts", "expected"), [(0.0, "stable"), (1.0, "stable"),
                                                  (4.0, "limit-cycle"),
                                                  (LIMIT_CYCLE_COUNTS + 2, "unstable")])
def test_stability_class_by_peak_to_peak_counts(counts: float, expected: str) -> None:
    time = np.arange(600) * DT
    fast = 0.5 * counts * Q * np.sign(np.sin(2 * np.pi * 150.0 * time))
    assert stability_class(fast, Q) == expected


def test_growing_oscillation_is_unstable_while_still_small() -> None:
    time = np.arange(600) * DT
    envelope = np.linspace(0.5, 3.0, time.size) * Q  # 1 to 6 counts peak to peak
    fast = envelope * np.sin(2 * np.pi * 150.0 * time)
    assert stability_class(fast, Q) == "unstable"
    assert stability_class(3.0 * Q * np.sin(2 * np.pi * 150.0 * time), Q) == "limit-cycle"


def test_bounce_off_while_pushing_is_unstable(wall: Scenario) -> None:
    out = _synthetic(wall)
    final = _final_window(wall, out["time"])
    lost = np.nonzero(final)[0][100:110]
    out["in_contact"][lost, 0] = False
    assert episode_metrics(out, [wall])[0]["stability"] == "unstable"
    # The same loss of contact while the hand's intention is outside the wall is no bounce.
    out["intent"][:] = 0.02
    assert episode_metrics(out, [wall])[0]["stability"] == "stable"


def test_non_finite_state_is_unstable(wall: Scenario) -> None:
    out = _synthetic(wall)
    out["plant"][-5, 0, 0] = np.nan
    assert episode_metrics(out, [wall])[0]["stability"] == "unstable"


def test_fast_motion_removes_a_ramp_and_keeps_a_tone() -> None:
    time = np.arange(2000) * DT
    tone = 1e-5 * np.sin(2 * np.pi * 200.0 * time)
    fast = fast_motion(0.01 * time + tone, DT)
    half = (time.size - fast.size) // 2
    assert fast.size == time.size - 100  # a 101-sample average, whole inside the signal
    np.testing.assert_allclose(fast, tone[half : time.size - half], atol=2e-7)


def test_pc_peak_impulse_and_rate_of_a_known_pulse(wall: Scenario) -> None:
    pulse = np.zeros(wall.num_steps)
    pulse[1000:1040] = 3.0  # 3 N for 40 samples, VE force 0: all of it deliverable
    m = episode_metrics(_synthetic(wall, pc_force=pulse), [wall])[0]
    assert m["pc_peak_force"] == pytest.approx(3.0)
    assert m["pc_impulse"] == pytest.approx(3.0 * 40 * DT)
    assert m["pc_force_rate"] == pytest.approx(3.0 / DT)


def test_pc_metrics_count_only_what_the_saturated_actuator_delivers(wall: Scenario) -> None:
    ve = np.full(wall.num_steps, 8.0)
    pc = np.zeros(wall.num_steps)
    pc[500] = 5.0  # 8 + 5 saturates at 8.5: 0.5 N of it is delivered
    m = episode_metrics(_synthetic(wall, ve_force=ve, pc_force=pc), [wall])[0]
    assert m["pc_peak_force"] == pytest.approx(0.5)
    assert m["pc_impulse"] == pytest.approx(0.5 * DT)


def test_energy_metrics_of_a_known_energy_trace(wall: Scenario) -> None:
    energy = np.zeros(wall.num_steps)
    energy[10:15] = -1e-3 * np.array([1.0, 2.0, 1.0, 3.0, 0.5])
    m = episode_metrics(_synthetic(wall, observed_energy=energy), [wall])[0]
    assert m["min_energy"] == pytest.approx(-3e-3)
    assert m["min_energy_vs_reference"] == pytest.approx(-3e-3)
    # Deficit rises 1, 1, then 2 mJ (from 1 to 3): 4 mJ generated; the falls do not cancel it.
    assert m["active_energy"] == pytest.approx(4e-3)


def test_pc_dissipated_energy_pairs_the_force_with_the_next_displacement(wall: Scenario) -> None:
    pc = np.zeros(wall.num_steps)
    dx = np.zeros(wall.num_steps)
    pc[200], dx[201] = 2.0, 1e-4
    m = episode_metrics(_synthetic(wall, pc_force=pc, displacement=dx), [wall])[0]
    assert m["pc_dissipated_energy"] == pytest.approx(2e-4)


def test_transparency_error_and_penetration(wall: Scenario) -> None:
    steps = wall.num_steps
    ve = np.full(steps, -2.0)
    applied = ve + 0.3
    x = np.full(steps, -1e-3)
    x[300] = -4e-3
    m = episode_metrics(_synthetic(wall, ve_force=ve, applied_force=applied, position=x),
                        [wall])[0]
    assert m["transparency_error"] == pytest.approx(0.3)
    assert m["max_penetration"] == pytest.approx(4e-3)


@pytest.mark.parametrize(("frequency_factor", "in_band"), [(1.0, True), (0.25, False)])
def test_mode_excitation_of_a_tone_in_and_out_of_the_band(wall: Scenario,
                                                          frequency_factor: float,
                                                          in_band: bool) -> None:
    time = np.arange(wall.num_steps) * DT
    mode = internal_mode_frequency(wall.device, wall.hand)
    deflection = 1e-6 * np.sin(2 * np.pi * frequency_factor * mode * time)
    plant = np.zeros((wall.num_steps, 1, 5))
    plant[:, 0, 0] = deflection
    m = episode_metrics(_synthetic(wall, plant=plant), [wall])[0]
    expected = 0.5 * wall.device.link_stiffnesses[0] * (1e-6) ** 2 / 2  # 1/2 k <a^2 sin^2>
    if in_band:
        assert m["mode_excitation"] == pytest.approx(expected, rel=0.05)
    else:
        assert m["mode_excitation"] < 0.01 * expected


def test_displayed_release_fraction_of_a_held_mass() -> None:
    scenario = make_scenario("active-display")
    start, end = scenario.contact_window
    time = np.arange(scenario.num_steps) * DT
    intent = scenario.intent.position(time)
    drop = intent[np.searchsorted(time, start)] - intent[np.searchsorted(time, end)]
    intended = float(scenario.ve.mass) * GRAVITY * drop
    # The PO falls by 60% of m g times the drop over the lowering.
    energy = -0.6 * intended * np.clip((time - start) / (end - start), 0.0, 1.0)
    out = _synthetic(scenario, observed_energy=energy, intent=intent)
    m = episode_metrics(out, [scenario])[0]
    assert m["displayed_release_fraction"] == pytest.approx(0.6, rel=1e-3)
    assert m["max_penetration"] == 0.0


def test_every_reward_term_matches_an_independent_recomputation() -> None:
    env = HapticEnv(scenario="wall-contact", pc="zero", privileged=True)
    env.reset(seed=0)
    scenario = env.scenario
    f_unit, e_unit = force_scale(scenario), energy_scale(scenario)
    m0, m1 = scenario.device.masses
    reduced = m0 * m1 / (m0 + m1)
    stiffness = float(scenario.ve.stiffness)
    infos, planes = [], []
    rng = np.random.default_rng(0)
    for _ in range(1500):  # through the impact
        _, reward, terminated, truncated, info = env.step(rng.uniform(-1, -0.3, 1))
        infos.append({**info, "reward": reward})
        planes.append(env.core.state["plant"][0].tolist())
        assert not (terminated or truncated)
    previous_pc = 0.0
    for k, info in enumerate(infos):
        x = info["position"]
        f_ve = stiffness * x if x < 0 else 0.0  # the K = 5000 N/m wall, B = 0
        pc = info["pc_force"]
        assert info["pc_impulse"] == pytest.approx(abs(pc) / f_unit, rel=1e-12, abs=1e-15)
        assert info["pc_magnitude"] == pytest.approx((pc / f_unit) ** 2, rel=1e-12, abs=1e-15)
        assert info["pc_rate"] == pytest.approx(((pc - previous_pc) / f_unit) ** 2, rel=1e-9,
                                                abs=1e-15)
        assert info["transparency"] == pytest.approx(((info["applied_force"] - f_ve) / f_unit)
                                                     ** 2, rel=1e-9, abs=1e-15)
        z = planes[k]
        assert info["mode_vibration"] == pytest.approx(
            0.5 * reduced * (z[2] - z[3]) ** 2 / e_unit, rel=1e-9, abs=1e-15)
        if k + 1 < len(infos):
            nxt = infos[k + 1]
            rise = (max(0.0, nxt["model_reference"] - nxt["observed_energy"])
                    - max(0.0, info["model_reference"] - info["observed_energy"]))
            assert info["active_energy"] == pytest.approx(max(0.0, rise) / e_unit, rel=1e-9,
                                                          abs=1e-15)
        terms = ("active_energy", "pc_impulse", "pc_magnitude", "pc_rate", "mode_vibration",
                 "transparency")
        assert info["reward"] == pytest.approx(-sum(info[t] for t in terms), rel=1e-12)
        previous_pc = pc
    assert any(info["pc_force"] != 0.0 for info in infos)  # the PC terms were exercised
    assert any(info["active_energy"] > 0.0 for info in infos)
    assert dataclasses.asdict(env.weights)["active_energy"] == 1.0  # default weights used


# Crafted final windows (encoder quantum 1) at the edges of each class: the thresholds are
# inclusive where the docstrings say "at most", and the growth test compares the RMS of the
# first and last thirds.
@pytest.mark.parametrize(("fast", "expected"), [
    ([0.75, -0.75] * 3, "stable"),                     # exactly REST_COUNTS peak to peak
    ([5.0, -5.0] * 3, "limit-cycle"),                  # exactly LIMIT_CYCLE_COUNTS, steady
    ([2, -2, 2, -2, 0, 0, 0, 0, 3, -3, 3, -3], "limit-cycle"),  # late RMS exactly 1.5x early
    ([2, -2, 2, -2, 0, 0, 0, 0, 4, -4, 4, -4], "unstable"),     # last third grows; middle quiet
    ([2, -2, 2, 0, 0, 0, 0, 0, 3, -3, 3, -3], "unstable"),      # thirds of four samples
    ([0.0, 2.0, -2.0], "unstable"),                    # thirds of one sample: 0 -> 2
])
def test_stability_class_at_the_edges_of_each_class(fast: list, expected: str) -> None:
    assert stability_class(np.array(fast, dtype=float), 1.0) == expected


def test_stability_class_of_an_empty_or_non_finite_window_is_unstable() -> None:
    assert stability_class(np.array([]), Q) == "unstable"
    assert stability_class(np.array([0.0, np.nan, 0.0]), Q) == "unstable"
    assert stability_class(np.array([0.0, 1e-6, 0.0]), Q, lost_contact=True) == "unstable"


def test_an_ideal_encoder_counts_in_micrometres() -> None:
    assert stability_class(np.array([0.0, 1.4e-6] * 3), 0.0) == "stable"
    assert stability_class(np.array([0.0, 5e-6] * 3), 0.0) == "limit-cycle"
    assert stability_class(np.array([0.0, 11e-6] * 3), 0.0) == "unstable"


def test_kinematic_probe_is_classed_by_the_passivity_of_its_port() -> None:
    probe = make_scenario("active-wall")
    steps = probe.num_steps
    for final_energy, expected in ((-0.9e-3, "stable"), (-1.1e-3, "unstable")):
        energy = np.linspace(0.0, final_energy, steps)
        # A large VE force that an actuator limit would clip: the probe has none.
        m = episode_metrics(_synthetic(probe, observed_energy=energy,
                                       ve_force=np.full(steps, 100.0),
                                       pc_force=np.full(steps, -50.0)), [probe])[0]
        assert m["stability"] == expected and m["stable"] == (expected == "stable")
        assert np.isnan(m["oscillation_amplitude"]) and np.isnan(m["oscillation_counts"])
        assert m["pc_peak_force"] == pytest.approx(50.0)


def test_a_non_finite_rollout_is_unstable_with_no_finite_oscillation(wall: Scenario) -> None:
    plant = np.zeros((wall.num_steps, 1, 5))
    plant[-1, 0, 0] = np.inf
    m = episode_metrics(_synthetic(wall, plant=plant), [wall])[0]
    assert m["stability"] == "unstable" and not m["stable"]
    # The encoder positions stayed finite, but the state did not: no amplitude is reported.
    assert not np.isfinite(m["oscillation_amplitude"])


def test_the_final_window_ends_where_the_scenario_says_stability_is_judged() -> None:
    held = make_scenario("active-display")  # settle_end: the end of the episode, after contact
    time = np.arange(held.num_steps) * held.timing.servo_dt
    settle = held.settle_end
    assert settle is not None and settle > held.contact_window[1] + STABILITY_WINDOW
    # Oscillating only in the last STABILITY_WINDOW s before settle_end (counts well above the
    # limit cycle's): judged there, so unstable; judged before it, it would look at rest.
    x = np.where(time >= settle - STABILITY_WINDOW, 20 * Q * np.sign(np.sin(2e3 * time)), 0.0)
    m = episode_metrics(_synthetic(held, position=x), [held])[0]
    assert m["stability"] == "unstable"
    assert m["oscillation_counts"] > LIMIT_CYCLE_COUNTS


def test_mode_excitation_reads_the_link_deflection_only(wall: Scenario) -> None:
    time = np.arange(wall.num_steps) * DT
    mode = internal_mode_frequency(wall.device, wall.hand)
    tone = 1e-6 * np.sin(2 * np.pi * mode * time)
    plant = np.zeros((wall.num_steps, 1, 5))
    # The whole device moving together at the mode frequency does not deflect the link; the
    # other states (the hand, the velocities) are not deflection either.
    plant[:, 0, 0] = 5 * tone + tone
    plant[:, 0, 1] = 5 * tone
    plant[:, 0, 2:] = 1e-3 * np.cos(2 * np.pi * mode * time)[:, None]
    m = episode_metrics(_synthetic(wall, plant=plant), [wall])[0]
    expected = 0.5 * wall.device.link_stiffnesses[0] * (1e-6) ** 2 / 2
    assert m["mode_excitation"] == pytest.approx(expected, rel=0.05)
    rigid = dataclasses.replace(wall, device=dataclasses.replace(
        wall.device, masses=(sum(wall.device.masses),), link_stiffnesses=(),
        link_dampings=(), ground_dampings=wall.device.ground_dampings[:1]))
    out = _synthetic(rigid)
    out["plant"] = np.zeros((rigid.num_steps, 1, 3))
    out["plant"][:, 0, 0] = tone
    assert episode_metrics(out, [rigid])[0]["mode_excitation"] == 0.0  # no internal mode


def test_pc_force_rate_of_a_single_sample_is_zero(wall: Scenario) -> None:
    short = dataclasses.replace(wall, duration=DT)
    m = episode_metrics(_synthetic(short, pc_force=np.array([3.0])), [short])[0]
    assert m["pc_force_rate"] == 0.0 and m["pc_peak_force"] == 3.0


def test_energy_against_the_model_reference(wall: Scenario) -> None:
    energy = np.zeros(wall.num_steps)
    energy[10:15] = -1e-3 * np.array([1.0, 2.0, 1.0, 3.0, 0.5])
    reference = np.zeros(wall.num_steps)
    reference[13] = 1e-3  # the model expected 1 mJ stored where the PO reads -3 mJ
    m = episode_metrics(_synthetic(wall, observed_energy=energy, model_reference=reference),
                        [wall])[0]
    assert m["min_energy"] == pytest.approx(-3e-3)
    assert m["min_energy_vs_reference"] == pytest.approx(-4e-3)
    # Deficits 1, 2, 1, 4, 0.5 mJ: rises of 1, 1 and 3 mJ.
    assert m["active_energy"] == pytest.approx(5e-3)


def test_oscillation_before_the_final_window_does_not_count(wall: Scenario) -> None:
    time = np.arange(wall.num_steps) * DT
    final = _final_window(wall, time)
    before = time < time[final][0] - 0.1
    x = np.where(before, 20 * Q * np.sign(np.sin(2e3 * time)), 0.0) - 1e-3
    m = episode_metrics(_synthetic(wall, position=x), [wall])[0]
    assert m["stability"] == "stable" and m["oscillation_amplitude"] == 0.0


def test_displayed_release_is_read_at_the_last_sample_when_the_lowering_outlasts_the_episode(
) -> None:
    base = make_scenario("active-display")
    start = base.contact_window[0]
    scenario = dataclasses.replace(base, contact_window=(start, base.duration + 1.0))
    time = np.arange(scenario.num_steps) * scenario.timing.servo_dt
    intent = scenario.intent.position(time)
    intended = float(scenario.ve.mass) * GRAVITY * (intent[np.searchsorted(time, start)]
                                                    - intent[-1])
    energy = np.zeros(scenario.num_steps)
    energy[-1] = -0.5 * intended  # all of the release shows on the very last sample
    m = episode_metrics(_synthetic(scenario, observed_energy=energy, intent=intent),
                        [scenario])[0]
    assert m["displayed_release_fraction"] == pytest.approx(0.5, rel=1e-9)


@pytest.mark.parametrize("extra", [0, -40])
def test_a_window_no_longer_than_the_average_is_returned_less_its_mean(extra: int) -> None:
    width = 2 * round(0.05 / (2 * DT)) + 1  # 101 samples of 0.5 ms
    x = 1e-3 + np.linspace(0.0, 1e-4, width + extra)
    np.testing.assert_allclose(fast_motion(x, DT), x - x.mean(), rtol=0, atol=1e-18)
    assert fast_motion(np.array([]), DT).size == 0


def test_held_mass_episode_cut_before_its_window_has_no_release_reading() -> None:
    """An episode that ends (unstable) before the held mass is lowered gives NaN for the
    displayed release rather than indexing past its record."""
    env = HapticEnv(scenario="active-display")
    env.log_ticks(True)
    env.reset(seed=0)
    for _ in range(50):   # 25 ms, the lowering starts at 0.3 s
        env.step(np.array([-1.0], dtype=np.float32))
    metrics = episode_metrics(env.logged_rollout(), [env.scenario])[0]
    assert env.scenario.contact_window[0] > 50 * env.servo_dt
    assert np.isnan(metrics["displayed_release_fraction"])
