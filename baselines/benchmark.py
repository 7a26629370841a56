"""The main job: the baseline table, the claims and the figures, regenerated in one command.

    python -m baselines.benchmark [--seeds N] [--out DIR]

Writes ``DIR/baselines.md`` (the tables the README shows), ``DIR/baselines.json`` (one record
per scenario, controller and seed), ``DIR/claims.json`` and ``DIR/figures/*.png``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from baselines.evaluate import (
    claims_table,
    evaluate,
    markdown_table,
    returns_table,
    summarize,
    write_json,
)
from baselines.figures import make_figures
from haptic_gym.claims import RIGID_PHANTOM, check_claims
from haptic_gym.metrics import energy_after_bounces
from haptic_gym.passivity import PC_NAMES
from haptic_gym.reporting import replace_block
from haptic_gym.scenarios import SCENARIO_NAMES, make_scenario, rollout


def bounce_report() -> str:
    """PO after each bounce of the nominal Fig. 7 probe, B = -50 and B = 0 N s/m (claim C5)."""
    lines = []
    for damping in (-50.0, 0.0):
        energies = energy_after_bounces(rollout(make_scenario("active-wall",
                                                              wall_damping=damping), "none"))
        values = ", ".join(f"{e:.3f}" for e in energies)
        lines.append(f"- B = {damping:g} N s/m: E_obsv after each bounce = {values} J")
    return "\n".join(lines)


def pc_ratio_report(records: Sequence[dict]) -> str:
    """Claims C3/C4 in numbers: reference-following PC output relative to the zero PC's, per
    seed on ``wall-contact`` (median and range over seeds)."""
    by = {(r["controller"], r["seed"]): r for r in records if r["scenario"] == "wall-contact"}
    seeds = sorted({seed for _, seed in by})
    lines = []
    for pc in ("model", "model-free"):
        for metric in ("pc_peak_force", "pc_impulse"):
            ratios = np.array([by[(pc, s)][metric] / by[("zero", s)][metric] for s in seeds
                               if by[("zero", s)][metric] > 0])
            if ratios.size:
                lines.append(f"- {pc} / zero, {metric}: median {np.median(ratios):.2f} "
                             f"(range {ratios.min():.2f}-{ratios.max():.2f}, {ratios.size} seeds;"
                             f" the paper: well below 1)")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.benchmark", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20, help="randomised seeds 0..N-1")
    parser.add_argument("--out", type=Path, default=Path("baselines/results"))
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--readme", type=Path, default=None,
                        help="also replace the block between the benchmark markers of this file")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        print("error: --seeds must be >= 1", file=sys.stderr)
        return 2
    seeds = list(range(args.seeds))
    records = evaluate(SCENARIO_NAMES, PC_NAMES, seeds, show_progress=not args.no_progress)
    rigid_records = evaluate(["wall-contact"], PC_NAMES, seeds, show_progress=False,
                             device=RIGID_PHANTOM)
    flexible = {k: float(v.mean()) for k, v in check_claims(seeds).items()}
    rigid = {k: float(v.mean()) for k, v in check_claims(seeds, RIGID_PHANTOM).items()}
    text = "\n\n".join([
        f"### Baselines over {len(seeds)} randomised hands and devices (mean ± std)",
        markdown_table(summarize(records)),
        "### Wall contact on the rigid control device (same 70 g, encoder, saturation, hands)",
        markdown_table(summarize(rigid_records)),
        "### Claims on the flexible PHANToM preset",
        claims_table(flexible, len(seeds)),
        "### Claims on the rigid control device (same apparent mass, encoder, saturation)",
        claims_table(rigid, len(seeds)),
        "### PC output of reference following relative to the zero PC (claims C3, C4)",
        pc_ratio_report(records),
        "### Fig. 7 probe, nominal wall (claim C5)",
        bounce_report(),
    ])
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "baselines.md").write_text(text + "\n")
    write_json(args.out / "baselines.json", records)
    write_json(args.out / "claims.json", {"seeds": len(seeds), "flexible": flexible,
                                          "rigid": rigid})
    for path in make_figures(args.out / "figures"):
        print(path)
    returns = returns_table() + "\n\n" + returns_table(device="rigid")
    print(returns)
    (args.out / "returns.md").write_text(returns + "\n")
    if args.readme is not None:
        replace_block(args.readme, "benchmark", text)
        replace_block(args.readme, "returns", returns)
    return 0



if __name__ == "__main__":
    sys.exit(main())
