"""The headroom references: schedules played as rows, the hindsight planner (never below its
warm start, deterministic, read by nothing that selects), protocol v2 and its cards."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest

import haptic_gym
from haptic_gym import headroom
from haptic_gym import score as scoring
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import env_kwargs_for, schedule_returns
from haptic_gym.headroom import PlannerSettings, compute_ceilings, load_ceilings, plan_ceilings
from haptic_gym.score import PROTOCOL_ENV_IDS, PROTOCOLS, ScoreProtocol, episodes_fingerprint

ROOT = Path(__file__).resolve().parents[1]
TEST = env_kwargs_for("HapticGym/Randomized-v0", "test")
TINY = PlannerSettings(segments=3, population=3, iterations=2)
#: Two held-out episodes of one scenario, with the headroom references.
TINY_HEADROOM = ScoreProtocol("tiny-headroom", ("HapticGym/WallContact-v0",), episodes=2,
                              tuning_episodes=2, bootstrap_reps=100, headroom=True)


def _single_env_schedule_return(env_kwargs: dict, seed: int, schedule: np.ndarray,
                                decision_ticks: int) -> float:
    """The schedule played by hand in one env, the segment read from the ticks elapsed."""
    env = HapticEnv(**env_kwargs)
    env.reset(seed=seed)
    periods = -(-env.scenario.num_steps // decision_ticks)
    total, ticks = 0.0, 0
    while True:
        segment = min(len(schedule) - 1, (ticks // decision_ticks) * len(schedule) // periods)
        _, reward, terminated, truncated, _ = env.step(
            np.array([schedule[segment]], dtype=np.float32))
        total += reward
        ticks += int(env.core.ticks[0])
        if terminated or truncated:
            return total


@pytest.mark.parametrize("repeat", [1, 5])
def test_a_schedule_s_return_is_the_single_env_s_playing_it(repeat: int) -> None:
    kwargs = {**TEST, "action_repeat": repeat}
    schedules = np.array([[-1.0, 0.3, -0.2], [0.1, -0.6, 0.0]])
    fast = schedule_returns(kwargs, [3, 11], schedules, decision_ticks=10)
    for row, seed in enumerate((3, 11)):
        assert fast[row] == _single_env_schedule_return(kwargs, seed, schedules[row], 10)


def test_schedule_returns_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="one row per seed"):
        schedule_returns(TEST, [0, 1], np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"in \[-1, 1\]"):
        schedule_returns(TEST, [0], np.array([[1.5]]))
    with pytest.raises(ValueError, match="must divide"):
        schedule_returns({**TEST, "action_repeat": 3}, [0], np.zeros((1, 1)), decision_ticks=10)


def test_the_planner_is_never_below_its_warm_start_and_deterministic() -> None:
    seeds, warm = [0, 6, 7], [-0.2, 0.0, 0.0]
    first = plan_ceilings(TEST, seeds, warm, TINY)
    assert [r["return"] for r in first] == [r["return"] for r in plan_ceilings(TEST, seeds, warm,
                                                                                TINY)]
    state = np.random.get_state()[1].copy()  # noqa: NPY002 (the global generator is restored)
    plan_ceilings(TEST, seeds[:1], warm[:1], TINY)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # noqa: NPY002
    fast = {**TEST, "action_repeat": TINY.decision_ticks}
    for record, action in zip(first, warm, strict=True):
        assert record["return"] >= record["warm_return"]
        assert record["warm_return"] == schedule_returns(
            fast, [record["seed"]], np.full((1, TINY.segments), action), TINY.decision_ticks)[0]
        again = schedule_returns(fast, [record["seed"]], np.array([record["schedule"]]),
                                 TINY.decision_ticks)[0]
        assert again == record["return"]  # the schedule returned earns the return reported


@pytest.mark.parametrize("kwargs", [{"segments": 0}, {"population": 1}, {"sigma0": -1.0},
                                    {"iterations": 2.5}])
def test_bad_planner_settings_are_refused(kwargs: dict) -> None:
    with pytest.raises(ValueError, match="PlannerSettings"):
        PlannerSettings(**kwargs)


@pytest.fixture(scope="module")
def tiny_ceiling(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("ceilings")
    record = compute_ceilings(TINY_HEADROOM, TINY, show_progress=False)
    (folder / "ceiling-tiny-headroom.json").write_text(json.dumps(record))
    return folder


def test_a_headroom_card_carries_the_references_and_the_fraction_closed(
        tiny_ceiling, monkeypatch) -> None:
    monkeypatch.setattr(headroom, "CEILING_FOLDER", tiny_ceiling)
    monkeypatch.setattr(scoring.running, "_HEADROOM", {})
    record = json.loads((tiny_ceiling / "ceiling-tiny-headroom.json").read_text())
    episodes = record["episodes"]["HapticGym/WallContact-v0"]
    for episode in episodes:
        assert episode["return"] >= episode["hindsight_return"]
    card = scoring.score("constant:-0.2", TINY_HEADROOM)
    entry = card["scenarios"]["HapticGym/WallContact-v0"]
    refs = entry["references"]
    assert np.isclose(refs["ceiling"], np.mean([e["return"] for e in episodes]))
    assert np.isclose(refs["hindsight-constant"],
                      np.mean([e["hindsight_return"] for e in episodes]))
    assert refs["ceiling"] >= refs["hindsight-constant"] >= refs["tuned-constant"]
    if refs["ceiling"] > refs["tuned-constant"]:
        expected = ((entry["mean_return"][0] - refs["tuned-constant"])
                    / (refs["ceiling"] - refs["tuned-constant"]))
        assert np.isclose(entry["headroom_closed"][0], expected, rtol=1e-9)
        assert card["headroom_closed"][0] == pytest.approx(expected, rel=1e-9)
    assert "headroom closed" in scoring.markdown_card(card)


def test_a_ceiling_of_other_episodes_is_refused(tiny_ceiling, tmp_path, monkeypatch) -> None:
    record = json.loads((tiny_ceiling / "ceiling-tiny-headroom.json").read_text())
    record["episodes_fingerprint"] = "0" * 64
    (tmp_path / "ceiling-tiny-headroom.json").write_text(json.dumps(record))
    monkeypatch.setattr(headroom, "CEILING_FOLDER", tmp_path)
    with pytest.raises(ValueError, match="fingerprints differ"):
        load_ceilings(TINY_HEADROOM)
    monkeypatch.setattr(headroom, "CEILING_FOLDER", tmp_path / "nowhere")
    with pytest.raises(ValueError, match="no shipped ceiling"):
        load_ceilings(TINY_HEADROOM)


def _importers_of(module: str) -> set[str]:
    """Repository files that import ``module`` (any form) or name its shipped files."""
    found = set()
    for path in [*ROOT.glob("haptic_gym/**/*.py"), *ROOT.glob("agents/**/*.py"),
                 *ROOT.glob("baselines/**/*.py")]:
        text = path.read_text()
        tree = ast.parse(text)
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == module or n.startswith(module + ".") for n in names) or (
                    isinstance(node, ast.ImportFrom) and node.module == "haptic_gym"
                    and any(a.name == module.split(".")[-1] for a in node.names)):
                found.add(str(path.relative_to(ROOT)))
        if "ceiling-" in text:
            found.add(str(path.relative_to(ROOT)))
    return found


def test_the_ceiling_is_read_by_no_code_that_selects_or_tunes() -> None:
    # Only reporting reads it: the score card's references and the headroom report.
    assert _importers_of("haptic_gym.headroom") <= {
        "haptic_gym/headroom.py", "haptic_gym/score/running.py", "agents/headroom.py",
        "baselines/pipeline.py"}
    tuning = ast.get_source_segment(
        (ROOT / "haptic_gym/score/contestants.py").read_text(),
        next(n for n in ast.parse((ROOT / "haptic_gym/score/contestants.py").read_text()).body
             if isinstance(n, ast.FunctionDef) and n.name == "_tuned_action"))
    assert "headroom" not in tuning and "ceiling" not in tuning


def test_protocol_v2_plays_100_episodes_per_id_with_v1_s_among_them() -> None:
    v1, v2 = PROTOCOLS["v1"], PROTOCOLS["v2"]
    assert v1.env_ids == v2.env_ids == PROTOCOL_ENV_IDS
    assert v2.headroom and not v1.headroom and "headroom" not in v1.as_dict()
    for env_id in v2.env_ids:
        seeds = v2.seeds(env_id)
        assert seeds == (list(range(100)) if env_id != "HapticGym/ActiveWall-v0" else [0])
        assert v1.seeds(env_id) == seeds[:len(v1.seeds(env_id))]


def test_the_shipped_v2_ceiling_is_v2_s_episodes_and_never_below_the_hindsight_constant(
        ) -> None:
    record = json.loads(headroom.ceiling_path("v2").read_text())
    assert record["episodes_fingerprint"] == episodes_fingerprint(PROTOCOLS["v2"])
    ceilings = load_ceilings(PROTOCOLS["v2"])
    for env_id in PROTOCOLS["v2"].env_ids:
        assert sorted(ceilings["ceiling"][env_id]) == PROTOCOLS["v2"].seeds(env_id)
        for episode in record["episodes"][env_id]:
            assert episode["return"] >= episode["hindsight_return"]


def test_the_protocols_ids_are_a_literal_a_registration_does_not_change() -> None:
    tree = ast.parse((ROOT / "haptic_gym/score/protocol.py").read_text())
    literal = next(n.value for n in tree.body if isinstance(n, ast.Assign)
                   and any(getattr(t, "id", "") == "PROTOCOL_ENV_IDS" for t in n.targets))
    assert isinstance(literal, ast.Tuple)
    assert all(isinstance(e, ast.Constant) for e in literal.elts)
    assert set(PROTOCOL_ENV_IDS) <= set(haptic_gym.ENV_IDS)


def test_a_shipped_v1_card_still_compares() -> None:
    """Two cards written under v1 before v2 existed (frozen in ``tests/data``): still valid,
    still v1's episodes, still ranked together, and refused beside a v2 card."""
    cards = [scoring.load_card(ROOT / f"tests/data/card-v1-{name}.json")
             for name in ("reference", "tuned-constant")]
    for card in cards:
        assert card["protocol"] == json.loads(json.dumps(PROTOCOLS["v1"].as_dict()))
        assert card["episodes_fingerprint"] == episodes_fingerprint(PROTOCOLS["v1"])
    ranked = scoring.compare(cards)
    assert [c["controller"]["name"] for c in ranked] == ["reference", "tuned-constant"]
    v2_card = {**cards[1], "protocol": json.loads(json.dumps(PROTOCOLS["v2"].as_dict()))}
    with pytest.raises(ValueError, match="not comparable"):
        scoring.compare([cards[0], v2_card])
