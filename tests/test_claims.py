"""The paper's claims as scenario tests over 20 randomised hands and devices.

Floors sit below the fractions the main job measures on the calibrated preset (the README's headline
claims table) with room for the spread between seeds; they are not tuned to pass. C1 and C2 were
calibration targets; C3, C4, C6 and C7 are predictions. Where a prediction fails on most seeds
(C3, C4), the tests assert the part of it that holds and the mechanism that breaks the rest.
"""

from __future__ import annotations

import numpy as np
import pytest

from haptic_gym.tasks.contact.claims import (
    RIGID_PHANTOM,
    check_claims,
    randomized_batch,
    run_batch,
    settled,
)
from haptic_gym.tasks.contact.metrics import energy_after_bounces
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import make_scenario

SEEDS = range(20)


@pytest.fixture(scope="module")
def flexible_claims() -> dict[str, np.ndarray]:
    return check_claims(SEEDS)


@pytest.fixture(scope="module")
def rigid_claims() -> dict[str, np.ndarray]:
    return check_claims(SEEDS, RIGID_PHANTOM)


def test_c1_stiff_wall_without_pc_is_unstable(flexible_claims) -> None:
    assert flexible_claims["C1"].mean() >= 0.4


def test_c2_zero_pc_settles_the_flexible_device_with_impulses(flexible_claims) -> None:
    assert flexible_claims["C2"].mean() >= 0.5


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
    assert rigid_claims["C6"].mean() >= 0.3


def test_c6_resetting_is_solved_on_some_hands_of_the_flexible_device(flexible_claims) -> None:
    assert flexible_claims["C6"].mean() >= 0.15


def test_c3_in_part_reference_following_rings_the_mode_less_with_a_smaller_peak() -> None:
    """The part of C3 that holds on the calibrated preset: over the seeds where both settle,
    the model PC's peak force and internal-mode excitation are below the zero PC's on most
    hands (the paper's Sec. III / Fig. 9 mechanism). Its impulse is not below half the zero
    PC's (the C3 conjunction), which is why C3 fails on most seeds."""
    runs = run_batch(randomized_batch("wall-contact", SEEDS), ("zero", "model"))
    zero, model = runs["zero"][1], runs["model"][1]
    both = [i for i in range(len(zero)) if settled(zero[i]) and settled(model[i])]
    assert len(both) >= 8
    peak = np.mean([model[i]["pc_peak_force"] < zero[i]["pc_peak_force"] for i in both])
    mode = np.mean([model[i]["mode_excitation"] < zero[i]["mode_excitation"] for i in both])
    half_impulse = np.mean([model[i]["pc_impulse"] < 0.5 * zero[i]["pc_impulse"]
                            for i in both])
    assert peak >= 0.6 and mode >= 0.6
    assert half_impulse <= 0.5


@pytest.mark.parametrize("observer", ["commanded", "delivered"])
def test_saturation_at_impact_opens_no_deficit_when_observer_and_reference_share_a_port(
        observer: str) -> None:
    """At 0.28 m/s the impact asks for more than the actuator's 8.5 N. With the PO and the
    model reference at one port (the network's output against S = K x^2 / 2, or the delivered
    force against the saturated spring's energy) W = E_obsv - S stays within a few encoder
    counts' worth of energy over the first 50 ms of contact. A delivered PO against the
    unsaturated S (the choice this benchmark once made) loses tens of mJ there, a deficit no PC
    force can remove: computed here from the same rollout to show what the shared port avoids."""
    scenario = make_scenario("wall-contact")
    out = rollout(scenario, "model", observer=observer)
    contact = out["in_contact"][:, 0].astype(bool)
    first = int(np.argmax(contact))
    window = slice(first, first + 100)
    assert np.abs(out["ve_force"][window, 0]).max() > scenario.device.max_force  # it saturates
    deficit = out["observed_energy"][window, 0] - out["model_reference"][window, 0]
    assert deficit.min() > -1e-3
    # The mixed ports: the delivered force's energy against the unsaturated spring's.
    delivered = np.concatenate([[0.0], np.cumsum(out["applied_force"][:-1, 0]
                                                 * out["displacement"][1:, 0])])
    spring = 0.5 * 5000.0 * np.minimum(out["position"][:, 0], 0.0) ** 2
    assert (delivered - spring)[window].min() < -0.01
