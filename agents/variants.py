"""The learned variants compared at one budget, on the validation split alone.

    python -m agents.variants [--budget 1007616] [--root agents/variants] [--readme README.md]
                              [--split-episodes 64] [--json FILE] [--block variants]

``--root agents/ablations-v1 --block ablations-v1`` reads the -v1 PPO study's one-factor
ablation (its gamma against v0's) in the same way: every variant of one root must have trained
on one id, which the table names.

Each variant is a folder of ``agents/variants/`` holding one shipped run per training seed
(``agents.select --ship``: each run's ``agent.json`` and validation log ``evaluations.npz``).
Every run evaluated its checkpoints on the same 32 validation episodes as it trained; a
variant's score at the budget is, per seed, the best of its evaluations at or before
``budget`` agent steps (what a run of that budget would have selected: a constant learning
rate and clip range make a longer run's first ``budget`` steps that shorter run), then the
mean and the spread over seeds. The CPU time per run is its training's wall time on one thread.
The held-out test split plays no part: it is the headroom table's (``agents.headroom``).

Then each shipped run's selected checkpoint (its NumPy export) plays ``--split-episodes`` fresh
episodes of the *training* split and as many fresh *validation* episodes (seeds from
:data:`SPLIT_SEED`, neither the training env's nor the selection's), mean and IQM. Compare
variants within a split, not a split with the other: the splits are regions of the hand's
parameters (:mod:`haptic_gym.tasks.contact.splits`) and the training split holds the extreme grip
stiffnesses, the hardest hands. Within the training split, an input that helps should help on
the very hands a run trained on: an informed variant below the blind one there is not
misled by unseen hands, it failed to use what it was told.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Where the variants' shipped runs live, a folder per variant.
ROOT = Path("agents/variants")
#: The comparison's budget in agent steps: 1M, where PPO's runs (rollouts of 8 envs x 1024
#: steps) end their last rollout, at 123 x 8192.
BUDGET = 1_007_616
#: First seed of the fresh train- and validation-split episodes of the split diagnostic.
SPLIT_SEED = 70_000
#: The randomised id, on which every variant trained.
RANDOMIZED = "HapticGym/Randomized-v0"
#: What each variant is, for the table.
DESCRIPTIONS = {
    "ppo-history4": "PPO, MLP, the last 4 frames (the shipped reference's configuration)",
    "ppo-history16": "PPO, MLP, the last 16 frames (80 ms of the contact)",
    "ppo-informed": "PPO, MLP, 4 frames and the episode's parameters (not blind)",
    "tqc-history4": "TQC (sb3-contrib), MLP, the last 4 frames",
    "ppo-lstm": "recurrent PPO (sb3-contrib), an LSTM over the frames",
    # The -v1 study's one-factor ablation (agents/ablations-v1): which change carries its gain.
    "ppo-v1": "PPO, v0's tuned entry (gamma 0.995): the board's `ppo-v1`",
    "ppo-v1-gamma-0.99": "PPO, v0's tuned entry with gamma 0.99",
    "ppo-swept-v1": "PPO, the -v1 study's best trial (gamma 0.99): the board's `ppo-swept-v1`",
    "ppo-swept-v1-gamma-0.995": "PPO, the -v1 study's best trial with gamma 0.995",
}


def variant_scores(folder: Path, budget: int) -> dict[str, Any]:
    """One variant's per-seed best validation return within ``budget`` and its runs' CPU
    time.

    Raises:
        ValueError: on a folder without runs, or a run with no evaluation within the budget.
    """
    runs = sorted(p for p in folder.iterdir() if (p / "agent.json").is_file())
    if not runs:
        raise ValueError(f"{folder} holds no shipped run (no */agent.json)")
    seeds, best, hours, steps, trained = [], [], [], [], []
    for run in runs:
        meta = json.loads((run / "agent.json").read_text())
        with np.load(run / "evaluations.npz") as log:
            at, returns = log["timesteps"], log["results"].mean(axis=1)
        within = at <= budget
        if not within.any():
            raise ValueError(f"{run}: no validation evaluation within {budget} steps")
        pick = int(np.argmax(np.where(within, returns, -np.inf)))
        seeds.append(int(meta["seed"]))
        best.append(float(returns[pick]))
        steps.append(int(at[pick]))
        hours.append(float(meta["wall_time_s"]) / 3600.0)
        trained.append(int(meta["timesteps"]))
    return {"seeds": seeds, "best": best, "steps": steps, "cpu_hours": hours,
            "timesteps": trained, "algo": meta["algo"], "env_kwargs": meta["env_kwargs"],
            "env_id": meta.get("env_id", RANDOMIZED)}


def split_returns(run: Path, split: str, episodes: int) -> np.ndarray:
    """A shipped run's returns on ``episodes`` fresh episodes of ``split`` of the randomised
    id (seeds from :data:`SPLIT_SEED`), with its own env options (``informed`` included)."""
    from agents.report import load_run_policy
    from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy

    meta, policy = load_run_policy(run)
    env_id = meta.get("env_id", RANDOMIZED)
    env_kwargs = env_kwargs_for(env_id, split, **meta.get("env_kwargs", {}))
    seeds = range(SPLIT_SEED, SPLIT_SEED + episodes)
    records = evaluate_policy(run.name, env_kwargs, lambda venv: policy, seeds, env_id)
    return np.array([r["return"] for r in records])


def split_gaps(folder: Path, episodes: int) -> dict[str, dict[str, list[float]]]:
    """Per split, per run of a variant, its mean and IQM return on fresh episodes."""
    from haptic_gym.evaluation.statistics import iqm

    runs = sorted(p for p in folder.iterdir() if (p / "agent.json").is_file())
    out: dict[str, dict[str, list[float]]] = {}
    for split in ("train", "validation"):
        returns = [split_returns(run, split, episodes) for run in runs]
        out[split] = {"mean": [float(r.mean()) for r in returns],
                      "iqm": [float(iqm(r)[0]) for r in returns]}
    return out


def table(root: Path, budget: int, split_episodes: int = 0,
          command: str = "python -m agents.variants --readme README.md",
          ) -> tuple[str, dict[str, Any]]:
    """The comparison's Markdown and record (with the split diagnostic when
    ``split_episodes`` > 0); ``command`` is the one the text names as its source.

    Raises:
        ValueError: when the variants trained on more than one id.
    """
    variants = {p.name: variant_scores(p, budget) for p in sorted(root.iterdir()) if p.is_dir()}
    env_ids = sorted({v["env_id"] for v in variants.values()})
    if len(env_ids) != 1:
        raise ValueError(f"the variants under {root} trained on several ids: {env_ids}; "
                         f"compare variants of one id")
    if split_episodes:
        for name, v in variants.items():
            v["split_means"] = split_gaps(root / name, split_episodes)
    lines = [f"Learned variants on `{env_ids[0]}`, each at its best validation "
             f"checkpoint within {budget:,} agent steps (32 validation episodes, the same for "
             f"every run; mean over training seeds, each seed's in brackets); CPU hours per "
             f"run of its whole training (`{command}`):", "",
             "| variant | what | seeds | best validation return | per seed | CPU h per run "
             "(steps trained) |", "|---|---|---|---|---|---|"]
    ranked = sorted(variants.items(), key=lambda kv: -np.mean(kv[1]["best"]))
    for name, v in ranked:
        per_seed = ", ".join(f"{b:.1f}" for b in v["best"])
        lines.append(f"| `{name}` | {DESCRIPTIONS.get(name, v['algo'])} | {len(v['seeds'])} | "
                     f"{np.mean(v['best']):.1f} | {per_seed} | {np.mean(v['cpu_hours']):.2f} "
                     f"({v['timesteps'][0]:,}) |")
    best = ranked[0][0]
    lines += ["", f"Best on validation at this budget: `{best}`."]
    if split_episodes:
        lines += ["", f"Each variant's selected checkpoints on {split_episodes} fresh episodes "
                  f"of the training split and of the validation split (seeds from "
                  f"{SPLIT_SEED}; mean over runs of each run's mean or IQM return). Compare "
                  f"variants within a split: the training split holds the hardest hands.", "",
                  "| variant | train: mean | train: IQM | validation: mean | validation: IQM |",
                  "|---|---|---|---|---|"]
        for name, v in ranked:
            cells = [f"{np.mean(v['split_means'][split][stat]):.1f}"
                     for split in ("train", "validation") for stat in ("mean", "iqm")]
            lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(lines), {"budget": budget, "split_episodes": split_episodes,
                              "variants": variants, "best": best}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.variants", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", type=int, default=BUDGET)
    parser.add_argument("--root", type=Path, default=ROOT)
    parser.add_argument("--readme", type=Path)
    parser.add_argument("--block", default="variants",
                        help="the generated block --readme rewrites (wherever it is held)")
    parser.add_argument("--json", type=Path, default=Path("baselines/results/variants.json"))
    parser.add_argument("--split-episodes", type=int, default=64,
                        help="fresh train/validation episodes per run (0: skip)")
    args = parser.parse_args(argv)
    try:
        if args.budget < 1:
            raise ValueError(f"--budget must be positive, got {args.budget}")
        if not args.root.is_dir():
            raise ValueError(f"no variants folder {args.root}")
        if args.split_episodes < 0:
            raise ValueError(f"--split-episodes must be >= 0, got {args.split_episodes}")
        text, record = table(args.root, args.budget, args.split_episodes,
                             " ".join(["python -m agents.variants",
                                       *(sys.argv[1:] if argv is None else argv)]))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(text)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    if args.readme is not None:
        from baselines.reporting import replace_block

        replace_block(args.readme, args.block, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
