"""The training comparison reads runs as ``agents.train`` writes them: curves at equal
decisions over seeds, the end of training apart, runs evaluated elsewhere refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tools import bench_training


def _run(folder: Path, steps: list[int], returns: list[float], selected: float,
         wall: float, n_envs: int) -> Path:
    folder.mkdir(parents=True)
    results = np.repeat(np.array(returns)[:, None], 32, axis=1)
    results[:, 0] += 1.0  # the curve is the mean over the 32 episodes
    results[:, 1] -= 1.0
    np.savez(folder / "evaluations.npz", timesteps=np.array(steps), results=results)
    (folder / "agent.json").write_text(json.dumps(
        {"selected": {"mean_return": selected}, "wall_time_s": wall, "n_envs": n_envs}))
    return folder


REFERENCES = {"tuned-constant": [-4.0, -2.0, -3.0, -100.0], "tuned_action": -0.1,
              "hindsight-constant": [-1.0, -1.0, -2.0, -50.0]}


@pytest.fixture(autouse=True)
def _no_simulation(monkeypatch):
    # The trivial policies' episodes are the simulator's; here, worked numbers.
    monkeypatch.setattr(bench_training, "_validation_references", lambda: REFERENCES)


def test_curves_are_compared_at_equal_decisions(tmp_path) -> None:
    a = [_run(tmp_path / "a" / f"s{i}", [99_968, 199_936, 204_800], [-3.0 - i, -2.0, -1.0],
              -1.0 - i, 10.0 * (i + 1), 64) for i in range(2)]
    b = [_run(tmp_path / "b" / "s0", [100_000, 200_000, 204_800], [-5.0, -4.0, -4.5], -4.0,
              50.0, 8)]
    result = bench_training.compare_runs({"A": a, "B": b})
    assert result["A"]["decisions"] == [100_000, 200_000, -1]  # the end of training apart
    text = bench_training.compare_report(result, "the command")
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert rows[1] == "| 100,000 | -3.5 ± 0.5 | -5.0 ± 0.0 |"
    assert rows[3] == "| end of training | -1.0 ± 0.0 | -4.5 ± 0.0 |"
    assert rows[4] == "| selected (best evaluation) | -1.5 ± 0.5 | -4.0 ± 0.0 |"
    # Each seed's selected evaluation is its best (A: the last, -1; B: the second, -4): its 32
    # episodes are that value, one of them 1 above and one 1 below, so their IQM is it.
    assert rows[5] == "| selected, IQM of its 32 episodes (mean over seeds) | -1.0 | -4.0 |"
    assert rows[6] == "| wall time per run [s] | 15 (64 envs) | 50 (8 envs) |"
    assert "`the command`" in text
    # The trivial policies on the same episodes, by mean and IQM (of four: the middle two).
    assert "(action -0.1, chosen on these very episodes) -27.2 (IQM -3.5)" in text
    assert "an oracle, -13.5 (IQM -1.5)" in text


def test_runs_evaluated_at_other_decisions_are_refused(tmp_path, capsys) -> None:
    a = _run(tmp_path / "a" / "s0", [100_000, 200_000], [-2.0, -1.0], -1.0, 1.0, 8)
    b = _run(tmp_path / "a" / "s1", [50_000, 100_000], [-2.0, -1.0], -1.0, 1.0, 8)
    with pytest.raises(ValueError, match="other decisions"):
        bench_training.compare_runs({"A": [a, b]})
    assert bench_training.main(["--compare-runs", f"A={tmp_path}/nothing/*"]) == 2
    assert "LABEL=GLOB" in capsys.readouterr().err


def test_recurrent_ppo_s_two_policies_run_the_same_setup_and_are_compared_in_one_run() -> None:
    """The two RecurrentPPO rows differ in their policy alone, and their ratio is read from the
    same condition of the same run."""
    rows = [s for s in bench_training.setups(65_536) if s.get("algo") == "ppo_lstm"]
    assert [r["overrides"]["policy"] for r in rows] == list(bench_training.RECURRENT_SETUPS)
    strip = [{k: v for k, v in r.items() if k not in ("label", "overrides")} for r in rows]
    assert strip[0] == strip[1]
    stepwise, whole = bench_training.RECURRENT_SETUPS.values()

    def condition(slow: float, fast: float) -> dict:
        return {"training": [{"label": stepwise, "after": {"decisions_per_second": slow}},
                             {"label": whole, "after": {"decisions_per_second": fast}}]}

    result = {"conditions": {"quiet": condition(500.0, 4000.0),
                             "loaded": condition(300.0, 1500.0)}}
    assert bench_training.recurrent_ratios(result) == {"quiet": 8.0, "loaded": 5.0}
