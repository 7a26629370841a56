"""Figures of the learned dissipators.

    python -m agents.figures --agent RUN_DIR [--seed S] [--records JSON] [--out DIR]
    python -m agents.figures --curves RUN_DIR ... [--out agents/figures] [--readme README.md]
    python -m agents.figures --policy RUN_DIR [--out agents/figures]

``--agent``: one held-out episode's trajectories side by side (the agent and the ``zero``,
``model`` and ``model-free`` baselines on ``HapticGym/Randomized-v0``, ``split="test"``, seed
``S``, through :func:`haptic_gym.evaluation.episodes.run_episode`), and with ``--records`` a bar
chart
of the JSON records ``python -m agents.evaluate --json`` writes.

``--curves``: learning curves (``learning_curves.png``): the validation return each run's
``evaluations.npz`` logged against servo ticks, the mean over training seeds and its range,
per algorithm, with the constant damper tuned on those validation episodes and the hindsight
best constant per episode (an oracle) drawn as lines; and a table of each algorithm's
validation return at its first, best and last evaluations, its seed-to-seed spread and the
curve's shape (:func:`agents.diagnose.curve_shape`), printed and with ``--readme`` written to the
README's ``curves`` block.

``--policy``: what a policy learned (``policy_damping.png``): the damping it commands over a
held-out episode beside the position and the PO energy against the model reference, on an easy
hand (the hindsight oracle's best constant for it is no damping) and on the hardest (its best
constant is the largest of the held-out episodes').
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.policy import AgentLoadError, load_agent
from haptic_gym.controllers.policies import law_policy
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.sim.tick import delivered_pc_force

BAR_METRICS = (("return", "return (score)"), ("pc_impulse", "PC impulse [N s]"),
               ("pc_peak_force", "PC peak [N]"), ("oscillation_amplitude", "osc. amp. [m]"),
               ("transparency_error", "transparency [N]"))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def trajectories(agent_dir: Path, seed: int) -> dict[str, tuple[dict, object]]:
    """``{controller: (recording, scenario)}`` for one held-out seed."""
    agent = load_agent(agent_dir)
    runs: dict[str, tuple[dict, object]] = {}
    controllers = [("agent", agent, {k: v for k, v in agent.env_kwargs.items()
                                     if k not in ("scenario", "split")})]
    # The paper's laws themselves: the env's plug, no damping added.
    controllers += [(pc, None, {"pc": pc}) for pc in ("zero", "model", "model-free")]
    for name, policy, kwargs in controllers:
        env = HapticEnv(scenario="randomized", split="test", **kwargs)
        actor = law_policy(env) if policy is None else policy
        env.log_ticks(True)
        obs, _ = env.reset(seed=seed)
        while True:
            action, _ = actor.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        runs[name] = (env.logged_rollout(), env.scenario)
    return runs


def plot_trajectories(runs: dict[str, tuple[dict, object]], path: Path) -> None:
    """Position, delivered PC force and energy vs reference, one column per controller."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, len(runs), figsize=(3.2 * len(runs), 6.5), sharex=True,
                             sharey="row")
    for col, (name, (out, scenario)) in enumerate(runs.items()):
        t = out["time"]
        f_pc = delivered_pc_force(out["ve_force"][:, 0], out["pc_force"][:, 0],
                              scenario.device.max_force)
        axes[0, col].plot(t, out["position"][:, 0] * 1e3, lw=0.7)
        axes[0, col].set_title(name, fontsize=9)
        axes[1, col].plot(t, f_pc, lw=0.5, color="tab:red")
        axes[2, col].plot(t, out["observed_energy"][:, 0] * 1e3, lw=0.7, label="E_obsv")
        axes[2, col].plot(t, out["model_reference"][:, 0] * 1e3, lw=0.7, ls="--", label="S + D")
        axes[2, col].set_xlabel("time [s]")
    axes[0, 0].set_ylabel("position [mm]")
    axes[1, 0].set_ylabel("PC force [N]")
    axes[2, 0].set_ylabel("energy [mJ]")
    axes[2, 0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_bars(records: list[dict], path: Path) -> None:
    """Mean ± std per controller of :data:`BAR_METRICS` (symlog axes: the spread is wide)."""
    plt = _pyplot()
    names = list(dict.fromkeys(r["controller"] for r in records))
    short = [n.split(":")[0] + (":" + n.split(":")[1] if n.startswith("agent") else "")
             for n in names]
    fig, axes = plt.subplots(1, len(BAR_METRICS), figsize=(3.2 * len(BAR_METRICS), 3.6))
    for ax, (key, label) in zip(axes, BAR_METRICS, strict=True):
        values = [[r[key] for r in records if r["controller"] == n and r[key] is not None]
                  for n in names]
        means = [np.mean(v) if v else np.nan for v in values]
        stds = [np.std(v) if v else 0.0 for v in values]
        ax.bar(range(len(names)), means, yerr=stds, color="tab:blue", alpha=0.8)
        ax.set_xticks(range(len(names)), short, rotation=60, fontsize=7)
        ax.set_title(label, fontsize=9)
        ax.set_yscale("symlog", linthresh=1e-3 if key != "return" else 1.0)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def curve_data(runs: Sequence[Path]) -> dict[str, dict[str, np.ndarray]]:
    """Per algorithm: ``ticks`` (servo ticks of each evaluation) and ``returns`` ``(seeds,
    evaluations)``, the mean validation return of each evaluation (runs cut to the shortest)."""
    grouped: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for run in runs:
        meta = json.loads((Path(run) / "agent.json").read_text())
        repeat = int(meta.get("servo_ticks_per_step", 1))
        with np.load(Path(run) / "evaluations.npz") as log:
            grouped.setdefault(meta["algo"], []).append(
                (log["timesteps"] * repeat, log["results"].mean(axis=1)))
    out = {}
    for algo, curves in grouped.items():
        length = min(len(t) for t, _ in curves)
        out[algo] = {"ticks": curves[0][0][:length],
                     "returns": np.array([r[:length] for _, r in curves])}
    return out


def curves_markdown(runs: Sequence[Path]) -> str:
    """Per algorithm: the mean validation return at the first, best and last evaluations
    (± the standard deviation over seeds), the seed-to-seed spread that
    :func:`agents.diagnose.curve_shape` judges the fall after the peak against, and the shape."""
    from agents.diagnose import curve_shape, reference_lines, seed_spread

    lines = reference_lines()
    rows = ["| algorithm | seeds | servo ticks | first | best (mean curve) | last | "
            "fall after the best | seed spread | curve |", "|---|---|---|---|---|---|---|---|---|"]
    for algo, data in curve_data(runs).items():
        returns = data["returns"]
        mean = returns.mean(axis=0)
        best = int(np.argmax(mean))
        spread = seed_spread(returns)
        rows.append(
            f"| {algo} | {returns.shape[0]} | {int(data['ticks'][-1]):,} | "
            f"{mean[0]:.0f} ± {returns[:, 0].std():.0f} | {mean[best]:.0f} ± "
            f"{returns[:, best].std():.0f} (at {int(data['ticks'][best]):,}) | "
            f"{mean[-1]:.0f} ± {returns[:, -1].std():.0f} | {mean[best] - mean[-1]:.0f} | "
            f"{spread:.0f} | {curve_shape(returns)} |")
    tuned = lines["tuned_constant"]
    return (f"Mean validation return (32 episodes) along training, ± std over seeds. On these "
            f"episodes the constant tuned on them scores {tuned['mean_return']:.0f} "
            f"(action {tuned['action']}) and the hindsight best constant per "
            f"episode (an oracle) {lines['hindsight_constant']:.0f}.\n\n" + "\n".join(rows))


def plot_learning_curves(runs: Sequence[Path], path: Path) -> None:
    """Validation return against servo ticks per algorithm (mean over seeds, their range),
    with the tuned constant's and the hindsight oracle's lines on the same episodes."""
    from agents.diagnose import reference_lines

    plt = _pyplot()
    lines = reference_lines()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for (algo, data), colour in zip(curve_data(runs).items(), ("tab:blue", "tab:red",
                                                               "tab:purple"), strict=False):
        x = data["ticks"] / 1e6
        returns = data["returns"]
        ax.plot(x, returns.mean(axis=0), color=colour, lw=1.8,
                label=f"{algo} (mean of {returns.shape[0]} seeds)")
        ax.fill_between(x, returns.min(axis=0), returns.max(axis=0), color=colour, alpha=0.2,
                        label=f"{algo}: seeds' range")
    ax.axhline(lines["tuned_constant"]["mean_return"], color="tab:gray", ls="--",
               label=f"constant tuned on validation (a = {lines['tuned_constant']['action']})")
    ax.axhline(lines["hindsight_constant"], color="tab:green", ls=":",
               label="best constant per episode, in hindsight (oracle)")
    ax.set_xlabel("servo ticks [millions] (2 kHz: 1 M ticks = 500 s of contact)")
    ax.set_ylabel("mean validation return (32 episodes)")
    ax.legend(fontsize="x-small")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def easy_and_hard_seeds(seeds: Sequence[int] = range(20)) -> tuple[int, int]:
    """Held-out seeds of an easy hand (the hindsight best constant is no damping; of those,
    the episode that constant scores best on) and the hardest (the largest best constant)."""
    from agents.evaluate import env_kwargs_for
    from haptic_gym.controllers.policies import CONSTANT_GRID
    from haptic_gym.evaluation.episodes import constant_returns

    kwargs = env_kwargs_for("HapticGym/Randomized-v0", "test")
    returns = constant_returns(kwargs, CONSTANT_GRID, seeds)
    best = returns.argmax(axis=0)
    seeds = list(seeds)
    easy = [j for j in range(len(seeds)) if best[j] == 0] or [int(np.argmin(best))]
    easy_j = max(easy, key=lambda j: returns[0, j])
    hard_j = max(range(len(seeds)), key=lambda j: (best[j], -returns[best[j], j]))
    return seeds[easy_j], seeds[hard_j]


def plot_policy_damping(agent_dir: Path, path: Path, seeds: tuple[int, int] | None = None
                        ) -> None:
    """The commanded damping, position and PO energy over an easy and a hard held-out episode
    (:func:`easy_and_hard_seeds`)."""
    from agents.report import load_run_policy

    meta, policy = load_run_policy(Path(agent_dir))
    kwargs = {k: v for k, v in meta.get("env_kwargs", {}).items()
              if k not in ("scenario", "split")}
    easy, hard = seeds or easy_and_hard_seeds()
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(9.0, 6.4), sharex="col")
    for col, (label, seed) in enumerate((("easy hand", easy), ("hard hand", hard))):
        env = HapticEnv(scenario="randomized", split="test", **kwargs)
        env.log_ticks(True)
        obs, _ = env.reset(seed=seed)
        damping = []
        while True:
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            damping += [info["agent_damping"]] * int(env.core.ticks[0])
            if terminated or truncated:
                break
        out, hand = env.logged_rollout(), env.scenario.hand
        t = out["time"]
        axes[0, col].plot(t, out["position"][:, 0] * 1e3, lw=0.7)
        axes[0, col].set_title(f"{label} (test seed {seed}: {hand.mass:.2g} kg, "
                               f"{hand.stiffness:.3g} N/m, {hand.damping:.2g} N s/m)",
                               fontsize=8)
        axes[1, col].plot(t, damping, lw=0.8, color="tab:red")
        axes[1, col].set_ylim(bottom=0.0)
        axes[2, col].plot(t, out["observed_energy"][:, 0] * 1e3, lw=0.7, label="E_obsv")
        axes[2, col].plot(t, out["model_reference"][:, 0] * 1e3, lw=0.7, ls="--",
                          label="S + D")
        axes[2, col].set_xlabel("time [s]")
    axes[0, 0].set_ylabel("position [mm]")
    axes[1, 0].set_ylabel("commanded damping [N s/m]")
    axes[2, 0].set_ylabel("energy [mJ]")
    axes[2, 0].legend(fontsize=7)
    fig.suptitle(f"{meta['algo']} seed {meta['seed']}", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.figures", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--records", type=Path, help="JSON from agents.evaluate --json")
    parser.add_argument("--curves", type=Path, nargs="*", help="run folders: learning curves")
    parser.add_argument("--policy", type=Path, help="a run folder: its commanded damping")
    parser.add_argument("--out", type=Path, default=Path("agents/reference/figures"))
    parser.add_argument("--readme", type=Path, help="with --curves: replace the README's "
                        "curves block with the curves' table")
    args = parser.parse_args(argv)
    if not (args.agent or args.curves or args.policy):
        print("error: give --agent, --curves or --policy", file=sys.stderr)
        return 2
    try:
        if args.curves:
            path = args.out / "learning_curves.png"
            plot_learning_curves(args.curves, path)
            print(path)
            table = curves_markdown(args.curves)
            print(table)
            if args.readme:
                from baselines.reporting import replace_block

                replace_block(args.readme, "curves", table)
        if args.policy:
            path = args.out / "policy_damping.png"
            plot_policy_damping(args.policy, path)
            print(path)
        if not args.agent:
            return 0
        runs = trajectories(args.agent, args.seed)
    except AgentLoadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    path = args.out / f"trajectories_seed{args.seed}.png"
    plot_trajectories(runs, path)
    print(path)
    if args.records:
        bars = args.out / "metrics.png"
        plot_bars(json.loads(args.records.read_text()), bars)
        print(bars)
    return 0


if __name__ == "__main__":
    sys.exit(main())
