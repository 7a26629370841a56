"""The sampled-data loop: saturation, delay, quantisation and batching (foundation issue)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from haptic_gym.sim.loop import initial_state, step
from haptic_gym.sim.params import PHANTOM, HandParams
from haptic_gym.sim.plant import flexible_plant, kinematic_probe
from haptic_gym.sim.tick import ServoConfig, saturate
from haptic_gym.sim.virtual_env import SpringDamperWall
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import make_scenario, randomize


def _probe_config(delay_steps: int = 0, max_force: float = np.inf, pc: str = "none") -> ServoConfig:
    return ServoConfig(plant=kinematic_probe(1e-3), ve=SpringDamperWall(stiffness=1000.0),
                       servo_dt=1e-3, delay_steps=delay_steps, max_force=max_force, pc=pc)


def _drive(config: ServoConfig, velocities: np.ndarray, x0: float = -0.001) -> list[dict]:
    state = initial_state(config, np.array([[x0]]))
    records = []
    for v in velocities:
        state, rec = step(config, state, np.array([v]))
        records.append(rec)
    return records


def test_saturation_clips_symmetrically() -> None:
    np.testing.assert_array_equal(saturate(np.array([-20.0, -1.0, 3.0, 9.0]), 8.5),
                                  [-8.5, -1.0, 3.0, 8.5])
    recs = _drive(_probe_config(max_force=2.0), np.full(20, -0.5))
    applied = np.array([r["applied_force"][0] for r in recs])
    commanded = np.array([r["ve_force"][0] for r in recs])
    assert np.all(np.abs(applied) <= 2.0)
    assert np.any(np.abs(commanded) > 2.0)
    np.testing.assert_allclose(applied, np.clip(commanded, -2.0, 2.0))


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_delay_applies_the_force_computed_delay_samples_earlier(delay: int) -> None:
    velocities = np.linspace(-0.3, 0.2, 30)
    recs = _drive(_probe_config(delay_steps=delay), velocities)
    commanded = np.array([r["ve_force"][0] for r in recs])
    applied = np.array([r["applied_force"][0] for r in recs])
    np.testing.assert_array_equal(applied[delay:], commanded[: len(commanded) - delay])
    np.testing.assert_array_equal(applied[:delay], 0.0)


def test_observer_counts_the_networks_output_times_encoder_displacement() -> None:
    # The paper's port (Fig. 8, steps 4 and 7): E_obsv integrates f_1 = f_2 + f_PC as computed,
    # carried through the delay line to the interval it acts over, before saturation.
    recs = _drive(_probe_config(delay_steps=2, max_force=1.5), np.linspace(-0.3, 0.3, 40))
    energy = 0.0
    saturated = 0
    for prev, rec in itertools.pairwise(recs):
        energy += prev["port_force"][0] * rec["displacement"][0]
        assert rec["observed_energy"][0] == pytest.approx(energy, abs=1e-15)
        saturated += abs(prev["port_force"][0]) > 1.5
    assert saturated > 5  # the case where the two ports differ is exercised


def test_delivered_observer_counts_the_saturated_force() -> None:
    config = dataclasses.replace(_probe_config(delay_steps=2, max_force=1.5), observer="delivered")
    recs = _drive(config, np.linspace(-0.3, 0.3, 40))
    energy = 0.0
    for prev, rec in itertools.pairwise(recs):
        np.testing.assert_array_equal(prev["applied_force"], np.clip(prev["port_force"], -1.5, 1.5))
        energy += prev["applied_force"][0] * rec["displacement"][0]
        assert rec["observed_energy"][0] == pytest.approx(energy, abs=1e-15)


def test_unknown_observer_port_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown observer 'network'"):
        dataclasses.replace(_probe_config(), observer="network")


def test_encoder_quantises_the_actuator_position() -> None:
    scenario = make_scenario("wall-contact")
    out = rollout(scenario, "none")
    res = scenario.device.encoder_resolution
    counts = out["position"] / res
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    true_x = out["plant"][:, 0, 0]
    assert np.all(np.abs(out["position"][:, 0] - true_x) <= res / 2 + 1e-12)


@pytest.mark.parametrize("pc", ["none", "zero", "model", "model-free", "coupling", "pc-limited"])
def test_batched_loop_equals_single_runs_bit_for_bit(pc: str) -> None:
    base = make_scenario("wall-contact")
    rng = np.random.default_rng(0)
    batch = [randomize(base, rng) for _ in range(3)]
    together = rollout(batch, pc)
    for i, scenario in enumerate(batch):
        alone = rollout(scenario, pc)
        for key in ("position", "applied_force", "observed_energy", "pc_force"):
            assert np.array_equal(together[key][:, i], alone[key][:, 0]), key


def test_unknown_pc_name_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown pc 'zer0'"):
        _probe_config(pc="zer0")


def test_mixed_chain_lengths_are_rejected() -> None:
    one_mass = dataclasses.replace(PHANTOM, masses=(0.07,), link_stiffnesses=(), link_dampings=(),
                                   ground_dampings=(0.01,))
    with pytest.raises(ValueError, match="same number of device masses"):
        flexible_plant([PHANTOM, one_mass], [HandParams(), HandParams()], 5e-4)


def test_friction_without_its_tables_is_rejected() -> None:
    with pytest.raises(ValueError, match="stick-slip tables"):
        ServoConfig(plant=flexible_plant(PHANTOM, None, 5e-4), ve=SpringDamperWall(),
                    servo_dt=5e-4, coulomb_friction=0.04)


def test_coupling_pc_uses_the_documented_margin_over_colgate_schenkel() -> None:
    config = ServoConfig(plant=kinematic_probe(1e-3), servo_dt=1e-3, pc="coupling",
                         ve=SpringDamperWall(stiffness=1000.0, damping=-2.0))
    assert config.law_parameter("colgate_schenkel_damping") == pytest.approx(
        1.5 * (1000.0 * 1e-3 / 2 + 2.0))
    wider = dataclasses.replace(config, law_options={"colgate_schenkel_margin": 3.0})
    assert wider.law_parameter("colgate_schenkel_damping") == pytest.approx(
        3.0 * (1000.0 * 1e-3 / 2 + 2.0))


@pytest.mark.parametrize(("pc", "reference"), [("model", "model_reference"),
                                               ("model-free", "model_free_reference")])
def test_reference_following_baselines_follow_their_own_reference(pc: str, reference: str
                                                                  ) -> None:
    # Each law's commanded force is Eqn. 5 against its own reference, sample by sample; the
    # two references differ on this rollout, so feeding one law the other's would show.
    from haptic_gym.sim.passivity import pc_reference_following

    out = rollout(make_scenario("wall-contact"), pc)
    expected = pc_reference_following(out["observed_energy"][:, 0], out[reference][:, 0],
                                      out["displacement"][:, 0])
    np.testing.assert_array_equal(out["pc_force"][:, 0], expected)
    assert np.any(out["model_reference"][:, 0] != out["model_free_reference"][:, 0])
    other = "model_free_reference" if reference == "model_reference" else "model_reference"
    wrong = pc_reference_following(out["observed_energy"][:, 0], out[other][:, 0],
                                   out["displacement"][:, 0])
    assert np.any(wrong != expected)


@pytest.mark.parametrize("pc", ["zero", "pc-limited"])
def test_zero_threshold_plugs_use_the_eqn3_prediction(pc: str) -> None:
    # The zero PC's force is -E_pred / dx with E_pred = E_obsv(k) + f_2(k) dx(k) (Eqn. 3), sample
    # by sample; without the f_2 dx term the forces differ on this rollout.
    from haptic_gym.sim.passivity import pc_damping_limited, pc_zero_threshold

    scenario = make_scenario("wall-contact")
    out = rollout(scenario, pc)
    energy, force = out["observed_energy"][:, 0], out["ve_force"][:, 0]
    dx = out["displacement"][:, 0]
    expected = pc_zero_threshold(energy, force, dx)
    blind = pc_zero_threshold(energy, np.zeros_like(force), dx)
    if pc == "pc-limited":
        cap = scenario.device.max_force * scenario.timing.servo_dt \
            / scenario.device.encoder_resolution
        expected = pc_damping_limited(expected, dx, scenario.timing.servo_dt, cap)
        blind = pc_damping_limited(blind, dx, scenario.timing.servo_dt, cap)
    np.testing.assert_array_equal(out["pc_force"][:, 0], expected)
    assert np.any(blind != expected)
