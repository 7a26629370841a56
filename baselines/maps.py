"""Phenomenon maps: where each baseline settles the wall contact and each claim holds, over two
physical planes around the PHANToM preset.

    python -m baselines.maps [--out DIR] [--json FILE] [--seeds N] [--cells N]
                             [--zwidth-seeds N] [--zwidth-cells N]

Planes (everything else is the preset; each cell runs the ``wall-contact`` scenario on ``N``
randomised hands, the evaluation seeds 0..N-1):

- **Diolaiti's dimensionless plane** (Diolaiti, Niemeyer, Barbagli & Salisbury, IEEE T-RO 22(2)
  2006): the actuator's physical damping ``b / (K T)`` against its Coulomb friction
  ``f_c / (K q)``, with K the wall's 5000 N/m, T the servo period and q the encoder quantum.
  Colgate & Schenkel's passivity bound is ``b / (K T) > 1/2``; Abbott & Okamura's friction bound
  ``f_c / (K q) > 1/2``.
- **Actuator mass fraction against delay**: the share of the tip mass on the actuator side of
  the cable (the internal mode's shape) against the computation delay ``tau`` in samples, half
  a sample apart (the fractional delays exact under the zero-order hold,
  :class:`haptic_gym.sim.params.TimingParams`).
- **Z-width** (Colgate & Brown, IEEE ICRA 1994): the wall's stiffness ``K`` (log-spaced) against
  its damping ``B``, without a PC, for the preset and four one-change variants of it (the rigid
  counterpart, no computation delay, a 1 kHz loop, the actuator's damping raised to the
  nominal wall's ``K T / 2``); :data:`ZWIDTH_EXPECTATIONS` says what each variant is expected
  to do and where the expectation comes from.

For each baseline the value of a cell is the fraction of hands on which the contact is not
unstable at the end of the hold (:func:`haptic_gym.tasks.contact.claims.settled`); for each of the
claims
C1-C4 the fraction on which it holds; on the Z-width plane, per variant, the fraction of hands
on which the contact without a PC is not unstable. Writes one PNG per plane (a panel per
baseline, claim or variant, a colour bar, axis units, the preset marked), a JSON of every cell,
and with ``--readme`` the ``maps`` and ``zwidth`` readings.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from baselines.evaluate import write_json
from baselines.reporting import replace_block
from haptic_gym._progress import progress
from haptic_gym.sim.laws import pc_names
from haptic_gym.sim.params import PHANTOM, PHANTOM_TIMING, TimingParams, rigid_counterpart
from haptic_gym.tasks.contact.claims import (
    WALL_CONTROLLERS,
    randomized_batch,
    settled,
    wall_contact_claims,
)
from haptic_gym.tasks.contact.metrics import episode_metrics
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import make_scenario

#: The claims drawn on the maps (the wall-contact ones).
MAP_CLAIMS = ("C1", "C2", "C3", "C4")


def _cell_values(scenarios: list, cell_of: np.ndarray, cells: int) -> dict[str, np.ndarray]:
    """Per cell: the settled fraction of every baseline and the fraction of every claim."""
    metrics = {pc: episode_metrics(rollout(scenarios, pc), scenarios) for pc in pc_names()}
    claims = wall_contact_claims(scenarios, {pc: metrics[pc] for pc in WALL_CONTROLLERS})
    values = {}
    for pc in pc_names():
        ok = np.array([settled(m) for m in metrics[pc]], dtype=float)
        values[pc] = np.array([ok[cell_of == c].mean() for c in range(cells)])
    for claim in MAP_CLAIMS:
        values[claim] = np.array([claims[claim][cell_of == c].mean() for c in range(cells)])
    return values


def diolaiti_plane(seeds: Sequence[int], size: int, show_progress: bool = True) -> dict:
    """The ``b / (K T)`` x ``f_c / (K q)`` plane (rows: damping, columns: friction)."""
    base = make_scenario("wall-contact")
    stiffness = float(base.ve.stiffness)
    kt = stiffness * base.timing.servo_dt
    kq = stiffness * base.device.encoder_resolution
    damping_axis = np.linspace(0.0, 1.0, size)
    friction_axis = np.linspace(0.0, 1.5, size)
    scenarios, cell_of = [], []
    for i, alpha in enumerate(damping_axis):
        for j, beta in enumerate(friction_axis):
            device = dataclasses.replace(
                PHANTOM, ground_dampings=(alpha * kt, *PHANTOM.ground_dampings[1:]),
                coulomb_friction=beta * kq)
            for scenario in randomized_batch("wall-contact", seeds, device):
                scenarios.append(scenario)
                cell_of.append(i * size + j)
    values = _cell_values(scenarios, np.array(cell_of), size * size)
    return {"x_label": "Coulomb friction f_c / (K q) [-]", "x": friction_axis.tolist(),
            "y_label": "actuator damping b / (K T) [-]", "y": damping_axis.tolist(),
            "preset": [PHANTOM.coulomb_friction / kq, PHANTOM.ground_dampings[0] / kt],
            # Abbott & Okamura's f_c > K q / 2 and Colgate & Schenkel's b > K T / 2.
            "bounds": {"x": 0.5, "y": 0.5},
            "values": {k: v.reshape(size, size).tolist() for k, v in values.items()}}


#: The delay axis of the mass x delay plane [samples]: evenly spaced, the preset's one sample
#: among them.
DELAY_AXIS = (0.0, 0.5, 1.0, 1.5, 2.0)


def mass_delay_plane(seeds: Sequence[int], size: int, delays: Sequence[float] = DELAY_AXIS,
                     show_progress: bool = True) -> dict:
    """The actuator mass fraction x delay plane (rows: delay, columns: fraction)."""
    tip = PHANTOM.total_mass
    fractions = np.linspace(0.1, 0.7, size)
    rows: dict[str, list] = {}
    for delay in progress(delays, "delays", total=len(delays), enabled=show_progress):
        scenarios, cell_of = [], []
        for j, fraction in enumerate(fractions):
            device = dataclasses.replace(PHANTOM, masses=(tip * fraction, tip * (1 - fraction)))
            for scenario in randomized_batch("wall-contact", seeds, device, delay):
                scenarios.append(scenario)
                cell_of.append(j)
        for key, value in _cell_values(scenarios, np.array(cell_of), size).items():
            rows.setdefault(key, []).append(value.tolist())
    return {"x_label": "actuator share of the tip mass [-]", "x": fractions.tolist(),
            "y_label": "computation delay [samples]", "y": [float(d) for d in delays],
            "preset": [PHANTOM.masses[0] / tip, make_scenario("wall-contact").timing.delay
                       / make_scenario("wall-contact").timing.servo_dt],
            "values": rows}


#: The Z-width plane's wall stiffness range [N/m], log-spaced (a Z-width spans decades), and
#: damping range [N s/m] (a little negative damping included: the lower edge of a Z-width).
ZWIDTH_STIFFNESS = (100.0, 30000.0)
ZWIDTH_DAMPING = (-2.0, 40.0)


def zwidth_variants() -> dict[str, tuple]:
    """The Z-width plane's configurations, ``{name: (device, timing)}``: the PHANToM preset and
    four variants, each one change from it.

    The physical damping variant raises the actuator's damping to ``K T / 2`` of the nominal
    5000 N/m wall at 2 kHz (1.25 N s/m, Colgate & Schenkel's passivity bound for that wall
    without a delay), from the calibrated 0.085 N s/m.
    """
    nominal_wall = make_scenario("wall-contact").ve.stiffness
    damped = dataclasses.replace(PHANTOM, ground_dampings=(
        0.5 * nominal_wall * PHANTOM_TIMING.servo_dt, *PHANTOM.ground_dampings[1:]))
    return {
        "preset": (PHANTOM, PHANTOM_TIMING),
        "rigid": (rigid_counterpart(PHANTOM), PHANTOM_TIMING),
        "no delay": (PHANTOM, PHANTOM_TIMING.with_delay(0)),
        "1 kHz": (PHANTOM, TimingParams(servo_dt=2 * PHANTOM_TIMING.servo_dt,
                                        delay_steps=PHANTOM_TIMING.delay_steps)),
        "physical damping": (damped, PHANTOM_TIMING),
    }


#: What each variant is expected to do to the renderable region against the preset:
#: ``(variant, quantity, "larger" or "smaller", source)``, the quantity one of
#: :data:`ZWIDTH_QUANTITIES`, each direction the source's, not read off the plane. Qualitative
#: findings on other laboratories' hardware and the sampled-data theory, not their numbers: a
#: check of direction, not a quantitative validation.
ZWIDTH_EXPECTATIONS = (
    ("rigid", "renderable cells", "larger",
     "Gil, Puerto, Diaz & Sanchez, IROS 2010: the vibration modes of the interface "
     "significantly limit the Z-width"),
    ("no delay", "renderable cells", "larger",
     "the sampled-data bound b > K (T / 2 + tau) + B, tests/test_sim_tick_fractional_delay.py: a "
     "delay lowers the stiffness limit"),
    ("1 kHz", "stiffest renderable K", "smaller",
     "Brown 1995, Sec. 3.3, the experiments of Colgate & Brown 1994: higher update rates "
     "allow stiffer virtual walls"),
    ("1 kHz", "most damped renderable B", "larger",
     "Brown 1995, Sec. 3.3: the stiffer walls of higher update rates come at the cost of "
     "reduced virtual damping"),
    ("physical damping", "renderable cells", "larger",
     "Brown 1995, Sec. 3.3: physical damping improves the Z-width at both update rates"),
)

#: The quantities the readings compare.
ZWIDTH_QUANTITIES = ("renderable cells", "stiffest renderable K", "most damped renderable B")


def _zwidth_quantities(grid: np.ndarray, stiffness: np.ndarray,
                       damping: np.ndarray) -> dict[str, float]:
    """The renderable cells (every hand settles) of one variant's grid, and the stiffest and
    most damped wall among them (NaN when none is)."""
    rows, cols = np.nonzero(grid >= 1.0)
    return {"renderable cells": float(rows.size),
            "stiffest renderable K": float(stiffness[cols].max()) if rows.size else np.nan,
            "most damped renderable B": float(damping[rows].max()) if rows.size else np.nan}


def zwidth_plane(seeds: Sequence[int], size: int, show_progress: bool = True) -> dict:
    """The ``log10 K`` x ``B`` plane (rows: damping, columns: stiffness) for each variant of
    :func:`zwidth_variants`: per cell the fraction of hands on which the wall contact without a
    PC is not unstable at the end of the hold (:func:`haptic_gym.tasks.contact.claims.settled`). A
    cell is
    *renderable* when every hand settles."""
    log_stiffness = np.linspace(*np.log10(ZWIDTH_STIFFNESS), size)
    damping = np.linspace(*ZWIDTH_DAMPING, size)
    variants = zwidth_variants()
    values = {}
    for name, (device, timing) in progress(variants.items(), "Z-width variants",
                                           total=len(variants), enabled=show_progress):
        hands = [dataclasses.replace(scenario, timing=timing)
                 for scenario in randomized_batch("wall-contact", seeds, device)]
        scenarios = [dataclasses.replace(scenario, ve=dataclasses.replace(
                         scenario.ve, stiffness=float(10.0 ** k), damping=float(b)))
                     for b in damping for k in log_stiffness for scenario in hands]
        metrics = episode_metrics(rollout(scenarios, "none"), scenarios)
        ok = np.array([settled(m) for m in metrics], dtype=float)
        values[name] = ok.reshape(size, size, len(hands)).mean(axis=2).tolist()
    nominal = make_scenario("wall-contact").ve
    return {"x_label": "wall stiffness log10 K [log10 N/m]", "x": log_stiffness.tolist(),
            "y_label": "wall damping B [N s/m]", "y": damping.tolist(),
            "preset": [float(np.log10(nominal.stiffness)), float(nominal.damping)],
            "values": values}


def _zwidth_format(quantity: str, value: float) -> str:
    """One quantity of :data:`ZWIDTH_QUANTITIES` with its unit (``none`` for NaN)."""
    if value != value:
        return "none"
    return {"renderable cells": f"{value:.0f}", "stiffest renderable K": f"{value:.0f} N/m",
            "most damped renderable B": f"{value:.1f} N s/m"}[quantity]


def zwidth_summary(plane: dict, seeds: int) -> str:
    """The Z-width readings: per variant the renderable cells (every hand settles), the stiffest
    and the most damped renderable wall, and each expectation of :data:`ZWIDTH_EXPECTATIONS`,
    as it comes out."""
    stiffness = 10.0 ** np.asarray(plane["x"])
    damping = np.asarray(plane["y"])
    lines = [f"Z-width readings ({seeds} hands per cell, no PC; a cell is renderable when every "
             "hand settles; `baselines/results/maps.json`):", "",
             "| variant | renderable cells | stiffest renderable K [N/m] | most damped renderable "
             "B [N s/m] | mean fraction settled |", "|---|---|---|---|---|"]
    found = {}
    for name, grid in plane["values"].items():
        grid = np.asarray(grid)
        found[name] = q = _zwidth_quantities(grid, stiffness, damping)
        stiffest, damped = q["stiffest renderable K"], q["most damped renderable B"]
        lines.append(f"| {name} | {q['renderable cells']:.0f} of {grid.size} | "
                     f"{'none' if stiffest != stiffest else f'{stiffest:.0f}'} | "
                     f"{'none' if damped != damped else f'{damped:.1f}'} | {grid.mean():.2f} |")
    lines.append("")
    for variant, quantity, direction, source in ZWIDTH_EXPECTATIONS:
        if variant not in found or "preset" not in found:
            continue
        mine, preset = found[variant][quantity], found["preset"][quantity]
        held = mine > preset if direction == "larger" else mine < preset  # False on NaN
        lines.append(f"- {variant}: {quantity} expected {direction} than the preset's ({source}): "
                     f"{_zwidth_format(quantity, mine)} against "
                     f"{_zwidth_format(quantity, preset)}, "
                     f"{'as expected' if held else 'not as expected'}.")
    return "\n".join(lines)


def summary(planes: dict, seeds: int) -> str:
    """The readings of the maps the README's text relies on, computed from the cells: each
    baseline's settled fraction per delay (averaged over the mass-share axis), and on
    Diolaiti's plane the friction range of the cells where each claim holds on at least half
    of the hands, with what C1 does there."""
    delay = planes["mass_delay"]
    lines = [f"Phenomenon-map readings ({seeds} hands per cell; `baselines/results/maps.json`):",
             "", "| baseline, claim | " + " | ".join(f"delay {d:g}" for d in delay["y"]) + " |",
             "|---|" + "---|" * len(delay["y"])]
    for key in (*pc_names(), *MAP_CLAIMS):
        means = np.asarray(delay["values"][key]).mean(axis=1)
        lines.append(f"| {key} | " + " | ".join(f"{m:.2f}" for m in means) + " |")
    lines += ["", "(delay in samples; per baseline the fraction of hands not unstable at the end "
              "of the hold, per claim the fraction on which it holds; mean over the "
              "actuator-share axis)", ""]
    plane = planes["diolaiti"]
    friction = np.asarray(plane["x"])
    c1 = np.asarray(plane["values"]["C1"])
    for claim in MAP_CLAIMS:
        grid = np.asarray(plane["values"][claim])
        rows, cols = np.nonzero(grid >= 0.5)
        if rows.size == 0:
            lines.append(f"- {claim} holds on half of the hands or more in no cell.")
            continue
        best_row, best_col = np.unravel_index(grid.argmax(), grid.shape)
        lines.append(
            f"- {claim} holds on half of the hands or more in {rows.size} of {grid.size} cells, "
            f"at f_c / (K q) from {friction[cols].min():.2f} to {friction[cols].max():.2f}; "
            f"its best cell: {grid.max():.2f} (f_c / (K q) {friction[best_col]:.2f}, "
            f"b / (K T) {plane['y'][best_row]:.2f}), where C1 holds on "
            f"{c1[best_row, best_col]:.2f}.")
    lines.append(f"- The preset: f_c / (K q) {plane['preset'][0]:.2f}, "
                 f"b / (K T) {plane['preset'][1]:.3f}.")
    return "\n".join(lines)


def draw(plane: dict, title: str, path: Path, star: str = "the PHANToM preset") -> Path:
    """One heatmap per baseline, claim or variant, ``star`` marked (``plane["preset"]``), a
    shared colour bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(plane["values"])
    cols = 5
    rows = int(np.ceil(len(keys) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.9 * rows), squeeze=False,
                             constrained_layout=True)
    x, y = np.asarray(plane["x"]), np.asarray(plane["y"])
    image = None
    for ax, key in zip(axes.flat, keys, strict=False):
        grid = np.asarray(plane["values"][key])
        image = ax.pcolormesh(_edges(x), _edges(y), grid, vmin=0.0, vmax=1.0, cmap="viridis",
                              shading="flat")
        ax.plot(*plane["preset"], marker="*", color="red", markersize=12, linestyle="none")
        if "bounds" in plane:
            ax.axvline(plane["bounds"]["x"], color="white", linestyle="--", linewidth=0.8)
            ax.axhline(plane["bounds"]["y"], color="white", linestyle="--", linewidth=0.8)
        what = "claim holds" if key.startswith("C") else "not unstable"
        ax.set_title(f"{key}: {what}", fontsize=9)
        ax.set_xlabel(plane["x_label"], fontsize=7)
        ax.set_ylabel(plane["y_label"], fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    fig.colorbar(image, ax=axes, label="fraction of hands", shrink=0.8)
    bounds = ("; dashed: Colgate & Schenkel's b > K T / 2 and Abbott & Okamura's f_c > K q / 2"
              if "bounds" in plane else "")
    fig.suptitle(f"{title} (red star: {star}{bounds})", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges around evenly spaced centres."""
    step = centres[1] - centres[0] if centres.size > 1 else 1.0
    return np.concatenate([centres - step / 2, [centres[-1] + step / 2]])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.maps", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("baselines/results/figures"))
    parser.add_argument("--json", type=Path, default=Path("baselines/results/maps.json"))
    parser.add_argument("--seeds", type=int, default=4, help="randomised hands per cell")
    parser.add_argument("--cells", type=int, default=7, help="cells per axis")
    # The Z-width plane runs one controller, not every law, so it affords a finer grid (a
    # stiffness step of x1.6 rather than x2.6) and more hands at a fraction of the cost.
    parser.add_argument("--zwidth-seeds", type=int, default=8,
                        help="randomised hands per cell of the Z-width plane")
    parser.add_argument("--zwidth-cells", type=int, default=13,
                        help="cells per axis of the Z-width plane")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--readme", type=Path, help="also replace the README's maps block")
    args = parser.parse_args(argv)
    if min(args.seeds, args.zwidth_seeds) < 1 or min(args.cells, args.zwidth_cells) < 2:
        print("error: --seeds and --zwidth-seeds must be >= 1, --cells and --zwidth-cells >= 2",
              file=sys.stderr)
        return 2
    seeds = list(range(args.seeds))
    planes = {"diolaiti": diolaiti_plane(seeds, args.cells, not args.no_progress),
              "mass_delay": mass_delay_plane(seeds, args.cells,
                                             show_progress=not args.no_progress),
              "zwidth": zwidth_plane(list(range(args.zwidth_seeds)), args.zwidth_cells,
                                     not args.no_progress)}
    titles = {"diolaiti": "Damping and friction against the wall (Diolaiti et al. 2006)",
              "mass_delay": "Internal-mode shape against delay",
              "zwidth": "Z-width without a PC: the preset and one change each "
                        "(Colgate & Brown 1994)"}
    log_k, wall_damping = planes["zwidth"]["preset"]
    stars = {"zwidth": f"the nominal wall, {10 ** log_k:.0f} N/m and {wall_damping:g} N s/m"}
    for name, plane in planes.items():
        print(draw(plane, titles[name], args.out / f"map_{name}.png",
                   stars.get(name, "the PHANToM preset")))
    write_json(args.json, {"seeds": len(seeds), "zwidth_seeds": args.zwidth_seeds,
                           "planes": planes})
    print(args.json)
    text = summary(planes, len(seeds))
    zwidth = zwidth_summary(planes["zwidth"], args.zwidth_seeds)
    print(text)
    print(zwidth)
    if args.readme:
        replace_block(args.readme, "maps", text)
        replace_block(args.readme, "zwidth", zwidth)
    return 0


if __name__ == "__main__":
    sys.exit(main())
