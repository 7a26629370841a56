"""The aggregate report: every training run and every baseline on the held-out split of every
scenario, with rliable's interval estimates.

    python -m agents.report RUN [RUN ...] [--env ID ...] [--episodes 20] [--pc P ...]
                            [--json FILE] [--figures DIR] [--readme README.md] [--workers 2]

Each RUN is a run folder of ``agents.train`` (or one shipped by ``agents.select --ship``);
runs of one algorithm are the training seeds of one method. Every registered env id is a
scenario, evaluated on ``--episodes`` held-out episodes (``split="test"``; the presets with
random hands within that split, so that every seed is a different episode; the kinematic probe
of Fig. 7 has one episode only, and is reported on that one: the report never counts repeated
identical episodes as independent). Every controller drives the same episodes through
:func:`haptic_gym.evaluation.episodes.evaluate_policy`; an agent runs its NumPy export
(:class:`agents.export.NumpyPolicy`, SB3's deterministic action to 1e-5), which is what a
2 kHz servo loop would run.

Beside the baselines run the trivial controllers (``agents.evaluate.TRIVIAL``): the constant
damper tuned on each scenario's validation split, a uniformly random policy, and the best
constant of each held-out episode chosen in hindsight, an oracle (reported against, never
counted among the baselines a method must clear).

Statistics follow Agarwal et al. (NeurIPS 2021) through ``rliable``, per scenario: the tasks are
the held-out episodes and the runs are the training seeds (a baseline, which has no training,
is one run). Reported per controller: the interquartile mean (IQM) of the return (the score)
and of the physical metrics, with 95% stratified-bootstrap intervals that resample episodes and
runs (``task_bootstrap=True``); the fraction of (run, episode) pairs in each stability class
with its interval; the probability that a learned method's return beats each baseline's on an
episode (Mann-Whitney over runs, averaged over episodes), with its interval, again resampling
episodes and runs; and performance profiles of the return (PNG). The last lines say,
scenario by scenario, whether each learned method's IQM interval lies wholly above every
baseline's.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

import haptic_gym
from agents.evaluate import (
    TRIVIAL,
    agent_env_kwargs,
    evaluate_baseline,
    evaluate_trivial,
    trivial_note,
    tuned_constant,
)
from agents.policy import AgentLoadError, load_agent
from baselines.evaluate import write_json
from baselines.reporting import replace_block
from haptic_gym.evaluation.episodes import episode_seeds, evaluate_policy
from haptic_gym.evaluation.statistics import (
    BOOTSTRAP_REPS,
    BOOTSTRAP_SEED,
    METRICS,
    aggregate,
    iqm,
    probability_of_improvement,
    score_matrix,
    seeded_bootstrap,
)
from haptic_gym.sim.laws import pc_names
from haptic_gym.tasks.contact.metrics import STABILITY_CLASSES

# The statistics live in the library (haptic_gym.evaluation.statistics, shared with the score card);
# their
# names are kept here for the tools and tests that import them from the report.
__all__ = ["BOOTSTRAP_REPS", "BOOTSTRAP_SEED", "METRICS", "aggregate", "clearance",
           "episode_seeds", "evaluate_controllers", "iqm", "load_runs", "markdown_report",
           "probability_of_improvement", "score_matrix"]

#: Records that are oracles, not controllers: reported, never counted among the baselines a
#: method must clear (:func:`clearance`).
ORACLES = ("oracle-constant",)


def load_runs(paths: Sequence[Path]) -> dict[str, list[Path]]:
    """Run folders grouped by method (the algorithm), in the given order.

    Raises:
        AgentLoadError: on a folder that is not a run.
    """
    methods: dict[str, list[Path]] = {}
    for path in paths:
        meta_path = Path(path) / "agent.json"
        if not meta_path.is_file():
            raise AgentLoadError(f"{path} is not a run folder (no agent.json)")
        algo = json.loads(meta_path.read_text()).get("algo")
        methods.setdefault(f"{algo}", []).append(Path(path))
    return methods






def _evaluate_job(job: tuple[str, str, str, list[int]]) -> list[dict[str, Any]]:
    """One (controller, scenario) evaluation: ``(kind, name, env_id, seeds)``, ``kind`` being
    ``baseline`` (``name`` a PC), ``trivial`` (the :data:`agents.evaluate.TRIVIAL` controllers)
    or ``run`` (``name`` a run folder)."""
    kind, name, env_id, seeds = job
    label = f"{env_id}[test]"
    if kind == "baseline":
        return evaluate_baseline(name, env_id, "test", seeds, label)
    if kind == "trivial":
        return evaluate_trivial(env_id, "test", seeds, label)[0]
    meta, policy = load_run_policy(Path(name))
    kwargs = agent_env_kwargs(env_id, "test", meta.get("env_kwargs", {}))
    records = evaluate_policy(meta["algo"], kwargs, lambda env: policy, seeds, label)
    for record in records:
        record["run"] = str(name)
        record["training_seed"] = int(meta["seed"])
    return records


#: Algorithms whose policy the NumPy export does not express (an LSTM's state).
NOT_EXPORTABLE = ("ppo_lstm",)


def load_run_policy(run: Path) -> tuple[dict[str, Any], Any]:
    """``(agent.json, NumPy policy)`` of a run: its ``policy_numpy.npz`` if shipped
    (``agents.select --ship``), else the export of its ``model.zip``.

    Raises:
        AgentLoadError: when the run has neither.
    """
    from agents.export import NumpyPolicy, export_agent

    meta = json.loads((run / "agent.json").read_text())
    if (run / "policy_numpy.npz").is_file() and not (run / "model.zip").is_file():
        return meta, NumpyPolicy.load(run / "policy_numpy.npz")
    if meta.get("algo") in NOT_EXPORTABLE:
        return meta, load_agent(run)  # its recurrent state needs SB3
    return meta, export_agent(load_agent(run))


def evaluate_controllers(methods: dict[str, list[Path]], baselines: Sequence[str],
                         env_ids: Sequence[str], seeds: Sequence[int],
                         workers: int = 1, trivial: bool = True) -> list[dict[str, Any]]:
    """Records of every baseline, the trivial controllers and every run on every scenario's
    held-out ``seeds`` (:func:`episode_seeds`), on ``workers`` processes."""
    chosen = {env_id: episode_seeds(env_id, seeds) for env_id in env_ids}
    jobs = [("baseline", pc, env_id, chosen[env_id]) for env_id in env_ids for pc in baselines]
    if trivial:
        jobs += [("trivial", "", env_id, chosen[env_id]) for env_id in env_ids]
    jobs += [("run", str(path), env_id, chosen[env_id]) for env_id in env_ids
             for paths in methods.values() for path in paths]
    if workers <= 1:
        results = [_evaluate_job(job) for job in jobs]
    else:
        # A fresh interpreter per worker: a forked child of a process whose numba threads ran
        # (GNU OpenMP) would be killed, and torch's threads are not fork-safe either.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            results = list(pool.map(_evaluate_job, jobs))
    records = [r for result in results for r in result]
    for record in records:
        record.setdefault("run", record["controller"])
    return records
















def _separation(mine: tuple[float, float, float], theirs: tuple[float, float, float],
                higher_is_better: bool) -> str:
    """``clears`` when one interval lies wholly on the better side of the other, ``trails``
    when wholly on the worse side, ``overlaps`` otherwise."""
    (_, lo, hi), (_, their_lo, their_hi) = mine, theirs
    if not higher_is_better:
        lo, hi, their_lo, their_hi = -hi, -lo, -their_hi, -their_lo
    return "clears" if lo > their_hi else "trails" if hi < their_lo else "overlaps"


def clearance(summary: dict[str, Any]) -> list[str]:
    """Per scenario and learned method, for the IQM return, the mean return and the stable
    fraction: the
    baselines whose 95% interval it clears (lies wholly above), overlaps, or trails (lies
    wholly below); ``clears every baseline's`` when it clears them all (a summary without
    mean returns, from an earlier report, is read without that line). An oracle
    (:data:`ORACLES`) is no baseline: where the method stands against it is said apart."""
    lines = []
    for scenario, entry in summary.items():
        for method in entry["learned"]:
            parts = []
            controllers = [b for b in entry["baselines"] if b not in ORACLES]
            oracles = [b for b in entry["baselines"] if b in ORACLES]
            readings = [("IQM return", entry["iqm"]["return"]),
                        ("Mean return", entry.get("mean_return")),
                        ("Stable fraction", entry["classes"]["stable"])]
            for label, values in ((k, v) for k, v in readings if v is not None):
                groups: dict[str, list[str]] = {"clears": [], "overlaps": [], "trails": []}
                for b in controllers:
                    groups[_separation(values[method], values[b], True)].append(f"`{b}`")
                if not groups["overlaps"] and not groups["trails"]:
                    part = f"{label}: clears every baseline's interval"
                else:
                    part = f"{label}: " + "; ".join(
                        f"{verb} {', '.join(names)}" for verb, names in groups.items()
                        if names)
                part += "".join(f" (the oracle `{o}`: it "
                                f"{_separation(values[method], values[o], True)})"
                                for o in oracles)
                parts.append(part)
            lines.append(f"- {scenario}, `{method}` ({entry['runs'][method]} runs). "
                         + ". ".join(parts) + ".")
    return lines


def _fmt(value: tuple[float, float, float], scale: float = 1.0) -> str:
    point, lo, hi = (v * scale for v in value)
    return f"{point:.3g} [{lo:.3g}, {hi:.3g}]"


def markdown_report(summary: dict[str, Any], notes: Sequence[str] = ()) -> str:
    """Per scenario: the IQM table with intervals, then the probabilities of improvement; last,
    :func:`clearance`."""
    parts = list(notes)
    for scenario, entry in summary.items():
        header = ["controller", "runs", *[f"{c} (fraction)" for c in STABILITY_CLASSES],
                  *[label for _, label, _ in METRICS]]
        episodes = entry["episodes"]
        count = (f"{episodes} held-out episodes" if episodes != 1 else
                 "its one episode (nothing in it is drawn)")
        means = entry.get("mean_return")
        if means is not None:
            header.insert(2 + len(STABILITY_CLASSES), "mean return")
        lines = [f"**{scenario}**, {count}; IQM [95% CI] (the mean return: mean [95% CI]):", "",
                 "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for c in entry["controllers"]:
            cells = [f"`{c}`", str(entry["runs"][c])]
            cells += [_fmt(entry["classes"][cls][c]) for cls in STABILITY_CLASSES]
            cells += [_fmt(means[c])] if means is not None else []
            cells += [_fmt(entry["iqm"][key][c], scale) for key, _, scale in METRICS]
            lines.append("| " + " | ".join(cells) + " |")
        for method, probs in entry["improvement"].items():
            lines.append("")
            lines.append(f"P(`{method}` return > baseline's on an episode) [95% CI]: " + "; ".join(
                f"`{b}` {_fmt(v)}" for b, v in probs.items()) + ".")
        parts.append("\n".join(lines))
    parts.append("\n".join(clearance(summary)))
    return "\n\n".join(parts)


def plot_profiles(records: Sequence[dict], summary: dict[str, Any], folder: Path,
                  reps: int = BOOTSTRAP_REPS) -> list[Path]:
    """Performance profiles of the return with ``reps``-replication bootstrap bands, one panel
    per scenario (``profiles.png``), and the IQM intervals of the return (``iqm.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import library as rly
    from rliable import plot_utils

    folder.mkdir(parents=True, exist_ok=True)
    scenarios = list(summary)
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.2 * len(scenarios), 3.6),
                             squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        entry = summary[scenario]
        scores = {c: score_matrix(records, scenario, c, "return") for c in entry["controllers"]}
        stacked = np.concatenate([s.ravel() for s in scores.values()])
        lo, hi = np.percentile(stacked, [1, 99])
        taus = -np.geomspace(max(-lo, 1e-3), max(-hi, 1e-3), 60) if hi < 0 else \
            np.linspace(lo, hi, 60)
        with seeded_bootstrap():
            profiles, cis = rly.create_performance_profile(scores, taus, reps=reps)
        # Learned methods solid and dark, baselines dashed in ten distinct colours.
        palette = plt.get_cmap("tab10")
        colours = {c: ("black", "magenta", "saddlebrown")[entry["learned"].index(c) % 3]
                   if c in entry["learned"] else palette(entry["baselines"].index(c) % 10)
                   for c in entry["controllers"]}
        styles = {c: "-" if c in entry["learned"] else "--" for c in entry["controllers"]}
        plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=cis, ax=ax,
                                             colors=colours, linestyles=styles,
                                             xlabel="return τ", ylabel="fraction > τ",
                                             labelsize="small", ticklabelsize="small")
        ax.set_xscale("symlog")
        ax.set_xlim(taus.min(), taus.max())
        ax.set_title(scenario.replace("HapticGym/", ""), fontsize="small")
    axes[0][-1].legend(fontsize="x-small", loc="upper right")
    fig.tight_layout()
    profile_path = folder / "profiles.png"
    fig.savefig(profile_path, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(scenarios), figsize=(3.6 * len(scenarios), 4.2),
                             squeeze=False)
    for ax, scenario in zip(axes[0], scenarios, strict=True):
        returns = summary[scenario]["iqm"]["return"]
        names = list(returns)
        points = np.array([returns[n][0] for n in names])
        errors = np.array([[returns[n][0] - returns[n][1], returns[n][2] - returns[n][0]]
                           for n in names]).T
        colours = ["tab:red" if n in summary[scenario]["learned"] else "tab:gray" for n in names]
        ax.barh(range(len(names)), points, xerr=errors, color=colours, alpha=0.8)
        ax.set_yticks(range(len(names)), names, fontsize="x-small")
        ax.set_xscale("symlog")
        ax.set_xlabel("IQM return [95% CI]", fontsize="small")
        ax.set_title(scenario.replace("HapticGym/", ""), fontsize="small")
    fig.tight_layout()
    iqm_path = folder / "iqm.png"
    fig.savefig(iqm_path, dpi=110)
    plt.close(fig)
    return [profile_path, iqm_path]


def run_note(paths: Sequence[Path]) -> str:
    """One line per run: algorithm, seed, steps, wall time, the validation-selected step."""
    lines = []
    for path in paths:
        meta = json.loads((Path(path) / "agent.json").read_text())
        chosen = meta.get("selected", {})
        repeat = int(meta.get("servo_ticks_per_step", 1))
        ticks = f" ({meta['timesteps'] * repeat:,} servo ticks)" if repeat > 1 else ""
        lines.append(f"- `{path}`: {meta['algo']} seed {meta['seed']}, {meta['timesteps']} "
                     f"steps{ticks} on {meta['n_envs']} envs, {meta['wall_time_s'] / 60:.1f} min; "
                     f"checkpoint of step {chosen.get('step')} selected on the validation "
                     f"split (mean return {chosen.get('mean_return', float('nan')):.4g})")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="*", type=Path, help="run folders of agents.train")
    parser.add_argument("--env", nargs="*", default=list(haptic_gym.ENV_IDS),
                        help="scenarios (env ids); default every registered id")
    parser.add_argument("--episodes", type=int, default=20, help="held-out seeds 0..N-1")
    parser.add_argument("--pc", nargs="*", default=list(pc_names()), help="baselines")
    parser.add_argument("--json", type=Path, help="records and summary")
    parser.add_argument("--figures", type=Path, help="folder for profiles.png and iqm.png")
    parser.add_argument("--readme", type=Path, help="replace the README's report block")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--no-trivial", action="store_true", help="leave out the tuned "
                        "constant, the random policy and the hindsight oracle")
    parser.add_argument("--bootstrap-reps", type=int, default=BOOTSTRAP_REPS,
                        help="bootstrap replications per interval (>= 100)")
    parser.add_argument("--records", type=Path, help="re-aggregate the records of an earlier "
                        "--json instead of evaluating (the same numbers: evaluation is "
                        "deterministic)")
    args = parser.parse_args(argv)
    try:
        if args.episodes < 2:
            raise ValueError("--episodes must be >= 2 (an interval needs two episodes)")
        if args.bootstrap_reps < 100:
            raise ValueError("--bootstrap-reps must be >= 100")
        for pc in args.pc:
            if pc not in pc_names():
                raise ValueError(f"unknown controller {pc!r}; choose from {', '.join(pc_names())}")
        for env_id in args.env:
            if env_id not in haptic_gym.ENV_IDS:
                raise ValueError(f"unknown env id {env_id!r}; choose one of "
                                 f"{', '.join(haptic_gym.ENV_IDS)}")
        methods = load_runs(args.runs)
        if args.records:
            records = json.loads(args.records.read_text())["records"]
        else:
            records = evaluate_controllers(methods, args.pc, args.env, range(args.episodes),
                                           args.workers, trivial=not args.no_trivial)
    except (ValueError, AgentLoadError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    summary = aggregate(records, args.bootstrap_reps)
    notes = [run_note(args.runs)] if args.runs else []
    if any(r["controller"] in TRIVIAL for r in records):
        notes += [trivial_note(env_id, tuned_constant(env_id)) for env_id in args.env]
    text = markdown_report(summary, notes)
    print(text)
    if args.json:
        write_json(args.json, {"records": records, "summary": summary})
    if args.figures:
        plot_profiles(records, summary, args.figures, args.bootstrap_reps)
    if args.readme:
        replace_block(args.readme, "report", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
