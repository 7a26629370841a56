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
           "ppo-v1": tuple(f"ppo-v1-seed{i}" for i in range(3)),
           "ppo-asymmetric-v1": tuple(f"ppo-asymmetric-v1-seed{i}" for i in range(3)),
           "rma-student-v1": tuple(f"rma-student-v1-seed{i}" for i in range(3)),
           "ppo-suite-v1": tuple(f"ppo-suite-v1-seed{i}" for i in range(3)),
           "ppo-swept-v1": tuple(f"ppo-swept-v1-seed{i}" for i in range(5)),
           "sac-v1": tuple(f"sac-v1-seed{i}" for i in range(3)),
           "ppo-lstm-v1": tuple(f"ppo-lstm-v1-seed{i}" for i in range(3)),
           "tqc-v1": tuple(f"tqc-v1-seed{i}" for i in range(5)),
           "ppo-swept-suite-v1": tuple(f"ppo-swept-suite-v1-seed{i}" for i in range(3)),
           "ppo-lstm-suite-v1": tuple(f"ppo-lstm-suite-v1-seed{i}" for i in range(3))}
#: What each learned method was trained on.
TRAINED_ON = {"ppo": "Randomized-v0", "sac": "Randomized-v0", "ppo-v1": "Randomized-v1",
              "ppo-asymmetric-v1": "Randomized-v1, the critic informed",
              "rma-student-v1": "Randomized-v1, fitted to an informed teacher",
              "ppo-suite-v1": "the four aggregated -v1 ids",
              "ppo-swept-v1": "Randomized-v1, hyperparameters swept on it",
              "sac-v1": "Randomized-v1",
              "ppo-lstm-v1": "Randomized-v1, an LSTM over single frames",
              "tqc-v1": "Randomized-v1, quantile critics",
              "ppo-swept-suite-v1": "the four aggregated -v1 ids, hyperparameters swept on "
                                    "Randomized-v1",
              "ppo-lstm-suite-v1": "the four aggregated -v1 ids, an LSTM over single frames"}
#: The evaluations at a curve's end over which its spread is read (:func:`tail_spread`).
TAIL_EVALUATIONS = 6
#: The -v1 methods whose seed-0 dampings the "what each method learned" figure draws, by
#: their shipped folders' prefixes in ``agents/runs-v1``.
LEARNED_FIGURE_METHODS = ("ppo", "ppo-swept", "sac", "ppo-asymmetric", "rma-student",
                          "ppo-suite", "ppo-lstm", "tqc", "ppo-swept-suite", "ppo-lstm-suite")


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
    from haptic_gym.score.contestants import resolve

    for run in sorted(LONG_RUNS.iterdir()) if LONG_RUNS.is_dir() else ():
        # A longer run is not on the board (so not among the ceiling's warm starts): played
        # here on the same episodes, as the score runner plays a row.
        meta = json.loads((run / "agent.json").read_text())
        contestant = resolve(str(run))
        name = f"{_method(run.name)}-v1-longer"
        long_played = evaluate_policy(
            name, env_kwargs_for(RANDOMIZED, protocol.split, **contestant.env_kwargs),
            lambda venv, c=contestant: c.make_policy(venv, RANDOMIZED, protocol), seeds,
            RANDOMIZED)
        rows[name] = np.array([[r["return"] for r in long_played]])
        kinds[name] = (f"blind, 1 run of {meta['timesteps'] / 1e6:.0f}M decisions, trained on "
                       f"{meta['env_id'].split('/')[-1]}; not a board row")
    rows["known-hand-constant"] = np.array([[r["return"] for r in played]])
    kinds["known-hand-constant"] = "informed reference (causal)"
    rows["hindsight-constant"] = np.array([[by_seed[s]["hindsight_return"] for s in seeds]])
    kinds["hindsight-constant"] = "after the fact"
    rows["ceiling"] = np.array([[by_seed[s]["return"] for s in seeds]])
    kinds["ceiling"] = "after the fact"
    stats = {stat: intervals({"return": rows}, stat)["return"] for stat in ("mean", "iqm")}
    selection = json.loads(SHIPPED_FIT.read_text())["selection"]
    per_id = per_id_means_and_iqms(
        {"tuned-constant": [{env_id: {int(r["seed"]): float(r["return"])
                                      for r in references[protocol.upper_reference][env_id]}
                             for env_id in protocol.aggregate_ids}],
         **{method: [cards[n] for n in names] for method, names in METHODS.items()}},
        {env_id: protocol.seeds(env_id) for env_id in protocol.aggregate_ids})
    return {"room": _room(protocol, ceiling, references), "curves": _curves(),
            "learned": _learned(seeds, by_seed),
            "env_id": RANDOMIZED,
            "protocol": PROTOCOL, "seeds": seeds, "kinds": kinds, "order": list(rows),
            "room_ids": list(protocol.aggregate_ids),
            "returns": {name: m.tolist() for name, m in rows.items()}, "statistics": stats,
            "per_id": per_id,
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
#: Longer runs of a -v1 method, whose curves show whether more budget helps: not board rows
#: (the board reads :data:`V1_RUNS` alone).
LONG_RUNS = ROOT / "agents" / "runs-v1-long"
#: The curves' figure.
CURVES_FIGURE = ROOT / "agents" / "figures" / "ppo_v1_curves.png"
#: What each method learned: its damping against time and against the episode.
LEARNED_FIGURE = ROOT / "agents" / "figures" / "v1_damping.png"


def _method(run_name: str) -> str:
    return run_name.rsplit("-seed", 1)[0]


def _validation_constants(kwargs_by_id: dict[str, tuple[dict, list[int]]]) -> dict[str, Any]:
    """The constant of the grid tuned on these validation episodes (the best mean over all of
    them) and the hindsight constant's mean on them (each episode's best)."""
    from haptic_gym.controllers.policies import CONSTANT_GRID
    from haptic_gym.evaluation.episodes import constant_returns

    grid = np.concatenate([constant_returns(kwargs, CONSTANT_GRID, seeds)
                           for kwargs, seeds in kwargs_by_id.values()], axis=1)
    best = int(np.argmax(grid.mean(axis=1)))
    return {"tuned_constant": {"action": CONSTANT_GRID[best],
                               "mean_return": float(grid[best].mean())},
            "hindsight_constant": float(grid.max(axis=0).mean())}


def _curves() -> dict[str, Any]:
    """The -v1 runs' validation curves (their checkpoint-selection episodes), with the constant
    tuned on those episodes and the hindsight constant on them, per validation set: 32
    validation episodes of Randomized-v1, or the suite's mix of every aggregated id. A student
    has no training curve of its own: its teacher's (informed) is drawn, and the student's
    return on the same episodes beside it."""
    import haptic_gym
    from agents.suite import SUITE, VALIDATION_PER_ID
    from agents.train import EVAL_SEED, validation_env_kwargs

    runs = []
    folders = [(run, False) for run in sorted(V1_RUNS.iterdir())]
    if LONG_RUNS.is_dir():
        folders += [(run, True) for run in sorted(LONG_RUNS.iterdir())]
    for run, probe in folders:
        meta = json.loads((run / "agent.json").read_text())
        student = (run / "teacher_evaluations.npz").is_file()
        log_file = run / ("teacher_evaluations.npz" if student else "evaluations.npz")
        with np.load(log_file) as log:
            returns = log["results"].mean(axis=1)
            steps = log["timesteps"]
        repeat = int(meta.get("servo_ticks_per_step", 1))
        selected = meta["teacher"]["selected"] if student else meta["selected"]
        runs.append({"name": run.name, "seed": meta["seed"], "probe": probe,
                     "method": _method(run.name) + (" (longer budget, not a board row)"
                                                    if probe else ""),
                     "ticks": (steps * repeat).tolist(), "steps": steps.tolist(),
                     "returns": returns.tolist(), "decisions": meta["timesteps"],
                     "minutes": meta["wall_time_s"] / 60.0,
                     "selected_step": selected["step"], "env_id": meta["env_id"],
                     "validation": "suite" if "suite" in meta else meta["env_id"],
                     "curve_of": "the informed teacher" if student else "the run",
                     "student_return": meta["selected"]["mean_return"] if student else None,
                     "episodes": selected["episodes"]})
    constants = {}
    for validation in sorted({r["validation"] for r in runs}):
        episodes = next(r["episodes"] for r in runs if r["validation"] == validation)
        if validation == "suite":
            ids = {env_id: (validation_env_kwargs(env_id, {**haptic_gym.ENV_IDS[env_id],
                                                           "action_repeat": 10}),
                            list(range(EVAL_SEED + j * VALIDATION_PER_ID,
                                       EVAL_SEED + (j + 1) * VALIDATION_PER_ID)))
                   for j, env_id in enumerate(SUITE)}
        else:
            ids = {validation: (validation_env_kwargs(validation, {
                **haptic_gym.ENV_IDS[validation], "action_repeat": 10}),
                list(range(EVAL_SEED, EVAL_SEED + episodes)))}
        constants[validation] = {"episodes": episodes, **_validation_constants(ids)}
    return {"runs": runs, "constants": constants}


def method_colours(methods: Sequence[str]) -> dict[str, Any]:
    """One colour per -v1 method (its shipped folders' prefix, ``ppo-swept``), the same in
    both figures: tab10 in :data:`LEARNED_FIGURE_METHODS`' order, without tab10's green and
    grey, which mark the constants' lines, then black and tab20's light blue; the others
    sorted after those.

    Raises:
        ValueError: on more methods than the palette's ten colours.
    """
    from matplotlib import colormaps

    palette = [colormaps["tab10"](i) for i in (0, 1, 3, 4, 5, 6, 8, 9)]
    palette += [(0.0, 0.0, 0.0, 1.0), colormaps["tab20"](1)]
    order = [m for m in LEARNED_FIGURE_METHODS if m in methods]
    order += sorted(set(methods) - set(order))
    if len(order) > len(palette):
        raise ValueError(f"the figures have colours for {len(palette)} methods, "
                         f"not {len(order)}")
    return dict(zip(order, palette, strict=False))


def curves_figure(curves: dict[str, Any], path: Path = CURVES_FIGURE) -> Path:
    """Each -v1 run's validation return against servo ticks, one panel per validation set,
    with the two constants' lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = list(curves["constants"])
    fig, axes = plt.subplots(1, len(sets), figsize=(6.0 * len(sets), 4.2), squeeze=False)
    # A longer run takes its method's colour, dashed.
    colours = method_colours({_method(r["name"]) for r in curves["runs"]})
    for ax, validation in zip(axes[0], sets, strict=True):
        constants = curves["constants"][validation]
        labelled = set()
        for run in (r for r in curves["runs"] if r["validation"] == validation):
            label = run["method"] + (" (its informed teacher)" if run["student_return"]
                                     is not None else "")
            ax.plot(np.array(run["ticks"]) / 1e6, run["returns"], lw=1.2,
                    ls="--" if run["probe"] else "-",
                    color=colours[_method(run["name"])],
                    label=None if label in labelled else label)
            labelled.add(label)
            if run["student_return"] is not None:
                ax.plot([run["ticks"][-1] / 1e6], [run["student_return"]], "v",
                        color=colours[_method(run["name"])],
                        label=None if "student" in labelled else "the blind student")
                labelled.add("student")
        ax.axhline(constants["tuned_constant"]["mean_return"], color="tab:gray", ls="--",
                   label=f"constant tuned on these episodes (a = "
                         f"{constants['tuned_constant']['action']})")
        ax.axhline(constants["hindsight_constant"], color="tab:green", ls=":",
                   label="best constant per episode, in hindsight")
        ax.set_xlabel("servo ticks [millions]")
        ax.set_ylabel(f"mean validation return ({constants['episodes']} episodes)")
        ax.set_yscale("symlog", linthresh=10.0)
        title = ("the suite's mix: 8 validation episodes of each aggregated -v1 id"
                 if validation == "suite" else f"{validation}'s validation split")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _learned(seeds: list[int], ceiling_by_seed: dict[int, Any]) -> dict[str, Any]:
    """Each :data:`LEARNED_FIGURE_METHODS`' seed-0 run on the held-out Randomized episodes:
    its damping at every servo tick (median and quartiles over the episodes against time),
    its mean damping per episode beside that episode's hindsight constant and hand mass."""
    from haptic_gym.ceiling import played_traces
    from haptic_gym.evaluation.episodes import env_kwargs_for
    from haptic_gym.score.contestants import resolve
    from haptic_gym.tasks.contact.task import action_to_damping

    hands = _features(seeds)
    from haptic_gym.sim.params import PHANTOM_TIMING
    from haptic_gym.tasks.contact.task import DEFAULT_ALPHA_MAX

    # Every tenth servo tick is drawn: one point per decision of the 10-tick agents.
    out: dict[str, Any] = {"plot_dt": 10 * PHANTOM_TIMING.servo_dt, "methods": {},
                           "hand_mass": (0.3 * np.exp(hands[:, 0])).tolist(),
                           "hindsight_damping": [float(action_to_damping(
                               ceiling_by_seed[s]["hindsight_action"], DEFAULT_ALPHA_MAX))
                               for s in seeds]}
    for prefix in LEARNED_FIGURE_METHODS:
        folder = V1_RUNS / f"{prefix}-seed0"
        if not folder.is_dir():
            continue
        contestant = resolve(str(folder.relative_to(ROOT)) if folder.is_relative_to(ROOT)
                             else str(folder))
        kwargs = env_kwargs_for(RANDOMIZED, "test", **contestant.env_kwargs)
        traces = played_traces(kwargs, lambda venv, c=contestant: c.make_policy(
            venv, RANDOMIZED, None), seeds)
        # An episode that failed early stops there: the quartiles are over those still running.
        damping = np.full((len(seeds), max(len(a) for a in traces.actions)), np.nan)
        for row, actions in enumerate(traces.actions):
            damping[row, :len(actions)] = action_to_damping(actions, DEFAULT_ALPHA_MAX)
        out["methods"][prefix] = {
            "quartiles": np.nanpercentile(damping[:, ::10], [25, 50, 75], axis=0).tolist(),
            "episode_mean": [float(np.mean(action_to_damping(a, DEFAULT_ALPHA_MAX)))
                             for a in traces.actions]}
    return out


def learned_figure(learned: dict[str, Any], path: Path = LEARNED_FIGURE) -> Path:
    """What each method learned, on the held-out Randomized episodes: damping against time;
    each episode's mean damping against the damping of that episode's hindsight constant;
    and against the hand's mass."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15.0, 4.2))
    hindsight = np.array(learned["hindsight_damping"])
    mass = np.array(learned["hand_mass"])
    colours = method_colours(list(learned["methods"]))
    for name, m in learned["methods"].items():
        colour = colours[name]
        q = np.array(m["quartiles"])
        t = np.arange(q.shape[1]) * learned["plot_dt"]
        axes[0].plot(t, q[1], color=colour, lw=1.2, label=f"{name}-v1, seed 0")
        axes[0].fill_between(t, q[0], q[2], color=colour, alpha=0.15, lw=0)
        axes[1].scatter(hindsight, m["episode_mean"], s=10, color=colour, alpha=0.7,
                        label=f"{name}-v1")
        axes[2].scatter(mass, m["episode_mean"], s=10, color=colour, alpha=0.7,
                        label=f"{name}-v1")
    axes[0].set_xlabel("time in the episode [s]")
    axes[0].set_ylabel("commanded damping [N s/m] (median, quartiles)")
    # Most hands' hindsight constant is no damping: a linear scale near 0, log above.
    axes[1].set_xscale("symlog", linthresh=0.1)
    axes[1].set_xlabel("the episode's hindsight constant [N s/m]")
    axes[1].set_ylabel("the episode's mean commanded damping [N s/m]")
    axes[2].set_xscale("log")
    axes[2].set_xlabel("hand mass [kg]")
    axes[2].set_ylabel("the episode's mean commanded damping [N s/m]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small")
    fig.suptitle("What each -v1 method learned, on the held-out Randomized-v1 episodes",
                 fontsize=10)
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


def per_id_means_and_iqms(runs_by_row: dict[str, list[dict[str, dict[int, float]]]],
                          seeds_by_id: dict[str, list[int]]) -> dict[str, dict[str, list]]:
    """Each row's mean and IQM return on each id's episodes, pooled over the row's runs (a
    run is ``{env_id: {seed: return}}``), as rliable pools a ``(runs, episodes)`` matrix: the
    IQM is the mean of the middle half of every run's returns together.

    Raises:
        ValueError: when a run lacks an episode of ``seeds_by_id``.
    """
    from haptic_gym.evaluation.statistics import iqm

    out: dict[str, dict[str, list]] = {}
    for row, runs in runs_by_row.items():
        out[row] = {}
        for env_id, seeds in seeds_by_id.items():
            try:
                matrix = np.array([[run[env_id][s] for s in seeds] for run in runs])
            except KeyError as exc:
                raise ValueError(f"row {row!r} has no return of {env_id} episode {exc}") \
                    from None
            out[row][env_id] = [float(matrix.mean()), float(iqm(matrix)[0])]
    return out


def mean_cost_shares(returns: np.ndarray) -> tuple[float, float]:
    """How few episodes decide a row's mean: the largest episode's share of the row's total
    cost, and the three largest episodes' together. ``returns`` is the ``(runs, episodes)``
    matrix of a row; an episode's cost is minus its return averaged over the runs (the -v1
    rewards are costs, so every return is at most 0).

    Raises:
        ValueError: on a positive return, which is not a cost.
    """
    cost = -np.asarray(returns, dtype=float).mean(axis=0)
    if (cost < 0).any():
        raise ValueError("a return above 0 is not a cost: the shares read the -v1 rewards")
    top = np.sort(cost)[::-1]
    total = float(cost.sum())
    return (float(top[0]) / total, float(top[:3].sum()) / total) if total > 0 else (0.0, 0.0)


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
             "How few episodes decide a row's mean: the last column gives the largest "
             "episode's share of the row's total cost, and the three largest episodes'. "
             "Where they are large, the row's mean and its mean gap closed are the outcome "
             "of a few hands, and its IQM is the column to read (the board scores by "
             "IQMs).", "",
             "| row | kind | mean return [95% CI] | IQM return [95% CI] | gap to the ceiling "
             "closed (mean / IQM) | the mean's largest episode / three largest |",
             "|---|---|---|---|---|---|"]
    for name in result["order"]:
        kind = result["kinds"][name]
        m, q = stats["mean"][name], stats["iqm"][name]
        largest, three = mean_cost_shares(np.array(result["returns"][name]))
        lines.append(f"| `{name}` | {kind} | {m[0]:.4g} [{m[1]:.4g}, {m[2]:.4g}] "
                     f"| {q[0]:.4g} [{q[1]:.4g}, {q[2]:.4g}] "
                     f"| {closed('mean', m[0])} / {closed('iqm', q[0])} "
                     f"| {100 * largest:.0f}% / {100 * three:.0f}% |")
    per_id = result["per_id"]
    ids = list(next(iter(per_id.values())))
    lines += ["", "Mean against IQM on every aggregated id: each row's mean / IQM return on "
                  "each id's held-out episodes (the board's, pooled over a method's runs; "
                  "from the cards). Where the mean is far below the IQM, a few failing "
                  "episodes carry it.", "",
              "| row | " + " | ".join(i.split("/")[-1] for i in ids) + " |",
              "|---|" + "---|" * len(ids)]
    for name, by_id in per_id.items():
        lines.append(f"| `{name}` | " + " | ".join(
            f"{by_id[i][0]:.4g} / {by_id[i][1]:.4g}" for i in ids) + " |")
    curves = result["curves"]
    lines += ["", "The runs trained on the -v1 ids (`agents/runs-v1`; each method's "
                  "hyperparameters are on the learning page), their validation return on "
                  "their checkpoint-selection episodes; the figure "
                  "`agents/figures/ppo_v1_curves.png`. A student's curve is its informed "
                  "teacher's; the student's own return on those episodes is in "
                  "the last column. On each selection set, the constant tuned there and the "
                  "hindsight constant score:", ""]
    for validation, c in curves["constants"].items():
        where = ("the suite's mix (8 validation episodes of each aggregated id)"
                 if validation == "suite" else f"{c['episodes']} validation episodes of "
                                               f"{validation}")
        lines.append(f"- {where}: tuned constant {c['tuned_constant']['mean_return']:.4g} "
                     f"(a = {c['tuned_constant']['action']}), hindsight constant "
                     f"{c['hindsight_constant']:.4g};")
    lines += ["", "A curve is flat where both of the next-to-last columns are small: the "
                  "change over its last five evaluations, and the spread (largest minus "
                  "smallest) of its last six, which a curve that swings keeps large whatever "
                  "its two ends.", "",
              "| run | selection set | decisions | CPU minutes | first | best (at decision) "
              "| last | last minus five evaluations before | spread of the last six "
              "| selected at | the student |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for run in curves["runs"]:
        r = np.array(run["returns"])
        top = int(np.argmax(r))
        steps = np.array(run["steps"])
        student = ("-" if run["student_return"] is None else f"{run['student_return']:.4g}")
        where = "suite" if run["validation"] == "suite" else run["validation"].split("/")[-1]
        name = f"{run['name']}, longer budget" if run["probe"] else run["name"]
        lines.append(f"| `{name}` | {where} | {run['decisions']:,} | "
                     f"{run['minutes']:.1f} "
                     f"| {r[0]:.4g} | {r[top]:.4g} ({int(steps[top]):,}) | {r[-1]:.4g} "
                     f"| {r[-1] - r[max(0, len(r) - TAIL_EVALUATIONS)]:+.3g} "
                     f"| {tail_spread(r):.3g} "
                     f"| {run['selected_step']:,} "
                     f"| {student} |")
    lines += ["", *_budget_matched_lines(curves)]
    if any(run["probe"] for run in curves["runs"]):
        lines += ["", "A run marked *longer budget* (`agents/runs-v1-long`) is not a board row: "
                      "it shows what more decisions do to its method's curve."]
    no_damping = float(np.mean(actions == -1.0))
    lines += ["", f"The known-hand constant holds no damping on {100 * no_damping:.0f}% of the "
                  f"test episodes; its other choices span "
                  f"{actions.min():g} to {actions.max():g}."]
    return "\n".join(lines)


def tail_spread(returns: np.ndarray, evaluations: int = TAIL_EVALUATIONS) -> float:
    """The largest minus the smallest of a curve's last ``evaluations`` validation returns
    (all of them on a shorter curve): how far it still swings at the end of training.

    Raises:
        ValueError: on an empty curve or fewer than two evaluations asked.
    """
    r = np.asarray(returns, dtype=float)
    if r.size == 0 or evaluations < 2:
        raise ValueError(f"a spread needs a curve and at least two evaluations, not "
                         f"{r.size} returns and {evaluations} evaluations")
    tail = r[-evaluations:]
    return float(tail.max() - tail.min())


def _compared_runs(curves: dict[str, Any]) -> list[dict[str, Any]]:
    """The runs compared at equal decisions: a student has no curve of its own (its teacher's
    is informed) and a longer run is not a board row, so neither is compared."""
    return [r for r in curves["runs"] if not r["probe"] and r["student_return"] is None]


def budget_matched(curves: dict[str, Any], budget: int | None = None
                   ) -> tuple[int, dict[tuple[str, str], list[float]]]:
    """Each board method's best validation return within ``budget`` decisions (by default the
    shortest board run's budget), per seed, keyed by (method, selection set): the methods
    compared at equal decisions, where their shipped checkpoints were chosen over budgets that
    differ. Only the methods whose every run reached ``budget`` are compared."""
    runs = _compared_runs(curves)
    budget = min(int(r["steps"][-1]) for r in runs) if budget is None else budget
    reached: dict[tuple[str, str], bool] = {}
    by_method: dict[tuple[str, str], list[float]] = {}
    for run in runs:
        steps, returns = np.array(run["steps"]), np.array(run["returns"])
        key = (_method(run["name"]), run["validation"])
        reached[key] = reached.get(key, True) and int(steps[-1]) >= budget
        by_method.setdefault(key, []).append(float(returns[steps <= budget].max()))
    return budget, {key: values for key, values in by_method.items() if reached[key]}


#: A further comparison budget is at least this many times the one before it, so that runs of
#: nominally one budget (2,000,000 and 2,007,040 decisions) are not split into two columns.
BUDGET_STEP = 1.25


def matched_budgets(curves: dict[str, Any]) -> list[int]:
    """The budgets (in decisions) at which the board methods are compared: the shortest board
    run's, then in turn the shortest run at least ``BUDGET_STEP`` times longer than the budget
    before, kept while at least two methods of one selection set reached it (a method alone
    at a budget is compared with nothing)."""
    finals = sorted({int(r["steps"][-1]) for r in _compared_runs(curves)})
    budgets = [finals[0]]
    while longer := [f for f in finals if f >= BUDGET_STEP * budgets[-1]]:
        _, by_method = budget_matched(curves, longer[0])
        per_set: dict[str, int] = {}
        for _, validation in by_method:
            per_set[validation] = per_set.get(validation, 0) + 1
        if max(per_set.values(), default=0) < 2:
            break
        budgets.append(longer[0])
    return budgets


def _budget_matched_lines(curves: dict[str, Any]) -> list[str]:
    budgets = matched_budgets(curves)
    tables = [budget_matched(curves, budget)[1] for budget in budgets]
    within = " and ".join(f"{budget:,}" for budget in budgets)
    lines = [f"At equal decisions: each board method's best validation return within the "
             f"shortest board run's budget and within each longer budget that two methods of a "
             f"selection set reached ({within} decisions), the mean over its seeds (each "
             f"seed's beside it; - where a method's runs stopped short of the budget). Compare "
             f"rows of one selection set only:", "",
             "| method | selection set | "
             + " | ".join(f"best within {budget:,} | per seed" for budget in budgets) + " |",
             "|---|---|" + "---|---|" * len(budgets)]
    for method, validation in sorted(tables[0], key=lambda key: (key[1],
                                                                 -np.mean(tables[0][key]))):
        where = "suite" if validation == "suite" else validation.split("/")[-1]
        cells = []
        for table in tables:
            longer = table.get((method, validation))
            cells += (["-", "-"] if longer is None else
                      [f"{np.mean(longer):.4g}", ", ".join(f"{v:.4g}" for v in longer)])
        lines.append(f"| `{method}-v1` | {where} | " + " | ".join(cells) + " |")
    return lines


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
    learned_figure(result["learned"])
    text = block(result)
    if args.readme is not None:
        from baselines.reporting import replace_block

        replace_block(args.readme.resolve(), "headroom-v4", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
