"""The sampled-data loop: saturation, delay, quantisation and batching (foundation issue)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from haptic_gym.params import PHANTOM, HandParams
from haptic_gym.physics import flexible_plant, kinematic_probe
from haptic_gym.scenarios import make_scenario, randomize, rollout
from haptic_gym.servo import ServoConfig, initial_state, saturate, step
from haptic_gym.virtual_env import SpringDamperWall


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


def test_observer_counts_applied_force_times_encoder_displacement() -> None:
    recs = _drive(_probe_config(delay_steps=2, max_force=1.5), np.linspace(-0.3, 0.3, 40))
    energy = 0.0
    for prev, rec in itertools.pairwise(recs):
        energy += prev["applied_force"][0] * rec["displacement"][0]
        assert rec["observed_energy"][0] == pytest.approx(energy, abs=1e-15)


def test_encoder_quantises_the_actuator_position() -> None:
    scenario = make_scenario("wall-contact")
    out = rollout(scenario, "none")
    res = scenario.device.encoder_resolution
    counts = out["position"] / res
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    true_x = out["plant"][:, 0, 0]
    assert np.all(np.abs(out["position"][:, 0] - true_x) <= res / 2 + 1e-12)


@pytest.mark.parametrize("pc", ["none", "zero", "model", "model-free", "coupling"])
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


def test_coulomb_friction_opposes_motion_and_removes_energy() -> None:
    """The sampled friction option: a free device coasting at 0.2 m/s slows down faster with
    0.04 N of backdrive friction than without, and never reverses because of it."""
    from haptic_gym.physics import mechanical_energy
    from haptic_gym.virtual_env import SpringDamperWall

    energies = []
    for friction in (0.0, 0.04):
        device = dataclasses.replace(PHANTOM, coulomb_friction=friction)
        config = ServoConfig(plant=flexible_plant(device, None, 5e-4),
                             ve=SpringDamperWall(wall_position=-1.0), servo_dt=5e-4,
                             encoder_resolution=device.encoder_resolution,
                             coulomb_friction=friction)
        state = initial_state(config, np.array([[0.0, 0.0, 0.2, 0.2, 0.0]]))
        for _ in range(400):
            state, _ = step(config, state, np.zeros(1))
            assert state.plant[0, 2] > -1e-3  # friction never drives it backwards
        energies.append(mechanical_energy(state.plant, device, None)[0])
    assert energies[1] < 0.8 * energies[0]
