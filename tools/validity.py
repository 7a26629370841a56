"""The benchmark's validity findings, measured before (the ``-v0`` ids, protocol v2) and after
(the ``-v1`` ids, protocol v4), on the protocol's 100 held-out test episodes of each id.

    python -m tools.validity [--readme README.md] [--json baselines/results/validity.json]

What it measures, each row of the ``validity`` block of the docs' validity page:

1. the zero PC's WallContact test episode 32: its return and its worst step;
2. every (id x law) pair, the laws ``none``, ``zero``, ``model-free``, ``model`` with no damping
   added: the worst step against the per-step bound, the episodes with a step above it, the
   episodes whose return is below ``-bound (ticks + 1)`` (ending at once would have paid better),
   and the terminated ones;
3. ended early against run to the end: on the first 40 test episodes with no PC, the mean of
   each episode's best return over every stopping point chosen after the fact (the cost so far
   plus the termination penalty) against the return run to the end;
4. the kinematic probe (ActiveWall) and ActiveDisplay's episode 43: whether they end as failures;
5. what the reward favours: the share of test episodes, per id, on which no PC's return is at
   least the best law's, and for Randomized the share of test hands on which no PC is classed
   stable;
6. the ranking by the mean against the ranking by the IQM of the v4 cards (Kendall's tau), and
   the most one episode can move a v4 card's score.

Nothing here is typed in: every figure is computed from episodes played by this command or
read from the shipped cards, and the block says which.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAWS = ("none", "zero", "model-free", "model")
NAMES = ("WallContact", "ActiveWall", "Resetting", "ActiveDisplay", "Randomized")
EPISODES = 100
EARLY_EPISODES = 40


def _id(name: str, version: int) -> str:
    return f"HapticGym/{name}-v{version}"


def _play(env_id: str, pc: str, seeds: Sequence[int]) -> list[dict]:
    """Each seed's episode with the law ``pc`` and no damping: its return, the per-step
    rewards, ticks, termination and stability class."""
    from gymnasium.vector import AutoresetMode

    from haptic_gym.controllers.policies import ConstantPolicy
    from haptic_gym.envs.vector import HapticVectorEnv
    from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy

    kwargs = env_kwargs_for(env_id, "test", pc=pc)
    records = evaluate_policy(pc, kwargs, lambda env: ConstantPolicy(-1.0), seeds, env_id)
    # The same episodes again, every step's reward kept (the rows of one vector env are the
    # single env's episodes to the bit).
    venv = HapticVectorEnv(num_envs=len(seeds), autoreset_mode=AutoresetMode.DISABLED,
                           **kwargs)
    venv.reset(seed=list(seeds))
    ticks = [scenario.num_steps for scenario in venv.core.scenarios]
    active = np.ones(len(seeds), dtype=bool)
    rewards: list[list[float]] = [[] for _ in seeds]
    low = np.full((len(seeds), 1), -1.0, dtype=np.float32)
    while active.any():
        _, reward, terminated, truncated, _ = venv.step(low)
        for row in np.nonzero(active)[0]:
            rewards[row].append(float(reward[row]))
        finished = terminated | truncated
        active &= ~finished
        if active.any() and finished.any():
            # A row that ended plays on from a new episode (never counted) until all have.
            venv.reset(options={"reset_mask": finished})
    venv.close()
    out = []
    for record, row_rewards, row_ticks in zip(records, rewards, ticks, strict=True):
        if not np.isclose(sum(row_rewards), record["return"], rtol=1e-9, atol=1e-9):
            raise RuntimeError(f"{env_id} seed {record['seed']}: the replay is not the episode")
        out.append({"seed": record["seed"], "return": record["return"],
                    "rewards": np.array(row_rewards), "ticks": row_ticks,
                    "terminated": bool(record["terminated_unstable"]),
                    "stability": record["stability"]})
    return out


def _worst_steps(played: list[dict], bound: float) -> dict:
    # The last step of a terminated episode carries its penalty: the per-step cost is every
    # other step's.
    worst = min(float(np.min(p["rewards"][:-1] if p["terminated"] else p["rewards"]))
                for p in played)
    above = sum(bool(np.any((p["rewards"][:-1] if p["terminated"] else p["rewards"]) < -bound))
                for p in played)
    below_floor = sum(p["return"] < -bound * (p["ticks"] + 1) for p in played)
    return {"worst_step": worst, "episodes_above_bound": int(above),
            "returns_below_floor": int(below_floor),
            "terminated": int(sum(p["terminated"] for p in played)),
            "episodes": len(played)}


def _ended_early(played: list[dict], bound: float, termination: float) -> dict:
    """Each episode's best return over stopping points chosen in hindsight (stopping after step
    ``j`` pays the costs so far and the termination penalty for the ticks left)."""
    best, full = [], []
    for p in played:
        rewards = p["rewards"][:-1] if p["terminated"] else p["rewards"]
        so_far = np.cumsum(rewards)
        steps = np.arange(1, rewards.size + 1)
        stopped = so_far - termination * bound * (p["ticks"] - steps + 1)
        best.append(float(max(stopped.max(), p["return"])))
        full.append(float(p["return"]))
    return {"hindsight_stop_mean": float(np.mean(best)), "run_to_end_mean": float(np.mean(full)),
            "episodes_better_stopped": int(sum(b > f for b, f in zip(best, full, strict=True)))}


def _kendall_tau(cards: list[dict]) -> dict:
    """Kendall's tau between the v4 cards ranked by the IQM score and by the mean score (the
    mean return normalised by the references' means), over the aggregated ids."""
    from scipy.stats import kendalltau

    by_iqm, by_mean = [], []
    for card in cards:
        ids = [e for e, entry in card["scenarios"].items() if entry["in_aggregate"]]
        by_iqm.append(card["normalized_score"][0])
        scores = []
        for env_id in ids:
            entry = card["scenarios"][env_id]
            low, high = entry["references"]["random"], entry["references"]["tuned-constant"]
            scores.append(100 * (entry["mean_return"][0] - low) / (high - low))
        by_mean.append(float(np.mean(scores)))
    tau = kendalltau(by_iqm, by_mean).statistic
    return {"cards": len(cards), "kendall_tau": float(tau),
            "largest_single_episode_move": max(c["single_episode_influence"] for c in cards)}


def measure() -> dict:
    from haptic_gym.evaluation.episodes import episode_seeds
    from haptic_gym.tasks.contact.task import RewardWeights

    weights = RewardWeights()
    bound = weights.per_step_bound
    out: dict = {"bound": bound, "pairs": {}, "ended_early": {}, "episode_32": {},
                 "failures": {}, "no_pc_best": {}}
    for version in (0, 1):
        for name in NAMES:
            env_id = _id(name, version)
            seeds = episode_seeds(env_id, range(EPISODES))
            played = {pc: _play(env_id, pc, seeds) for pc in LAWS}
            for pc in LAWS:
                out["pairs"][f"{env_id} {pc}"] = _worst_steps(played[pc], bound)
            if name in ("WallContact", "Resetting"):
                out["ended_early"][env_id] = _ended_early(played["none"][:EARLY_EPISODES],
                                                          bound, weights.termination)
            if name == "WallContact":
                zero = next(p for p in played["zero"] if p["seed"] == 32)
                out["episode_32"][env_id] = {"return": zero["return"],
                                             "worst_step": float(zero["rewards"].min())}
            if name == "ActiveDisplay":
                none = next(p for p in played["none"] if p["seed"] == 43)
                out["failures"][f"{env_id} episode 43, none"] = none["terminated"]
            if name == "ActiveWall":
                for pc in LAWS:
                    out["failures"][f"{env_id} {pc}"] = played[pc][0]["terminated"]
            best_law = np.max([[p["return"] for p in played[pc]] for pc in LAWS[1:]], axis=0)
            none_returns = np.array([p["return"] for p in played["none"]])
            entry = {"none_at_least_best_law": float(np.mean(none_returns >= best_law))}
            if name == "Randomized":
                entry["none_stable"] = float(np.mean([p["stability"] == "stable"
                                                      for p in played["none"]]))
            out["no_pc_best"][env_id] = entry
    cards = [json.loads(p.read_text()) for p in
             sorted((ROOT / "baselines/results/cards-v4").glob("*/card.json"))]
    if cards:
        out["v4_cards"] = _kendall_tau(cards)
    return out


def block(result: dict) -> str:
    bound = result["bound"]
    lines = ["Regenerated by `python -m tools.validity --readme README.md` (every figure played "
             f"here on the protocol's 100 test episodes per id, no damping added; the per-step "
             f"bound is {bound:g}).", "",
             "**Episode 32 of WallContact, zero PC**: " + "; ".join(
                 f"`{env_id}` returns {v['return']:.5g}, worst step {v['worst_step']:.3g}"
                 for env_id, v in result["episode_32"].items()) + ".", "",
             "| id | law | worst step | episodes with a step above the bound | returns below "
             "-bound (ticks + 1) | terminated |", "|---|---|---|---|---|---|"]
    within = {0: 0, 1: 0}
    for key, v in result["pairs"].items():
        env_id, pc = key.split(" ")
        version = int(env_id[-1])
        within[version] += v["episodes_above_bound"] == 0
        lines.append(f"| `{env_id}` | {pc} | {v['worst_step']:.3g} | "
                     f"{v['episodes_above_bound']} / {v['episodes']} | "
                     f"{v['returns_below_floor']} | {v['terminated']} |")
    pairs = len(result["pairs"]) // 2
    lines += ["", f"Pairs whose every step is within the bound: {within[0]} of {pairs} on v0, "
                  f"{within[1]} of {pairs} on v1.", "",
              "| id | mean return, best stopping point in hindsight | mean return run to the "
              "end | episodes better stopped |", "|---|---|---|---|"]
    for env_id, v in result["ended_early"].items():
        lines.append(f"| `{env_id}` (no PC, {EARLY_EPISODES} episodes) | "
                     f"{v['hindsight_stop_mean']:.5g} | {v['run_to_end_mean']:.5g} | "
                     f"{v['episodes_better_stopped']} |")
    lines += ["", "Failures: " + "; ".join(f"{k}: {'ends as a failure' if v else 'runs to the end'}"
                                         for k, v in result["failures"].items()) + ".", "",
              "| id | share of test episodes on which no PC does at least as well as the best "
              "law | Randomized: share of test hands stable with no PC |", "|---|---|---|"]
    for env_id, v in result["no_pc_best"].items():
        stable = f"{v['none_stable']:.2f}" if "none_stable" in v else ""
        lines.append(f"| `{env_id}` | {v['none_at_least_best_law']:.2f} | {stable} |")
    if "v4_cards" in result:
        v = result["v4_cards"]
        lines += ["", f"The {v['cards']} v4 cards (`baselines/results/cards-v4`): Kendall's tau "
                      f"between the ranking by the IQM score and by the mean score "
                      f"{v['kendall_tau']:.2f}; the most one episode set to the worst return "
                      f"the bound allows moves a card's score: "
                      f"{v['largest_single_episode_move']:.3g} points."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.validity", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--readme", type=Path, help="rewrite the validity block beside it")
    parser.add_argument("--json", type=Path, default=ROOT / "baselines/results/validity.json")
    args = parser.parse_args(argv)
    result = measure()
    args.json.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    text = block(result)
    if args.readme is not None:
        from baselines.reporting import replace_block

        replace_block(args.readme.resolve(), "validity", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
