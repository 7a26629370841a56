"""The main job: the baseline table, the claims and the figures, regenerated in one command.

    python -m baselines.benchmark [--seeds N] [--out DIR]

Writes ``DIR/baselines.md`` (the tables the README shows), ``DIR/baselines.json`` (one record
per scenario, controller and seed), ``DIR/claims.json`` and ``DIR/figures/*.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import scipy.stats

from baselines.evaluate import (
    claims_table,
    evaluate,
    markdown_table,
    returns_table,
    summarize,
    write_json,
)
from baselines.figures import make_figures
from baselines.reporting import replace_block
from haptic_gym.sim.laws import pc_names
from haptic_gym.sim.tick import OBSERVER_PORTS
from haptic_gym.tasks.contact.claims import RIGID_PHANTOM, check_claims_and_parts
from haptic_gym.tasks.contact.metrics import energy_after_bounces
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import SCENARIO_NAMES, make_scenario


def bounce_report() -> str:
    """PO after each bounce of the nominal Fig. 7 probe, B = -50 and B = 0 N s/m (claim C5)."""
    lines = []
    for damping in (-50.0, 0.0):
        energies = energy_after_bounces(rollout(make_scenario("active-wall",
                                                              wall_damping=damping), "none"))
        values = ", ".join(f"{e:.3f}" for e in energies)
        lines.append(f"- B = {damping:g} N s/m: E_obsv after each bounce = {values} J")
    return "\n".join(lines)


def law_rows(tables: dict[str, Sequence[dict]]) -> dict[str, str]:
    """Each law's lines of the summary tables (``{setting: summarize(...)}``), one Markdown table
    per law with the setting as its first column: the rows of the baselines page's sections."""
    by_law: dict[str, list[dict]] = {}
    for setting, rows in tables.items():
        for row in rows:
            by_law.setdefault(row["controller"], []).append({**row, "setting": setting})
    return {law: markdown_table(rows, group_keys=("setting", "scenario"))
            for law, rows in by_law.items()}


def headline(claims: dict[str, dict[str, float]], seeds: int) -> str:
    """The README's headline: the claims table, with the command that wrote it."""
    return (f"The paper's claims on {seeds} randomised hands and devices, both devices and both "
            "observer ports (fractions of seeds on which each holds; written by `python -m "
            "baselines.benchmark --readme README.md`; every table: the docs' results page):\n\n"
            + claims_table(claims, seeds))


def pc_ratio_report(records: Sequence[dict]) -> str:
    """Claims C3/C4 in numbers: reference-following PC output relative to the zero PC's, per
    seed on ``wall-contact``: the median over seeds with a 95% bootstrap interval (10,000
    resamples of the seeds, percentile method), and the range."""
    by = {(r["controller"], r["seed"]): r for r in records if r["scenario"] == "wall-contact"}
    seeds = sorted({seed for _, seed in by})
    lines = []
    for pc in ("model", "model-free"):
        for metric in ("pc_peak_force", "pc_impulse", "mode_excitation"):
            ratios = np.array([by[(pc, s)][metric] / by[("zero", s)][metric] for s in seeds
                               if by[("zero", s)][metric] > 0])
            if ratios.size < 2:
                continue
            ci = scipy.stats.bootstrap((ratios,), np.median, n_resamples=10_000,
                                       method="percentile", random_state=0).confidence_interval
            lines.append(f"- {pc} / zero, {metric}: median {np.median(ratios):.2f} "
                         f"(95% CI {ci.low:.2f}-{ci.high:.2f}; range {ratios.min():.2f}-"
                         f"{ratios.max():.2f}; {ratios.size} seeds; the paper: well below 1)")
    return "\n".join(lines)


def claim_parts_report(parts: dict[str, dict[str, np.ndarray]]) -> str:
    """The fraction of seeds on which each part of the wall-contact claims C1-C4 holds (a claim
    is their conjunction; :func:`haptic_gym.tasks.contact.claims.check_claims_and_parts`)."""
    lines = ["| claim | part | fraction of seeds |", "|---|---|---|"]
    for claim, named in parts.items():
        for name, holds in named.items():
            lines.append(f"| {claim} | {name} | {holds.mean():.2f} |")
    return "\n".join(lines)


def all_unstable_report(records: Sequence[dict]) -> str:
    """Seeds of the wall contact on which every baseline ends ``unstable``, per device (the
    observer at the network's port)."""
    lines = []
    for device in ("flexible", "rigid"):
        by_seed: dict[int, list[str]] = {}
        for r in records:
            if (r["scenario"] == "wall-contact" and r.get("device", "flexible") == device
                    and r.get("observer", "commanded") == "commanded"):
                by_seed.setdefault(r["seed"], []).append(r["stability"])
        seeds = sorted(s for s, classes in by_seed.items()
                       if all(c == "unstable" for c in classes))
        lines.append(f"- {device} device: seeds {seeds or 'none'} of {len(by_seed)}")
    return "Wall-contact seeds on which every baseline ends `unstable`:\n" + "\n".join(lines)


def calibration_report(path: Path, flexible: dict[str, float]) -> str:
    """The calibration targets on the calibration seeds beside the same claims on the
    evaluation seeds (from ``python -m baselines.calibrate``'s JSON)."""
    if not path.exists():
        return f"(no calibration record at {path})"
    record = json.loads(path.read_text())
    chosen = record["chosen"]
    seeds = record["calibration_seeds"]
    rows = [
        ("Fig. 2: no PC unstable, PO negative (C1)", chosen["fraction_fig2"], flexible["C1"]),
        ("Figs. 3, 6: zero PC not unstable at the end, impulsive (C2)",
         min(chosen["fraction_fig3_end"], chosen["fraction_fig6"]), flexible["C2"]),
        ("Fig. 3: zero PC not unstable at the end", chosen["fraction_fig3_end"], None),
        ("Fig. 3: zero PC vibrates in the first 0.5 s", chosen["fraction_fig3_transient"],
         None),
        ("Fig. 6: zero PC peak >= half the actuator limit", chosen["fraction_fig6"], None),
    ]
    lines = [f"Calibration (`python -m baselines.calibrate`): {len(seeds)} calibration seeds "
             f"({seeds[0]}-{seeds[-1]}), disjoint from the evaluation seeds; objective "
             f"{chosen['objective']:.3f} (0: every target met on every seed); internal mode "
             f"{chosen['mode_frequency_hz']:.1f} Hz with the nominal hand (target 200 Hz).", "",
             "| target | calibration seeds | evaluation seeds |", "|---|---|---|"]
    for label, calib, evaluation in rows:
        shown = "-" if evaluation is None else f"{evaluation:.2f}"
        lines.append(f"| {label} | {calib:.2f} | {shown} |")
    lines.append("")
    lines.append("(C2 on the calibration seeds is bounded by the smaller of its two parts; the "
                 "search does not score the conjunction.)")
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
    records = evaluate(SCENARIO_NAMES, pc_names(), seeds, show_progress=not args.no_progress)
    delivered_records = evaluate(["wall-contact", "resetting"], pc_names(), seeds,
                                 show_progress=False, observer="delivered")
    rigid_records = evaluate(["wall-contact"], pc_names(), seeds, show_progress=False,
                             device=RIGID_PHANTOM)
    claims: dict[str, dict[str, float]] = {}
    parts: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for device_name, device in (("flexible", None), ("rigid", RIGID_PHANTOM)):
        for observer in OBSERVER_PORTS:
            key = f"{device_name}, {observer}"
            result, parts[key] = check_claims_and_parts(seeds, device, observer)
            claims[key] = {k: float(v.mean()) for k, v in result.items()}
    # One summary per setting: the tables of the results page and each law's rows.
    summaries = {"flexible, commanded": summarize(records),
                 "flexible, delivered": summarize(delivered_records),
                 "rigid, commanded": summarize(rigid_records)}
    text = "\n\n".join([
        f"### Baselines over {len(seeds)} randomised hands and devices (mean ± std)",
        "Stability classes as fractions of seeds; the observer at the network's port (the "
        "paper's).",
        markdown_table(summaries["flexible, commanded"]),
        "### The observer at the delivered (saturated) force",
        markdown_table(summaries["flexible, delivered"]),
        "### Wall contact on the rigid control device (same tip mass, encoder, saturation, "
        "friction, hands)",
        markdown_table(summaries["rigid, commanded"]),
        "### Claims: both devices, both observer ports",
        claims_table(claims, len(seeds)),
        "Parts of the wall-contact claims, flexible device, observer at the network's port:",
        claim_parts_report(parts["flexible, commanded"]),
        "### Calibration targets and the same claims on the evaluation seeds",
        calibration_report(args.out / "calibration.json", claims["flexible, commanded"]),
        "### PC output of reference following relative to the zero PC (claims C3, C4)",
        pc_ratio_report(records),
        "### Fig. 7 probe, nominal wall (claim C5)",
        bounce_report(),
        "### Seeds no baseline holds",
        all_unstable_report(records + [{**r, "device": "rigid"} for r in rigid_records]),
    ])
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "baselines.md").write_text(text + "\n")
    write_json(args.out / "baselines.json", records + [
        {**r, "observer": "delivered"} for r in delivered_records] + [
        {**r, "device": "rigid"} for r in rigid_records])
    write_json(args.out / "claims.json", {"seeds": len(seeds), "claims": claims})
    for path in make_figures(args.out / "figures"):
        print(path)
    returns = returns_table() + "\n\n" + returns_table(device="rigid")
    print(returns)
    (args.out / "returns.md").write_text(returns + "\n")
    if args.readme is not None:
        replace_block(args.readme, "benchmark", text)
        replace_block(args.readme, "returns", returns)
        replace_block(args.readme, "headline", headline(claims, len(seeds)))
        rows = law_rows(summaries)
        for law in pc_names():
            replace_block(args.readme, f"rows-{law}", rows.get(law, f"(`{law}` has no rows)"))
    return 0



if __name__ == "__main__":
    sys.exit(main())
