"""The headroom table: how far each controller is from what the episode allowed.

    python -m agents.headroom [--protocol v2] [--learned NAME=RUN ...] [--informed NAME=RUN ...]
                              [--readme README.md] [--out baselines/results/headroom.json]
                              [--figure agents/figures/headroom.png]

Per scenario of the protocol, on its held-out episodes (v2: 100 per id, the same for every
row): the constant tuned on validation, the identify-then-damp controller
(:mod:`haptic_gym.adaptive`), each learned method (a run folder, or several: one per training
seed), the informed agents (trained with ``informed=True``; not blind, so never on the
leaderboard), the hindsight constant and the hindsight planner's ceiling (both read from the
protocol's shipped ceiling file, :mod:`haptic_gym.headroom`), mean and IQM of the return with
95% stratified-bootstrap intervals (:func:`haptic_gym.evaluation.statistics.intervals`). Then, on
the
randomised id, the mean gap to the ceiling per band of the hand's mass, and the targets of the
headroom work checked from the table.

The ceiling and the hindsight constant are references read after the fact; nothing here
selects or tunes anything.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: The learned blind method shipped as the reference agent.
REFERENCE_AGENT = Path("agents/reference")
#: The learned variants' shipped runs, a folder per variant (``agents.variants``): each is a
#: row, blind or informed as its runs were trained.
VARIANTS = Path("agents/variants")
#: Where the headroom record is written.
RECORD = Path("baselines/results/headroom.json")
#: Bands of log hand mass the randomised id's gaps are split into.
MASS_BANDS = 4
#: The randomised id, the one the per-band table reads.
RANDOMIZED = "HapticGym/Randomized-v0"


def _named(items: Sequence[str] | None) -> dict[str, list[Path]]:
    """``NAME=RUN[,RUN...]`` items as ``{name: [run folders]}``.

    Raises:
        ValueError: on an item without ``=`` or a folder without ``agent.json``.
    """
    out: dict[str, list[Path]] = {}
    for item in items or ():
        name, sep, paths = item.partition("=")
        if not sep or not name or not paths:
            raise ValueError(f"give NAME=RUN[,RUN...], got {item!r}")
        runs = [Path(p) for p in paths.split(",")]
        for run in runs:
            if not (run / "agent.json").is_file():
                raise ValueError(f"{run} is not a run folder (no agent.json)")
        out.setdefault(name, []).extend(runs)
    return out


def shipped_variants(root: Path = VARIANTS) -> tuple[dict[str, list[Path]],
                                                    dict[str, list[Path]]]:
    """The shipped variants' runs as ``(blind, informed)`` rows, by what their runs trained
    with (``env_kwargs["informed"]``).

    Raises:
        ValueError: on a variant whose runs mix blind and informed ones.
    """
    blind: dict[str, list[Path]] = {}
    informed: dict[str, list[Path]] = {}
    for folder in sorted(p for p in root.glob("*") if p.is_dir()):
        runs = sorted(p for p in folder.iterdir() if (p / "agent.json").is_file())
        flags = {bool(json.loads((r / "agent.json").read_text()).get("env_kwargs", {})
                      .get("informed", False)) for r in runs}
        if len(flags) > 1:
            raise ValueError(f"{folder} mixes blind and informed runs")
        if runs:
            (informed if flags.pop() else blind)[folder.name] = runs
    return blind, informed


def _returns(records: list[dict[str, Any]]) -> tuple[list[float], int]:
    """The episodes' returns and how many ended ``unstable``."""
    return ([float(r["return"]) for r in records],
            sum(r["stability"] == "unstable" for r in records))


def _run_returns(run: Path, env_id: str, protocol: Any, informed: bool
                 ) -> tuple[list[float], int]:
    """A run's returns on the protocol's episodes of ``env_id``, its own env options, and its
    unstable episodes."""
    from agents.report import load_run_policy
    from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy
    from haptic_gym.score import CONTROLLER_ENV_KWARGS

    meta, policy = load_run_policy(run)
    own = {k: v for k, v in meta.get("env_kwargs", {}).items()
           if k in CONTROLLER_ENV_KWARGS or k == "informed"}
    if bool(own.get("informed", False)) != informed:
        raise ValueError(f"{run}: informed={own.get('informed', False)} but listed as "
                         f"{'informed' if informed else 'blind'}")
    return _returns(evaluate_policy(run.name, env_kwargs_for(env_id, protocol.split, **own),
                                    lambda venv: policy, protocol.seeds(env_id), env_id))


def _known_hand_returns(env_id: str, protocol: Any) -> tuple[list[float], int]:
    """Identify-then-damp with the episode's true parameters in place of its sensed signature
    (:class:`haptic_gym.adaptive.KnownHandThenDamp`): a reference, since it reads the hand."""
    from haptic_gym.adaptive import known_hand
    from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy

    policy = known_hand()
    return _returns(evaluate_policy("known-hand-then-damp",
                                    env_kwargs_for(env_id, protocol.split, informed=True),
                                    lambda venv: policy, protocol.seeds(env_id), env_id))


def _contestant_returns(spec: str, env_id: str, protocol: Any) -> tuple[list[float], int]:
    """A named contestant's returns (:func:`haptic_gym.score.resolve`) and its unstable
    episodes."""
    from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy
    from haptic_gym.score import resolve

    contestant = resolve(spec)
    return _returns(evaluate_policy(
        contestant.name, env_kwargs_for(env_id, protocol.split, **contestant.env_kwargs),
        lambda venv: contestant.make_policy(venv, env_id, protocol), protocol.seeds(env_id),
        env_id))


def collect(protocol: Any, learned: dict[str, list[Path]], informed: dict[str, list[Path]],
            show_progress: bool = True) -> dict[str, Any]:
    """Every row's per-episode returns (``(runs, episodes)`` per row and id) and unstable
    episodes (summed over runs), the kinds of the rows and the hands of the randomised id's
    episodes."""
    from haptic_gym.envs.haptic_env import HapticEnv
    from haptic_gym.evaluation.episodes import env_kwargs_for
    from haptic_gym.score import headroom_references

    references = headroom_references(protocol)
    rows: dict[str, dict[str, list[list[float]]]] = {}
    unstable: dict[str, dict[str, int]] = {}
    kinds: dict[str, str] = {}
    started = time.perf_counter()

    def add(name: str, kind: str, env_id: str, played: list[tuple[list[float], int]]) -> None:
        rows.setdefault(name, {})[env_id] = [returns for returns, _ in played]
        unstable.setdefault(name, {})[env_id] = sum(count for _, count in played)
        kinds[name] = kind

    for env_id in protocol.env_ids:
        seeds = protocol.seeds(env_id)
        for name, kind in (("tuned-constant", "trivial"), ("identify-then-damp", "classical")):
            add(name, kind, env_id, [_contestant_returns(name, env_id, protocol)])
        add("known-hand-then-damp", "reference", env_id, [_known_hand_returns(env_id, protocol)])
        for group, kind, flag in ((learned, "learned", False), (informed, "informed", True)):
            for name, runs in group.items():
                add(name, kind, env_id,
                    [_run_returns(run, env_id, protocol, flag) for run in runs])
        for name in ("hindsight-constant", "ceiling"):
            rows.setdefault(name, {})[env_id] = [[references[name][env_id][s] for s in seeds]]
            kinds[name] = "reference"
        if show_progress:
            print(f"{env_id}: {len(seeds)} episodes ({time.perf_counter() - started:.0f} s)",
                  file=sys.stderr)
    env = HapticEnv(**env_kwargs_for(RANDOMIZED, protocol.split))
    hands = []
    for seed in protocol.seeds(RANDOMIZED):
        env.reset(seed=seed)
        hand = env.scenario.hand
        hands.append({"mass": hand.mass, "stiffness": hand.stiffness, "damping": hand.damping})
    return {"protocol": protocol.name, "rows": rows, "unstable": unstable, "kinds": kinds,
            "hands": hands,
            "seeds": {env_id: protocol.seeds(env_id) for env_id in protocol.env_ids}}


def summarise(record: dict[str, Any], reps: int = 2000) -> dict[str, Any]:
    """Mean and IQM with 95% intervals per row and id, the fraction of the tuned-to-hindsight
    gap each row closes in IQM, and the randomised id's gaps to the ceiling per mass band."""
    from haptic_gym.evaluation.statistics import intervals
    from haptic_gym.tasks.contact.splits import band_index

    rows = record["rows"]
    summary: dict[str, Any] = {"scenarios": {}, "bands": {}}
    for env_id in record["seeds"]:
        matrices = {name: np.array(per_id[env_id]) for name, per_id in rows.items()}
        entry = {stat: intervals({env_id: matrices}, stat, reps)[env_id]
                 for stat in ("mean", "iqm")}
        tuned, hindsight = entry["iqm"]["tuned-constant"][0], entry["iqm"]["hindsight-constant"][0]
        entry["iqm_gap_closed"] = {
            name: ((v[0] - tuned) / (hindsight - tuned) if hindsight > tuned else None)
            for name, v in entry["iqm"].items()}
        summary["scenarios"][env_id] = entry
    bands = [band_index("mass", h["mass"], MASS_BANDS) for h in record["hands"]]
    ceiling = np.array(rows["ceiling"][RANDOMIZED][0])
    for name, per_id in rows.items():
        gaps = ceiling[None, :] - np.array(per_id[RANDOMIZED])
        summary["bands"][name] = [
            float(gaps[:, [b == band for b in bands]].mean()) if band in bands else None
            for band in range(MASS_BANDS)]
    summary["band_counts"] = [bands.count(b) for b in range(MASS_BANDS)]
    return summary


def _fmt(value: Sequence[float]) -> str:
    point, low, high = value
    return f"{point:.4g} [{low:.4g}, {high:.4g}]"


def markdown(record: dict[str, Any], summary: dict[str, Any],
             env_ids: Sequence[str] | None = None, bands: bool = True) -> str:
    """The headroom table of ``env_ids`` (all), then the per-band gaps (``bands``)."""
    from haptic_gym.sim.params import HAND_RANGES

    kinds = record["kinds"]
    lines = [f"Protocol {record['protocol']}, its held-out test episodes (the same for every "
             f"row); mean and IQM of the return, 95% stratified-bootstrap intervals; "
             f"\"IQM gap closed\" is (IQM - IQM_tuned) / (IQM_hindsight - IQM_tuned). The "
             f"hindsight constant and the ceiling are read after the fact, and "
             f"`known-hand-then-damp` (identify-then-damp told the episode's parameters) reads "
             f"the hand: references, not controllers.", ""]
    for env_id, entry in summary["scenarios"].items():
        if env_ids is not None and env_id not in env_ids:
            continue
        n = len(record["seeds"][env_id])
        lines += [f"**{env_id}** ({n} episode{'s' if n > 1 else ''})", "",
                  "| row | kind | mean return [95% CI] | IQM return [95% CI] | IQM gap closed |",
                  "|---|---|---|---|---|"]
        for name in record["rows"]:
            closed = entry["iqm_gap_closed"][name]
            lines.append(f"| `{name}` | {kinds[name]} | {_fmt(entry['mean'][name])} | "
                         f"{_fmt(entry['iqm'][name])} | "
                         f"{'-' if closed is None else f'{100 * closed:.0f}%'} |")
        lines.append("")
    if not bands:
        return "\n".join(lines)
    lo, hi = HAND_RANGES["mass"]
    edges = np.exp(np.linspace(np.log(lo), np.log(hi), MASS_BANDS + 1))
    heads = [f"{edges[b]:.2g}-{edges[b + 1]:.2g} kg ({c})"
             for b, c in enumerate(summary["band_counts"])]
    tuned_gaps = summary["bands"].get("tuned-constant") or []
    worst = (max(range(len(tuned_gaps)), key=lambda b: -np.inf if tuned_gaps[b] is None
                 else tuned_gaps[b]) if tuned_gaps else None)
    where = ("" if worst is None else
             f"; the tuned constant is furthest from the ceiling on {heads[worst].split(' (')[0]}")
    lines += [f"Mean gap to the ceiling on {RANDOMIZED}, per band of the hand's mass (episodes "
              f"in brackets{where}):", "",
              "| row | " + " | ".join(heads) + " |", "|---|" + "---|" * MASS_BANDS]
    for name, gaps in summary["bands"].items():
        lines.append(f"| `{name}` | " + " | ".join("-" if g is None else f"{g:.4g}"
                                                    for g in gaps) + " |")
    return "\n".join(lines) + "\n"


def targets(record: dict[str, Any], summary: dict[str, Any]) -> list[str]:
    """The headroom targets on the randomised id, each stated as met or not with its numbers,
    for every learned blind row (none is picked on these test episodes): above the tuned
    constant with non-overlapping intervals (mean and IQM), above the adaptive baseline, and
    closing half the tuned-to-hindsight gap in IQM; then the ceiling against the hindsight
    constant, and per informed row its gap to the ceiling (optimisation) and to each blind row
    (inference)."""
    entry = summary["scenarios"][RANDOMIZED]
    learned = [n for n, k in record["kinds"].items() if k == "learned"]
    if not learned:
        return ["no learned blind row"]
    tuned, adaptive = entry["iqm"]["tuned-constant"], entry["iqm"]["identify-then-damp"]
    out = []
    for name in learned:
        for stat in ("mean", "iqm"):
            mine, theirs = entry[stat][name], entry[stat]["tuned-constant"]
            out.append(f"{name} above the tuned constant in {stat} with separate intervals: "
                       f"{'met' if mine[1] > theirs[2] else 'not met'} ({_fmt(mine)} vs "
                       f"{_fmt(theirs)})")
        out.append(f"{name} above identify-then-damp in IQM: "
                   f"{'met' if entry['iqm'][name][0] > adaptive[0] else 'not met'} "
                   f"({entry['iqm'][name][0]:.4g} vs {adaptive[0]:.4g})")
        closed = entry["iqm_gap_closed"][name]
        out.append(f"{name} closes half the tuned-to-hindsight IQM gap: "
                   f"{'met' if closed is not None and closed >= 0.5 else 'not met'} "
                   f"({'-' if closed is None else f'{100 * closed:.0f}%'}; tuned {tuned[0]:.4g})")
        if "unstable" in record:
            count = sum(record["unstable"][name].values())
            out.append(f"{name} stable on every episode of every id: "
                       f"{'met' if count == 0 else f'not met ({count} unstable)'}")
    rows = record["rows"]
    below = int(np.sum(np.array(rows["ceiling"][RANDOMIZED][0])
                       < np.array(rows["hindsight-constant"][RANDOMIZED][0])))
    out.append(f"ceiling at or above the hindsight constant on every episode: "
               f"{'met' if below == 0 else f'not met ({below} below)'}")
    for smart in (n for n, k in record["kinds"].items() if k == "informed"):
        for stat in ("mean", "iqm"):
            ceiling, mine = entry[stat]["ceiling"][0], entry[stat][smart][0]
            gaps = "; ".join(f"{smart} - {name} {mine - entry[stat][name][0]:.4g}"
                             for name in learned)
            out.append(f"{stat} gaps: ceiling - {smart} (optimisation) {ceiling - mine:.4g}; "
                       f"inference: {gaps}")
    return out


def plot(record: dict[str, Any], summary: dict[str, Any], path: Path) -> None:
    """IQM with its interval per row, a panel per scenario."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env_ids = list(summary["scenarios"])
    names = list(record["rows"])
    fig, axes = plt.subplots(1, len(env_ids), figsize=(3.2 * len(env_ids), 3.6), sharey=False)
    for ax, env_id in zip(np.atleast_1d(axes), env_ids, strict=True):
        iqm = summary["scenarios"][env_id]["iqm"]
        points = np.array([iqm[n][0] for n in names])
        low = points - np.array([iqm[n][1] for n in names])
        high = np.array([iqm[n][2] for n in names]) - points
        colours = ["tab:grey" if record["kinds"][n] == "reference" else "tab:blue"
                   for n in names]
        ax.barh(range(len(names)), points, xerr=[low, high], color=colours, capsize=2)
        ax.set_yticks(range(len(names)), names if ax is np.atleast_1d(axes)[0] else [""] *
                      len(names), fontsize=7)
        ax.invert_yaxis()
        ax.set_title(env_id.split("/")[-1], fontsize=8)
        ax.set_xlabel("IQM return (95% CI)", fontsize=7)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"Headroom, protocol {record['protocol']}: grey rows are references read "
                 f"in hindsight", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.headroom", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--protocol", default="v2")
    parser.add_argument("--learned", nargs="*", metavar="NAME=RUN[,RUN...]",
                        help=f"learned blind methods (default: reference={REFERENCE_AGENT} "
                             f"and the blind variants shipped in {VARIANTS})")
    parser.add_argument("--informed", nargs="*", metavar="NAME=RUN[,RUN...]",
                        help=f"informed agents (default: the informed variants in {VARIANTS})")
    parser.add_argument("--out", type=Path, default=RECORD)
    parser.add_argument("--readme", type=Path, help="write the headroom blocks here")
    parser.add_argument("--figure", type=Path, default=Path("agents/figures/headroom.png"))
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    from haptic_gym.score import get_protocol, portable

    try:
        protocol = get_protocol(args.protocol)
        if not protocol.headroom:
            raise ValueError(f"protocol {protocol.name!r} has no headroom references")
        blind, smart = shipped_variants()
        learned = ({"reference": [REFERENCE_AGENT], **blind} if args.learned is None
                   else _named(args.learned))
        informed = smart if args.informed is None else _named(args.informed)
        record = collect(protocol, learned, informed, show_progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    summary = summarise(record)
    table, checks = markdown(record, summary), targets(record, summary)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(portable({**record, "summary": summary, "targets": checks}),
                                   indent=1, sort_keys=True) + "\n")
    plot(record, summary, args.figure)
    text = table + "\nTargets on " + RANDOMIZED + ":\n\n" + "".join(f"- {c}\n" for c in checks)
    print(text)
    if args.readme is not None:
        from baselines.reporting import replace_block

        replace_block(args.readme, "headroom", text.rstrip("\n"))
        replace_block(args.readme, "headroom-top", markdown(
            record, summary, env_ids=(RANDOMIZED,), bands=False).rstrip("\n"))
    # The time goes to stderr, not the record: the main job must leave tracked files as they are.
    print(f"headroom table in {time.perf_counter() - started:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
