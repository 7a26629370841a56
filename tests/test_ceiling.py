"""Protocol v4's ceiling: a row's recorded actions replay to its return, the planner is never
below any warm start (the construction), and the shipped ceiling is at or above every shipped
card on every episode, converged by its own budget-doubling measure, read by nothing that
selects or tunes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from haptic_gym.ceiling import (
    CeilingSettings,
    WarmStart,
    plan_episodes,
    played_traces,
    trace_returns,
)
from haptic_gym.controllers.policies import ConstantPolicy, RandomPolicy
from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy
from haptic_gym.score import PROTOCOLS, episodes_fingerprint
from tests.test_headroom import _importers_of
from tools import ceiling as tool

ROOT = Path(__file__).resolve().parents[1]
WALL = env_kwargs_for("HapticGym/WallContact-v1", "test")
SEEDS = [3, 32]
#: The largest move of the mean or IQM the shipped ceiling may show when its budget doubles.
CONVERGED = 0.01


@pytest.mark.parametrize("field, value", [("segments", 0), ("population", 1),
                                          ("iterations", 1), ("sigma0", 0.0),
                                          ("offset_bound", float("nan")), ("seed", True)])
def test_a_bad_setting_is_refused_by_name(field: str, value) -> None:
    with pytest.raises(ValueError, match=f"CeilingSettings.{field}"):
        CeilingSettings(**{field: value})


def test_recorded_actions_replay_tick_by_tick_to_the_return_played() -> None:
    # A held constant at the agents' action repeat and a random policy at the servo rate.
    for kwargs, make in (({**WALL, "action_repeat": 10}, lambda venv: ConstantPolicy(-0.2)),
                         (WALL, lambda venv: RandomPolicy(0))):
        played = played_traces(kwargs, make, SEEDS)
        scored = [r["return"] for r in evaluate_policy("x", kwargs, make, SEEDS, "x")]
        np.testing.assert_array_equal(played.returns, scored)  # the score runner's sums
        assert [len(a) for a in played.actions] == [5029, 5029]
        again = trace_returns(kwargs, SEEDS, played.actions)
        np.testing.assert_allclose(again, played.returns, rtol=1e-12)


def test_short_actions_hold_no_damping_and_bad_actions_are_refused() -> None:
    none = trace_returns(WALL, SEEDS[:1], [np.array([])])
    held = played_traces(WALL, lambda venv: ConstantPolicy(-1.0), SEEDS[:1]).returns
    np.testing.assert_allclose(none, held, rtol=1e-12)
    with pytest.raises(ValueError, match="row 0's actions"):
        trace_returns(WALL, SEEDS[:1], [np.array([0.5, 1.5])])
    with pytest.raises(ValueError, match="one action array per seed"):
        trace_returns(WALL, SEEDS, [np.array([0.0])])


def _warm_starts() -> list[WarmStart]:
    starts = []
    for name, action in (("light", -0.6), ("heavy", 0.4)):
        played = played_traces({**WALL, "action_repeat": 10},
                               lambda venv, a=action: ConstantPolicy(a), SEEDS)
        starts.append(WarmStart(name, "none", played.actions, played.returns))
    played = played_traces({**WALL, "pc": "zero"}, lambda venv: ConstantPolicy(-1.0), SEEDS)
    starts.append(WarmStart("zero", "zero", played.actions, played.returns))
    return starts


def test_the_planner_is_at_or_above_every_warm_start_by_construction() -> None:
    starts = _warm_starts()
    own = np.array([w.returns for w in starts])
    planned = plan_episodes(WALL, SEEDS, starts, CeilingSettings(segments=4, population=3,
                                                                 iterations=2))
    for j, entry in enumerate(planned):
        assert entry["seed"] == SEEDS[j]
        assert entry["origin"] == starts[int(np.argmax(own[:, j]))].name
        assert entry["origin_return"] == own[:, j].max()
        assert entry["return"] >= entry["return_half_budget"] >= entry["origin_return"]
        assert entry["improved"] == (entry["return"] > entry["origin_return"])
        if entry["improved"]:
            # The best candidate, played again in its plug from its offsets, is the return.
            origin = next(w for w in starts if w.name == entry["origin"])
            base = origin.actions[j]
            offsets = np.array(entry["offsets"])
            segment = np.minimum(3, np.arange(len(base)) * 4 // len(base))
            plan = np.clip(base + offsets[segment], -1.0, 1.0)
            again = trace_returns({**WALL, "pc": origin.plug}, [SEEDS[j]], [plan])
            np.testing.assert_allclose(again, [entry["return"]], rtol=1e-12)


def test_a_warm_start_whose_actions_do_not_replay_its_return_is_refused() -> None:
    start = _warm_starts()[0]
    wrong = WarmStart("wrong", start.plug, start.actions, start.returns + 1.0)
    with pytest.raises(ValueError, match="warm start 'wrong'"):
        plan_episodes(WALL, SEEDS, [wrong], CeilingSettings(population=2, iterations=2))
    with pytest.raises(ValueError, match="no plan for every seed"):
        plan_episodes(WALL, SEEDS[:1], [start], CeilingSettings(population=2, iterations=2))


def _shipped() -> dict:
    return json.loads(tool.ceiling_file("v4").read_text())


def test_the_shipped_ceiling_is_v4_s_episodes_and_names_every_shipped_row() -> None:
    record = _shipped()
    protocol = PROTOCOLS["v4"]
    assert record["episodes_fingerprint"] == episodes_fingerprint(protocol)
    assert set(record["episodes"]) == set(protocol.env_ids)
    for env_id, entries in record["episodes"].items():
        assert [e["seed"] for e in entries] == protocol.seeds(env_id)
    assert sorted(record["rows"]) == sorted(tool.card_returns("v4"))


def test_the_shipped_ceiling_is_at_or_above_every_shipped_card_on_every_episode() -> None:
    record = _shipped()
    ceiling = {env_id: {e["seed"]: e["return"] for e in entries}
               for env_id, entries in record["episodes"].items()}
    compared = 0
    for row, by_id in tool.card_returns("v4").items():
        for env_id, returns in by_id.items():
            for seed, value in returns.items():
                assert ceiling[env_id][seed] >= value, (row, env_id, seed)
                compared += 1
    assert compared == len(record["rows"]) * sum(len(v) for v in ceiling.values())
    for entries in record["episodes"].values():
        for e in entries:
            assert e["return"] >= e["return_half_budget"] >= e["origin_return"]
            assert e["origin_return"] >= e["hindsight_return"]


def test_doubling_the_shipped_ceiling_s_budget_moves_its_iqm_by_under_1_percent() -> None:
    read = tool.headroom(_shipped())
    for env_id in PROTOCOLS["v4"].aggregate_ids:
        assert read["by_id"][env_id]["iqm_doubling_move"] < CONVERGED, env_id


def test_doubling_the_shipped_ceiling_s_budget_moves_its_mean_by_under_1_percent() -> None:
    read = tool.headroom(_shipped())
    for env_id in PROTOCOLS["v4"].aggregate_ids:
        assert read["by_id"][env_id]["mean_doubling_move"] < CONVERGED, env_id


def test_the_v4_ceiling_is_read_by_no_code_that_selects_or_tunes() -> None:
    # The library's own importers (v2's headroom module names its ``ceiling-v2`` file, which
    # is why it is found), and no module of the library, the agents or the baselines reads the
    # v4 record: only its own tool and the pipeline that runs it.
    assert _importers_of("haptic_gym.ceiling") <= {"haptic_gym/ceiling.py",
                                                   "haptic_gym/headroom.py",
                                                   "baselines/pipeline.py"}
    readers = {str(p.relative_to(ROOT)) for folder in ("haptic_gym", "agents", "baselines")
               for p in (ROOT / folder).rglob("*.py") if "ceiling-v4" in p.read_text()}
    assert readers <= {"baselines/pipeline.py"}


def test_a_planned_episode_s_plan_replays_to_its_ceiling() -> None:
    planned = plan_episodes(WALL, SEEDS, _warm_starts(), CeilingSettings(segments=4,
                                                                         population=3,
                                                                         iterations=2))
    for entry in planned:
        again = trace_returns({**WALL, "pc": entry["plug"]}, [entry["seed"]],
                              [entry["actions"]])
        np.testing.assert_allclose(again, [entry["return"]], rtol=1e-12)


def test_an_episode_no_warm_start_has_a_plan_for_is_refused() -> None:
    start = _warm_starts()[0]
    gap = WarmStart("gap", start.plug, (start.actions[0], np.empty(0)),
                    np.array([start.returns[0], np.nan]))
    with pytest.raises(ValueError, match=f"no warm start has a plan for seed {SEEDS[1]}"):
        plan_episodes(WALL, SEEDS, [gap], CeilingSettings(population=2, iterations=2))


def test_a_ceiling_started_from_the_previous_plans_never_falls() -> None:
    # The previous ceiling was found from a light constant and a law's PC; the new search is
    # given only a heavy constant (the rows that made the previous plans are gone): alone it
    # falls below the previous ceiling, started from the previous plans it never does.
    small = CeilingSettings(segments=4, population=3, iterations=2)
    light, heavy, zero = _warm_starts()
    before = plan_episodes(WALL, SEEDS, [light, zero], small)
    entries = [{k: v for k, v in e.items() if k != "actions"} for e in before]
    plans = {tool.plan_key("HapticGym/WallContact-v1", e["seed"]): e["actions"] for e in before}
    starts = tool.previous_warm_starts(entries, plans, "HapticGym/WallContact-v1", SEEDS)
    assert [s.name for s in starts] == [tool.PREVIOUS.format(p)
                                        for p in sorted({e["plug"] for e in entries})]
    for start in starts:  # each plug's start has a plan exactly where the previous used it
        assert [not np.isnan(r) for r in start.returns] == [e["plug"] == start.plug
                                                            for e in entries]
    alone = plan_episodes(WALL, SEEDS, [heavy], small)
    assert any(a["return"] < b["return"] for a, b in zip(alone, before, strict=True))
    after = plan_episodes(WALL, SEEDS, [heavy, *starts], small)
    for old, new in zip(before, after, strict=True):
        assert new["origin_return"] >= old["return"]
        assert new["return"] >= old["return"]
    with pytest.raises(ValueError, match="plans miss"):
        tool.previous_warm_starts(entries, {}, "HapticGym/WallContact-v1", SEEDS)
    with pytest.raises(ValueError, match="not this protocol's episodes"):
        tool.previous_warm_starts(entries, plans, "HapticGym/WallContact-v1", SEEDS[::-1])


def test_the_plans_file_is_the_same_bytes_for_the_same_plans(tmp_path: Path) -> None:
    plans = {"B-1": np.linspace(-1.0, 1.0, 7), "A-2": np.full(5, -0.25)}
    first, second = tmp_path / "a-plans.npz", tmp_path / "b-plans.npz"
    tool.write_plans(first, plans)
    tool.write_plans(second, dict(reversed(plans.items())))
    assert first.read_bytes() == second.read_bytes()
    back = tool.read_plans(first)
    assert sorted(back) == sorted(plans)
    for key, value in plans.items():
        np.testing.assert_array_equal(back[key], value)
    assert tool.plans_file(tmp_path / "ceiling-v4.json").name == "ceiling-v4-plans.npz"


def test_the_shipped_ceiling_is_at_or_above_the_one_it_started_from() -> None:
    record = _shipped()
    if not record["warm_started_from_previous"]:
        pytest.skip("the shipped ceiling was planned --fresh: it started from no record")
    entries = [e for v in record["episodes"].values() for e in v]
    assert all(e["return"] >= e["previous_return"] for e in entries)
    assert all(e["origin_return"] >= e["previous_return"] for e in entries)


def test_the_shipped_plans_replay_to_the_shipped_ceiling_on_every_episode() -> None:
    # What lets the next ceiling start from this one: every episode's plan, played in its plug,
    # earns the recorded ceiling (to the record's 12 digits).
    record = _shipped()
    plans = tool.read_plans(tool.plans_file(tool.ceiling_file("v4")))
    assert len(plans) == sum(len(entries) for entries in record["episodes"].values())
    for env_id, entries in record["episodes"].items():
        kwargs = env_kwargs_for(env_id, PROTOCOLS["v4"].split)
        for plug in sorted({e["plug"] for e in entries}):
            mine = [e for e in entries if e["plug"] == plug]
            again = trace_returns({**kwargs, "pc": plug}, [e["seed"] for e in mine],
                                  [plans[tool.plan_key(env_id, e["seed"])] for e in mine])
            np.testing.assert_allclose(again, [e["return"] for e in mine], rtol=1e-10,
                                       err_msg=f"{env_id} in {plug}")
