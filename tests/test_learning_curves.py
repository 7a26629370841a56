"""The learning-curve readings: a curve's shape is judged against its seeds' spread, and the
curves' table reads each run's evaluations in servo ticks, cut to the shortest run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents import diagnose, figures


def _run(folder: Path, algo: str, seed: int, returns: list[float], repeat: int = 10,
         every: int = 100) -> Path:
    folder.mkdir(parents=True)
    (folder / "agent.json").write_text(json.dumps(
        {"algo": algo, "seed": seed, "servo_ticks_per_step": repeat}))
    steps = every * np.arange(1, len(returns) + 1)
    # evaluations.npz as SB3's EvalCallback writes it: results (evaluations, episodes).
    results = np.repeat(np.asarray(returns, float)[:, None], 4, axis=1)
    np.savez(folder / "evaluations.npz", timesteps=steps, results=results)
    return folder


def test_a_curve_falling_after_its_peak_by_more_than_the_seeds_spread_peaks_then_falls() -> None:
    falls = np.array([[-300, -100, -200], [-310, -110, -210], [-290, -90, -190]], float)
    assert diagnose.curve_shape(falls) == "peaks, then falls"
    rises = np.array([[-300, -200, -100], [-310, -210, -110], [-290, -190, -90]], float)
    assert diagnose.curve_shape(rises) == "rises"
    # Moves smaller than the seeds' spread are neither.
    flat = np.array([[-100, -120, -105], [-200, -180, -190], [-150, -160, -140]], float)
    assert diagnose.curve_shape(flat) == "flat"


def test_the_curves_table_reads_servo_ticks_and_cuts_runs_to_the_shortest(tmp_path,
                                                                          monkeypatch) -> None:
    runs = [_run(tmp_path / "a", "ppo", 0, [-300, -150, -120, -200]),
            _run(tmp_path / "b", "ppo", 1, [-280, -130, -100]),
            _run(tmp_path / "c", "sac", 0, [-250, -240], repeat=1)]
    data = figures.curve_data(runs)
    assert data["ppo"]["returns"].shape == (2, 3)  # seed 0's fourth evaluation is cut
    np.testing.assert_array_equal(data["ppo"]["ticks"], [1000, 2000, 3000])
    np.testing.assert_array_equal(data["sac"]["ticks"], [100, 200])
    monkeypatch.setattr(diagnose, "reference_lines", lambda episodes=32: {
        "tuned_constant": {"action": -0.1, "mean_return": -194.0}, "hindsight_constant": -58.0})
    table = figures.curves_markdown(runs)
    ppo = next(line for line in table.splitlines() if line.startswith("| ppo"))
    cells = [c.strip() for c in ppo.strip("|").split("|")]
    assert cells[1] == "2" and cells[2] == "3,000"
    assert cells[3] == "-290 ± 10" and cells[5] == "-110 ± 10"
    assert cells[4].startswith("-110 ± 10 (at 3,000)") and cells[6] == "0"
    assert cells[8] == "rises"
    assert "-194 (action -0.1)" in table and "-58" in table
