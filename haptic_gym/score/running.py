"""Playing the contestants and the references on the protocol's episodes, and summarising them
into cards (:func:`score`, :func:`score_many`)."""

from __future__ import annotations

import functools
import json
import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

import haptic_gym
from haptic_gym._progress import progress
from haptic_gym.evaluation.episodes import (
    env_kwargs_for,
    evaluate_policy,
)
from haptic_gym.evaluation.statistics import METRICS, aggregate, iqm, stratified_mean_interval
from haptic_gym.score.card import (
    EPISODE_KEYS,
    leaderboard,
    load_card,
    markdown_card,
    method_leaderboard,
    plain_value,
    portable,
    validate_card,
    write_card,
)
from haptic_gym.score.contestants import Contestant, probe_contestant, resolve
from haptic_gym.score.protocol import (
    CARD_FORMAT,
    PROTOCOL,
    PROTOCOLS,
    ScoreProtocol,
    episodes_fingerprint,
    get_protocol,
)
from haptic_gym.score.scoring import Scoring
from haptic_gym.tasks.contact.metrics import STABILITY_CLASSES


def _play(contestant: Contestant, env_id: str, protocol: ScoreProtocol) -> list[dict[str, Any]]:
    """The contestant's episodes on ``env_id``, every seed a row of one native vector env
    (:func:`haptic_gym.evaluation.episodes.evaluate_policy`)."""
    records = evaluate_policy(contestant.name,
                              env_kwargs_for(env_id, protocol.split, **contestant.env_kwargs),
                              lambda env: contestant.make_policy(env, env_id, protocol),
                              protocol.seeds(env_id), env_id)
    return [{key: record[key] for key in ("scenario", "controller", *EPISODE_KEYS)}
            for record in records]


def _play_job(job: tuple[str, dict[str, Any], str | None, str, ScoreProtocol]
              ) -> list[dict[str, Any]]:
    spec, env_kwargs, name, env_id, protocol = job
    return _play(resolve(spec, env_kwargs, name), env_id, protocol)


def _run(jobs: list[tuple[Contestant, str]], protocol: ScoreProtocol, workers: int,
         show_progress: bool) -> list[list[dict[str, Any]]]:
    """Every (contestant, env id) job's records, in order; on ``workers`` fresh interpreters
    when more than one (each resolves its contestant from its POLICY string again)."""
    if workers <= 1:
        return [_play(c, env_id, protocol)
                for c, env_id in progress(jobs, "scoring", total=len(jobs),
                                          enabled=show_progress)]
    specs = [(c.source, {k: v for k, v in c.env_kwargs.items()}, c.name, env_id, protocol)
             for c, env_id in jobs]
    # Spawned, not forked: a forked child of a process whose numba threads ran would be killed.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        return list(progress(pool.map(_play_job, specs), "scoring", total=len(jobs),
                             enabled=show_progress))


@functools.cache
def _triple(value: Sequence[float]) -> list[float]:
    return [float(v) for v in value]


def _normalise(value: float, lower: float, upper: float) -> float:
    return 100.0 * (value - lower) / (upper - lower)


#: The headroom references of a protocol with ``headroom``, per env id and seed: the hindsight
#: constant's return and the planner's ceiling, from the shipped file (read once per process).
_HEADROOM: dict[ScoreProtocol, dict[str, dict[str, dict[int, float]]]] = {}


def headroom_references(protocol: ScoreProtocol) -> dict[str, dict[str, dict[int, float]]]:
    """``{"hindsight-constant": {env_id: {seed: R}}, "ceiling": {...}}`` of a protocol with
    ``headroom``, from its shipped ceiling file (:func:`haptic_gym.headroom.load_ceilings`).

    Raises:
        ValueError: when the protocol has no headroom references, or the file is missing or
            was computed for other episodes.
    """
    if not protocol.headroom:
        raise ValueError(f"protocol {protocol.name!r} has no headroom references")
    if protocol not in _HEADROOM:
        from haptic_gym.headroom import load_ceilings

        _HEADROOM[protocol] = load_ceilings(protocol)
    return _HEADROOM[protocol]


def _iqm(values: Sequence[float]) -> float:
    """The interquartile mean (:func:`haptic_gym.evaluation.statistics.iqm`, rliable's: the mean of
    the
    middle 50%), the one both tasks' cards use."""
    return float(iqm(np.asarray(values, dtype=float))[0])


def _closed(value: Any, tuned: float, ceiling: float) -> Any:
    return (value - tuned) / (ceiling - tuned)


def worst_returns(env_id: str, seeds: Sequence[int], split: str = "test") -> list[float]:
    """Per seed, the lowest return its episode allows, ``-bound * max(1, w_T) * (ticks + 1)``
    (the task's per-tick bound and the termination weight ``w_T``, 1 by default;
    :data:`haptic_gym.tasks.contact.task.REWARD_TABLE`): ticks ``1 .. j`` cost at most
    ``bound`` each and ending at ``j`` costs ``w_T bound (ticks - j + 1)``, so every return of
    a version-1 id is at or above it by construction."""
    from haptic_gym.envs.haptic_env import HapticEnv

    env = HapticEnv(**env_kwargs_for(env_id, split))
    weights = env.options.weights
    bound = weights.per_step_bound * max(1.0, weights.termination)
    out = []
    for seed in seeds:
        env.reset(seed=int(seed))
        out.append(-bound * (env.scenario.num_steps + 1))
    return out


def _returns(records: list[dict]) -> np.ndarray:
    return np.array([r["return"] for r in records], dtype=float)


def _summarise_iqm(played: dict[str, list[dict]],
                   references: dict[str, dict[str, list[dict]]],
                   protocol: ScoreProtocol) -> dict[str, Any]:
    """A card of protocol ``v4``: every scenario's score by the IQM, the aggregate over the
    ids not beside it (:mod:`haptic_gym.score.aggregate`), one run."""
    from haptic_gym.score.aggregate import (
        ScenarioReturns,
        aggregate_estimates,
        single_episode_influence,
    )

    scenarios, inputs = {}, {}
    for env_id in protocol.env_ids:
        lower = references[protocol.lower_reference][env_id]
        upper = references[protocol.upper_reference][env_id]
        seeds = [int(r["seed"]) for r in played[env_id]]
        for name, records in ((protocol.lower_reference, lower),
                              (protocol.upper_reference, upper)):
            if [int(r["seed"]) for r in records] != seeds:
                raise ValueError(f"{env_id}: the {name} reference played other seeds")
        entry = ScenarioReturns(_returns(played[env_id])[None, :], _returns(lower),
                                _returns(upper))
        one = aggregate_estimates({env_id: entry}, protocol.bootstrap_reps)
        mine = [{**r, "controller": "_contestant", "run": "_contestant"}
                for r in played[env_id]]
        summary = aggregate(mine, protocol.bootstrap_reps)[env_id]
        scenarios[env_id] = {
            "episodes": len(seeds), "seeds": seeds,
            "in_aggregate": env_id not in protocol.beside,
            "normalized_score": one["iqm"],
            "probability_of_improvement": one["probability_of_improvement"],
            "mean_return": _triple(summary["mean_return"]["_contestant"]),
            "iqm": {key: _triple(summary["iqm"][key]["_contestant"]) for key, _, _ in METRICS},
            "classes": {cls: _triple(summary["classes"][cls]["_contestant"])
                        for cls in STABILITY_CLASSES},
            "references": {protocol.lower_reference: float(np.mean(entry.lower)),
                           protocol.upper_reference: float(np.mean(entry.upper))},
            "references_iqm": {protocol.lower_reference: _iqm(entry.lower),
                               protocol.upper_reference: _iqm(entry.upper)},
        }
        if env_id not in protocol.beside:
            inputs[env_id] = entry
    estimates = aggregate_estimates(inputs, protocol.bootstrap_reps)
    worst = {env_id: worst_returns(env_id, scenarios[env_id]["seeds"], protocol.split)
             for env_id in inputs}
    return {"scenarios": scenarios, "normalized_score": estimates["iqm"],
            "optimality_gap": estimates["optimality_gap"],
            "probability_of_improvement": estimates["probability_of_improvement"],
            "single_episode_influence": single_episode_influence(inputs, worst)}


def _summarise(played: dict[str, list[dict]],
               references: dict[str, dict[str, list[dict]]],
               protocol: ScoreProtocol) -> dict[str, Any]:
    if protocol.statistic == "iqm":
        return _summarise_iqm(played, references, protocol)
    scenarios, normalised_samples, points = {}, [], []
    closed_samples, closed_points = [], []
    headroom = headroom_references(protocol) if protocol.headroom else None
    for env_id in protocol.env_ids:
        lower = references[protocol.lower_reference][env_id]
        upper = references[protocol.upper_reference][env_id]
        mine = [{**r, "controller": "_contestant", "run": "_contestant"}
                for r in played[env_id]]
        summary = aggregate(mine, protocol.bootstrap_reps)[env_id]
        lower_mean = float(np.mean([r["return"] for r in lower]))
        upper_mean = float(np.mean([r["return"] for r in upper]))
        if not upper_mean > lower_mean:
            raise ValueError(f"{env_id}: the upper reference ({protocol.upper_reference}, "
                             f"{upper_mean:.6g}) does not score above the lower "
                             f"({protocol.lower_reference}, {lower_mean:.6g}); no scale")
        mean = summary["mean_return"]["_contestant"]
        normalised = [_normalise(v, lower_mean, upper_mean) for v in mean]
        returns = np.array([r["return"] for r in played[env_id]])
        normalised_samples.append(_normalise(returns, lower_mean, upper_mean))
        points.append(normalised[0])
        scenarios[env_id] = {
            "episodes": len(returns),
            "seeds": [int(r["seed"]) for r in played[env_id]],
            "normalized_score": normalised,
            "mean_return": _triple(mean),
            "iqm": {key: _triple(summary["iqm"][key]["_contestant"]) for key, _, _ in METRICS},
            "classes": {cls: _triple(summary["classes"][cls]["_contestant"])
                        for cls in STABILITY_CLASSES},
            "references": {protocol.lower_reference: lower_mean,
                           protocol.upper_reference: upper_mean},
        }
        if headroom is not None:
            seeds = [int(r["seed"]) for r in played[env_id]]
            per_seed = {name: [values[env_id][seed] for seed in seeds]
                        for name, values in headroom.items()}
            ceiling = float(np.mean(per_seed["ceiling"]))
            entry = scenarios[env_id]
            entry["references"].update({name: float(np.mean(v)) for name, v in per_seed.items()})
            entry["references_iqm"] = {
                protocol.lower_reference: _iqm([r["return"] for r in lower]),
                protocol.upper_reference: _iqm([r["return"] for r in upper]),
                **{name: _iqm(v) for name, v in per_seed.items()}}
            if ceiling > upper_mean:  # a scenario with no headroom has no fraction to close
                entry["headroom_closed"] = [_closed(v, upper_mean, ceiling) for v in mean]
                closed_samples.append(_closed(returns, upper_mean, ceiling))
                closed_points.append(entry["headroom_closed"][0])
    low, high = stratified_mean_interval(normalised_samples, protocol.bootstrap_reps)
    out = {"scenarios": scenarios, "normalized_score": [float(np.mean(points)), low, high]}
    if closed_samples:
        low, high = stratified_mean_interval(closed_samples, protocol.bootstrap_reps)
        out["headroom_closed"] = [float(np.mean(closed_points)), low, high]
    return out


#: The references' records per protocol: read from the protocol's shipped file, or played
#: once per process where it has none.
_REFERENCES: dict[ScoreProtocol, dict[str, dict[str, list[dict]]]] = {}
#: Where a protocol's shipped references live (beside its ceiling).
REFERENCE_FOLDER = Path(__file__).resolve().parents[1] / "references"


def references_path(protocol_name: str) -> Path:
    """The shipped file of a protocol's lower and upper references' episodes."""
    return REFERENCE_FOLDER / f"references-{protocol_name}.json"


def _reference_jobs(protocol: ScoreProtocol) -> list[tuple[Contestant, str]]:
    """The (reference, env id) jobs that play the protocol's lower and upper references."""
    references = [resolve(protocol.lower_reference), resolve(protocol.upper_reference)]
    return [(c, env_id) for c in references for env_id in protocol.env_ids]


def _by_reference(jobs: list[tuple[Contestant, str]],
                  results: Sequence[list[dict]]) -> dict[str, dict[str, list[dict]]]:
    """``{reference: {env_id: records}}`` of the played reference jobs."""
    played: dict[str, dict[str, list[dict]]] = {}
    for (c, env_id), records in zip(jobs, results, strict=True):
        played.setdefault(c.name, {})[env_id] = records
    return played


def compute_references(protocol: ScoreProtocol, show_progress: bool = False
                       ) -> dict[str, Any]:
    """The reference record of ``protocol`` that :func:`load_references` reads: the
    references' episodes (every float as played, so a card made from it has the bits of one
    made by playing them), the tuned constant's action per id, the episodes fingerprint."""
    from haptic_gym.score.contestants import _tuned_action

    started = time.perf_counter()
    jobs = _reference_jobs(protocol)
    played = _by_reference(jobs, _run(jobs, protocol, 1, show_progress))  # tuned here, cached
    tuned = {env_id: _tuned_action(env_id, protocol.tuning_seed, protocol.tuning_episodes,
                                   protocol.statistic)
             for env_id in protocol.env_ids}
    return {"protocol": protocol.name, "episodes_fingerprint": episodes_fingerprint(protocol),
            "package_version": haptic_gym.__version__,
            "command": f"python -m haptic_gym.score --write-references --protocol "
                       f"{protocol.name}",
            "seconds": round(time.perf_counter() - started, 1),
            "tuned_actions": tuned,
            "references": {name: {env_id: [{k: plain_value(v) for k, v in r.items()}
                                           for r in records]
                                  for env_id, records in by_id.items()}
                           for name, by_id in played.items()}}


def load_references(protocol: ScoreProtocol) -> dict[str, dict[str, list[dict]]] | None:
    """The shipped references' episodes of ``protocol``, or ``None`` when it ships none (they
    are then played).

    Raises:
        ValueError: when the file was made for other episodes (its fingerprint is not the
            protocol's) or other references: regenerate it with ``python -m
            haptic_gym.score --write-references --protocol NAME``.
    """
    path = references_path(protocol.name)
    if not path.is_file():
        return None
    record = json.loads(path.read_text())
    again = (f"regenerate it: python -m haptic_gym.score --write-references --protocol "
             f"{protocol.name}")
    if record.get("episodes_fingerprint") != episodes_fingerprint(protocol):
        raise ValueError(f"{path} was made for other episodes than protocol "
                         f"{protocol.name!r} plays (fingerprints differ); {again}")
    references = record["references"]
    names = {protocol.lower_reference, protocol.upper_reference}
    if set(references) != names or any(set(by_id) != set(protocol.env_ids)
                                        for by_id in references.values()):
        raise ValueError(f"{path} does not hold {sorted(names)} on every id of protocol "
                         f"{protocol.name!r}; {again}")
    return references


def score_many(contestants: Sequence[Contestant | str], protocol: ScoreProtocol | str = PROTOCOL,
               workers: int = 1, show_progress: bool = False) -> list[dict[str, Any]]:
    """The cards of several contestants (each a :class:`Contestant` or a POLICY string),
    their episodes played as one set of jobs on ``workers`` processes. The references'
    episodes come from the protocol's shipped file (:func:`load_references`); a protocol
    without one plays them too, once per process.

    Raises:
        ValueError: on an unknown protocol, a POLICY that does not resolve, a policy whose
            first action is not one finite number, or (while playing) a non-finite action.
    """
    protocol = get_protocol(protocol) if isinstance(protocol, str) else protocol
    resolved = [resolve(c) if isinstance(c, str) else c for c in contestants]
    for contestant in resolved:
        probe_contestant(contestant, protocol)
    jobs = [(c, env_id) for c in resolved for env_id in protocol.env_ids]
    if protocol not in _REFERENCES and (shipped := load_references(protocol)) is not None:
        _REFERENCES[protocol] = shipped  # a card plays only its contestants
    reference_jobs = [] if protocol in _REFERENCES else _reference_jobs(protocol)
    results = _run(jobs + reference_jobs, protocol, workers, show_progress)
    if reference_jobs:
        _REFERENCES[protocol] = _by_reference(reference_jobs, results[len(jobs):])
    cards = []
    for i, contestant in enumerate(resolved):
        mine = results[i * len(protocol.env_ids):(i + 1) * len(protocol.env_ids)]
        played = dict(zip(protocol.env_ids, mine, strict=True))
        card = {
            "format": CARD_FORMAT,
            "protocol": protocol.as_dict(),
            "package_version": haptic_gym.__version__,
            "episodes_fingerprint": episodes_fingerprint(protocol),
            "controller": {"name": contestant.name, "kind": contestant.kind,
                           "source": contestant.source, "env_kwargs": contestant.env_kwargs},
            **_summarise(played, _REFERENCES[protocol], protocol),
            "episodes": [{"env_id": env_id, **{k: plain_value(r[k]) for k in EPISODE_KEYS}}
                         for env_id in protocol.env_ids for r in played[env_id]],
        }
        card = portable(card)  # the record as written: what another machine writes too
        validate_card(card)
        cards.append(card)
    return cards


def score(contestant: Contestant | str, protocol: ScoreProtocol | str = PROTOCOL,
          env_kwargs: dict[str, Any] | None = None, workers: int = 1,
          show_progress: bool = False) -> dict[str, Any]:
    """The card of ``contestant`` (a :class:`Contestant` or a POLICY string with its own
    ``env_kwargs``) under ``protocol`` (:func:`score_many` of one).

    Raises:
        ValueError: as :func:`score_many`, and on ``env_kwargs`` given with a Contestant.
    """
    if isinstance(contestant, str):
        contestant = resolve(contestant, env_kwargs)
    elif env_kwargs:
        raise ValueError("env_kwargs go with a POLICY string; a Contestant carries its own")
    return score_many([contestant], protocol, workers, show_progress)[0]




def _score_policy(policy: str, env_kwargs: dict[str, Any], name: str | None,
                  protocol: ScoreProtocol, workers: int = 1,
                  show_progress: bool = False) -> dict[str, Any]:
    return score(resolve(policy, env_kwargs, name), protocol, workers=workers,
                 show_progress=show_progress)


def board(cards: Sequence[dict[str, Any]], top: int | None = None) -> str:
    """The leaderboard of comparable cards as Markdown: by method, over runs and scenarios
    with the protocol's references (:func:`haptic_gym.score.card.method_leaderboard`) for an
    IQM protocol (``v4``); one row per card for the others (v1, v2:
    :func:`haptic_gym.score.card.leaderboard`).

    Raises:
        ValueError: on cards that are not comparable, or of an unknown protocol.
    """
    if not cards:
        raise ValueError("nothing to compare")
    protocol = get_protocol(cards[0]["protocol"]["name"])
    if protocol.statistic != "iqm":
        return leaderboard(cards, top=top)
    references = _REFERENCES.get(protocol) or load_references(protocol)
    if references is None:
        jobs = _reference_jobs(protocol)
        references = _by_reference(jobs, _run(jobs, protocol, 1, False))
        _REFERENCES[protocol] = references
    seeds = {e["env_id"]: [] for e in cards[0]["episodes"]}
    for episode in cards[0]["episodes"]:
        seeds[episode["env_id"]].append(int(episode["seed"]))
    returns: dict[str, dict[str, list[float]]] = {}
    for name, by_id in references.items():
        returns[name] = {}
        for env_id, records in by_id.items():
            if [int(r["seed"]) for r in records] != seeds[env_id]:
                raise ValueError(f"{env_id}: the {name} reference played other seeds than "
                                 f"the cards")
            returns[name][env_id] = [float(r["return"]) for r in records]
    return method_leaderboard(cards, returns, top=top, reps=protocol.bootstrap_reps)


def _leaderboard(paths: Sequence[Path]) -> str:
    return board([load_card(p) for p in paths])


def _write_references(protocol: ScoreProtocol, show_progress: bool = False) -> Path:
    record = compute_references(protocol, show_progress=show_progress)
    path = references_path(protocol.name)
    path.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return path


#: The contact task's scoring (:class:`~haptic_gym.score.scoring.Scoring`): protocols v1, v2, v4.
SCORING = Scoring(protocols=PROTOCOLS, card_format=CARD_FORMAT, score=_score_policy,
                  write_card=write_card, markdown=markdown_card, leaderboard=_leaderboard,
                  write_references=_write_references)
