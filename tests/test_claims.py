"""The paper's claims as scenario tests over 20 randomised hands and devices.

Floors sit below the fractions measured by ``python -m baselines.evaluate --claims`` (see the
README) with room for the spread between seeds; they are not tuned to pass. Where the flexible
model does not reproduce a claim (C2-C4, C6 on the flexible preset), the tests assert the
physical mechanism that breaks it instead, against the rigid control device.
"""

from __future__ import annotations

import numpy as np
import pytest

from haptic_gym.claims import RIGID_PHANTOM, check_claims, randomized_batch, run_batch
from haptic_gym.metrics import energy_after_bounces
from haptic_gym.scenarios import make_scenario, rollout

SEEDS = range(20)


@pytest.fixture(scope="module")
def flexible_claims() -> dict[str, np.ndarray]:
    return check_claims(SEEDS)


@pytest.fixture(scope="module")
def rigid_claims() -> dict[str, np.ndarray]:
    return check_claims(SEEDS, RIGID_PHANTOM)


def test_c1_stiff_wall_without_pc_is_unstable(flexible_claims) -> None:
    assert flexible_claims["C1"].mean() >= 0.6


def test_c5_negative_damping_wall_loses_energy_bounce_after_bounce(flexible_claims) -> None:
    assert flexible_claims["C5"].mean() >= 0.95


def test_c5_nominal_values() -> None:
    active = make_scenario("active-wall")
    passive = make_scenario("active-wall", wall_damping=0.0)
    e_active = energy_after_bounces(rollout(active, "none"))
    e_passive = energy_after_bounces(rollout(passive, "none"))
    assert e_active.size == 3 and np.all(np.diff(e_active) < 0)
    # The probe's motion is the same each bounce, so B = -50 N s/m loses the same ~25 J each time.
    np.testing.assert_allclose(np.diff(e_active), e_active[0], rtol=0.02)
    assert np.all(np.abs(e_passive) < 0.02 * np.abs(e_active[-1]))


def test_c7_reference_following_displays_intended_release(flexible_claims) -> None:
    assert flexible_claims["C7"].mean() >= 0.75


def test_c2_and_c6_hold_on_the_rigid_control_device(rigid_claims) -> None:
    assert rigid_claims["C2"].mean() >= 0.5
    assert rigid_claims["C6"].mean() >= 0.5


def test_internal_mode_is_what_defeats_the_energy_pcs() -> None:
    """Same hands, encoder, saturation and wall: the PCs stabilise the rigid device far more
    often than the flexible one (the impulsive PC rings the ~200 Hz mode, Sec. III)."""
    flexible = run_batch(randomized_batch("wall-contact", SEEDS), ("zero", "model"))
    rigid = run_batch(randomized_batch("wall-contact", SEEDS, RIGID_PHANTOM), ("zero", "model"))
    for pc in ("zero", "model"):
        stable_flex = np.mean([m["stable"] for m in flexible[pc][1]])
        stable_rigid = np.mean([m["stable"] for m in rigid[pc][1]])
        assert stable_rigid >= stable_flex + 0.4, (pc, stable_flex, stable_rigid)


@pytest.mark.parametrize(("speed", "saturates"), [(0.28, True), (0.05, False)])
def test_impact_saturation_opens_a_deficit_the_model_pc_cannot_close(speed, saturates) -> None:
    """At 0.28 m/s the impact needs more than the 8.5 N the actuator has, so S = K x^2 / 2
    exceeds the energy actually delivered: W = E_obsv - S drops tens of mJ within 50 ms of
    contact, a deficit no PC force can remove (C3/C4 fail on the flexible preset)."""
    scenario = make_scenario("wall-contact", approach_speed=speed)
    out = rollout(scenario, "model")
    contact = out["in_contact"][:, 0].astype(bool)
    first = int(np.argmax(contact))
    window = slice(first, first + 100)
    deficit = out["observed_energy"][window, 0] - out["model_reference"][window, 0]
    saturated = np.abs(out["ve_force"][window, 0]).max() > scenario.device.max_force
    assert saturated == saturates
    if saturates:
        assert deficit.min() < -0.02
    else:
        assert deficit.min() > -1e-3
