"""The IQM protocol's statistics (:mod:`haptic_gym.score.aggregate`): rliable's arithmetic, the
two-level bootstrap, the paired probability of improvement, rank intervals, and the bound on
what one episode can do to a score."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.evaluation.statistics import trimmed_mean
from haptic_gym.score.aggregate import (
    ScenarioReturns,
    aggregate_estimates,
    rank_intervals,
    run_scores,
    single_episode_influence,
)

rng = np.random.default_rng(1)


def _scenario(runs: int, episodes: int, shift: float = 0.0) -> ScenarioReturns:
    lower = rng.normal(-100.0, 10.0, episodes)
    upper = rng.normal(-10.0, 2.0, episodes)
    return ScenarioReturns(rng.normal(-10.0 + shift, 2.0, (runs, episodes)), lower, upper)


def test_the_iqm_is_rliables():
    from rliable import metrics

    values = rng.normal(size=(3, 37))
    assert trimmed_mean(values.ravel()) == pytest.approx(metrics.aggregate_iqm(values))
    assert trimmed_mean(np.array([4.0])) == 4.0


def test_the_references_score_0_and_100_and_the_gap_is_rliables():
    from rliable import metrics

    entry = _scenario(1, 40)
    assert run_scores({"a": ScenarioReturns(entry.lower, entry.lower, entry.upper)})[0, 0] == 0
    assert run_scores({"a": ScenarioReturns(entry.upper, entry.lower, entry.upper)})[0, 0] == \
        pytest.approx(100.0)
    scenarios = {"a": _scenario(3, 40, 1.0), "b": _scenario(3, 40, -1.0)}
    scores = run_scores(scenarios)
    estimates = aggregate_estimates(scenarios, reps=200)
    assert estimates["iqm"][0] == pytest.approx(metrics.aggregate_iqm(scores))
    assert estimates["optimality_gap"][0] == pytest.approx(
        metrics.aggregate_optimality_gap(scores, gamma=100.0))
    for low_point_high in estimates.values():
        low, high = low_point_high[1], low_point_high[2]
        assert low <= low_point_high[0] <= high


def test_improvement_pairs_episodes_by_seed():
    """Against itself a controller improves on half the episodes; a controller better on every
    episode improves with probability 1, whatever its margin."""
    entry = _scenario(1, 30)
    same = ScenarioReturns(entry.upper[None, :], entry.lower, entry.upper)
    better = ScenarioReturns(entry.upper[None, :] + 1e-3, entry.lower, entry.upper)
    assert aggregate_estimates({"a": same}, reps=50)["probability_of_improvement"] == \
        [0.5, 0.5, 0.5]
    assert aggregate_estimates({"a": better}, reps=50)["probability_of_improvement"][0] == 1.0


def test_a_single_run_still_has_an_interval_over_episodes():
    """rliable's run bootstrap leaves a one-seed row without an interval; resampling the seeds
    gives it one."""
    estimates = aggregate_estimates({"a": _scenario(1, 50), "b": _scenario(1, 50)}, reps=300)
    point, low, high = estimates["iqm"]
    assert low < point < high


def test_more_runs_narrow_the_interval():
    few = aggregate_estimates({"a": _scenario(2, 40)}, reps=400)["iqm"]
    many = aggregate_estimates({"a": _scenario(20, 40)}, reps=400)["iqm"]
    assert many[2] - many[1] < few[2] - few[1]


def test_rank_intervals_separate_what_differs_and_not_what_ties():
    base = _scenario(3, 60)
    methods = {
        "good": {"a": ScenarioReturns(base.runs + 5.0, base.lower, base.upper)},
        "same": {"a": ScenarioReturns(base.runs, base.lower, base.upper)},
        "twin": {"a": ScenarioReturns(base.runs.copy(), base.lower, base.upper)},
    }
    ranks = rank_intervals(methods, reps=300)
    assert ranks["good"] == [1.0, 1.0, 1.0]
    assert ranks["same"][0] == ranks["twin"][0] == 2.0


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_no_single_episode_decides_a_score(seed):
    """Setting any one episode's return to the worst the bound allows (here -1e9, far below
    every other) moves the aggregate by at most the gap of two neighbouring middle returns over
    half the episodes, whatever the draw: a few points at most for 100 episodes, nothing like
    the mean's unbounded shift."""
    generator = np.random.default_rng(seed)
    scenarios = {}
    for name in ("a", "b", "c", "d"):
        lower = generator.normal(-5000.0, 500.0, 100)
        upper = generator.normal(-10.0, 3.0, 100)
        runs = generator.normal(-12.0, 4.0, (2, 100))
        scenarios[name] = ScenarioReturns(runs, lower, upper)
    moved = single_episode_influence(scenarios, dict.fromkeys(scenarios, -1e9))
    assert moved < 1.0
    # The mean would have moved by about 1e9 / 100 / 5000 * 100 points.
    entry = scenarios["a"]
    runs = entry.runs.copy()
    runs[0, 0] = -1e9
    mean_move = 100 * (runs[0].mean() - entry.runs[0].mean()) / (entry.upper.mean()
                                                                 - entry.lower.mean())
    assert abs(mean_move) > 1e4


def test_bad_input_is_refused_by_name():
    entry = _scenario(1, 10)
    with pytest.raises(ValueError, match="same seeds"):
        ScenarioReturns(entry.runs, entry.lower[:5], entry.upper)
    with pytest.raises(ValueError, match="not finite"):
        ScenarioReturns(np.full((1, 10), np.nan), entry.lower, entry.upper)
    with pytest.raises(ValueError, match="no scale"):
        run_scores({"x": ScenarioReturns(entry.runs, entry.upper, entry.lower)})
    with pytest.raises(ValueError, match="same runs"):
        run_scores({"a": _scenario(1, 10), "b": _scenario(2, 10)})
