"""Protocol v4's headroom: how far above the tuned constant any row could score, and the
Randomized gap split into inference and control.

    python -m tools.headroom_v4 [--readme README.md] [--json baselines/results/headroom_v4.json]

**The room on the board.** The ceiling (:mod:`haptic_gym.ceiling`'s record) and the hindsight
constant scored as protocol v4 scores a fixed controller: per aggregated id, ``100 (IQM(R) -
IQM(R_random)) / (IQM(R_tuned) - IQM(R_random))``, then the aggregate IQM over the ids with its
interval, the optimality gap and the probability of improvement over the tuned constant
(:func:`haptic_gym.score.aggregate.aggregate_estimates`). No row can score above the ceiling's
score on an id, whatever it learns.

**Inference and control, on Randomized.** On the 100 held-out episodes of
``HapticGym/Randomized-v1`` (protocol v4's), the rows, each with the mean and the IQM of its
returns (95% stratified-bootstrap intervals; a learned method over its training seeds):

- the constant tuned on validation (protocol v4's reference) and the blind rows of the board
  that choose a damping from what they sense: identify-then-damp, PPO and SAC (their cards);
- the **known-hand constant** (:mod:`haptic_gym.known_hand`): told the episode's parameters,
  one damping chosen by a regression fit on thousands of training episodes. A causal
  controller that knows the hand and holds one damping;
- the hindsight constant and the ceiling (:mod:`haptic_gym.ceiling`'s record): the best
  constant of each episode, and the best plan of any law and damping schedule, after the fact.

The gap from the tuned constant to the ceiling splits at the known-hand constant (what knowing
the parameters buys with one damping: the inference a blind controller could do at best), at
the hindsight constant (what the parameters do not say, and the regression's error), and at the
ceiling (what more than one damping buys: control). The ``headroom-v4`` block of the docs'
learning page is regenerated from here.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RANDOMIZED = "HapticGym/Randomized-v1"
PROTOCOL = "v4"
#: The blind board rows compared, by their cards' names (a method over its seeds).
METHODS = {"identify-then-damp": ("identify-then-damp",),
           "ppo": tuple(f"ppo-seed{i}" for i in range(5)),
           "sac": tuple(f"sac-seed{i}" for i in range(5)),
           "ppo-v1": tuple(f"ppo-v1-seed{i}" for i in range(3))}
#: What each learned method was trained on.
TRAINED_ON = {"ppo": "Randomized-v0", "sac": "Randomized-v0", "ppo-v1": "Randomized-v1"}


def measure() -> dict[str, Any]:
    """Every row's held-out returns on :data:`RANDOMIZED` and their statistics."""
    from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy
    from haptic_gym.evaluation.statistics import intervals
    from haptic_gym.known_hand import SHIPPED_FIT, shipped
    from haptic_gym.score.protocol import episodes_fingerprint, get_protocol
    from haptic_gym.score.running import load_references
    from tools.ceiling import card_returns, ceiling_file

    protocol = get_protocol(PROTOCOL)
    seeds = protocol.seeds(RANDOMIZED)
    ceiling = json.loads(ceiling_file(PROTOCOL).read_text())
    if ceiling["episodes_fingerprint"] != episodes_fingerprint(protocol):
        raise ValueError("the shipped ceiling is of other episodes: python -m tools.ceiling")
    by_seed = {e["seed"]: e for e in ceiling["episodes"][RANDOMIZED]}
    references = load_references(protocol)
    if references is None:
        raise ValueError(f"protocol {PROTOCOL} ships no references")
    tuned = {int(r["seed"]): float(r["return"])
             for r in references[protocol.upper_reference][RANDOMIZED]}
    cards = card_returns(PROTOCOL)
    fit = shipped()
    played = evaluate_policy("known-hand-constant",
                             env_kwargs_for(RANDOMIZED, protocol.split, informed=True,
                                            action_repeat=10),
                             lambda venv: fit, seeds, RANDOMIZED)
    rows: dict[str, np.ndarray] = {"tuned-constant": np.array([[tuned[s] for s in seeds]])}
    kinds = {"tuned-constant": "reference (validation)"}
    for method, names in METHODS.items():
        rows[method] = np.array([[cards[n][RANDOMIZED][s] for s in seeds] for n in names])
        kinds[method] = (f"blind, {len(names)} run{'s' if len(names) > 1 else ''}"
                         + (f", trained on {TRAINED_ON[method]}" if method in TRAINED_ON
                            else ""))
    rows["known-hand-constant"] = np.array([[r["return"] for r in played]])
    kinds["known-hand-constant"] = "informed reference (causal)"
    rows["hindsight-constant"] = np.array([[by_seed[s]["hindsight_return"] for s in seeds]])
    kinds["hindsight-constant"] = "after the fact"
    rows["ceiling"] = np.array([[by_seed[s]["return"] for s in seeds]])
    kinds["ceiling"] = "after the fact"
    stats = {stat: intervals({"return": rows}, stat)["return"] for stat in ("mean", "iqm")}
    selection = json.loads(SHIPPED_FIT.read_text())["selection"]
    return {"room": _room(protocol, ceiling, references), "curves": _curves(),
            "env_id": RANDOMIZED,
            "protocol": PROTOCOL, "seeds": seeds, "kinds": kinds, "order": list(rows),
            "room_ids": list(protocol.aggregate_ids),
            "returns": {name: m.tolist() for name, m in rows.items()}, "statistics": stats,
            "known_hand_actions": [float(fit.choose(
                np.atleast_2d(e))[0]) for e in _features(seeds)],
            "fit": {"training_episodes": len(fit.seeds), "penalty": fit.penalty,
                    "selection": selection}}


def _room(protocol: Any, ceiling: dict[str, Any], references: dict[str, Any]
          ) -> dict[str, Any]:
    """The ceiling's and the hindsight constant's v4 scores: per aggregated id and overall."""
    from haptic_gym.score.aggregate import ScenarioReturns, aggregate_estimates, run_scores

    def returns(name: str, env_id: str, seeds: list[int]) -> np.ndarray:
        by_seed = {int(r["seed"]): float(r["return"]) for r in references[name][env_id]}
        return np.array([by_seed[s] for s in seeds])

    out: dict[str, Any] = {}
    for row, key in (("ceiling", "return"), ("hindsight-constant", "hindsight_return")):
        scenarios = {}
        for env_id in protocol.aggregate_ids:
            seeds = protocol.seeds(env_id)
            by_seed = {e["seed"]: e[key] for e in ceiling["episodes"][env_id]}
            scenarios[env_id] = ScenarioReturns(
                np.array([[by_seed[s] for s in seeds]]),
                returns(protocol.lower_reference, env_id, seeds),
                returns(protocol.upper_reference, env_id, seeds))
        per_id = run_scores(scenarios)[0]
        out[row] = {"scenarios": {env_id: float(v) for env_id, v in
                                  zip(scenarios, per_id, strict=True)},
                    **aggregate_estimates(scenarios, reps=protocol.bootstrap_reps)}
    return out


#: The runs retrained on the -v1 task, whose validation curves the block shows.
V1_RUNS = ROOT / "agents" / "runs-v1"
#: The curves' figure.
CURVES_FIGURE = ROOT / "agents" / "figures" / "ppo_v1_curves.png"


def _curves() -> dict[str, Any]:
    """The -v1 runs' validation curves (the checkpoint-selection episodes, 32 of the validation
    split) beside the constant tuned on those episodes and the hindsight constant on them."""
    import haptic_gym
    from agents.train import EVAL_SEED, validation_env_kwargs
    from haptic_gym.controllers.policies import CONSTANT_GRID
    from haptic_gym.evaluation.episodes import constant_returns

    runs = []
    for run in sorted(V1_RUNS.iterdir()):
        meta = json.loads((run / "agent.json").read_text())
        with np.load(run / "evaluations.npz") as log:
            returns = log["results"].mean(axis=1)
            steps = log["timesteps"]
            ticks = steps * int(meta.get("servo_ticks_per_step", 1))
        runs.append({"name": run.name, "seed": meta["seed"], "ticks": ticks.tolist(),
                     "steps": steps.tolist(),
                     "returns": returns.tolist(), "decisions": meta["timesteps"],
                     "minutes": meta["wall_time_s"] / 60.0,
                     "selected_step": meta["selected"]["step"], "env_id": meta["env_id"],
                     "episodes": meta["selected"]["episodes"]})
    env_id = runs[0]["env_id"]
    episodes = runs[0]["episodes"]
    kwargs = validation_env_kwargs(env_id, {**haptic_gym.ENV_IDS[env_id], "action_repeat": 10})
    grid = constant_returns(kwargs, CONSTANT_GRID, range(EVAL_SEED, EVAL_SEED + episodes))
    best = int(np.argmax(grid.mean(axis=1)))
    return {"runs": runs, "env_id": env_id, "episodes": episodes,
            "tuned_constant": {"action": CONSTANT_GRID[best],
                               "mean_return": float(grid[best].mean())},
            "hindsight_constant": float(grid.max(axis=0).mean())}


def curves_figure(curves: dict[str, Any], path: Path = CURVES_FIGURE) -> Path:
    """Each -v1 run's validation return against servo ticks, with the two constants' lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for run in curves["runs"]:
        ax.plot(np.array(run["ticks"]) / 1e6, run["returns"], lw=1.4,
                label=f"PPO seed {run['seed']}")
    ax.axhline(curves["tuned_constant"]["mean_return"], color="tab:gray", ls="--",
               label=f"constant tuned on these episodes (a = "
                     f"{curves['tuned_constant']['action']})")
    ax.axhline(curves["hindsight_constant"], color="tab:green", ls=":",
               label="best constant per episode, in hindsight")
    ax.set_xlabel("servo ticks [millions]")
    ax.set_ylabel(f"mean validation return ({curves['episodes']} episodes)")
    ax.set_yscale("symlog", linthresh=10.0)
    ax.set_title(f"PPO retrained on {curves['env_id']}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _features(seeds: Sequence[int]) -> np.ndarray:
    from haptic_gym.known_hand import episode_features

    return episode_features(RANDOMIZED, "test", seeds)


def _room_lines(room: dict[str, Any], ids: list[str]) -> list[str]:
    lines = ["| row | aggregate IQM score [95% CI] | optimality gap | P(better than "
             "tuned-constant) [95% CI] | " + " | ".join(i.split("/")[-1] for i in ids) + " |",
             "|---|---|---|---|" + "---|" * len(ids)]
    for name in ("ceiling", "hindsight-constant"):
        v = room[name]
        q, p = v["iqm"], v["probability_of_improvement"]
        # Three decimals: the room above the tuned constant is a small fraction of a point.
        lines.append(f"| `{name}` | {q[0]:.3f} [{q[1]:.3f}, {q[2]:.3f}] "
                     f"| {v['optimality_gap'][0]:.3f} | {p[0]:.3f} [{p[1]:.3f}, {p[2]:.3f}] | "
                     + " | ".join(f"{v['scenarios'][i]:.3f}" for i in ids) + " |")
    return lines


def block(result: dict[str, Any]) -> str:
    stats = result["statistics"]
    tuned = {stat: stats[stat]["tuned-constant"][0] for stat in stats}
    ceiling = {stat: stats[stat]["ceiling"][0] for stat in stats}

    def closed(stat: str, value: float) -> str:
        gap = ceiling[stat] - tuned[stat]
        if gap <= 1e-9 * max(1.0, abs(tuned[stat])):
            return "-"
        share = 100 * (value - tuned[stat]) / gap
        # A share that is the sums' rounding (a row equal to the tuned constant) reads 0%.
        return f"{(share if abs(share) >= 1e-6 else 0.0):.3g}%"

    fit = result["fit"]
    actions = np.array(result["known_hand_actions"])
    lines = [f"Regenerated by `python -m tools.headroom_v4 --readme README.md`. The room on "
             f"protocol {result['protocol']}'s board: the ceiling and the hindsight constant "
             f"scored as v4 scores a fixed controller (the tuned constant is 100 by "
             f"definition, every row of the board is at or below the ceiling on every "
             f"episode):", "", *_room_lines(result["room"], result["room_ids"]), "",
             f"Inference and control, on protocol "
             f"{result['protocol']}'s {len(result['seeds'])} held-out episodes of "
             f"{result['env_id']} (the same for every row; 95% stratified-bootstrap intervals, "
             f"a learned method's over its training seeds). The known-hand constant is fit on "
             f"{fit['training_episodes']} training episodes, its ridge penalty "
             f"{fit['penalty']:g} chosen on "
             f"{len(fit['selection']['penalties'])} candidates by the validation IQM "
             f"(`python -m haptic_gym.known_hand`).", "",
             "| row | kind | mean return [95% CI] | IQM return [95% CI] | gap to the ceiling "
             "closed (mean / IQM) |", "|---|---|---|---|---|"]
    for name in result["order"]:
        kind = result["kinds"][name]
        m, q = stats["mean"][name], stats["iqm"][name]
        lines.append(f"| `{name}` | {kind} | {m[0]:.4g} [{m[1]:.4g}, {m[2]:.4g}] "
                     f"| {q[0]:.4g} [{q[1]:.4g}, {q[2]:.4g}] "
                     f"| {closed('mean', m[0])} / {closed('iqm', q[0])} |")
    curves = result["curves"]
    lines += ["", f"PPO retrained on {curves['env_id']} (v0's tuned hyperparameters, "
                  f"`agents/runs-v1`): its validation return ({curves['episodes']} episodes, "
                  f"the checkpoint-selection set; on them the constant tuned there scores "
                  f"{curves['tuned_constant']['mean_return']:.4g} and the hindsight constant "
                  f"{curves['hindsight_constant']:.4g}), the figure "
                  f"`agents/figures/ppo_v1_curves.png`:", "",
              "| run | decisions | CPU minutes | first | best (at decision) | last | last minus "
              "five evaluations before | selected at |", "|---|---|---|---|---|---|---|---|"]
    for run in curves["runs"]:
        r = np.array(run["returns"])
        top = int(np.argmax(r))
        steps = np.array(run["steps"])
        lines.append(f"| `{run['name']}` | {run['decisions']:,} | {run['minutes']:.1f} "
                     f"| {r[0]:.4g} | {r[top]:.4g} ({int(steps[top]):,}) | {r[-1]:.4g} "
                     f"| {r[-1] - r[max(0, len(r) - 6)]:+.3g} | {run['selected_step']:,} |")
    no_damping = float(np.mean(actions == -1.0))
    lines += ["", f"The known-hand constant holds no damping on {100 * no_damping:.0f}% of the "
                  f"test episodes; its other choices span "
                  f"{actions.min():g} to {actions.max():g}."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.headroom_v4", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--readme", type=Path, help="rewrite the headroom-v4 block beside it")
    parser.add_argument("--json", type=Path, default=ROOT / "baselines/results/headroom_v4.json")
    args = parser.parse_args(argv)
    try:
        result = measure()
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from haptic_gym.score.card import portable

    args.json.write_text(json.dumps(portable(result), indent=1, sort_keys=True) + "\n")
    curves_figure(result["curves"])
    text = block(result)
    if args.readme is not None:
        from baselines.reporting import replace_block

        replace_block(args.readme.resolve(), "headroom-v4", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
