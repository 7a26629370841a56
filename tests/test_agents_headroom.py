"""The headroom report and the variants table read their numbers from the records they are
given: gap closed, per-band gaps, the targets' verdicts and the budget's checkpoint choice,
checked on small synthetic records whose answers are known."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents import headroom as report
from agents import variants

RANDOMIZED = report.RANDOMIZED


def _record(learned: list[float], informed: list[float] | None = None) -> dict:
    """Eight episodes of the randomised id: tuned at -10, hindsight at -2, ceiling at -1."""
    n = len(learned)
    rows = {"tuned-constant": [[-10.0] * n], "identify-then-damp": [[-6.0] * n],
            "reference": [learned], "hindsight-constant": [[-2.0] * n], "ceiling": [[-1.0] * n]}
    kinds = {"tuned-constant": "trivial", "identify-then-damp": "classical",
             "reference": "learned", "hindsight-constant": "reference", "ceiling": "reference"}
    if informed is not None:
        rows["informed"], kinds["informed"] = [informed], "informed"
    # Masses at the two ends of the hand's range: half the episodes in the lightest band.
    hands = [{"mass": 0.06 if i % 2 else 1.9, "stiffness": 300.0, "damping": 2.0}
             for i in range(n)]
    return {"protocol": "synthetic", "rows": {k: {RANDOMIZED: v} for k, v in rows.items()},
            "kinds": kinds, "hands": hands, "seeds": {RANDOMIZED: list(range(n))}}


def test_the_gap_closed_is_the_fraction_of_tuned_to_hindsight() -> None:
    record = _record([-6.0] * 8)  # halfway from -10 to -2
    summary = report.summarise(record, reps=50)
    closed = summary["scenarios"][RANDOMIZED]["iqm_gap_closed"]
    assert closed["reference"] == pytest.approx(0.5)
    assert closed["tuned-constant"] == pytest.approx(0.0)
    assert closed["hindsight-constant"] == pytest.approx(1.0)


def test_the_bands_are_the_mean_gap_to_the_ceiling_of_their_episodes() -> None:
    learned = [-3.0 if i % 2 else -7.0 for i in range(8)]  # light hands -3, heavy ones -7
    summary = report.summarise(_record(learned), reps=50)
    gaps = summary["bands"]["reference"]
    assert gaps[0] == pytest.approx(2.0) and gaps[-1] == pytest.approx(6.0)
    assert summary["band_counts"][0] == summary["band_counts"][-1] == 4
    assert gaps[1] is None and gaps[2] is None  # no episode in the middle bands


def test_the_targets_say_met_only_when_the_numbers_meet_them() -> None:
    met = report.targets(r := _record([-1.5] * 8, informed=[-1.2] * 8),
                         report.summarise(r, reps=50))
    missed = report.targets(r := _record([-11.0] * 8), report.summarise(r, reps=50))
    assert all(": met" in line for line in met[:5]), met
    assert "inference" in met[-1] and "optimisation" in met[-1]
    assert sum(": not met" in line for line in missed) == 4, missed
    assert "ceiling at or above the hindsight constant on every episode: met" in missed[4]


def _ship(folder: Path, seed: int, steps: list[int], returns: list[float]) -> None:
    run = folder / f"ppo-seed{seed}"
    run.mkdir(parents=True)
    (run / "agent.json").write_text(json.dumps(
        {"seed": seed, "algo": "ppo", "wall_time_s": 3600.0, "timesteps": steps[-1],
         "env_kwargs": {"history": 4}}))
    np.savez(run / "evaluations.npz", timesteps=np.array(steps),
             results=np.array(returns)[:, None] * np.ones((1, 3)))


def test_a_variant_s_score_is_its_best_checkpoint_within_the_budget(tmp_path: Path) -> None:
    _ship(tmp_path / "fast", 0, [100, 200, 300], [-50.0, -20.0, -5.0])
    _ship(tmp_path / "fast", 1, [100, 200, 300], [-40.0, -30.0, -1.0])
    _ship(tmp_path / "slow", 0, [100, 200, 300], [-10.0, -90.0, -90.0])
    text, record = variants.table(tmp_path, budget=200)
    assert record["variants"]["fast"]["best"] == [-20.0, -30.0]  # the 300-step ones not seen
    assert record["variants"]["slow"]["best"] == [-10.0]
    assert record["best"] == "slow" and "`slow`" in text
    with pytest.raises(ValueError, match="within 50 steps"):
        variants.table(tmp_path, budget=50)


def test_a_variants_table_names_its_id_and_refuses_mixed_ids(tmp_path: Path) -> None:
    _ship(tmp_path / "a", 0, [100, 200], [-5.0, -4.0])
    _ship(tmp_path / "b", 0, [100, 200], [-6.0, -3.0])
    meta = json.loads((tmp_path / "b/ppo-seed0/agent.json").read_text())
    (tmp_path / "b/ppo-seed0/agent.json").write_text(
        json.dumps({**meta, "env_id": "HapticGym/Randomized-v1"}))
    with pytest.raises(ValueError, match="several ids"):
        variants.table(tmp_path, budget=200)
    (tmp_path / "a/ppo-seed0/agent.json").write_text(
        json.dumps({**meta, "seed": 0, "env_id": "HapticGym/Randomized-v1"}))
    text, _ = variants.table(tmp_path, budget=200, command="the command")
    assert "`HapticGym/Randomized-v1`" in text and "(`the command`)" in text


def test_shipped_variants_are_rows_blind_or_informed_by_their_runs(tmp_path: Path) -> None:
    for variant, informed in (("plain", False), ("told", True)):
        for seed in (0, 1):
            run = tmp_path / variant / f"ppo-seed{seed}"
            run.mkdir(parents=True)
            (run / "agent.json").write_text(json.dumps(
                {"seed": seed, "env_kwargs": {"history": 4, "informed": informed}}))
    blind, told = report.shipped_variants(tmp_path)
    assert list(blind) == ["plain"] and list(told) == ["told"]
    assert [p.name for p in told["told"]] == ["ppo-seed0", "ppo-seed1"]
    (tmp_path / "plain" / "ppo-seed1" / "agent.json").write_text(json.dumps(
        {"seed": 1, "env_kwargs": {"informed": True}}))
    with pytest.raises(ValueError, match="mixes blind and informed"):
        report.shipped_variants(tmp_path)
