"""Regenerate figures in the manner of the paper's Figs. 2, 3, 7, 9, 10, 11 and 12.

    python -m baselines.figures [--out DIR]

Each trajectory figure shows, for the nominal preset (no randomisation): (a) encoder position,
(b) velocity estimate, (c) the observed energy E_obsv against the model-based (S + D) and
model-free (Eqn. 6) references, (d) the PC force the actuator delivered. Fig. 7 overlays the PO of
the active wall (B = -50 N s/m) without and with the zero-threshold PC and of the passive wall
(B = 0) that serves as reference.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from haptic_gym.sim.tick import delivered_pc_force
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import Scenario, make_scenario

#: (file stem, scenario, controller, title) of each trajectory figure.
TRAJECTORY_FIGURES = (
    ("fig02_wall_no_pc", "wall-contact", "none", "Fig. 2: K = 5000 N/m, no PO/PC"),
    ("fig03_wall_zero_pc", "wall-contact", "zero", "Fig. 3: zero-threshold PO/PC"),
    ("fig09_wall_model_pc", "wall-contact", "model", "Fig. 9: reference energy from the model"),
    ("fig10_wall_model_free_pc", "wall-contact", "model-free",
     "Fig. 10: reference energy without the model (Eqn. 6)"),
    ("fig11_resetting_zero_pc", "resetting", "zero",
     "Fig. 11: damped field, then the wall; zero-threshold PC"),
    ("fig12_resetting_model_pc", "resetting", "model",
     "Fig. 12: damped field, then the wall; reference following"),
)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory(out: dict[str, np.ndarray], scenario: Scenario, title: str,
                    path: Path, env: int = 0) -> None:
    """Four panels (position, velocity, energy vs references, delivered PC force) to ``path``."""
    plt = _pyplot()
    t = out["time"]
    f_pc = delivered_pc_force(out["ve_force"][:, env], out["pc_force"][:, env],
                              scenario.device.max_force)
    fig, axes = plt.subplots(4, 1, figsize=(7.0, 8.0), sharex=True)
    axes[0].plot(t, out["position"][:, env] * 1e3, lw=0.8)
    axes[0].axhline(0.0, color="k", lw=0.5, ls=":")
    axes[0].set_ylabel("(a) position [mm]")
    axes[1].plot(t, out["velocity"][:, env], lw=0.6)
    axes[1].set_ylabel("(b) velocity [m/s]")
    axes[2].plot(t, out["observed_energy"][:, env] * 1e3, lw=0.8, label="E_obsv")
    axes[2].plot(t, out["model_reference"][:, env] * 1e3, lw=0.8, ls="--", label="S + D (model)")
    axes[2].plot(t, out["model_free_reference"][:, env] * 1e3, lw=0.8, ls=":",
                 label="Eqn. 6 (model-free)")
    axes[2].set_ylabel("(c) energy [mJ]")
    axes[2].legend(fontsize=7, loc="best")
    axes[3].plot(t, f_pc, lw=0.6, color="tab:red")
    axes[3].set_ylabel("(d) PC force [N]")
    axes[3].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_fig7(path: Path) -> None:
    """PO of the Fig. 7 probe: active wall with and without the PC, and the passive reference."""
    plt = _pyplot()
    active = make_scenario("active-wall")
    passive = dataclasses.replace(active, ve=dataclasses.replace(active.ve, damping=0.0))
    fig, ax = plt.subplots(figsize=(7.0, 3.5))
    for scenario, pc, style, label in (
        (active, "none", "--", "B = -50 N s/m, no PC (active)"),
        (active, "zero", "-", "B = -50 N s/m, zero-threshold PC"),
        (passive, "none", ":", "B = 0 (reference)"),
    ):
        out = rollout(scenario, pc)
        ax.plot(out["time"], out["observed_energy"][:, 0], ls=style, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("E_obsv [J]")
    ax.set_title("Fig. 7: K = 710 N/m, probe velocity cos(pi t) m/s, 1 kHz", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def make_figures(out_dir: Path) -> list[Path]:
    """Write every figure into ``out_dir``; return the paths."""
    paths = []
    for stem, name, pc, title in TRAJECTORY_FIGURES:
        scenario = make_scenario(name)
        path = out_dir / f"{stem}.png"
        plot_trajectory(rollout(scenario, pc), scenario, title, path)
        paths.append(path)
    path = out_dir / "fig07_active_wall.png"
    plot_fig7(path)
    paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.figures", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("baselines/results/figures"),
                        help="output folder (default: baselines/results/figures)")
    args = parser.parse_args(argv)
    for path in make_figures(args.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
