"""Scores as rliable recommends (Agarwal et al., NeurIPS 2021), from episode returns alone, for
any task: a scenario's score per run, normalised by references no single episode decides, and
the aggregate over runs x scenarios with stratified bootstrap intervals.

Per run ``r`` and scenario ``j``, with ``R`` the returns of the scenario's held-out episodes::

    s_rj = 100 (IQM(R_rj) - IQM(R_lower,j)) / (IQM(R_upper,j) - IQM(R_lower,j))

0 is the lower reference (the random policy), 100 the upper (the constant tuned on validation
by the same statistic). The IQM trims a quarter of the episodes from each end, so one episode,
however bad, moves a scenario's score by at most the gap between two neighbouring middle
returns over half the episodes (:func:`single_episode_influence` measures it).

The aggregates over the ``(runs, scenarios)`` matrix ``s``:

- **IQM** of every ``s_rj`` (rliable's ``aggregate_iqm``);
- **optimality gap**, the mean of ``max(0, 100 - s_rj)``: how far below the tuned constant
  the method falls where it does (rliable's ``aggregate_optimality_gap`` with ``gamma = 100``;
  no ceiling is claimed);
- **probability of improvement** over the upper reference: per scenario, the probability that
  the method's return on an episode exceeds the reference's on the same episode (a tie counts a
  half), averaged over runs and scenarios. rliable's compares runs; a deterministic reference
  has one run, which would make it 0 or 1, so the episodes are paired by seed instead.

The intervals are 95% percentile intervals of a stratified, two-level bootstrap: per scenario
(the strata), the held-out seeds are drawn with replacement (the same draw for the method's
runs and for the references, which played the same seeds), and the runs with replacement; every
statistic, the references' IQMs included, is recomputed on each draw. Resampling runs alone
(rliable's) would give a single-seed row no interval at all.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from haptic_gym.evaluation.statistics import trimmed_mean

__all__ = ["AGGREGATE_SEED", "ScenarioReturns", "aggregate_estimates", "aggregated",
           "check_protocol_options", "rank_intervals", "run_scores", "single_episode_influence",
           "trimmed_mean"]

#: The bootstrap's seed (every interval is reproducible).
AGGREGATE_SEED = 0


@dataclass(frozen=True)
class ScenarioReturns:
    """One scenario's returns, every array over the same held-out seeds in the same order.

    Attributes:
        runs: ``(runs, episodes)``, the method's training seeds (one row for a fixed
            controller).
        lower, upper: ``(episodes,)``, the lower and upper references'.
    """

    runs: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        runs = np.atleast_2d(np.asarray(self.runs, dtype=float))
        object.__setattr__(self, "runs", runs)
        for name in ("lower", "upper"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != runs.shape[1:]:
                raise ValueError(f"{name} reference has {values.shape} returns, the runs "
                                 f"{runs.shape[1:]}: the same seeds, in order")
            object.__setattr__(self, name, values)
        if not np.isfinite(runs).all():
            raise ValueError("a return is not finite")


def check_protocol_options(name: str, env_ids: Sequence[str], statistic: str,
                           beside: Sequence[str]) -> None:
    """The checks every task's protocol applies to its statistic and its ids beside the
    aggregate.

    Raises:
        ValueError: on a statistic other than ``"mean"`` or ``"iqm"``, or ids beside the
            aggregate that are not some (not all) of the protocol's.
    """
    if statistic not in ("mean", "iqm"):
        raise ValueError(f"protocol {name!r}: statistic must be 'mean' or 'iqm', "
                         f"got {statistic!r}")
    if not set(beside) < set(env_ids):
        raise ValueError(f"protocol {name!r}: the ids beside the aggregate must be some of its "
                         f"ids, not all")


def aggregated(env_ids: Sequence[str], beside: Sequence[str]) -> tuple[str, ...]:
    """The ids an aggregate is over: ``env_ids`` but those ``beside`` it, in order."""
    return tuple(env_id for env_id in env_ids if env_id not in beside)


def _scores(runs: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``s`` of every run (last axis the episodes; leading axes broadcast)."""
    low, high = trimmed_mean(lower), trimmed_mean(upper)
    if np.any(high <= low):
        raise ValueError("the upper reference's IQM is not above the lower's: no scale")
    return 100.0 * (trimmed_mean(runs) - low[..., None]) / (high - low)[..., None]


def run_scores(scenarios: Mapping[str, ScenarioReturns]) -> np.ndarray:
    """The ``(runs, scenarios)`` matrix of normalised scores ``s_rj``.

    Raises:
        ValueError: when the scenarios hold different numbers of runs, or a scenario's upper
            reference does not score above its lower.
    """
    counts = {entry.runs.shape[0] for entry in scenarios.values()}
    if len(counts) != 1:
        raise ValueError(f"every scenario needs the same runs, got {sorted(counts)}")
    columns = []
    for env_id, entry in scenarios.items():
        try:
            columns.append(_scores(entry.runs, entry.lower, entry.upper))
        except ValueError as exc:
            raise ValueError(f"{env_id}: {exc}") from None
    return np.stack(columns, axis=1)


def _improvement(runs: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """P(run's return > the reference's on the same episode), a tie a half, per run."""
    return (runs > upper).mean(axis=-1) + 0.5 * (runs == upper).mean(axis=-1)


def _statistics(scores: np.ndarray, improvement: np.ndarray) -> np.ndarray:
    """IQM, optimality gap and probability of improvement over the last two axes."""
    flat = scores.reshape(*scores.shape[:-2], -1)
    return np.stack([trimmed_mean(flat),
                     np.maximum(0.0, 100.0 - flat).mean(axis=-1),
                     improvement.reshape(*improvement.shape[:-2], -1).mean(axis=-1)], axis=-1)


def _replicate(entry: ScenarioReturns, seeds: np.ndarray, runs: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """The ``(reps, runs)`` scores and improvements of one scenario on resampled seeds and
    runs."""
    resampled = entry.runs[runs[:, :, None], seeds[:, None, :]]
    lower, upper = entry.lower[seeds], entry.upper[seeds]
    return (_scores(resampled, lower, upper),
            _improvement(resampled, upper[:, None, :]))


def _draws(scenarios: Mapping[str, ScenarioReturns], reps: int,
           rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per scenario, ``reps`` draws of its seeds and runs with replacement."""
    out = []
    for entry in scenarios.values():
        runs, episodes = entry.runs.shape
        out.append((rng.integers(0, episodes, (reps, episodes)),
                    rng.integers(0, runs, (reps, runs))))
    return out


def aggregate_estimates(scenarios: Mapping[str, ScenarioReturns], reps: int = 2000,
                        seed: int = AGGREGATE_SEED) -> dict[str, list[float]]:
    """``{"iqm", "optimality_gap", "probability_of_improvement": [point, low, high]}`` over
    the scenarios' runs (the module docstring defines them and their intervals).

    Raises:
        ValueError: as :func:`run_scores`, or on ``reps`` below 1.
    """
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    scores = run_scores(scenarios)
    improvement = np.stack([_improvement(e.runs, e.upper) for e in scenarios.values()], axis=1)
    point = _statistics(scores, improvement)
    rng = np.random.default_rng(seed)
    replicated = [_replicate(entry, seeds, runs) for entry, (seeds, runs)
                  in zip(scenarios.values(), _draws(scenarios, reps, rng), strict=True)]
    reps_scores = np.stack([s for s, _ in replicated], axis=-1)  # (reps, runs, scenarios)
    reps_improvement = np.stack([p for _, p in replicated], axis=-1)
    low, high = np.percentile(_statistics(reps_scores, reps_improvement), [2.5, 97.5], axis=0)
    names = ("iqm", "optimality_gap", "probability_of_improvement")
    return {name: [float(point[i]), float(low[i]), float(high[i])]
            for i, name in enumerate(names)}


def rank_intervals(methods: Mapping[str, Mapping[str, ScenarioReturns]], reps: int = 2000,
                   seed: int = AGGREGATE_SEED) -> dict[str, list[float]]:
    """Each method's rank by aggregate IQM (1 the best) and its 95% interval, ``{method:
    [rank, low, high]}``: every replication draws the seeds once per scenario for all methods
    (they played the same episodes) and each method's runs, ranks the methods' IQMs, and the
    interval is the ranks' 2.5 and 97.5 percentiles.

    Raises:
        ValueError: when the methods were scored on different scenarios or seeds' counts.
    """
    names = list(methods)
    if not names:
        return {}
    ids = list(methods[names[0]])
    if any(list(m) != ids for m in methods.values()):
        raise ValueError("every method must be scored on the same scenarios, in order")
    rng = np.random.default_rng(seed)
    episodes = [methods[names[0]][env_id].runs.shape[1] for env_id in ids]
    seeds = [rng.integers(0, n, (reps, n)) for n in episodes]
    point = np.array([trimmed_mean(run_scores(methods[n]).ravel()) for n in names])
    replicated = np.empty((reps, len(names)))
    for i, name in enumerate(names):
        columns = []
        for j, env_id in enumerate(ids):
            entry = methods[name][env_id]
            if entry.runs.shape[1] != episodes[j]:
                raise ValueError(f"{name} played {entry.runs.shape[1]} episodes of {env_id}, "
                                 f"{names[0]} {episodes[j]}")
            runs = rng.integers(0, entry.runs.shape[0], (reps, entry.runs.shape[0]))
            columns.append(_replicate(entry, seeds[j], runs)[0])
        replicated[:, i] = trimmed_mean(np.concatenate(columns, axis=1))
    # Rank 1 the highest IQM; ties share the better rank.
    ranks = (replicated[:, None, :] > replicated[:, :, None]).sum(axis=2) + 1
    point_ranks = (point[None, :] > point[:, None]).sum(axis=1) + 1
    low, high = np.percentile(ranks, [2.5, 97.5], axis=0)
    return {name: [float(point_ranks[i]), float(low[i]), float(high[i])]
            for i, name in enumerate(names)}


def single_episode_influence(scenarios: Mapping[str, ScenarioReturns],
                             worst: Mapping[str, Sequence[float] | float]) -> float:
    """The most the aggregate IQM moves [points] when any one episode's return of any run is
    set to the worst its scenario allows (``worst[env_id]``, one value or one per episode: the
    task's ``-bound * (steps + 1)``), the references as they are."""
    base = trimmed_mean(run_scores(scenarios).ravel())
    largest = 0.0
    for env_id, entry in scenarios.items():
        floor = np.broadcast_to(np.asarray(worst[env_id], dtype=float), entry.runs.shape[1:])
        for run in range(entry.runs.shape[0]):
            for episode in range(entry.runs.shape[1]):
                runs = entry.runs.copy()
                runs[run, episode] = floor[episode]
                moved = {**scenarios, env_id: ScenarioReturns(runs, entry.lower, entry.upper)}
                largest = max(largest,
                              abs(trimmed_mean(run_scores(moved).ravel()) - base))
    return float(largest)
