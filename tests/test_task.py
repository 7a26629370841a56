"""The task as a table: a reward term is one row of ``REWARD_TABLE``, from which the weights,
the term names, one step's full-scale cost and the docs' table derive."""

from __future__ import annotations

import dataclasses
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

from haptic_gym.tasks.contact.task import (
    REWARD_TABLE,
    REWARD_TABLE_V0,
    REWARD_TERMS,
    TASK_DTYPE,
    RewardWeights,
    task_record,
)

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_weights_terms_and_bound_derive_from_the_table() -> None:
    names = [term.name for term in REWARD_TABLE]
    assert [f.name for f in dataclasses.fields(RewardWeights)] == [*names, "termination"]
    assert list(REWARD_TERMS) == names
    defaults = RewardWeights()
    assert [getattr(defaults, n) for n in names] == [t.weight for t in REWARD_TABLE]
    weights = RewardWeights(pc_rate=2.5, transparency=0.0)
    assert weights.per_step_bound == pytest.approx(
        sum(getattr(weights, t.name) * t.full_scale for t in REWARD_TABLE))
    assert pickle.loads(pickle.dumps(weights)) == weights
    record = task_record(weights, 1000.0, False, 7, 2)
    assert list(record["weights"][0]) == [getattr(weights, n) for n in names]
    assert record["termination_rate"][0] == weights.termination * weights.per_step_bound


def test_the_compiled_terms_are_the_table_s_in_its_order() -> None:
    from haptic_gym.tasks.contact.task import EPISODE_DTYPE, reward_terms

    episode = np.zeros(1, dtype=EPISODE_DTYPE).view(np.recarray)[0]
    episode.force_unit, episode.energy_unit, episode.reduced_mass = 2.0, 0.5, 0.1
    episode.last_pc_force = 0.25
    terms = reward_terms(episode, 1.0, -0.5, 0.75, 0.1, 0.3, 0.2, -0.2)
    assert len(terms) == len(REWARD_TABLE)
    by_name = dict(zip(REWARD_TERMS, terms, strict=True))
    assert by_name["active_energy"] == pytest.approx((0.3 - 0.1) / 0.5)
    assert by_name["pc_impulse"] == pytest.approx(0.5 / 2.0)
    assert by_name["pc_magnitude"] == pytest.approx(0.25**2)
    assert by_name["pc_rate"] == pytest.approx(((-0.5 - 0.25) / 2.0) ** 2)
    assert by_name["mode_vibration"] == pytest.approx(0.1 * 0.4**2 / 2 / 0.5)
    assert by_name["transparency"] == pytest.approx(((0.75 - 1.0) / 2.0) ** 2)


def test_the_action_repeat_is_the_env_loop_s_not_the_task_s() -> None:
    assert "action_repeat" not in TASK_DTYPE.names


def test_the_environment_pages_print_the_table() -> None:
    sys.path.insert(0, str(DOCS))
    try:
        import env_pages
    finally:
        sys.path.remove(str(DOCS))
    table = env_pages.reward_table()
    for term in REWARD_TABLE:
        assert f"| `{term.name}` |" in table
    assert "| `termination` |" in table
    assert "`min(1, \\|f_PC\\| / F)`" in table  # the current (-v1) table
    assert "`\\|f_PC\\| / F`" in env_pages.reward_table(REWARD_TABLE_V0)
