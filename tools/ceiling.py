"""Protocol v4's ceiling: the hindsight planner over every shipped row, and the headroom read
from it.

    python -m tools.ceiling [--protocol v4] [--readme README.md] [--fresh]
                            [--out haptic_gym/references/ceiling-v4.json] [--iterations 16 ...]

Per id of the protocol and per held-out episode (:mod:`haptic_gym.ceiling`): every shipped row
of the protocol's board (``tools.cards.shipped_contestants``) is played again with its actions
recorded at every servo tick, its return checked against its card's; the hindsight constant
(the best constant of the grid on the episode) is added, and the previous ceiling's own plan of
the episode (``ceiling-v4-plans.npz`` beside the record, replayed to the previous record's
return; ``--fresh`` leaves it out); the best of them is refined by CMA-ES. The record keeps each
episode's ceiling, where it started from (and the row its plan first came from, its
``lineage``), and the best after half the iterations, so that the move of the mean and the IQM
when the budget doubles is shown. Each episode's best plan is written to the plans file.

Started from the previous plans, a new ceiling is at or above the previous one on every episode
by construction, even when a row the previous plan came from is no longer shipped (a retrained
row replaces its runs): the ceiling only ever rises.

Then the headroom, read on the aggregated ids and per band of the hand's mass on Randomized:
the tuned constant, the hindsight constant and the ceiling (mean and IQM of the return), and
the share of the gap from the tuned constant to the ceiling that choosing the constant per
episode closes (the rest needs more than one constant: a schedule, or a law's own PC).

The ``ceiling-v4`` block of the docs' validity page is regenerated from the record.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: Bands of log hand mass the randomised id's headroom is split into.
MASS_BANDS = 4
#: The randomised id's name, whatever the protocol's version of it.
RANDOMIZED = "Randomized"


#: The warm start made of the previous ceiling's plans in one plug: ``PREVIOUS.format(plug)``.
PREVIOUS = "previous-ceiling[{}]"


def ceiling_file(protocol_name: str) -> Path:
    """The shipped ceiling of a protocol from v4 on (v2's is :mod:`haptic_gym.headroom`'s)."""
    return ROOT / "haptic_gym" / "references" / f"ceiling-{protocol_name}.json"


def plans_file(record_path: Path) -> Path:
    """The per-tick plans beside a ceiling record (``ceiling-v4-plans.npz`` beside
    ``ceiling-v4.json``)."""
    return record_path.with_name(f"{record_path.stem}-plans.npz")


def plan_key(env_id: str, seed: int) -> str:
    """An episode's name in the plans file."""
    return f"{env_id.split('/')[-1]}-{int(seed)}"


def write_plans(path: Path, plans: dict[str, np.ndarray]) -> None:
    """Write ``plans`` as a compressed ``.npz`` that is the same bytes for the same plans (a
    zip member's time stamp is fixed, unlike ``numpy.savez``'s), replaced whole."""
    import io
    import os
    import zipfile

    partial = path.with_name(path.name + ".partial")
    with zipfile.ZipFile(partial, "w") as archive:
        for key in sorted(plans):
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.ascontiguousarray(plans[key],
                                                                   dtype=np.float64))
            member = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            member.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(member, buffer.getvalue())
    os.replace(partial, path)


def read_plans(path: Path) -> dict[str, np.ndarray]:
    """The plans of :func:`write_plans`."""
    with np.load(path) as archive:
        return {key: archive[key] for key in archive.files}


def previous_warm_starts(entries: Sequence[dict[str, Any]], plans: dict[str, np.ndarray],
                         env_id: str, seeds: Sequence[int]) -> list[Any]:
    """The previous ceiling's plans of ``env_id`` as warm starts, one per plug the previous
    record planned in (:data:`PREVIOUS`), each with the previous ceiling's return on the
    episodes planned in its plug and NaN (no plan) on the others.

    Raises:
        ValueError: when the previous entries are not ``seeds``' episodes or a plan is missing.
    """
    from haptic_gym.ceiling import WarmStart

    seeds = [int(s) for s in seeds]
    if [int(e["seed"]) for e in entries] != seeds:
        raise ValueError(f"the previous ceiling of {env_id} is not this protocol's episodes")
    missing = [e["seed"] for e in entries if plan_key(env_id, e["seed"]) not in plans]
    if missing:
        raise ValueError(f"the previous ceiling's plans miss {env_id} seed {missing[0]}")
    starts = []
    for plug in sorted({e["plug"] for e in entries}):
        mine = [e["plug"] == plug for e in entries]
        starts.append(WarmStart(
            PREVIOUS.format(plug), plug,
            tuple(plans[plan_key(env_id, e["seed"])] if m else np.empty(0)
                  for e, m in zip(entries, mine, strict=True)),
            np.array([float(e["return"]) if m else np.nan
                      for e, m in zip(entries, mine, strict=True)])))
    return starts


class _RowConstants:
    """Each row's own constant action (the hindsight constant of its episode), every step."""

    batch_invariant = True

    def __init__(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions, dtype=np.float32)[:, None]

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.actions, state


def card_returns(protocol_name: str) -> dict[str, dict[str, dict[int, float]]]:
    """Every shipped card's held-out returns: ``{row: {env_id: {seed: return}}}``."""
    from tools.cards import cards_folder

    out: dict[str, dict[str, dict[int, float]]] = {}
    for path in sorted(cards_folder(protocol_name).glob("*/card.json")):
        card = json.loads(path.read_text())
        if card.get("protocol", {}).get("name") != protocol_name:
            continue
        rows = out.setdefault(card["controller"]["name"], {})
        for episode in card["episodes"]:
            rows.setdefault(episode["env_id"], {})[int(episode["seed"])] = float(
                episode["return"])
    return out


def _iqm(values: Sequence[float]) -> float:
    from haptic_gym.evaluation.statistics import trimmed_mean

    return float(trimmed_mean(np.asarray(values, dtype=np.float64)))


def plan_id(protocol_name: str, env_id: str, settings: Any,
            previous: Path | None = None) -> list[dict[str, Any]]:
    """One id's ceiling entries (module docstring): every shipped row played again with its
    actions recorded and checked against its card, the hindsight constant, the previous
    ceiling's plans (the record at ``previous`` and its plans file, when given), the search.
    Each entry holds its best plan as ``actions`` (an array) and its ``lineage``."""
    from haptic_gym.ceiling import WarmStart, plan_episodes, played_traces, trace_returns
    from haptic_gym.controllers.policies import CONSTANT_GRID
    from haptic_gym.evaluation.episodes import constant_returns, env_kwargs_for
    from haptic_gym.score.protocol import get_protocol
    from tools.cards import shipped_contestants

    protocol = get_protocol(protocol_name)
    cards = card_returns(protocol_name)
    seeds = protocol.seeds(env_id)
    env_kwargs = env_kwargs_for(env_id, protocol.split)
    warm = []
    for contestant in shipped_contestants(protocol_name):
        played = played_traces(
            env_kwargs_for(env_id, protocol.split, **contestant.env_kwargs),
            lambda venv, c=contestant: c.make_policy(venv, env_id, protocol), seeds)
        shipped = np.array([cards[contestant.name][env_id][s] for s in seeds])
        # The card holds 12 significant digits; the play must be the card's episodes.
        if not np.allclose(played.returns, shipped, rtol=1e-10, atol=0.0):
            j = int(np.argmax(np.abs(played.returns - shipped)))
            raise ValueError(f"{contestant.name} on {env_id} seed {seeds[j]}: played "
                             f"{played.returns[j]!r}, its card says {shipped[j]!r}")
        warm.append(WarmStart(contestant.name, contestant.env_kwargs.get("pc", "none"),
                              played.actions, played.returns))
    fast = {**env_kwargs, "action_repeat": 10}
    best_constant = np.asarray(CONSTANT_GRID)[
        constant_returns(fast, CONSTANT_GRID, seeds).argmax(axis=0)]
    played = played_traces(fast, lambda venv: _RowConstants(best_constant), seeds)
    warm.append(WarmStart("hindsight-constant", "none", played.actions, played.returns))
    before: dict[int, dict[str, Any]] = {}
    if previous is not None:
        # Last, so that a row level with the previous plan is the origin (the first of equals).
        entries = json.loads(previous.read_text())["episodes"][env_id]
        before = {int(e["seed"]): e for e in entries}
        for start in previous_warm_starts(entries, read_plans(plans_file(previous)), env_id,
                                          seeds):
            # The record holds 12 significant digits: start from the plan's own return, played.
            mine = np.flatnonzero(~np.isnan(start.returns))
            replayed = trace_returns({**env_kwargs, "pc": start.plug},
                                     [seeds[j] for j in mine], [start.actions[j] for j in mine])
            if not np.allclose(replayed, start.returns[mine], rtol=1e-10, atol=0.0):
                j = int(mine[np.argmax(np.abs(replayed - start.returns[mine]))])
                raise ValueError(f"{start.name} on {env_id} seed {seeds[j]}: its plan plays "
                                 f"{replayed[mine.tolist().index(j)]!r}, the previous record "
                                 f"says {start.returns[j]!r} (the simulator changed?); run "
                                 f"with --fresh")
            # The plan's own return is the previous ceiling as recorded, as a row's is its
            # card's: the replay sums the same rewards tick by tick, the row that first played
            # the plan summed them step by step, and the two differ in the last digits kept.
            # The larger of the two keeps the ceiling from falling by that rounding.
            returns = start.returns.copy()
            returns[mine] = np.maximum(replayed, start.returns[mine])
            warm.append(WarmStart(start.name, start.plug, start.actions, returns))
    # The replay check's tolerance covers the recorded return's rounding.
    planned = plan_episodes(env_kwargs, seeds, warm, settings, replay_tolerance=1e-10)
    for entry, action, constant_return in zip(planned, best_constant, played.returns,
                                              strict=True):
        entry["hindsight_action"] = float(action)
        entry["hindsight_return"] = float(constant_return)
        if entry["origin"].startswith(PREVIOUS.split("[")[0]):
            old = before[entry["seed"]]
            entry["lineage"] = old.get("lineage", old["origin"])
        else:
            entry["lineage"] = entry["origin"]
        if before:
            entry["previous_return"] = float(before[entry["seed"]]["return"])
    return planned


def rebuild_plans(record_path: Path) -> dict[str, np.ndarray]:
    """The per-tick plans of a record written before plans were kept, rebuilt from what it
    names: each episode's origin row (still shipped) played again, plus its offsets, in its
    plug; each plan checked to replay to the record's return.

    Raises:
        ValueError: when an origin row is no longer shipped, or a rebuilt plan does not replay
            to the record's return.
    """
    from haptic_gym.ceiling import CeilingSettings, played_traces, trace_returns
    from haptic_gym.evaluation.episodes import env_kwargs_for
    from haptic_gym.score.protocol import get_protocol
    from tools.cards import shipped_contestants

    record = json.loads(record_path.read_text())
    protocol = get_protocol(record["protocol"])
    segments = CeilingSettings(**record["settings"]).segments
    rows = {c.name: c for c in shipped_contestants(protocol.name)}
    plans: dict[str, np.ndarray] = {}
    for env_id, entries in record["episodes"].items():
        env_kwargs = env_kwargs_for(env_id, protocol.split)
        for origin in sorted({e["origin"] for e in entries}):
            mine = [e for e in entries if e["origin"] == origin]
            seeds = [int(e["seed"]) for e in mine]
            if origin == "hindsight-constant":
                played = played_traces({**env_kwargs, "action_repeat": 10},
                                       lambda venv, m=mine: _RowConstants(
                                           np.array([e["hindsight_action"] for e in m])), seeds)
            elif origin in rows:
                row = rows[origin]
                played = played_traces(
                    env_kwargs_for(env_id, protocol.split, **row.env_kwargs),
                    lambda venv, c=row, i=env_id: c.make_policy(venv, i, protocol), seeds)
            else:
                raise ValueError(f"{env_id}: the record's origin {origin!r} is not a shipped "
                                 f"row; its plans cannot be rebuilt")
            built = []
            for e, actions in zip(mine, played.actions, strict=True):
                segment = np.minimum(segments - 1, np.arange(len(actions)) * segments
                                     // max(len(actions), 1))
                built.append(np.clip(actions + np.asarray(e["offsets"])[segment], -1.0, 1.0))
            for plug in sorted({e["plug"] for e in mine}):
                chosen = [j for j, e in enumerate(mine) if e["plug"] == plug]
                again = trace_returns({**env_kwargs, "pc": plug}, [seeds[j] for j in chosen],
                                      [built[j] for j in chosen])
                want = np.array([mine[j]["return"] for j in chosen])
                if not np.allclose(again, want, rtol=1e-10, atol=0.0):
                    j = chosen[int(np.argmax(np.abs(again - want)))]
                    raise ValueError(f"{env_id} seed {seeds[j]}: the rebuilt plan plays "
                                     f"{again[chosen.index(j)]!r}, the record says "
                                     f"{mine[j]['return']!r}")
            for e, plan in zip(mine, built, strict=True):
                plans[plan_key(env_id, e["seed"])] = plan
    return plans


def _plan_job(job: tuple[str, str, Any, Path | None]) -> list[dict[str, Any]]:
    return plan_id(*job)


def compute(protocol_name: str, settings: Any, workers: int = 2,
            show_progress: bool = True,
            previous: Path | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The ceiling record of ``protocol_name`` (module docstring) and its per-tick plans, the
    ids planned on ``workers`` fresh interpreters when more than one (each id's search is
    independent), started from the previous record at ``previous`` (and its plans file) when
    given.

    Raises:
        ValueError: when the previous record is another protocol's or another set of episodes.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    import haptic_gym
    from haptic_gym.controllers.policies import CONSTANT_GRID
    from haptic_gym.envs.haptic_env import HapticEnv
    from haptic_gym.evaluation.episodes import env_kwargs_for
    from haptic_gym.score.protocol import episodes_fingerprint, get_protocol
    from tools.cards import shipped_contestants

    protocol = get_protocol(protocol_name)
    cards = card_returns(protocol_name)
    contestants = shipped_contestants(protocol_name)
    missing = [c.name for c in contestants if c.name not in cards]
    if missing:
        raise ValueError(f"no shipped {protocol_name} card for {', '.join(missing)}: "
                         f"python -m tools.cards first")
    if previous is not None:
        before = json.loads(previous.read_text())
        if (before.get("protocol") != protocol.name
                or before.get("episodes_fingerprint") != episodes_fingerprint(protocol)):
            raise ValueError(f"{previous} is not protocol {protocol.name}'s ceiling of these "
                             f"episodes; run with --fresh")
    started = time.perf_counter()
    jobs = [(protocol_name, env_id, settings, previous) for env_id in protocol.env_ids]
    if workers <= 1:
        results = map(_plan_job, jobs)
        pool = None
    else:
        # Spawned, not forked: a forked child of a process whose numba threads ran would die.
        pool = ProcessPoolExecutor(max_workers=workers,
                                   mp_context=multiprocessing.get_context("spawn"))
        results = pool.map(_plan_job, jobs)
    episodes: dict[str, list[dict[str, Any]]] = {}
    plans: dict[str, np.ndarray] = {}
    try:
        for (_, env_id, _, _), planned in zip(jobs, results, strict=True):
            for entry in planned:
                plans[plan_key(env_id, entry["seed"])] = entry.pop("actions")
            episodes[env_id] = planned
            if show_progress:
                print(f"{env_id}: {len(planned)} episodes, "
                      f"{sum(e['improved'] for e in planned)} improved on their best row "
                      f"({time.perf_counter() - started:.0f} s)", file=sys.stderr)
    finally:
        if pool is not None:
            pool.shutdown()
    randomized = next(i for i in protocol.env_ids if RANDOMIZED in i)
    env = HapticEnv(**env_kwargs_for(randomized, protocol.split))
    hands = {}
    for seed in protocol.seeds(randomized):
        env.reset(seed=seed)
        hands[str(seed)] = {"mass": env.scenario.hand.mass,
                            "stiffness": env.scenario.hand.stiffness,
                            "damping": env.scenario.hand.damping}
    env.close()
    return {"protocol": protocol.name, "episodes_fingerprint": episodes_fingerprint(protocol),
            "package_version": haptic_gym.__version__, "settings": asdict(settings),
            "rows": [c.name for c in contestants], "grid": [float(a) for a in CONSTANT_GRID],
            "seconds": round(time.perf_counter() - started, 1),
            "command": f"python -m tools.ceiling --protocol {protocol.name}",
            "warm_started_from_previous": previous is not None,
            "episodes": episodes, "hands": hands}, plans


def headroom(record: dict[str, Any]) -> dict[str, Any]:
    """The headroom read from a ceiling record and the protocol's shipped tuned constant:
    per id (and per mass band on Randomized), mean and IQM of the tuned constant, the
    hindsight constant and the ceiling, the budget-doubling move, and the share of the gap
    from the tuned constant to the ceiling that the hindsight constant closes."""
    from haptic_gym.score.protocol import get_protocol
    from haptic_gym.score.running import load_references

    protocol = get_protocol(record["protocol"])
    references = load_references(protocol)
    if references is None:
        raise ValueError(f"protocol {protocol.name} ships no references")
    tuned = {env_id: {int(r["seed"]): float(r["return"]) for r in rows}
             for env_id, rows in references[protocol.upper_reference].items()}

    def summary(entries: list[dict[str, Any]], env_id: str) -> dict[str, Any]:
        columns = {"tuned": [tuned[env_id][e["seed"]] for e in entries],
                   "hindsight": [e["hindsight_return"] for e in entries],
                   "ceiling": [e["return"] for e in entries],
                   "ceiling_half_budget": [e["return_half_budget"] for e in entries]}
        out: dict[str, Any] = {"episodes": len(entries)}
        for stat, f in (("mean", lambda v: float(np.mean(v))), ("iqm", _iqm)):
            values = {name: f(v) for name, v in columns.items()}
            out[stat] = values
            gap = values["ceiling"] - values["tuned"]
            # No share of a gap that is rounding: the ceiling at the tuned constant.
            tiny = 1e-9 * max(1.0, abs(values["tuned"]))
            out[f"{stat}_constant_share"] = (None if gap <= tiny else
                                             (values["hindsight"] - values["tuned"]) / gap)
            out[f"{stat}_doubling_move"] = (
                abs(values["ceiling"] - values["ceiling_half_budget"])
                / max(abs(values["ceiling"]), 1e-12))
        return out

    by_id = {env_id: summary(record["episodes"][env_id], env_id)
             for env_id in protocol.env_ids}
    randomized = next(i for i in record["episodes"] if RANDOMIZED in i)
    entries = record["episodes"][randomized]
    mass = np.log(np.array([record["hands"][str(e["seed"])]["mass"] for e in entries]))
    edges = np.quantile(mass, np.linspace(0.0, 1.0, MASS_BANDS + 1))
    band = np.clip(np.searchsorted(edges, mass, side="right") - 1, 0, MASS_BANDS - 1)
    bands = []
    for b in range(MASS_BANDS):
        mine = [e for e, k in zip(entries, band, strict=True) if k == b]
        bands.append({"mass_kg": [float(np.exp(edges[b])), float(np.exp(edges[b + 1]))],
                      **summary(mine, randomized)})
    beside = set(getattr(protocol, "beside", ()) or ())
    origins: dict[str, int] = {}
    lineages: dict[str, int] = {}
    for entries in record["episodes"].values():
        for e in entries:
            origins[e["origin"]] = origins.get(e["origin"], 0) + 1
            lineage = e.get("lineage", e["origin"])
            lineages[lineage] = lineages.get(lineage, 0) + 1
    return {"by_id": by_id, "randomized_bands": bands, "beside": sorted(beside),
            "origins": dict(sorted(origins.items())),
            "lineages": dict(sorted(lineages.items())),
            "improved": {env_id: sum(e["improved"] for e in entries)
                         for env_id, entries in record["episodes"].items()}}


def _share(value: float | None) -> str:
    # + 0.0 turns a rounded -0 into 0.
    return "-" if value is None else f"{round(100 * value) + 0.0:.0f}%"


def block(record: dict[str, Any]) -> str:
    """The ``ceiling-v4`` block: the ceiling's construction, its cost, the doubling move and
    the headroom read from it."""
    read = headroom(record)
    s = record["settings"]
    lines = [f"Regenerated by `{record['command']} --readme README.md` "
             f"(`haptic_gym/references/ceiling-{record['protocol']}.json`, "
             f"{record['seconds']:.0f} s on this machine; the reference step `ceiling-"
             f"{record['protocol']}`). Per held-out episode: the best of every shipped row "
             f"({len(record['rows'])} rows) and the hindsight constant, refined by CMA-ES "
             f"over {s['segments']} offsets ({s['population']} candidates x "
             f"{s['iterations']} iterations). Every row's actions were recorded as it played "
             f"and replayed tick by tick to its own return before the search; the doubling "
             f"move compares the best after {s['iterations'] // 2} iterations with the best "
             f"after {s['iterations']}.", "",
             "| id | episodes | refined above their best row | tuned constant (mean / IQM) "
             "| hindsight constant | ceiling | doubling move (mean / IQM) "
             "| gap closed by one constant per episode (mean / IQM) |",
             "|---|---|---|---|---|---|---|---|"]
    for env_id, v in read["by_id"].items():
        label = env_id.split("/")[-1] + (" (beside)" if env_id in read["beside"] else "")
        lines.append(
            f"| {label} | {v['episodes']} | {read['improved'][env_id]} "
            f"| {v['mean']['tuned']:.4g} / {v['iqm']['tuned']:.4g} "
            f"| {v['mean']['hindsight']:.4g} / {v['iqm']['hindsight']:.4g} "
            f"| {v['mean']['ceiling']:.4g} / {v['iqm']['ceiling']:.4g} "
            f"| {100 * v['mean_doubling_move']:.2f}% / {100 * v['iqm_doubling_move']:.2f}% "
            f"| {_share(v['mean_constant_share'])} / {_share(v['iqm_constant_share'])} |")
    lines += ["", "On Randomized, per band of the hand's mass (quartiles of the test hands):", "",
              "| hand mass [kg] | episodes | tuned constant (mean / IQM) | hindsight constant "
              "| ceiling | gap closed by one constant per episode (mean / IQM) |",
              "|---|---|---|---|---|---|"]
    for v in read["randomized_bands"]:
        lo, hi = v["mass_kg"]
        lines.append(
            f"| {lo:.3g} - {hi:.3g} | {v['episodes']} "
            f"| {v['mean']['tuned']:.4g} / {v['iqm']['tuned']:.4g} "
            f"| {v['mean']['hindsight']:.4g} / {v['iqm']['hindsight']:.4g} "
            f"| {v['mean']['ceiling']:.4g} / {v['iqm']['ceiling']:.4g} "
            f"| {_share(v['mean_constant_share'])} / {_share(v['iqm_constant_share'])} |")
    def counts(by_name: dict[str, int]) -> str:
        return ", ".join(f"`{name}` {count}" for name, count in
                         sorted(by_name.items(), key=lambda kv: (-kv[1], kv[0])))

    worst = max(e["replay_error"] for entries in record["episodes"].values() for e in entries)
    previous = sum(n for name, n in read["origins"].items()
                   if name.startswith(PREVIOUS.split("[")[0]))
    entries = [e for v in record["episodes"].values() for e in v]
    started = ""
    if record.get("warm_started_from_previous"):
        above = sum(e["return"] > e["previous_return"] for e in entries)
        below = sum(e["return"] < e["previous_return"] for e in entries)
        started = (f"The search started from the previous ceiling's own plans (each replayed to "
                   f"the previous record's return), so this ceiling is at or above the previous "
                   f"one on every episode: above it on {above}, below it on {below}; "
                   f"{previous} episodes started from a previous plan, strictly better than "
                   f"every row there. ")
    lines += ["", f"{started}Where each episode's search started (its best warm start): "
                  f"{counts(read['origins'])}. The row each episode's plan first came from (as "
                  f"shipped then): "
                  f"{counts(read['lineages'])}. The largest difference between a warm start's "
                  f"replayed actions and its own return, over every warm start and episode: "
                  f"{worst:.1e} (relative)."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from haptic_gym.ceiling import CeilingSettings

    parser = argparse.ArgumentParser(prog="python -m tools.ceiling", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--protocol", default="v4")
    parser.add_argument("--out", type=Path, help="default: the protocol's shipped file")
    parser.add_argument("--readme", type=Path, help="rewrite the ceiling block beside it")
    parser.add_argument("--workers", type=int, default=2,
                        help="ids planned at once, each on its own interpreter")
    parser.add_argument("--block-only", action="store_true",
                        help="rewrite the block from the shipped record, playing nothing")
    parser.add_argument("--fresh", action="store_true",
                        help="start from the rows alone, not from the previous record's plans")
    parser.add_argument("--rebuild-plans", action="store_true",
                        help="write the plans file of the shipped record from its origin rows "
                             "and offsets (a record written before plans were kept), planning "
                             "nothing")
    for name, default in asdict(CeilingSettings()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    args = parser.parse_args(argv)
    out = args.out or ceiling_file(args.protocol)
    try:
        if args.rebuild_plans:
            write_plans(plans_file(out), rebuild_plans(out))
            record = json.loads(out.read_text())
        elif args.block_only:
            record = json.loads(out.read_text())
        else:
            settings = CeilingSettings(**{k: getattr(args, k)
                                          for k in asdict(CeilingSettings())})
            previous = (out if not args.fresh and out.exists() and plans_file(out).exists()
                        else None)
            record, plans = compute(args.protocol, settings, workers=args.workers,
                                    previous=previous)
            from haptic_gym.score.card import portable

            # The plans first: a record is never shipped without the plans it names.
            write_plans(plans_file(out), plans)
            out.write_text(json.dumps(portable(record), indent=1, sort_keys=True) + "\n")
            record = json.loads(out.read_text())
        text = block(record)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.readme is not None:
        from baselines.reporting import replace_block

        replace_block(args.readme.resolve(), f"ceiling-{args.protocol}", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
