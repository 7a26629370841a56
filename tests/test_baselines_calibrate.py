"""The PHANToM preset is the calibration's result, and the calibration's pieces do what they
say (python -m baselines.calibrate itself takes minutes: it is not run here)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from baselines.calibrate import BOUNDS, TERMS, device_from, evaluate_devices
from haptic_gym.sim.params import NOMINAL_HAND, PHANTOM, PHANTOM_TIMING
from haptic_gym.sim.plant import internal_mode_frequency
from haptic_gym.tasks.contact.scenarios import make_scenario

RECORD = Path(__file__).resolve().parents[1] / "baselines" / "results" / "calibration.json"


def test_the_preset_is_the_calibrated_device() -> None:
    chosen = json.loads(RECORD.read_text())["chosen"]
    for name in ("masses", "link_stiffnesses", "link_dampings", "ground_dampings"):
        np.testing.assert_allclose(getattr(PHANTOM, name), chosen[name], rtol=1e-12)
    assert PHANTOM.coulomb_friction == pytest.approx(chosen["coulomb_friction"], rel=1e-12)
    assert PHANTOM_TIMING.delay_steps == chosen["delay_steps"]
    for name in ("wall-contact", "resetting", "active-display"):
        assert make_scenario(name).timing == PHANTOM_TIMING
    assert internal_mode_frequency(PHANTOM, NOMINAL_HAND) == pytest.approx(
        chosen["mode_frequency_hz"], rel=1e-9)


def test_the_calibrated_parameters_lie_within_their_stated_bounds() -> None:
    record = json.loads(RECORD.read_text())
    best = min(record["runs"], key=lambda r: r["objective"])
    for value, (name, bound) in zip(best["vector"], record["bounds"].items(), strict=True):
        assert bound["low"] <= value <= bound["high"], name
    assert PHANTOM.total_mass < 0.075  # the datasheet's apparent tip mass


def test_device_from_maps_each_parameter_where_it_says() -> None:
    device = device_from([0.06, 0.25, 4.0, 0.0, 0.1, 0.05])
    np.testing.assert_allclose(device.masses, (0.015, 0.045))
    assert device.link_stiffnesses == (1e4,) and device.link_dampings == (1.0,)
    assert device.ground_dampings[0] == 0.1 and device.coulomb_friction == 0.05
    assert len(BOUNDS) == 6


def test_objective_terms_are_fractions_and_score_a_known_failure() -> None:
    # A device with heavy physical damping: without a PC the contact does not go unstable,
    # so the Fig. 2 target must be missed on every seed.
    damped = device_from([0.06, 0.3, 4.4, 0.0, 0.3, 0.08])
    result = evaluate_devices([damped], delay_steps=0, seeds=(1000, 1001))[0]
    for term in TERMS:
        assert 0.0 <= result[term] <= 1.0, term
    assert result["objective"] == pytest.approx(sum(result[t] for t in TERMS))
    assert result["fraction_fig2"] == 0.0 and result["fig2_no_pc_unstable"] == 1.0


def test_devices_at_several_delays_score_as_they_do_one_delay_at_a_time() -> None:
    # One batch per delay: mixing delays in one call changes no device's terms.
    devices = [PHANTOM, device_from([0.06, 0.3, 4.4, 0.0, 0.3, 0.08])]
    mixed = evaluate_devices(devices, [0.5, 1.0], seeds=(1000,))
    apart = [evaluate_devices([devices[0]], 0.5, seeds=(1000,))[0],
             evaluate_devices([devices[1]], 1, seeds=(1000,))[0]]
    assert mixed == apart


@pytest.mark.parametrize("flag", ["--continuous-delay", "--delay-profile", "--predictions"])
def test_the_delay_searches_never_overwrite_the_preset_s_record(flag: str, capsys) -> None:
    from baselines.calibrate import main

    before = RECORD.read_bytes()
    assert main([flag]) == 2
    assert "records of their own" in capsys.readouterr().err
    assert RECORD.read_bytes() == before


def test_the_identifications_are_the_records_and_the_preset_is_the_one_at_delay_1() -> None:
    from baselines.calibrate import identifications
    from haptic_gym.sim.params import RIGID_PHANTOM, rigid_counterpart

    found = identifications(RECORD, RECORD.parent / "calibration_delay.json")
    assert [delay for _, _, delay, _ in found] == sorted(delay for _, _, delay, _ in found)
    by_delay = {delay: (device, objective) for _, device, delay, objective in found}
    assert set(by_delay) >= {0.0, 1.0} and len(by_delay) == 3
    device, objective = by_delay[1.0]
    assert device == PHANTOM and rigid_counterpart(device) == RIGID_PHANTOM
    assert PHANTOM_TIMING.with_delay(1.0) == PHANTOM_TIMING
    assert objective == json.loads(RECORD.read_text())["chosen"]["objective"]


def test_the_predictions_table_puts_targets_predictions_and_the_probe_apart() -> None:
    from baselines.calibrate import CLAIM_ORDER, predictions_summary

    claims = {c: i / 10 for i, c in enumerate(CLAIM_ORDER)}
    record = {"seeds": [0, 1], "claim_order": list(CLAIM_ORDER), "rows": [
        {"identification": "identified at delay 1", "delay_samples": 1.0, "objective": 0.5,
         "device": "flexible", "observer": "commanded", "claims": claims}]}
    text = predictions_summary(record)
    header = next(line for line in text.splitlines() if line.startswith("| identification"))
    assert header.index("C2 (cal.)") < header.index("C3 (pred.)") < header.index("C7 (pred.)") \
        < header.index("C5 (free)")
    assert "| identified at delay 1 (0.500) | 1.000 | flexible, commanded | 0.00 | 0.10 |" in text
