"""The teleoperation baselines: the predictions' sweep and how each came out, the baselines'
rows on held-out episodes beside the trivial policies, a figure per architecture and the maps.

    python -m baselines.teleop [--out DIR] [--json FILE] [--readme README.md] [--cards]
                               [--episodes N] [--tuning-episodes N] [--cells N] [--hands N]

- **Sweep** (:mod:`baselines.teleop_predictions`): the fixed contact (``HapticGym/Teleop-
  WallContact-v0``'s episode) at each constant delay of :data:`~baselines.teleop_predictions.
  SWEEP_DELAYS` and on the jittery, lossy channels, for every stabiliser and architecture,
  no agent; then each prediction T1-T4 as it comes out.
- **Rows**: ``HapticGym/Teleop-Randomized-v0`` on ``N`` held-out episodes (the ``test`` split,
  seeds ``0 .. N-1``), every stabiliser with no agent, and with none the trivial policies:
  random actions, one constant tuned on validation episodes (the ``validation`` split, seeds
  20000 on: the score protocol's tuning episodes), and each episode's best constant in
  hindsight; mean and IQM of the return, and the physical metrics
  (:func:`haptic_gym.tasks.teleop.task.episode_metrics`).
- **Figures**: per architecture, each stabiliser on the fixed contact: master and slave
  positions, the port forces, the port observers and the network's energy.
- **Maps**: one-way delay against the wall's stiffness, per stabiliser and architecture, the
  fraction of ``--hands`` validation hands on which the contact settles without run-away.

Writes ``teleop.json`` (every number), ``teleop_<architecture>.png`` and ``teleop_maps.png``
into ``--out``, and with ``--readme`` the ``teleop-predictions``, ``teleop-rows`` and
``teleop-stabilisers`` blocks (the teleoperation page's and the baselines page's). With
``--cards``, the v3 score cards of every stabiliser, the trivial policies and the agents of
``agents/teleop/`` (``baselines/results/cards/teleop/``) and the ``teleop-leaderboard`` block.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from baselines.evaluate import write_json
from baselines.reporting import replace_block
from baselines.teleop_predictions import (
    JITTER_CHANNELS,
    JITTER_SEEDS,
    PASSIVE_DEFICIT,
    SETTLED_OSCILLATION,
    SWEEP_DELAYS,
    TELEOP_PREDICTIONS,
)
from haptic_gym._progress import progress
from haptic_gym.controllers.policies import ConstantPolicy
from haptic_gym.evaluation.statistics import iqm
from haptic_gym.score.teleop import (
    TELEOP_CONTROLLER_ENV_KWARGS,
    TELEOP_PROTOCOLS,
    hindsight_constant,
    play_teleop,
    references,
    score_teleop,
    teleop_contestant,
    teleop_leaderboard,
    write_teleop_card,
)
from haptic_gym.sim.channel import ChannelParams
from haptic_gym.sim.params import HandParams
from haptic_gym.sim.teleop import ARCHITECTURES, RECORD_FIELDS, STABILISERS, RemoteWall
from haptic_gym.tasks.teleop.task import (
    episode_metrics,
    hand_in_split,
    run_episode,
    teleop_wall_contact,
)

#: The randomised teleoperation id, whose held-out episodes the rows play.
RANDOMIZED_ID = "HapticGym/Teleop-Randomized-v0"
#: The trivial policies' rows, beside the stabilisers' (all with no stabiliser).
TRIVIAL = ("random", "tuned constant", "hindsight constant")
#: The maps' axes: one-way delay [samples], wall stiffness [N/m] (log-spaced).
MAP_DELAYS = (0, 80)
MAP_STIFFNESS = (500.0, 20000.0)
_F = {name: i for i, name in enumerate(RECORD_FIELDS)}


def _settled(metrics: dict[str, float]) -> bool:
    return metrics["contact_oscillation"] <= SETTLED_OSCILLATION


def _passive(metrics: dict[str, float]) -> bool:
    return metrics["active_energy"] <= PASSIVE_DEFICIT


def sweep() -> dict:
    """Every stabiliser and architecture on the fixed contact at every delay of the sweep, and
    on the jittery channels (one run per schedule seed): ``{"constant": [rows], "jitter":
    [rows]}``, each row the metrics with its configuration."""
    base = teleop_wall_contact()
    rows: dict[str, list[dict]] = {"constant": [], "jitter": []}
    for architecture in ARCHITECTURES:
        for stabiliser in STABILISERS:
            for delay in SWEEP_DELAYS:
                scenario = dataclasses.replace(base, forward=ChannelParams(delay),
                                               backward=ChannelParams(delay))
                records = run_episode(scenario, architecture, stabiliser)
                rows["constant"].append({"architecture": architecture, "stabiliser": stabiliser,
                                         "delay_steps": delay,
                                         **episode_metrics(records, scenario),
                                         "crest_factor": crest_factor(records)})
            for delay, jitter, loss in JITTER_CHANNELS:
                channel = ChannelParams(delay, jitter, loss)
                scenario = dataclasses.replace(base, forward=channel, backward=channel)
                for seed in JITTER_SEEDS:
                    records = run_episode(scenario, architecture, stabiliser,
                                          rng=np.random.default_rng(seed))
                    rows["jitter"].append({"architecture": architecture,
                                           "stabiliser": stabiliser, "delay_steps": delay,
                                           "jitter_steps": jitter, "loss_rate": loss,
                                           "seed": seed, **episode_metrics(records, scenario)})
    # The constant damping T3 compares the corrections' crest factor with (a = 0 at both ports:
    # 9.9 N s/m, the agent's middle action), at the fixed id's channel.
    damping = float(ConstantPolicy(0.0).damping)
    records = run_episode(base, "position-force", "none", (damping, damping))
    rows["constant_damping"] = {"damping": damping, "crest_factor": crest_factor(records),
                                **episode_metrics(records, base)}
    return rows


def crest_factor(records: np.ndarray) -> float:
    """The corrections' crest factor: the largest ``|c|`` over the RMS of ``c``, over the
    samples and ports where a correction acts (0 where none does)."""
    both = np.concatenate([records[:, _F["master_correction"]],
                           records[:, _F["slave_correction"]]])
    acting = both[both != 0.0]
    if acting.size == 0:
        return 0.0
    return float(np.abs(acting).max() / np.sqrt(np.mean(acting ** 2)))


def _select(rows: list[dict], **where) -> list[dict]:
    return [r for r in rows if all(r[k] == v for k, v in where.items())]


def check_predictions(result: dict) -> list[dict]:
    """Each prediction of :data:`~baselines.teleop_predictions.TELEOP_PREDICTIONS` as it came
    out of the sweep: ``{"key", "held", "reading"}``."""
    constant, jitter = result["constant"], result["jitter"]
    smallest, largest = SWEEP_DELAYS[0], SWEEP_DELAYS[-1]
    out = []

    pf_none = {r["delay_steps"]: r for r in _select(constant, architecture="position-force",
                                                     stabiliser="none")}
    held = (not _settled(pf_none[largest])
            and pf_none[largest]["active_energy"] > pf_none[smallest]["active_energy"])
    out.append({"key": "T1", "held": held, "reading": (
        f"at {largest} samples the contact oscillates "
        f"{pf_none[largest]['contact_oscillation']:.2f} N peak-to-peak (settled: <= "
        f"{SETTLED_OSCILLATION} N), largest deficit "
        f"{pf_none[largest]['active_energy'] * 1e3:.1f} mJ against "
        f"{pf_none[smallest]['active_energy'] * 1e3:.1f} mJ at {smallest}; settled at delays "
        f"{[d for d, r in pf_none.items() if _settled(r)] or 'none'}")})

    wave = _select(constant, stabiliser="wave")
    drifts = {r["delay_steps"]: r["final_drift"] for r in wave
              if r["architecture"] == "position-force"}
    held = all(_passive(r) for r in wave) and drifts[largest] > drifts[smallest]
    worst = max(r["active_energy"] for r in wave)
    out.append({"key": "T2", "held": held, "reading": (
        f"largest deficit over the sweep {worst:.1e} J; drift after the return "
        f"{drifts[smallest] * 1e3:.2f} mm at {smallest} samples, {drifts[largest] * 1e3:.2f} mm "
        f"at {largest}")})

    tdpn = _select(constant, stabiliser="tdpn") + _select(jitter, stabiliser="tdpn")
    passive = all(_passive(r) for r in tdpn)
    bounded = all(np.isfinite(r["peak_contact_force"]) for r in tdpn)
    fixed = _select(constant, stabiliser="tdpn", architecture="position-force",
                    delay_steps=20)[0]
    reference = result["constant_damping"]
    impulsive = fixed["crest_factor"] > reference["crest_factor"]
    net = _select(constant, stabiliser="tdpa", architecture="position-force", delay_steps=20)[0]
    out.append({"key": "T3", "held": passive and bounded and impulsive, "reading": (
        f"largest deficit over {len(tdpn)} runs {max(r['active_energy'] for r in tdpn):.1e} J; "
        f"crest factor {fixed['crest_factor']:.1f} against {reference['crest_factor']:.1f} for a "
        f"constant {reference['damping']:.1f} N s/m (the net-energy TDPA's series PC, which adds "
        f"a force as the seed's does rather than cutting one: {net['crest_factor']:.1f}); "
        f"contact settled on {sum(_settled(r) for r in tdpn)} of {len(tdpn)} runs")})

    tdpa = _select(constant, stabiliser="tdpa") + _select(jitter, stabiliser="tdpa")
    worst_tdpa = max(r["active_energy"] for r in tdpa)
    out.append({"key": "T4", "held": worst_tdpa > PASSIVE_DEFICIT and passive, "reading": (
        f"net-energy TDPA's largest deficit {worst_tdpa * 1e3:.2f} mJ, on "
        f"{sum(not _passive(r) for r in tdpa)} of {len(tdpa)} runs; the network's "
        f"{'zero' if passive else 'not zero'} everywhere")})
    return out


def predictions_block(checks: list[dict], result: dict) -> str:
    """The ``teleop-predictions`` block: each prediction, its source and how it came out, and
    the sweep's table at no agent."""
    lines = ["Predictions, stated before the sweep ran (`baselines/teleop_predictions.py`), "
             "checks of direction, not quantitative validations "
             "(`python -m baselines.teleop`):", ""]
    for prediction, check in zip(TELEOP_PREDICTIONS, checks, strict=True):
        outcome = "as expected" if check["held"] else "not as expected"
        lines.append(f"- **{prediction.key}** ({outcome}). {prediction.statement} "
                     f"*Source:* {prediction.source}. *Came out:* {check['reading']}.")
    lines += ["", "The sweep, the fixed contact with no agent (contact force's peak-to-peak "
              "over the hold's last 0.5 s [N] / the network's largest deficit [mJ]):", "",
              "| architecture | stabiliser | " + " | ".join(f"{d} samples"
                                                          for d in SWEEP_DELAYS) + " |",
              "|---|---|" + "---|" * len(SWEEP_DELAYS)]
    for architecture in ARCHITECTURES:
        for stabiliser in STABILISERS:
            cells = []
            for delay in SWEEP_DELAYS:
                r = _select(result["constant"], architecture=architecture,
                            stabiliser=stabiliser, delay_steps=delay)[0]
                cells.append(f"{r['contact_oscillation']:.2f} / {r['active_energy'] * 1e3:.2f}")
            lines.append(f"| {architecture} | {stabiliser} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def stabilisers_block() -> str:
    """The ``teleop-stabilisers`` block: each two-port stabiliser's equations and source, from
    :data:`haptic_gym.sim.teleop.STABILISERS` (the code's own strings)."""
    lines = ["| stabiliser | equations (as the compiled tick runs them) | source |",
             "|---|---|---|"]
    for s in STABILISERS.values():
        lines.append(f"| `{s.name}` | {s.equations.replace('|', '/')} | {s.source} |")
    return "\n".join(lines)


def play(policy_for: Callable[[int], object], seeds: Sequence[int], split: str,
         stabiliser: str = "none", architecture: str = "position-force") -> list[dict]:
    """One episode per seed of ``HapticGym/Teleop-Randomized-v0`` on ``split``
    (:func:`haptic_gym.score.teleop.play_teleop`, the score protocol's player), the policy
    ``policy_for(num_envs)`` acting."""
    return play_teleop(lambda n, env_id: policy_for(n), "HapticGym/Teleop-Randomized-v0", seeds,
                       split, {"stabiliser": stabiliser, "architecture": architecture})


def rows(episodes: int, tuning_episodes: int) -> dict:
    """The held-out rows: every stabiliser and architecture with no agent, and the trivial
    policies, which are the teleoperation score protocol's references
    (:func:`haptic_gym.score.teleop.references`; ``v3`` itself at its 100 and 32 episodes)."""
    protocol = TELEOP_PROTOCOLS["v3"]
    if (episodes, tuning_episodes) != (protocol.episodes, protocol.tuning_episodes):
        protocol = dataclasses.replace(protocol, name=f"rows-{episodes}-{tuning_episodes}",
                                       episodes=episodes, tuning_episodes=tuning_episodes)
    test = protocol.seeds(RANDOMIZED_ID)
    table: dict[str, list[dict]] = {}
    for architecture in ARCHITECTURES:
        for stabiliser in progress(STABILISERS, f"stabilisers, {architecture}"):
            table[f"{architecture} / {stabiliser}"] = play(
                lambda n: ConstantPolicy(-1.0, width=2), test, "test", stabiliser, architecture)
    refs = references(protocol)
    for name in TRIVIAL:
        table[name] = refs[name.replace(" ", "-")][RANDOMIZED_ID]
    best = table["tuned constant"][0]["action"]
    return {"episodes": episodes, "tuning_episodes": tuning_episodes, "tuned_action": best,
            "tuned_damping": float(ConstantPolicy(best).damping), "rows": table}


ROW_METRICS = (("active_energy", "largest deficit [mJ]", 1e3),
               ("pc_impulse", "correction impulse [N s]", 1.0),
               ("position_rmse", "position RMSE, free [mm]", 1e3),
               ("force_rmse", "force RMSE, contact [N]", 1.0),
               ("contact_oscillation", "contact p-p, hold [N]", 1.0),
               ("final_drift", "drift after return [mm]", 1e3))


def rows_block(table: dict) -> str:
    """The ``teleop-rows`` block: return mean and IQM and the metrics' means per row."""
    n = table["episodes"]
    lines = [f"`HapticGym/Teleop-Randomized-v0`, {n} held-out episodes (test split, seeds 0.."
             f"{n - 1}), each architecture and stabiliser with no agent, and the trivial policies "
             f"(no stabiliser); the tuned constant is a = {table['tuned_action']:g} "
             f"({table['tuned_damping']:.1f} N s/m at both ports, the best mean return on "
             f"{table['tuning_episodes']} validation episodes); `python -m baselines.teleop`:",
             "", "| row (architecture / stabiliser) | return (mean) | return (IQM) | settled | "
             "run away | "
             + " | ".join(label for _, label, _ in ROW_METRICS) + " |",
             "|---|---|---|---|---|" + "---|" * len(ROW_METRICS)]
    for name, episodes in table["rows"].items():
        returns = np.array([e["return"] for e in episodes])
        settled = sum(_settled(e) for e in episodes)
        cells = " | ".join(f"{np.mean([e[key] for e in episodes]) * scale:.2f}"
                           for key, _, scale in ROW_METRICS)
        label = f"{name} (position-force)" if name in TRIVIAL else name
        unstable = sum(e["unstable"] for e in episodes)
        lines.append(f"| {label} | {returns.mean():.1f} | {float(iqm(returns[None, :])[0]):.1f} "
                     f"| {settled} of {len(episodes)} | {unstable} | {cells} |")
    return "\n".join(lines)


def _validation_hands(count: int) -> list[HandParams]:
    rng = np.random.default_rng(7)
    return [hand_in_split(rng, "validation") for _ in range(count)]


def maps(cells: int, hands: int) -> dict:
    """Per stabiliser and architecture, the fraction of ``hands`` validation hands on which
    the fixed contact settles, over one-way delay x wall stiffness (``cells`` x ``cells``)."""
    delays = np.unique(np.round(np.linspace(*MAP_DELAYS, cells)).astype(int))
    stiffness = np.geomspace(*MAP_STIFFNESS, cells)
    people = _validation_hands(hands)
    values = {}
    for architecture in ARCHITECTURES:
        for stabiliser in progress(STABILISERS, f"maps, {architecture}"):
            grid = np.zeros((stiffness.size, delays.size))
            for i, k in enumerate(stiffness):
                for j, d in enumerate(delays):
                    for hand in people:
                        scenario = dataclasses.replace(
                            teleop_wall_contact(), hand=hand, wall=RemoteWall(stiffness=k),
                            forward=ChannelParams(int(d)), backward=ChannelParams(int(d)))
                        m = episode_metrics(run_episode(scenario, architecture, stabiliser),
                                            scenario)
                        grid[i, j] += _settled(m) / len(people)
            values[f"{architecture} / {stabiliser}"] = grid.tolist()
    return {"delay_steps": delays.tolist(), "stiffness": stiffness.tolist(), "hands": hands,
            "values": values}


def draw_architecture(architecture: str, path: Path) -> Path:
    """Each stabiliser on the fixed contact: positions, forces, energies."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenario = teleop_wall_contact()
    t = np.arange(scenario.num_steps) * scenario.servo_dt
    fig, axes = plt.subplots(len(STABILISERS), 3, figsize=(13, 2.4 * len(STABILISERS)),
                             sharex=True, squeeze=False)
    for row, stabiliser in enumerate(STABILISERS):
        r = run_episode(scenario, architecture, stabiliser)
        ax = axes[row]
        ax[0].plot(t, r[:, _F["master_position"]] * 1e3, label="master")
        ax[0].plot(t, r[:, _F["slave_position"]] * 1e3, label="slave")
        ax[0].axhline(scenario.wall.wall_position * 1e3, color="k", lw=0.8, ls=":",
                      label="wall")
        ax[0].set_ylabel(f"{stabiliser}\nposition [mm]")
        ax[1].plot(t, r[:, _F["master_force"]], label="f_m on master", lw=0.8)
        ax[1].plot(t, r[:, _F["slave_force"]], label="f_s on slave", lw=0.8)
        ax[1].plot(t, r[:, _F["contact_force"]], label="contact F_e", lw=0.8)
        ax[1].set_ylabel("force [N]")
        ax[2].plot(t, r[:, _F["master_observer"]] * 1e3, label="W_m", lw=0.8)
        ax[2].plot(t, r[:, _F["slave_observer"]] * 1e3, label="W_s", lw=0.8)
        ax[2].plot(t, r[:, _F["network_energy"]] * 1e3, label="E_net", lw=1.2, color="k")
        ax[2].set_ylabel("energy [mJ]")
        if row == 0:
            for a in ax:
                a.legend(fontsize=7, loc="upper right")
    for a in axes[-1]:
        a.set_xlabel("time [s]")
    fig.suptitle(f"{architecture}, {scenario.forward.delay_steps}-sample delay each way "
                 f"(HapticGym/Teleop-WallContact-v0, no agent)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_maps(plane: dict, path: Path) -> Path:
    """The maps panel: a map per architecture and stabiliser."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    delays_ms = np.asarray(plane["delay_steps"]) * 0.5
    stiffness = np.asarray(plane["stiffness"])
    fig, axes = plt.subplots(len(ARCHITECTURES), len(STABILISERS),
                             figsize=(3.2 * len(STABILISERS), 3.0 * len(ARCHITECTURES)),
                             sharex=True, sharey=True, squeeze=False)
    image = None
    for i, architecture in enumerate(ARCHITECTURES):
        for j, stabiliser in enumerate(STABILISERS):
            ax = axes[i, j]
            grid = np.asarray(plane["values"][f"{architecture} / {stabiliser}"])
            image = ax.pcolormesh(delays_ms, stiffness, grid, vmin=0.0, vmax=1.0,
                                  shading="nearest", cmap="viridis")
            ax.set_yscale("log")
            ax.set_title(f"{architecture}\n{stabiliser}", fontsize=9)
            ax.plot([10.0], [5000.0], marker="*", color="r", ms=9)
            if j == 0:
                ax.set_ylabel("wall stiffness [N/m]")
            if i == len(ARCHITECTURES) - 1:
                ax.set_xlabel("one-way delay [ms]")
    fig.colorbar(image, ax=axes, shrink=0.8,
                 label=f"fraction of {plane['hands']} validation hands settled")
    fig.suptitle("Where each teleoperation baseline settles the contact (red star: the fixed "
                 "id)", fontsize=10)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


#: Where the teleoperation agents live (one folder per run, as ``agents/runs``).
AGENTS = Path("agents/teleop")
#: Where the v3 cards are written (the v5 cards: :data:`CARDS_V5`).
CARDS = Path("baselines/results/cards/teleop")
CARDS_V5 = Path("baselines/results/cards/teleop-v5")


#: The learned dissipators of the position-position architecture, alone and as a residual on
#: top of the time-domain passivity network, each after the rows it must beat (no agent, and
#: one constant tuned in its own architecture): ``(method, what it is)``, the v5 cards' names.
POSITION_POSITION_ROWS = (
    ("stabiliser-none-position-position", "position-position, no agent"),
    ("tuned-constant-position-position", "position-position, one constant tuned on validation"),
    ("ppo-position-position-v1", "position-position, PPO's damping at both ports"),
    ("stabiliser-tdpn-position-position", "position-position with TDPN, no agent"),
    ("tuned-constant-on-tdpn-position-position",
     "position-position with TDPN, one constant under it tuned on validation"),
    ("ppo-on-tdpn-position-position-v1",
     "position-position with TDPN, PPO's damping under it (a residual)"),
)
#: The learned methods among :data:`POSITION_POSITION_ROWS` (their runs: ``METHOD-seedN``).
POSITION_POSITION_LEARNED = tuple(m for m, _ in POSITION_POSITION_ROWS if m.startswith("ppo-"))
#: The row every other of :data:`POSITION_POSITION_ROWS` is paired with, episode by episode.
POSITION_POSITION_BASE = "stabiliser-tdpn-position-position"


def position_position_block(written: Sequence[dict], protocol: str = "v5",
                            hindsight: Sequence[tuple[str, str, list[dict], list[dict]]] = (),
                            ) -> str:
    """The ``teleop-position-position`` block: on the randomised id's held-out episodes, each
    row of :data:`POSITION_POSITION_ROWS` over its runs (a learned method: its training seeds),
    its returns, the probability that a run's episode beats
    :data:`POSITION_POSITION_BASE`'s on the same seed (the contact task's aggregate, 95%
    stratified bootstrap over runs and episodes), the median return gain over it on the
    episodes where it is better and where it is worse, the fraction of episodes better than it
    on its lowest quarter of returns and on the rest, and the physical metrics pooled over runs;
    then the ``hindsight`` rows, ``(name, what, randomised episodes, fixed episodes)`` (each
    episode's best constant: :func:`hindsight_constant`), bounds over constants.

    Raises:
        ValueError: naming a row none of ``written`` (``protocol``'s cards) holds.
    """
    import re

    from haptic_gym.score.aggregate import ScenarioReturns, aggregate_estimates

    chosen = TELEOP_PROTOCOLS[protocol]
    env_id, = chosen.aggregate_ids
    fixed_id, = chosen.beside
    by_method: dict[str, list[dict]] = {}
    for card in sorted(written, key=lambda c: c["controller"]["name"]):
        by_method.setdefault(re.sub(r"-seed\d+$", "", card["controller"]["name"]), []).append(
            card)
    missing = [m for m, _ in (*POSITION_POSITION_ROWS, ("random", "")) if m not in by_method]
    if missing:
        raise ValueError(f"no {protocol} card of {', '.join(missing)}: train and ship them "
                         f"(docs/teleoperation.md) before writing the block")

    def episodes(card: dict, of: str) -> list[dict]:
        return sorted((e for e in card["episodes"] if e["env_id"] == of),
                      key=lambda e: e["seed"])

    # The lower reference only fixes the scores' scale, which a probability of improvement
    # does not read: the random card's returns, the protocol's lower reference's.
    lower = [e["return"] for e in episodes(by_method["random"][0], env_id)]
    base = [e["return"] for e in episodes(by_method[POSITION_POSITION_BASE][0], env_id)]
    rows = [(method, what, [episodes(c, env_id) for c in by_method[method]],
             [e for c in by_method[method] for e in episodes(c, fixed_id)])
            for method, what in POSITION_POSITION_ROWS]
    rows += [(name, what, [sorted(played, key=lambda e: e["seed"])], fixed)
             for name, what, played, fixed in hindsight]
    lines = [f"`{env_id}`, protocol {protocol}'s {chosen.episodes} held-out episodes (test "
             f"split), each row over its runs (a learned row: its training seeds); returns "
             f"are the mean over runs of each run's mean and IQM; P(better than "
             f"{POSITION_POSITION_BASE}) pairs episodes by seed (95% stratified bootstrap); the "
             f"metrics pool every run's episodes; the hindsight rows, each episode's best "
             f"constant, bound what one constant could do (`python -m baselines.teleop --cards "
             f"--readme README.md`):", "",
             "| row | what it is | runs | return (mean) | return (IQM) | P(better than "
             "TDPN) [95% CI] | gain over TDPN, median where better / worse | better than "
             "TDPN on its worst quarter / the rest | run away | "
             "settled | largest deficit [mJ] | largest actuator output [mJ] | correction "
             f"impulse [N s] | force RMSE, contact [N] | `{fixed_id}` return |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    # TDPN's hardest episodes: its lowest quarter of returns on the held-out seeds.
    hardest = np.asarray(base) < np.quantile(base, 0.25)

    def median_gain(gains: np.ndarray) -> str:
        return f"{np.median(gains):+.1f}" if gains.size else "-"

    for method, what, played, fixed in rows:
        returns = np.array([[e["return"] for e in run] for run in played])
        if [e["seed"] for e in played[0]] != [e["seed"] for e in
                                              episodes(by_method["random"][0], env_id)]:
            raise ValueError(f"{method}: not the protocol's held-out seeds")
        pooled = [e for run in played for e in run]
        improvement = aggregate_estimates(
            {env_id: ScenarioReturns(returns, lower, base)},
            chosen.bootstrap_reps)["probability_of_improvement"]
        gains = (returns - np.asarray(base)[None, :]).ravel()
        lines.append(
            f"| {method} | {what} | {len(played)} | {returns.mean(axis=1).mean():.1f} | "
            f"{np.mean([float(iqm(run[None, :])[0]) for run in returns]):.1f} | "
            f"{improvement[0]:.2f} [{improvement[1]:.2f}, {improvement[2]:.2f}] | "
            f"{median_gain(gains[gains > 0])} / {median_gain(gains[gains < 0])} | "
            f"{np.mean(returns[:, hardest] > np.asarray(base)[hardest]):.2f} / "
            f"{np.mean(returns[:, ~hardest] > np.asarray(base)[~hardest]):.2f} | "
            f"{sum(e['unstable'] for e in pooled)} of {len(pooled)} | "
            f"{sum(_settled(e) for e in pooled)} of {len(pooled)} | "
            f"{max(e['active_energy'] for e in pooled) * 1e3:.2f} | "
            f"{max(e['actuator_active_energy'] for e in pooled) * 1e3:.2f} | "
            f"{np.mean([e['pc_impulse'] for e in pooled]):.2f} | "
            f"{np.mean([e['force_rmse'] for e in pooled]):.2f} | "
            f"{np.mean([e['return'] for e in fixed]):.1f} |")
    return "\n".join(lines)


def draw_position_position_curves(agents: Sequence[Path], path: Path) -> Path:
    """The learned rows of :data:`POSITION_POSITION_ROWS`' validation curves: per method, each
    seed's mean and IQM return on its 32 validation episodes against decisions (``agents.train``
    logs them), beside the same episodes played with no agent and with the constant the v5
    protocol tunes in that architecture (the same seeds: the protocol tunes on them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from haptic_gym.score.teleop import tuned_action

    learned = [(m, w) for m, w in POSITION_POSITION_ROWS if m in POSITION_POSITION_LEARNED]
    v5 = TELEOP_PROTOCOLS["v5"]
    env_id, = v5.aggregate_ids
    fig, axes = plt.subplots(2, len(learned), figsize=(6 * len(learned), 6.4), sharex=True,
                             squeeze=False)
    for col, (method, what) in enumerate(learned):
        runs = sorted(a for a in agents if a.name.startswith(f"{method}-seed"))
        if not runs:
            raise ValueError(f"no run of {method} under agents/teleop/")
        meta = json.loads((runs[0] / "agent.json").read_text())
        options = {k: v for k, v in meta["env_kwargs"].items()
                   if k in TELEOP_CONTROLLER_ENV_KWARGS}
        seeds = list(range(meta["selected"]["eval_seed"],
                           meta["selected"]["eval_seed"] + meta["selected"]["episodes"]))
        tuned = tuned_action(env_id, v5, tuple(sorted(options.items())))
        # A tuned constant of no damping is the no-agent row: one line, named for both.
        references_of = ((("no agent = the tuned constant (a = -1)", -1.0),) if tuned == -1.0
                         else (("no agent", -1.0), (f"tuned constant (a = {tuned:g})", tuned)))
        lines = {name: np.array([e["return"] for e in play_teleop(
            lambda n, i, a=action: ConstantPolicy(a, width=2), env_id, seeds, "validation",
            options)]) for name, action in references_of}
        for row, (label, statistic) in enumerate((("mean", np.mean),
                                                 ("IQM", lambda r: float(iqm(r[None, :])[0])))):
            ax = axes[row, col]
            for run in runs:
                log = np.load(run / "evaluations.npz")
                ax.plot(log["timesteps"] / 1e6, [statistic(r) for r in log["results"]],
                        marker=".", label=run.name)
            for (name, returns), style in zip(lines.items(), ("--", ":"), strict=False):
                ax.axhline(statistic(returns), color="k", ls=style, lw=1, label=name)
            ax.set_ylabel(f"validation return ({label})")
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(f"{method}\n{what}", fontsize=9)
                ax.legend(fontsize=7)
            else:
                ax.set_xlabel("decisions [millions]")
    fig.suptitle(f"{env_id}: the learned position-position dissipators' validation curves")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_position_position_damping(agents: Sequence[Path], path: Path) -> Path:
    """What the learned rows of :data:`POSITION_POSITION_ROWS` learned: seed 0's damping at
    each port [N s/m] against time, with the contact force, on the fixed contact's episode and
    on the first validation episode whose channel has the largest delay of the first 32 (the
    checkpoints were selected on these 32)."""
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from haptic_gym.controllers.numpy_policy import NumpyPolicy

    learned = POSITION_POSITION_LEARNED
    v5 = TELEOP_PROTOCOLS["v5"]
    randomized, = v5.aggregate_ids
    fixed, = v5.beside
    validation = gym.make(randomized, split="validation").unwrapped
    delays = {}
    for seed in range(v5.tuning_seed, v5.tuning_seed + v5.tuning_episodes):
        validation.reset(seed=seed)
        delays[seed] = validation.scenario.forward.delay_steps
    longest = max(delays, key=lambda s: (delays[s], -s))
    nominal = gym.make(fixed).unwrapped
    nominal.reset(seed=0)
    plays = ((fixed, "test", 0, f"{fixed} (delay {nominal.scenario.forward.delay_steps} "
                                f"samples each way)"),
             (randomized, "validation", longest,
              f"{randomized}, validation seed {longest} (forward delay {delays[longest]} "
              f"samples)"))
    fig, axes = plt.subplots(len(learned), len(plays), figsize=(13, 3.2 * len(learned)),
                             sharex="col", squeeze=False)
    for row, method in enumerate(learned):
        run = next(a for a in agents if a.name == f"{method}-seed0")
        meta = json.loads((run / "agent.json").read_text())
        options = {k: v for k, v in meta["env_kwargs"].items()
                   if k in TELEOP_CONTROLLER_ENV_KWARGS}
        policy = NumpyPolicy.load(run / "policy_numpy.npz")
        for col, (env_id, split, seed, title) in enumerate(plays):
            env = gym.make(env_id, split=split, **options)
            obs, _ = env.reset(seed=seed)
            dt = env.unwrapped.servo_dt * env.unwrapped.options.action_repeat
            trace: dict[str, list[float]] = {"master_damping": [], "slave_damping": [],
                                             "contact_force": []}
            done = False
            while not done:
                action, _ = policy.predict(obs[None, :])
                obs, _, terminated, truncated, info = env.step(action[0])
                for key, values in trace.items():
                    values.append(float(info[key]))
                done = terminated or truncated
            env.close()
            t = np.arange(len(trace["contact_force"])) * dt
            ax = axes[row, col]
            ax.plot(t, trace["master_damping"], label="damping at the master", lw=0.9)
            ax.plot(t, trace["slave_damping"], label="damping at the slave", lw=0.9)
            ax.set_ylabel(f"{method}\ndamping [N s/m]", fontsize=8)
            force = ax.twinx()
            force.plot(t, trace["contact_force"], color="0.6", lw=0.8, label="contact force")
            force.set_ylabel("contact force [N]", fontsize=8)
            if row == 0:
                ax.set_title(title, fontsize=9)
                ax.legend(fontsize=7, loc="upper left")
                force.legend(fontsize=7, loc="upper right")
            if row == len(learned) - 1:
                ax.set_xlabel("time [s]")
    fig.suptitle("What the learned position-position dissipators do (seed 0)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cards(agents: Sequence[Path], out: Path = CARDS,
          protocol: str = "v3") -> tuple[str, list[dict]]:
    """The cards of every stabiliser with no agent, the trivial policies and ``agents`` under
    ``protocol`` (v3, or v5 on the bounded-cost ids), written to ``out/<name>/``; returns the
    board (the ``teleop-leaderboard`` block for v3, ``teleop-leaderboard-v5`` for v5) and the
    cards."""
    specs = [(f"stabiliser:{name}", f"stabiliser-{name}", {}) for name in STABILISERS]
    # The same stabilisers in the other architecture (a contestant may choose it; the
    # references stay position-force). The wave channel runs the same under both names.
    specs += [(f"stabiliser:{name}", f"stabiliser-{name}-position-position",
               {"architecture": "position-position"}) for name in STABILISERS if name != "wave"]
    specs += [("random", "random", {}), ("tuned-constant", "tuned-constant", {})]
    # The trivial rows a learned dissipator in position-position, alone or on top of the
    # time-domain passivity network, must beat: one constant tuned in its own architecture.
    specs += [("tuned-constant", f"tuned-constant-{suffix}", kwargs)
              for suffix, kwargs in (("position-position", {"architecture": "position-position"}),
                                     ("on-tdpn-position-position",
                                      {"architecture": "position-position",
                                       "stabiliser": "tdpn"}))]
    specs += [(str(path), path.name, {}) for path in agents]
    written = []
    for spec, name, env_kwargs in progress(specs, "cards"):
        card = score_teleop(teleop_contestant(spec, env_kwargs, name=name,
                                              protocol=TELEOP_PROTOCOLS[protocol]), protocol)
        write_teleop_card(card, out / name)
        written.append(card)
    what = ("the teleoperation ids" if protocol == "v3" else
            "the bounded-cost teleoperation ids, by the IQM over runs x ids (the contact "
            "task's aggregate; `ppo` trained on v0's reward in position-force, scored as it "
            "is; the `-v1` methods trained on `HapticGym/Teleop-Randomized-v1`)")
    return (f"Protocol {protocol}, {what} (`python -m baselines.teleop --cards "
            f"--readme README.md`; each card: `python -m haptic_gym.score POLICY --protocol "
            f"{protocol}`; cards in `{out}/`):\n\n" + teleop_leaderboard(written)), written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.teleop", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("baselines/results/figures"))
    parser.add_argument("--json", type=Path, default=Path("baselines/results/teleop.json"))
    parser.add_argument("--readme", type=Path, help="replace the teleop blocks of the README")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes per row")
    parser.add_argument("--tuning-episodes", type=int, default=32)
    parser.add_argument("--cells", type=int, default=9, help="cells per map axis")
    parser.add_argument("--hands", type=int, default=5, help="validation hands per map cell")
    parser.add_argument("--cards", action="store_true",
                        help=f"also score every stabiliser, the trivial policies and the agents "
                             f"of {AGENTS}/ under protocol v3 (the teleop-leaderboard block)")
    args = parser.parse_args(argv)
    for name in ("episodes", "tuning_episodes", "cells", "hands"):
        if getattr(args, name) < 1:
            print(f"error: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    result = sweep()
    checks = check_predictions(result)
    predictions = predictions_block(checks, result)
    print(predictions)
    table = rows(args.episodes, args.tuning_episodes)
    row_text = rows_block(table)
    print(row_text)
    plane = maps(args.cells, args.hands)
    args.out.mkdir(parents=True, exist_ok=True)
    for architecture in ARCHITECTURES:
        draw_architecture(architecture, args.out / f"teleop_{architecture}.png")
    draw_maps(plane, args.out / "teleop_maps.png")
    write_json(args.json, {"sweep": result, "predictions": checks, "rows": table,
                           "maps": plane})
    agents = sorted(p for p in AGENTS.glob("*") if p.is_dir())
    if args.cards:
        board, _ = cards(agents)
        board_v5, written_v5 = cards(agents, CARDS_V5, "v5")
        v5 = TELEOP_PROTOCOLS["v5"]
        randomized, = v5.aggregate_ids
        fixed, = v5.beside
        bounds = [(f"hindsight-constant-{suffix}", f"{where}, each episode's best constant",
                   hindsight_constant(randomized, v5.seeds(randomized), v5.split, options),
                   hindsight_constant(fixed, v5.seeds(fixed), v5.split, options))
                  for suffix, where, options in (
                      ("position-position", "position-position",
                       {"architecture": "position-position"}),
                      ("on-tdpn-position-position", "position-position with TDPN",
                       {"architecture": "position-position", "stabiliser": "tdpn"}))]
        position_position = position_position_block(written_v5, hindsight=bounds)
        draw_position_position_curves(agents, args.out / "teleop_position_position_v1.png")
        draw_position_position_damping(agents, args.out / "teleop_position_position_damping.png")
        print(board)
        print(board_v5)
        print(position_position)
    if args.readme:
        if args.cards:
            replace_block(args.readme, "teleop-leaderboard", board)
            replace_block(args.readme, "teleop-leaderboard-v5", board_v5)
            replace_block(args.readme, "teleop-position-position", position_position)
        replace_block(args.readme, "teleop-predictions", predictions)
        replace_block(args.readme, "teleop-rows", row_text)
        replace_block(args.readme, "teleop-stabilisers", stabilisers_block())
    return 0


if __name__ == "__main__":
    sys.exit(main())
