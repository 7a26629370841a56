"""One seed's trajectories side by side (agent vs the paper's PCs) and a bar chart of metrics.

    python -m agents.figures --agent RUN_DIR [--seed S] [--records JSON] [--out DIR]

The trajectory figure runs the agent and the ``zero``, ``model`` and ``model-free`` baselines on
the same held-out episode (``HapticGym/Randomized-v0``, ``split="test"``, seed ``S``) through
:func:`haptic_gym.evaluation.run_episode`. The bar chart reads the JSON records written by
``python -m agents.evaluate --json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.policy import AgentLoadError, load_agent
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.policies import BaselinePolicy
from haptic_gym.servo import delivered_pc_force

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
    controllers += [(pc, pc, {"privileged": True}) for pc in ("zero", "model", "model-free")]
    for name, policy, kwargs in controllers:
        env = HapticEnv(scenario="randomized", split="test", **kwargs)
        actor = BaselinePolicy(policy, env) if isinstance(policy, str) else policy
        env.record(True)
        obs, _ = env.reset(seed=seed)
        while True:
            action, _ = actor.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        runs[name] = (env.recording(), env.scenario)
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.figures", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", type=Path, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--records", type=Path, help="JSON from agents.evaluate --json")
    parser.add_argument("--out", type=Path, default=Path("agents/reference/figures"))
    args = parser.parse_args(argv)
    try:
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
