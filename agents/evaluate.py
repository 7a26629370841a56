"""Evaluate saved agents and the PC baselines on the same seeds of the held-out split.

    python -m agents.evaluate [--agent PATH ...] [--env HapticGym/Randomized-v0]
                              [--split test] [--seeds N] [--pc P ...] [--json PATH]
                              [--markdown PATH] [--no-trivial]

For many training runs with interval estimates, use ``python -m agents.report``.

Every controller drives the same env (``split="test"``; a preset with random hands drawn within
that split, so that its seeds are distinct episodes) through
:func:`haptic_gym.evaluation.episodes.evaluate_policy`, one episode per seed; the table gives, per
controller, the fraction of seeds stable and the mean ± std of the return (the benchmark score)
and of every metric of :mod:`haptic_gym.tasks.contact.metrics`. Beside the baselines run the trivial
controllers (:data:`TRIVIAL`): the constant damper tuned on the validation split, a random
policy, and the hindsight best constant per episode, marked as an oracle. Reloading a model
and re-running gives the same numbers (the env and the deterministic policy are both seeded).
"""

from __future__ import annotations

import argparse
import copy
import functools
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import haptic_gym
from agents.policy import AgentLoadError, load_agent
from baselines.evaluate import TABLE_METRICS, markdown_table, summarize, write_outputs
from baselines.reporting import replace_block
from haptic_gym.controllers.policies import ConstantPolicy, RandomPolicy, RowConstants, law_policy
from haptic_gym.evaluation.episodes import (
    dominance_pairs,
    env_kwargs_for,
    evaluate_policy,
    hindsight_constants,
    tune_constant,
)
from haptic_gym.sim.laws import pc_names
from haptic_gym.tasks.contact.splits import SPLITS

#: (record key, column label, scale) of the agent table: the score, then the baseline table's
#: metrics that apply to a wall contact, then the worst deficit below the model reference.
COLUMNS = (
    ("return", "return (score)", 1.0),
    *(c for c in TABLE_METRICS if c[0] not in ("min_energy", "displayed_release_fraction")),
    ("min_energy_vs_reference", "min E - ref [mJ]", 1e3),
)




def agent_env_kwargs(env_id: str, split: str, trained_kwargs: dict) -> dict:
    """Constructor kwargs of an agent's evaluation env: the agent's own observation layout and
    weights (``trained_kwargs``, its ``agent.json``'s), the evaluation's scenario and split."""
    return env_kwargs_for(env_id, split, **{k: v for k, v in trained_kwargs.items()
                                            if k not in ("scenario", "split")})


def evaluate_baseline(pc: str, env_id: str, split: str, seeds: Sequence[int],
                      label: str) -> list[dict]:
    """Records of the PC law ``pc`` itself on ``seeds``: the env's compiled plug ``pc=``, no
    damping added (:func:`haptic_gym.evaluation.episodes.law_policy`)."""
    return evaluate_policy(pc, env_kwargs_for(env_id, split, pc=pc), law_policy, seeds, label)


#: The trivial controllers every learned result is compared with (their records' names): the
#: constant damper tuned on the validation split, a uniformly random policy, and the hindsight
#: best constant of each episode, an oracle (it picks after seeing the episode's returns).
TRIVIAL = ("tuned-constant", "random", "oracle-constant")

#: Validation episodes the constant is tuned on: the ones ``agents.train`` selects checkpoints
#: on (its ``EVAL_SEED``, 32 episodes), so the constant and the agents choose alike.
TUNING_EPISODES = 32


@functools.cache
def tuned_constant(env_id: str) -> dict:
    """The constant damper of ``env_id`` tuned on its validation split
    (:func:`haptic_gym.evaluation.episodes.tune_constant` over the checkpoint-selection episodes); a
    copy of the process's one tuning per id (the tuning is deterministic: the evaluation and
    its note ask for it twice)."""
    return copy.deepcopy(_tuned_constant(env_id))


@functools.cache
def _tuned_constant(env_id: str) -> dict:
    from agents.train import EVAL_SEED, validation_env_kwargs

    kwargs = validation_env_kwargs(env_id, env_kwargs_for(env_id, "validation"))
    return tune_constant(kwargs, range(EVAL_SEED, EVAL_SEED + TUNING_EPISODES))


def evaluate_trivial(env_id: str, split: str, seeds: Sequence[int],
                     label: str) -> tuple[list[dict], dict]:
    """Records of the :data:`TRIVIAL` controllers on ``seeds`` of ``split`` and the tuned
    constant's record (its action, damping, grid and validation returns)."""
    kwargs = env_kwargs_for(env_id, split)
    choice = tuned_constant(env_id)
    records = evaluate_policy("tuned-constant", kwargs,
                              lambda env: ConstantPolicy(choice["action"]), seeds, label)
    records += evaluate_policy("random", kwargs, lambda env: RandomPolicy(0), seeds, label)
    best = hindsight_constants(kwargs, seeds)
    # Each row its own episode's hindsight constant: one batch for every seed.
    records += evaluate_policy("oracle-constant", kwargs,
                               lambda env: RowConstants([best[int(s)] for s in seeds]), seeds,
                               label)
    for record in records:
        if record["controller"] == "oracle-constant":
            record["oracle_action"] = best[int(record["seed"])]
    return records, choice


def trivial_note(env_id: str, choice: dict) -> str:
    """One line on the trivial controllers: the tuned constant's choice and what each is."""
    return (f"- Trivial controllers on {env_id}: `tuned-constant` holds action "
            f"{choice['action']:g} ({choice['damping']:.3g} N s/m), the best mean return of "
            f"{len(choice['grid'])} constants on {len(choice['seeds'])} validation episodes "
            f"(the checkpoint-selection set; grid "
            f"`haptic_gym.controllers.policies.CONSTANT_GRID`); "
            f"`random` draws each action uniformly from [-1, 1]; `oracle-constant` holds, on "
            f"each held-out episode, the constant of the same grid that scored best on that very "
            f"episode: an oracle, not a controller (the headroom of recognising the episode and "
            f"holding one damping), never used to choose anything.")


def evaluate_all(env_id: str, seeds: Sequence[int], baselines: Sequence[str],
                 agent_paths: Sequence[Path], split: str = "test",
                 trivial: bool = True) -> list[dict]:
    """Records of every baseline, the trivial controllers (:data:`TRIVIAL`) and every agent
    on ``seeds``."""
    label = f"{env_id}[{split}]"
    # Every agent is loaded before anything is evaluated: a bad folder is an error at once.
    agents = [(path, load_agent(path)) for path in agent_paths]
    records: list[dict] = []
    for pc in baselines:
        records += evaluate_baseline(pc, env_id, split, seeds, label)
    if trivial:
        records += evaluate_trivial(env_id, split, seeds, label)[0]
    for path, agent in agents:
        if agent.env_id != env_id and haptic_gym.ENV_IDS[agent.env_id]["scenario"] != \
                "randomized":
            print(f"note: {path} was trained on {agent.env_id}", file=sys.stderr)
        kwargs = agent_env_kwargs(env_id, split, agent.env_kwargs)
        name = f"agent:{agent.meta['algo']}:{Path(path).name}"
        records += evaluate_policy(name, kwargs, lambda env, a=agent: a, seeds, label)
    return records


def agent_note(path: Path) -> str:
    """One line on how an agent was trained, from its ``agent.json``."""
    meta = load_agent(path).meta
    chosen = meta.get("selected")
    selection = (f"; checkpoint of step {chosen['step']} chosen on {chosen['episodes']} "
                 f"validation episodes" if chosen else "")
    repeat = int(meta.get("servo_ticks_per_step", 1))
    ticks = f" ({meta['timesteps'] * repeat:,} servo ticks)" if repeat > 1 else ""
    return (f"- `{path}`: {meta['algo']} seed {meta['seed']} on {meta['env_id']}, "
            f"{meta['timesteps']} steps{ticks} on {meta['n_envs']} envs, trained in "
            f"{meta['wall_time_s'] / 60:.1f} min on this machine{selection} (`agent.json`: "
            f"`{meta.get('command', '')}`)")


def validity_note(records: Sequence[dict]) -> str:
    """Reward validity on these records: how many controller pairs one seed's physical metrics
    order, and on how many of them the return agrees (:func:`dominance_pairs`); the
    disagreements listed."""
    pairs = dominance_pairs(records)
    agree = sum(p["reward_agrees"] for p in pairs)
    lines = [f"Reward validity: on {len(pairs)} (seed, controller pair)s where one controller is "
             f"at least as good on every physical metric and better on one, the return ranks "
             f"it higher on {agree}."]
    lines += [f"- seed {p['seed']}: {p['better']} dominates {p['worse']} physically, but its "
              f"return {p['better_return']:.4g} is not above {p['worse_return']:.4g}"
              for p in pairs if not p["reward_agrees"]]
    return "\n".join(lines)


def per_seed_note(records: Sequence[dict]) -> str:
    """How each agent's score compares with every other controller seed by seed (a mean can be
    won on a few costly seeds), its stability classes against the baselines', and every
    controller's median PC peak force: the statements the README makes of the agent table."""
    by_seed: dict[int, dict[str, dict]] = {}
    for r in records:
        by_seed.setdefault(r["seed"], {})[r["controller"]] = r
    controllers = list(dict.fromkeys(r["controller"] for r in records))
    agents = [c for c in controllers if c.startswith("agent:")]
    seeds = sorted(by_seed)
    lines = []
    for agent in agents:
        others = [c for c in controllers if c != agent]
        best = sum(all(by_seed[s][agent]["return"] > by_seed[s][c]["return"] for c in others)
                   for s in seeds)
        wins = {c: sum(by_seed[s][agent]["return"] > by_seed[s][c]["return"] for s in seeds)
                for c in others}
        above = ", ".join(f"`{c}` {n}" for c, n in wins.items())
        unstable = [s for s in seeds if by_seed[s][agent]["stability"] == "unstable"]
        baselines = [c for c in others if not c.startswith("agent:")]
        company = ", ".join(
            f"{s}: {sum(by_seed[s][c]['stability'] == 'unstable' for c in baselines)} of "
            f"{len(baselines)}" for s in unstable)
        lines.append(f"- `{agent}`, seed by seed ({len(seeds)} seeds): its return is the best "
                     f"of all controllers on {best}; above each other controller on: {above}. "
                     f"It ends `unstable` on seeds {unstable or 'none'}"
                     + (f" (baselines also `unstable` there: {company})." if unstable else "."))
    all_cycle = [s for s in seeds
                 if all(r["stability"] == "limit-cycle" for r in by_seed[s].values())]
    lines.append(f"- Seeds on which every controller ends in a limit cycle: {all_cycle or 'none'}.")
    peaks = ", ".join(
        f"`{c}` {np.median([by_seed[s][c]['pc_peak_force'] for s in seeds]):.2g} N"
        for c in controllers)
    lines.append(f"- Median PC peak force: {peaks}.")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", nargs="*", type=Path, default=[], help="run folders")
    parser.add_argument("--env", default="HapticGym/Randomized-v0")
    parser.add_argument("--split", default="test", choices=SPLITS)
    parser.add_argument("--seeds", type=int, default=20, help="seeds 0..N-1")
    parser.add_argument("--pc", nargs="*", default=list(pc_names()), help="baselines to include")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--readme", type=Path, help="also replace the README's agents block")
    parser.add_argument("--no-trivial", action="store_true", help="leave out the tuned "
                        "constant, the random policy and the hindsight oracle")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        print("error: --seeds must be >= 1", file=sys.stderr)
        return 2
    try:
        for pc in args.pc:
            if pc not in pc_names():
                raise ValueError(f"unknown controller {pc!r}; choose from {', '.join(pc_names())}")
        records = evaluate_all(args.env, list(range(args.seeds)), args.pc, args.agent,
                               args.split, trivial=not args.no_trivial)
    except (ValueError, AgentLoadError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = markdown_table(summarize(records, ("controller",)), COLUMNS, ("controller",))
    notes = [agent_note(path) for path in args.agent]
    if not args.no_trivial:
        notes.append(trivial_note(args.env, tuned_constant(args.env)))
    if notes:
        text = "\n".join(notes) + "\n\n" + text
    text += "\n\n" + per_seed_note(records) + "\n\n" + validity_note(records)
    write_outputs(text, records, args.json, args.markdown)
    if args.readme:
        replace_block(args.readme, "agents", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
