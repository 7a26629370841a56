"""Evaluate the PC baselines on the paper's scenarios over randomised hands and devices.

    python -m baselines.evaluate [--scenario S ...] [--pc P ...] [--seeds N]
                                 [--json PATH] [--markdown PATH] [--claims]

Prints a Markdown table (per scenario and controller: fraction of seeds stable, and the mean and
standard deviation of every metric of :mod:`haptic_gym.tasks.contact.metrics`) and writes a JSON
list of records
``{scenario, controller, seed, ...metrics}``. ``--claims`` adds the fractions of seeds on which each
of the paper's claims C1-C7 holds (:mod:`haptic_gym.tasks.contact.claims`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from haptic_gym._progress import progress
from haptic_gym.sim.laws import pc_names
from haptic_gym.sim.params import DeviceParams
from haptic_gym.tasks.contact.claims import CLAIMS, check_claims, randomized_batch
from haptic_gym.tasks.contact.metrics import STABILITY_CLASSES, TABLE_METRICS, episode_metrics
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import SCENARIO_NAMES


def evaluate(scenarios: Sequence[str], controllers: Sequence[str], seeds: Sequence[int],
             show_progress: bool = True, device: DeviceParams | None = None,
             observer: str = "commanded") -> list[dict]:
    """Roll out every controller on every scenario for every seed (one batch per pair).

    ``device`` replaces the preset device before randomisation (e.g. the rigid control);
    ``observer`` is the port the PO watches (:mod:`haptic_gym.sim.tick`).
    """
    for name in scenarios:
        if name not in SCENARIO_NAMES:
            raise ValueError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIO_NAMES)}")
    for pc in controllers:
        if pc not in pc_names():
            raise ValueError(f"unknown controller {pc!r}; choose from {', '.join(pc_names())}")
    records = []
    pairs = [(s, c) for s in scenarios for c in controllers]
    for name, pc in progress(pairs, "evaluate", total=len(pairs), enabled=show_progress):
        batch = randomized_batch(name, seeds, device)
        metrics = episode_metrics(rollout(batch, pc, observer=observer), batch)
        for seed, m in zip(seeds, metrics, strict=True):
            records.append({"scenario": name, "controller": pc, "seed": int(seed), **m})
    return records


def summarize(records: Sequence[dict],
              group_keys: Sequence[str] = ("scenario", "controller")) -> list[dict]:
    """Per group: episodes, the fraction of each stability class, mean and std of every numeric
    field."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(tuple(r[k] for k in group_keys), []).append(r)
    rows = []
    for key, group in groups.items():
        row = {**dict(zip(group_keys, key, strict=True)), "episodes": len(group),
               **{f"{c}_fraction": float(np.mean([g["stability"] == c for g in group]))
                  for c in STABILITY_CLASSES}}
        for name, value in group[0].items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or name == "seed":
                continue
            values = np.array([np.nan if g[name] is None else g[name] for g in group],
                              dtype=float)
            finite = values[np.isfinite(values)]
            row[name] = float(finite.mean()) if finite.size else float("nan")
            row[name + "_std"] = float(finite.std()) if finite.size else float("nan")
        rows.append(row)
    return rows


def _fmt(value: float, scale: float) -> str:
    return f"{value * scale:.3g}" if math.isfinite(value) else "-"


def markdown_table(rows: Sequence[dict], columns: Sequence[tuple[str, str, float]] = TABLE_METRICS,
                   group_keys: Sequence[str] = ("scenario", "controller")) -> str:
    """The summary as a Markdown table (mean ± std over seeds) of ``columns``
    ``(key, label, scale)``."""
    header = [*group_keys, "stable / limit-cycle / unstable"] + [label for _, label, _ in columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [str(row[k]) for k in group_keys]
        cells.append(" / ".join(f"{row[c + '_fraction']:.2f}" for c in STABILITY_CLASSES)
                     + f" ({row['episodes']})")
        for name, _, scale in columns:
            mean, std = row.get(name, math.nan), row.get(name + "_std", math.nan)
            cells.append("-" if not math.isfinite(mean) else
                         f"{_fmt(mean, scale)} ± {_fmt(std, scale)}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: What each claim is to the PHANToM preset: a target of its calibration
#: (``python -m baselines.calibrate``), or a prediction made from it afterwards.
CLAIM_ROLES: dict[str, str] = {
    "C1": "calibration (Fig. 2)", "C2": "calibration (Figs. 3, 6)", "C3": "prediction (Fig. 9)",
    "C4": "prediction (Fig. 10)", "C5": "device-free (Fig. 7)", "C6": "prediction (Figs. 11-12)",
    "C7": "prediction (Sec. IV.2)",
}


def claims_table(columns: dict[str, dict[str, float]], seeds: int) -> str:
    """The claim fractions as a Markdown table, one column per setting (``{label: {claim:
    fraction}}``), with each claim's role for the calibrated preset."""
    labels = list(columns)
    lines = ["| claim | role | " + " | ".join(labels) + " | definition |",
             "|" + "---|" * (len(labels) + 3)]
    for key, text in CLAIMS.items():
        cells = [f"{columns[label][key]:.2f}" for label in labels]
        lines.append(f"| {key} | {CLAIM_ROLES[key]} | " + " | ".join(cells) + f" | {text} |")
    lines.append("")
    lines.append(f"Fractions of {seeds} randomised seeds on which each claim holds.")
    return "\n".join(lines)


def returns_table(env_id: str = "HapticGym/WallContact-v0", seeds: Sequence[int] = (0,),
                  device: str = "phantom") -> str:
    """Episode return and its reward terms per PC law, each law itself run through the
    Gymnasium env (``pc=LAW``, no damping added: :func:`haptic_gym.controllers.policies.law_policy`;
    mean
    over ``seeds``; ``WallContact-v0`` is deterministic, one seed suffices), on the device
    preset ``device`` (``phantom`` or the ``rigid`` control case)."""
    import haptic_gym
    from haptic_gym.controllers.policies import law_policy
    from haptic_gym.evaluation.episodes import evaluate_policy
    from haptic_gym.tasks.contact.task import REWARD_TERMS

    if env_id not in haptic_gym.ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}")
    kwargs = dict(haptic_gym.ENV_IDS[env_id], privileged=True, device=device)
    header = ["controller", "return", *REWARD_TERMS, "ended unstable"]
    where = "" if device == "phantom" else f", `device=\"{device}\"`"
    lines = [f"Returns on `{env_id}`{where} (default weights, {len(seeds)} seed(s)):", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for pc in pc_names():
        recs = evaluate_policy(pc, {**kwargs, "pc": pc}, law_policy, seeds, env_id)
        cells = [pc, f"{np.mean([r['return'] for r in recs]):.4g}"]
        cells += [f"{np.mean([r['reward_' + k] for r in recs]):.4g}" for k in REWARD_TERMS]
        cells.append(f"{np.mean([r['terminated_unstable'] for r in recs]):.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Significant digits a record's floats are written with: what the computation holds from one
#: machine to another (the same episodes on another CPU differ in the last one or two of the
#: 17 digits a float prints with: a sum's order, a libm), so that a fresh clone regenerates
#: the committed records byte for byte.
RECORD_DIGITS = 12


def _json_safe(obj: object, digits: int | None) -> object:
    if isinstance(obj, float):
        if not math.isfinite(obj):
            return None
        return obj if digits is None else float(f"{obj:.{digits}g}")
    if isinstance(obj, dict):
        return {k: _json_safe(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v, digits) for v in obj]
    return obj


def write_json(path: Path, payload: object, digits: int | None = RECORD_DIGITS) -> None:
    """Write ``payload`` as JSON, its floats to ``digits`` significant digits (``None``: every
    digit, for a record of parameters the library reads back exactly, as the calibration's);
    non-finite numbers become null."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_json_safe(payload, digits), indent=1) + "\n")


def write_outputs(text: str, records: Sequence[dict], json_path: Path | None,
                  markdown_path: Path | None) -> None:
    """Print the Markdown ``text``; write the records as JSON and the text as Markdown."""
    print(text)
    if json_path:
        write_json(json_path, list(records))
    if markdown_path:
        markdown_path.parent.mkdir(parents=True, exist_ok=True)
        markdown_path.write_text(text + "\n")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m baselines.evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", nargs="+", default=list(SCENARIO_NAMES),
                        metavar="S", help=f"scenarios ({', '.join(SCENARIO_NAMES)})")
    parser.add_argument("--pc", nargs="+", default=list(pc_names()), metavar="P",
                        help=f"controllers ({', '.join(pc_names())})")
    parser.add_argument("--seeds", type=int, default=20, help="randomised seeds 0..N-1")
    parser.add_argument("--json", type=Path, help="write the per-episode records here")
    parser.add_argument("--markdown", type=Path, help="write the Markdown tables here")
    parser.add_argument("--claims", action="store_true", help="also check claims C1-C7")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--returns", action="store_true",
                        help="also print the baselines' returns on HapticGym/WallContact-v0")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.seeds < 1:
        print("error: --seeds must be >= 1", file=sys.stderr)
        return 2
    seeds = list(range(args.seeds))
    try:
        records = evaluate(args.scenario, args.pc, seeds, show_progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = markdown_table(summarize(records))
    if args.claims:
        fractions = {k: float(v.mean()) for k, v in check_claims(seeds).items()}
        text += "\n\n" + claims_table({"flexible": fractions}, len(seeds))
    if args.returns:
        text += "\n\n" + returns_table() + "\n\n" + returns_table(device="rigid")
    write_outputs(text, records, args.json, args.markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
