"""The statistics of a benchmark's records: interquartile means, probabilities of improvement
and stratified-bootstrap intervals (Agarwal et al., NeurIPS 2021, through ``rliable``), per
scenario and controller. Used by ``agents.report`` and the score card
(:mod:`haptic_gym.score`); ``rliable`` is the ``report`` extra.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from haptic_gym.tasks.contact.metrics import STABILITY_CLASSES, TABLE_METRICS

__all__ = ["BOOTSTRAP_REPS", "BOOTSTRAP_SEED", "METRICS", "aggregate", "bootstrap_interval",
           "interval", "intervals", "iqm", "paired", "probability_of_improvement",
           "score_matrix", "seeded_bootstrap", "stratified_mean_interval", "trimmed_mean"]

#: (record key, label, scale) of the IQM columns: the score, the active energy generated, then
#: the baseline table's physical metrics that apply to every scenario (lower is better for each).
METRICS = (
    ("return", "return (score)", 1.0),
    ("active_energy", "active E [mJ]", 1e3),
    *(c for c in TABLE_METRICS if c[0] in ("pc_impulse", "pc_peak_force", "mode_excitation",
                                           "transparency_error", "max_penetration")),
)

#: Bootstrap replications and seed: the intervals are reproducible run to run.
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0


def score_matrix(records: Sequence[dict], scenario: str, controller: str,
                 key: str) -> np.ndarray:
    """``(runs, episodes)`` of ``key`` for one controller on one scenario (rliable's layout:
    runs are training seeds, tasks the held-out episodes, both in a fixed order)."""
    mine = [r for r in records if r["scenario"] == scenario and r["controller"] == controller]
    runs = sorted({r["run"] for r in mine})
    seeds = sorted({r["seed"] for r in mine})
    table = {(r["run"], r["seed"]): float(r[key]) for r in mine}
    return np.array([[table[(run, seed)] for seed in seeds] for run in runs])


def bootstrap_interval(values: np.ndarray, statistic: Any,
                       reps: int = BOOTSTRAP_REPS) -> list[float]:
    """``[point, low, high]``: ``statistic(values)`` and its 95% percentile-bootstrap interval,
    resampling the values (seeded, :data:`BOOTSTRAP_SEED`: the same card on every run); a
    single value is its own interval."""
    point = float(statistic(values))
    if values.size < 2:
        return [point, point, point]
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    picks = rng.integers(0, values.size, (reps, values.size))
    replicated = np.array([statistic(values[p]) for p in picks])
    low, high = np.percentile(replicated, [2.5, 97.5])
    return [point, float(low), float(high)]


def stratified_mean_interval(samples: list[np.ndarray],
                             reps: int = BOOTSTRAP_REPS) -> tuple[float, float]:
    """95% percentile interval of the mean over strata (scenarios) of each stratum's mean,
    resampling within each stratum (a stratified bootstrap, seeded). Written out because a
    stratum of one episode (the kinematic probe) is fixed, which ``scipy.stats.bootstrap``
    refuses (it needs two observations per sample)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means = np.zeros(reps)
    for sample in samples:
        picks = rng.integers(0, sample.size, (reps, sample.size))
        means += sample[picks].mean(axis=1)
    means /= len(samples)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


def trimmed_mean(values: np.ndarray) -> np.ndarray:
    """The interquartile mean along the last axis: the mean of the middle half, ``int(n / 4)``
    cut from each end of the sorted values (:func:`iqm`'s arithmetic, per row; one value is its
    own IQM)."""
    ordered = np.sort(values, axis=-1)
    cut = int(0.25 * ordered.shape[-1])
    return ordered[..., cut:ordered.shape[-1] - cut].mean(axis=-1)


def iqm(scores: np.ndarray) -> np.ndarray:
    """The interquartile mean of all the scores, ``[IQM]``: the mean of the middle half,
    ``int(n / 4)`` cut from each end of the sorted scores. It is the arithmetic of rliable's
    ``metrics.aggregate_iqm`` (``scipy.stats.trim_mean(scores, 0.25, axis=None)``) without its
    per-call overhead, which the bootstrap pays thousands of times (equality tested)."""
    ordered = np.sort(scores, axis=None)
    cut = int(0.25 * ordered.size)
    return np.array([ordered[cut:ordered.size - cut].mean()])


def probability_of_improvement(pair: np.ndarray) -> np.ndarray:
    """``[P(X > Y)]`` of a ``(runs, episodes, 2)`` pair (:func:`paired`): per episode, the
    fraction of (run of X, run of Y) pairs in which X scores higher, a tie counting a half (the
    Mann-Whitney U over ``n_x n_y``), averaged over episodes. rliable's
    ``metrics.probability_of_improvement`` computes the same with one ``scipy`` call per episode;
    this is that arithmetic vectorised (equality tested)."""
    x, y = pair[..., 0], pair[..., 1]
    greater = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    ties = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return np.array([np.mean(greater + 0.5 * ties)])


@contextmanager
def seeded_bootstrap() -> Iterator[None]:
    """rliable 1.2's stratified bootstrap draws its indices from NumPy's global generator (its
    ``random_state`` reaches only arch's): seed that generator for the block, then restore it,
    so that every interval and profile is reproducible."""
    saved = np.random.get_state()  # noqa: NPY002  (the legacy generator rliable draws from)
    np.random.seed(BOOTSTRAP_SEED)  # noqa: NPY002
    try:
        with warnings.catch_warnings():
            # rliable 1.2 seeds arch's bootstrap with a RandomState, which arch 7 deprecates.
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            yield
    finally:
        np.random.set_state(saved)  # noqa: NPY002


def interval(scores: dict[str, np.ndarray], func,
             reps: int = BOOTSTRAP_REPS) -> dict[str, tuple[float, float, float]]:
    """``{name: (point, lo, hi)}``: ``func`` of each ``(runs, tasks)`` score matrix and its 95%
    stratified-bootstrap interval over ``reps`` replications, resampling tasks and runs
    (rliable's ``get_interval_estimates`` with ``task_bootstrap=True``), seeded.

    Raises:
        ImportError: without rliable (``pip install 'haptic-gym[report]'``).
    """
    try:
        from rliable import library as rly
    except ImportError as exc:
        raise ImportError("the intervals need rliable: pip install 'haptic-gym[report]'") from exc

    with seeded_bootstrap():
        points, cis = rly.get_interval_estimates(
            scores, func, task_bootstrap=True, reps=reps,
            random_state=np.random.RandomState(BOOTSTRAP_SEED))
    return {k: (float(points[k][0]), float(cis[k][0][0]), float(cis[k][1][0])) for k in points}


@functools.lru_cache(maxsize=8)
def _bootstrap_indices(shapes: tuple[tuple[int, int], ...],
                       reps: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The indices :func:`interval` draws for score matrices of ``shapes`` ``(runs, tasks)``,
    in order: rliable 1.2's stratified bootstrap with ``task_bootstrap=True`` draws, each
    replication, a run for every cell (``np.random.choice(runs, (runs, tasks))``) and a task
    for every column (``np.random.choice(tasks, (1, tasks))``) from NumPy's global generator,
    seeded once per call (:func:`seeded_bootstrap`); these are those draws, replayed.

    Returns:
        Per shape ``(run_index (reps, runs, tasks), task_index (reps, 1, tasks))``.
    """
    out = []
    with seeded_bootstrap():
        for runs, tasks in shapes:
            run_index = np.empty((reps, runs, tasks), dtype=np.int64)
            task_index = np.empty((reps, 1, tasks), dtype=np.int64)
            for rep in range(reps):
                run_index[rep] = np.random.choice(runs, (runs, tasks), replace=True)  # noqa: NPY002
                task_index[rep] = np.random.choice(tasks, (1, tasks), replace=True)  # noqa: NPY002
            run_index.flags.writeable = task_index.flags.writeable = False  # cached
            out.append((run_index, task_index))
    return out


#: The interval's percentiles as arch computes them for a two-sided 95% interval.
_ALPHA = (1.0 - 0.95) / 2
_PERCENTILES = [100 * _ALPHA, 100 * (1.0 - _ALPHA)]


def _replicated(matrix: np.ndarray, indices: tuple[np.ndarray, np.ndarray],
                statistic: str) -> np.ndarray:
    """``statistic`` (``"iqm"`` or ``"mean"``) of every bootstrap replication of ``matrix``,
    ``(reps,)``: the arithmetic of :func:`iqm` and of ``np.mean`` on each resampled matrix,
    one row per replication (equality with rliable tested)."""
    run_index, task_index = indices
    resampled = matrix[run_index, task_index].reshape(run_index.shape[0], -1)
    if statistic == "mean":
        return resampled.mean(axis=1)
    ordered = np.sort(resampled, axis=1)
    cut = int(0.25 * ordered.shape[1])
    return ordered[:, cut:ordered.shape[1] - cut].mean(axis=1)


def intervals(scores: dict[str, dict[str, np.ndarray]], statistic: str,
              reps: int = BOOTSTRAP_REPS) -> dict[str, dict[str, tuple[float, float, float]]]:
    """:func:`interval` of many score sets at once, to the bit: ``{key: {name: (point, lo,
    hi)}}`` for ``scores`` ``{key: {name: (runs, tasks) matrix}}`` whose keys share the names
    and each name's shape (the metrics of one scenario's controllers), ``statistic`` the
    interquartile mean (``"iqm"``, :func:`iqm`) or the mean (``"mean"``).

    Every call of :func:`interval` seeds the same generator, so score sets of the same shapes
    draw the same indices: they are drawn once here (:func:`_bootstrap_indices`) and every set
    is resampled with them in one array operation, not thousands of rliable calls.

    Raises:
        ValueError: on another statistic, or keys whose names or shapes differ.
    """
    if statistic not in ("iqm", "mean"):
        raise ValueError(f"statistic must be 'iqm' or 'mean', got {statistic!r}")
    if not scores:
        return {}
    first = next(iter(scores.values()))
    shapes = [tuple(np.shape(m)) for m in first.values()]
    for key, sets in scores.items():
        if list(sets) != list(first) or [tuple(np.shape(m)) for m in sets.values()] != shapes:
            raise ValueError(f"score set {key!r}: its names or shapes differ from the first's")
    indices = _bootstrap_indices(tuple(shapes), reps)
    point = iqm if statistic == "iqm" else (lambda x: np.array([np.mean(x)]))
    out: dict[str, dict[str, tuple[float, float, float]]] = {}
    for key, sets in scores.items():
        out[key] = {}
        for (name, matrix), drawn in zip(sets.items(), indices, strict=True):
            matrix = np.asarray(matrix, dtype=float)
            low, high = np.percentile(_replicated(matrix, drawn, statistic), _PERCENTILES)
            out[key][name] = (float(point(matrix)[0]), float(low), float(high))
    return out


def paired(learned: np.ndarray, baseline: np.ndarray) -> np.ndarray:
    """``(runs, episodes, 2)``: a learned method's runs beside a one-run baseline repeated, so
    that rliable's stratified bootstrap resamples episodes and runs of the pair together (a
    baseline has no training seed: each copy of its run is the same run).

    Raises:
        ValueError: when the baseline has more than one run.
    """
    if baseline.shape[0] != 1:
        raise ValueError("a baseline is one run per episode")
    return np.stack([learned, np.repeat(baseline, learned.shape[0], axis=0)], axis=-1)


def aggregate(records: Sequence[dict], reps: int = BOOTSTRAP_REPS) -> dict[str, Any]:
    """Per scenario and controller: IQM and 95% interval of every :data:`METRICS` key, the
    mean return with its interval, the stability-class fractions with intervals, and each
    learned method's probability of improvement over each baseline; ``reps`` bootstrap
    replications for each interval (recorded in each entry).

    Raises:
        ValueError: when ``reps`` is below 100 (too few for a 95% interval's tails).

    Returns:
        One entry per scenario::

            {scenario: {"controllers": [...], "iqm": {key: {controller: (point, lo, hi)}},
                        "mean_return": {controller: (point, lo, hi)},
                        "classes": {class: {controller: (point, lo, hi)}},
                        "improvement": {method: {baseline: (point, lo, hi)}},
                        "runs": {controller: n}, "episodes": n, "bootstrap_reps": reps}}
    """
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 100:
        raise ValueError(f"bootstrap reps must be an integer >= 100, got {reps!r}")
    out: dict[str, Any] = {}
    for scenario in dict.fromkeys(r["scenario"] for r in records):
        # The stability class as one indicator per class, so its fractions bootstrap alike.
        here = [{**r, **{f"is_{cls}": float(r["stability"] == cls) for cls in STABILITY_CLASSES}}
                for r in records if r["scenario"] == scenario]
        controllers = list(dict.fromkeys(r["controller"] for r in here))
        learned = [c for c in controllers if any(r["controller"] == c and r["run"] != c
                                                 for r in here)]
        baselines = [c for c in controllers if c not in learned]
        entry: dict[str, Any] = {
            "controllers": controllers, "learned": learned, "baselines": baselines,
            "runs": {c: score_matrix(here, scenario, c, "return").shape[0]
                     for c in controllers},
            "episodes": len({r["seed"] for r in here}),
            "bootstrap_reps": reps,
            "iqm": intervals({key: {c: score_matrix(here, scenario, c, key)
                                     for c in controllers} for key, _, _ in METRICS},
                             "iqm", reps),
        }
        # The mean keeps the costly unstable episodes the IQM trims.
        means = intervals({**{f"is_{cls}": {c: score_matrix(here, scenario, c, f"is_{cls}")
                                            for c in controllers}
                              for cls in STABILITY_CLASSES},
                           "return": {c: score_matrix(here, scenario, c, "return")
                                      for c in controllers}}, "mean", reps)
        entry["classes"] = {cls: means[f"is_{cls}"] for cls in STABILITY_CLASSES}
        entry["mean_return"] = means["return"]
        improvement: dict[str, dict[str, tuple[float, float, float]]] = {m: {} for m in learned}
        for m in learned:
            for b in baselines:
                improvement[m][b] = interval(
                    {"pair": paired(score_matrix(here, scenario, m, "return"),
                                     score_matrix(here, scenario, b, "return"))},
                    probability_of_improvement, reps)["pair"]
        entry["improvement"] = improvement
        out[scenario] = entry
    return out
