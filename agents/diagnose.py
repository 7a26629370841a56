"""Controlled experiments on why a learned dissipator does (not) learn: one change at a time.

    python -m agents.diagnose [--variants NAME ...] [--seeds 0 1 2] [--budget 2000000]
                              [--evaluations 10] [--out agents/diagnosis] [--runs DIR]
                              [--workers 2]

Each variant (:data:`VARIANTS`) is the former tuned configuration (``agents/hyperparams/
{algo}_diagnosis.yml``: the tuned files as they were when the diagnosis ran, before the study
was rerun at a decision every 5 ms) with one change (an env option or a hyperparameter),
trained on the same budget of **servo ticks** (simulated interaction time: with
``action_repeat=k`` an agent step is k ticks) for each seed, and evaluated at the same tick
counts on the same 32 validation episodes ``agents.train`` selects checkpoints on. The table
gives, per variant, the validation return at the budget and at its peak (mean and spread over
seeds) and the curve's shape; the constant damper tuned on those episodes and the hindsight
best constant per episode are drawn as lines (the latter an oracle). ``--out`` receives
``diagnosis.json`` (every curve), ``diagnosis.md`` and ``diagnosis.png``.
The held-out test split is never touched.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["VARIANTS", "Variant", "curve_shape", "run_variant", "summarize"]

ENV_ID = "HapticGym/Randomized-v0"
HYPERPARAMS = Path(__file__).parent / "hyperparams"


@dataclass(frozen=True)
class Variant:
    """One configuration of the diagnosis.

    Attributes:
        algo: ``ppo`` or ``sac``.
        change: what differs from the former tuned configuration, in words.
        overrides: hyperparameter entries replaced.
        env_kwargs: env options (``action_repeat``, ``history``).
    """

    algo: str
    change: str
    overrides: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def action_repeat(self) -> int:
        """Servo ticks per agent step."""
        return int(self.env_kwargs.get("action_repeat", 1))


def _gamma(value: float) -> dict[str, Any]:
    """A discount for the learner and, consistently, for the reward normaliser."""
    return {"gamma": value,
            "normalize": f"{{'norm_obs': True, 'norm_reward': True, 'gamma': {value}}}"}


#: The experiments. ``ppo`` and ``sac`` are the former tuned files (``*_diagnosis.yml``): 2 kHz
#: decisions, a discount of 0.99 (PPO: a horizon of 1 / (1 - 0.99) = 100 ticks, 50 ms) or
#: 0.999 (SAC: 0.5 s). The rest change one thing each.
VARIANTS: dict[str, Variant] = {
    "ppo": Variant("ppo", "the former tuned PPO: a decision every tick, gamma 0.99 (50 ms)"),
    "ppo-gamma-0.999": Variant("ppo", "gamma 0.999 per tick (0.5 s)", _gamma(0.999)),
    "ppo-repeat-10": Variant("ppo", "action_repeat 10 (a decision every 5 ms; gamma 0.99 per "
                             "decision: 0.5 s)", env_kwargs={"action_repeat": 10}),
    "ppo-repeat-10-gamma-0.9": Variant(
        "ppo", "action_repeat 10 with gamma 0.9 per decision (the former 50 ms horizon)",
        _gamma(0.9), {"action_repeat": 10}),
    "ppo-repeat-10-gamma-0.995": Variant(
        "ppo", "action_repeat 10 with gamma 0.995 per decision (1 s)", _gamma(0.995),
        {"action_repeat": 10}),
    "ppo-repeat-4": Variant("ppo", "action_repeat 4 (2 ms; gamma 0.99: 0.2 s)",
                            env_kwargs={"action_repeat": 4}),
    "ppo-repeat-10-history-4": Variant("ppo", "action_repeat 10 and 4 stacked frames",
                                       env_kwargs={"action_repeat": 10, "history": 4}),
    "ppo-repeat-10-raw-reward": Variant(
        "ppo", "action_repeat 10 without reward normalisation",
        {"normalize": "{'norm_obs': True, 'norm_reward': False}"}, {"action_repeat": 10}),
    "ppo-repeat-10-low-noise": Variant(
        "ppo", "action_repeat 10 with less exploration (log-std -3, no entropy bonus)",
        {"ent_coef": 0.0,
         "policy_kwargs": "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), log_std_init=-3)"},
        {"action_repeat": 10}),
    "ppo-repeat-10-lr-linear": Variant(
        "ppo", "action_repeat 10 with the learning rate decayed linearly to 0",
        {"learning_rate": "lin_0.00013957246437983146"}, {"action_repeat": 10}),
    "sac": Variant("sac", "the former tuned SAC: a decision every tick, gamma 0.999 (0.5 s)"),
    "sac-repeat-10": Variant("sac", "action_repeat 10 (gamma 0.999 per decision: 5 s)",
                             env_kwargs={"action_repeat": 10}),
    "sac-repeat-10-gamma-0.99": Variant(
        "sac", "action_repeat 10 with gamma 0.99 per decision (0.5 s)", _gamma(0.99),
        {"action_repeat": 10}),
}


def run_variant(job: tuple[str, int, int, int, str]) -> dict[str, Any]:
    """Train one (variant, seed) on ``budget`` servo ticks with ``evaluations`` validation
    evaluations; returns its curve in servo ticks."""
    import torch

    from agents.train import train

    name, seed, budget, evaluations, runs = job
    torch.set_num_threads(1)
    variant = VARIANTS[name]
    repeat = variant.action_repeat
    steps = budget // repeat
    start = time.perf_counter()
    run_dir = train(variant.algo, ENV_ID, steps, seed, out=Path(runs) / name,
                    env_kwargs=dict(variant.env_kwargs), eval_freq=max(1, steps // evaluations),
                    eval_episodes=32, progress_bar=False,
                    conf=HYPERPARAMS / f"{variant.algo}_diagnosis.yml", overrides=variant.overrides)
    with np.load(run_dir / "evaluations.npz") as log:
        ticks = (log["timesteps"] * repeat).tolist()
        returns = log["results"].mean(axis=1).tolist()
    return {"variant": name, "seed": seed, "run": str(run_dir), "ticks": ticks,
            "returns": returns, "wall_time_s": time.perf_counter() - start}


def seed_spread(curves: np.ndarray) -> float:
    """The seed-to-seed spread of curves ``(seeds, evaluations)``: the standard deviation over
    seeds of the final return, averaged with that of each seed's peak."""
    return float(0.5 * (curves[:, -1].std() + curves.max(axis=1).std()))


def curve_shape(curves: np.ndarray) -> str:
    """The shape of seed curves ``(seeds, evaluations)`` of validation returns, judged against
    their seed-to-seed spread ``s`` (the standard deviation over seeds of the final return,
    averaged with that of the peak): ``peaks, then falls`` when the mean curve ends more than
    ``s`` below its peak; else ``rises`` when it ends more than ``s`` above its first
    evaluation; else ``flat``."""
    mean = curves.mean(axis=0)
    spread = seed_spread(curves)
    if mean.max() - mean[-1] > spread:
        return "peaks, then falls"
    if mean[-1] - mean[0] > spread:
        return "rises"
    return "flat"


def summarize(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per variant: final and peak validation returns (mean, std over seeds), shape, time."""
    rows = []
    order = list(VARIANTS)
    names = sorted(dict.fromkeys(r["variant"] for r in results),
                   key=lambda n: order.index(n) if n in order else len(order))
    for name in names:
        mine = sorted((r for r in results if r["variant"] == name), key=lambda r: r["seed"])
        length = min(len(r["returns"]) for r in mine)
        curves = np.array([r["returns"][:length] for r in mine])
        rows.append({"variant": name, "change": VARIANTS[name].change if name in VARIANTS
                     else "", "seeds": [r["seed"] for r in mine],
                     "final_mean": float(curves[:, -1].mean()),
                     "final_std": float(curves[:, -1].std()),
                     "peak_mean": float(curves.max(axis=1).mean()),
                     "peak_std": float(curves.max(axis=1).std()),
                     "shape": curve_shape(curves),
                     "wall_time_min": float(np.mean([r["wall_time_s"] for r in mine]) / 60)})
    return rows


def reference_lines(episodes: int = 32) -> dict[str, Any]:
    """The tuned constant (best mean over the grid on these validation episodes) and the
    hindsight oracle's mean return on the same episodes."""
    from agents.train import EVAL_SEED, validation_env_kwargs
    from haptic_gym.controllers.policies import CONSTANT_GRID
    from haptic_gym.evaluation.episodes import constant_returns

    kwargs = validation_env_kwargs(ENV_ID, {"scenario": "randomized"})
    returns = constant_returns(kwargs, CONSTANT_GRID, range(EVAL_SEED, EVAL_SEED + episodes))
    means = returns.mean(axis=1)
    best = int(np.argmax(means))
    return {"tuned_constant": {"action": CONSTANT_GRID[best], "mean_return": float(means[best])},
            "hindsight_constant": float(returns.max(axis=0).mean())}


def markdown(rows: Sequence[dict[str, Any]], lines: dict[str, Any], budget: int) -> str:
    """The diagnosis table."""
    out = [f"Validation return (32 episodes, the checkpoint-selection set) after {budget:,} "
           f"servo ticks ({budget / 2000 / 2.5:.0f} episodes of 2.5 s at 2 kHz), mean ± std "
           f"over seeds. On these episodes the constant damper tuned on them scores "
           f"{lines['tuned_constant']['mean_return']:.0f} (action "
           f"{lines['tuned_constant']['action']}) and the hindsight best constant per episode "
           f"(an oracle) {lines['hindsight_constant']:.0f}.", "",
           "| variant | the one change | seeds | return at the budget | peak return | curve | "
           "minutes per run |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| `{r['variant']}` | {r['change']} | {len(r['seeds'])} | "
                   f"{r['final_mean']:.0f} ± {r['final_std']:.0f} | {r['peak_mean']:.0f} ± "
                   f"{r['peak_std']:.0f} | {r['shape']} | {r['wall_time_min']:.1f} |")
    return "\n".join(out)


def plot(results: Sequence[dict[str, Any]], lines: dict[str, Any], path: Path) -> None:
    """One panel per variant: each seed's curve, the mean, and the two constant lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [row["variant"] for row in summarize(results)]
    columns = min(4, len(names))
    rows = -(-len(names) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.6 * columns, 2.8 * rows), squeeze=False,
                             sharey=True)
    for ax, name in zip(axes.ravel(), names, strict=False):
        for r in (r for r in results if r["variant"] == name):
            ax.plot(np.array(r["ticks"]) / 1e6, r["returns"], color="tab:blue", alpha=0.35, lw=1)
        ax.axhline(lines["tuned_constant"]["mean_return"], color="tab:gray", ls="--",
                   label="tuned constant")
        ax.axhline(lines["hindsight_constant"], color="tab:green", ls=":",
                   label="hindsight constant (oracle)")
        ax.set_title(name, fontsize="small")
        ax.set_yscale("symlog", linthresh=100)
        ax.tick_params(labelsize="x-small")
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    axes[0][0].legend(fontsize="xx-small")
    fig.supxlabel("servo ticks [millions]", fontsize="small")
    fig.supylabel("validation return", fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.diagnose", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS))
    parser.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    parser.add_argument("--budget", type=int, default=2_000_000, help="servo ticks per run")
    parser.add_argument("--evaluations", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("agents/diagnosis"))
    parser.add_argument("--runs", type=Path, default=Path("runs/diagnosis"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--results", type=Path, help="add the runs of an earlier "
                        "diagnosis.json (variants run again replace theirs)")
    parser.add_argument("--readme", type=Path, help="also replace the README's diagnosis block")
    parser.add_argument("--aggregate", action="store_true", help="train nothing: summarise the "
                        "runs logged in RUNS/results.jsonl")
    parser.add_argument("--resume", action="store_true", help="skip the (variant, seed) "
                        "runs already logged in RUNS/results.jsonl (each run is logged as it "
                        "ends)")
    args = parser.parse_args(argv)
    unknown = [v for v in args.variants if v not in VARIANTS]
    if unknown or args.budget < 1 or args.evaluations < 1 or args.workers < 1 or not args.seeds:
        print(f"error: unknown variants {unknown} or a non-positive budget, evaluation count, "
              f"worker count, or no seeds; variants: {', '.join(VARIANTS)}", file=sys.stderr)
        return 2
    log = args.runs / "results.jsonl"
    done = []
    if (args.resume or args.aggregate) and log.is_file():
        done = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    finished = {(r["variant"], r["seed"]) for r in done}
    jobs = [(name, seed, args.budget, args.evaluations, str(args.runs))
            for name in args.variants for seed in args.seeds if (name, seed) not in finished
            and not args.aggregate]
    args.runs.mkdir(parents=True, exist_ok=True)
    results = [r for r in done if r["variant"] in args.variants and r["seed"] in args.seeds]
    # A fresh interpreter per worker: numba's threads and torch's need no fork-safety here.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.workers, mp_context=context) as pool:
        for future in as_completed([pool.submit(run_variant, job) for job in jobs]):
            result = future.result()
            with log.open("a") as stream:
                stream.write(json.dumps(result) + "\n")
            results.append(result)
    if args.results and args.results.is_file():
        earlier = json.loads(args.results.read_text())["runs"]
        keep = {(r["variant"], r["seed"]) for r in results}
        results = [r for r in earlier if (r["variant"], r["seed"]) not in keep] + results
    lines = reference_lines()
    rows = summarize(results)
    args.out.mkdir(parents=True, exist_ok=True)
    command = " ".join(["python -m agents.diagnose", *(argv or sys.argv[1:])])
    (args.out / "diagnosis.json").write_text(json.dumps(
        {"command": command, "budget_servo_ticks": args.budget, "lines": lines, "rows": rows,
         "variants": {k: asdict(v) for k, v in VARIANTS.items()}, "runs": results},
        indent=1) + "\n")
    text = markdown(rows, lines, args.budget)
    (args.out / "diagnosis.md").write_text(text + "\n")
    if args.readme:
        from baselines.reporting import replace_block

        replace_block(args.readme, "diagnosis", text)
    plot(results, lines, args.out / "diagnosis.png")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
