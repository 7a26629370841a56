"""Choose the shipped reference agent among training runs on the validation split alone.

    python -m agents.select RUN [RUN ...] --out agents/reference [--ship agents/runs]

Every run's ``agent.json`` records the mean validation return of its selected checkpoint
(``agents.train`` evaluates all its checkpoints on the same validation episodes); the run
with the highest is copied to ``--out`` with ``selection.json`` listing every candidate. The
held-out test split plays no part. ``--ship DIR`` also writes every run to
``DIR/{algo}-seed{seed}/`` for ``agents.report``: its ``agent.json``, its validation log and the
NumPy export of its selected checkpoint (``policy_numpy.npz``, the observation statistics
built in; the report runs that export), not the SB3 archive (a SAC archive with its critics
and optimiser states is 3 MB) nor the TensorBoard logs. A recurrent policy (``ppo_lstm``),
whose LSTM state the NumPy export does not express, ships its selected checkpoint's SB3
archive and observation statistics instead (``model.zip``, ``obs_normalization.npz``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.export import export_agent
from agents.policy import load_agent
from agents.report import NOT_EXPORTABLE

__all__ = ["RUN_FILES", "SHIPPED_FILES", "select_reference", "ship_runs"]

#: The files of the reference, copied whole.
RUN_FILES = ("model.zip", "obs_normalization.npz", "agent.json", "evaluations.npz")

#: The files of a shipped run besides its NumPy export.
SHIPPED_FILES = ("agent.json", "evaluations.npz")


def _validation_return(run: Path) -> float:
    meta = json.loads((run / "agent.json").read_text())
    chosen = meta.get("selected")
    if not chosen or chosen.get("split") != "validation":
        raise ValueError(f"{run} has no checkpoint selected on the validation split")
    return float(chosen["mean_return"])


def ship_runs(runs: Sequence[Path], folder: Path) -> list[Path]:
    """Write each run's :data:`SHIPPED_FILES` and the NumPy export of its selected checkpoint
    to ``folder/{algo}-seed{seed}/`` (for an algorithm the export does not express, the
    checkpoint's ``model.zip`` and ``obs_normalization.npz``); returns the copies.

    Raises:
        ValueError: when two runs share an algorithm and seed.
    """
    shipped = []
    for run in runs:
        meta = json.loads((run / "agent.json").read_text())
        target = folder / f"{meta['algo']}-seed{meta['seed']}"
        if target in shipped:
            raise ValueError(f"two runs are {target.name}")
        target.mkdir(parents=True, exist_ok=True)
        for name in SHIPPED_FILES:
            if (run / name).is_file():
                shutil.copy2(run / name, target / name)
        if meta["algo"] in NOT_EXPORTABLE:
            shutil.copy2(run / "model.zip", target / "model.zip")
            if (run / "obs_normalization.npz").is_file():  # a run trained unnormalised has none
                shutil.copy2(run / "obs_normalization.npz", target / "obs_normalization.npz")
        else:
            export_agent(load_agent(run)).save(target / "policy_numpy.npz")
        shipped.append(target)
    return shipped


def select_reference(runs: Sequence[Path], out: Path) -> dict[str, Any]:
    """Copy the run with the best validation return to ``out``; returns ``selection.json``.

    Raises:
        ValueError: on no runs, or a run without a validation selection.
    """
    if not runs:
        raise ValueError("no runs to choose from")
    scores = {str(run): _validation_return(run) for run in runs}
    best = max(scores, key=scores.get)
    out.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        if (Path(best) / name).is_file():
            shutil.copy2(Path(best) / name, out / name)
    selection = {"chosen": best, "by": "mean return on the validation split",
                 "candidates": scores}
    (out / "selection.json").write_text(json.dumps(selection, indent=1) + "\n")
    return selection


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.select", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--ship", type=Path, help="also copy every run here")
    args = parser.parse_args(argv)
    try:
        for run in args.runs:
            if not (run / "agent.json").is_file():
                raise ValueError(f"{run} is not a run folder (no agent.json)")
        if args.ship:
            for path in ship_runs(args.runs, args.ship):
                print(path)
        selection = select_reference(args.runs, args.out)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(selection, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
