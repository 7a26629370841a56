"""Protocol v4 on the shipped cards: every return above the floor the bound allows, no single
episode deciding a score, learned methods entered as their seeds, force actions refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from haptic_gym.score import board, get_protocol, resolve
from haptic_gym.score.aggregate import ScenarioReturns, single_episode_influence
from haptic_gym.score.contestants import probe_contestant
from haptic_gym.score.running import references_path, worst_returns

ROOT = Path(__file__).resolve().parents[1]
CARDS = sorted((ROOT / "baselines/results/cards-v4").glob("*/card.json"))
#: The most one episode may move a v4 card's score [points], stated here and held by every
#: shipped card: 5 of the 100 between the references. The laws, the references and the
#: agents move by hundredths; the rows whose own returns are spread widest (pc-limited,
#: virtual-coupling) by a few points, since the IQM's middle half is then wide. On v2 one
#: episode made 99.97% of the zero PC's summed return.
SINGLE_EPISODE_LIMIT = 5.0


def _cards() -> list[dict]:
    return [json.loads(path.read_text()) for path in CARDS]


def test_cards_are_shipped_for_every_law_reference_and_agent() -> None:
    names = {card["controller"]["name"] for card in _cards()}
    assert {"none", "zero", "model", "model-free", "random", "tuned-constant",
            "identify-then-damp", "reference", "ppo-seed0", "sac-seed4"} <= names


def test_no_shipped_episode_scores_below_the_floor_the_bound_allows() -> None:
    """Every episode of every law and shipped agent on the v4 ids returns at least
    ``-bound (ticks + 1)``: the bound holds on what was played, not only in the table."""
    protocol = get_protocol("v4")
    floors = {env_id: dict(zip(protocol.seeds(env_id),
                               worst_returns(env_id, protocol.seeds(env_id)), strict=True))
              for env_id in protocol.env_ids}
    for card in _cards():
        for episode in card["episodes"]:
            floor = floors[episode["env_id"]][episode["seed"]]
            assert episode["return"] >= floor, (card["controller"]["name"], episode)


def test_no_single_episode_decides_a_shipped_score() -> None:
    """Recomputed from each card's episodes and the shipped references: setting any one
    episode's return to the worst the bound allows moves the card's score by less than the
    stated limit (on v2, one WallContact episode was 99.97% of the zero PC's summed
    return)."""
    protocol = get_protocol("v4")
    references = json.loads(references_path("v4").read_text())["references"]
    worst = {env_id: worst_returns(env_id, protocol.seeds(env_id))
             for env_id in protocol.aggregate_ids}
    for card in _cards():
        scenarios = {}
        for env_id in protocol.aggregate_ids:
            mine = [e["return"] for e in card["episodes"] if e["env_id"] == env_id]
            scenarios[env_id] = ScenarioReturns(
                np.array([mine]),
                [r["return"] for r in references["random"][env_id]],
                [r["return"] for r in references["tuned-constant"][env_id]])
        moved = single_episode_influence(scenarios, worst)
        assert moved < SINGLE_EPISODE_LIMIT, (card["controller"]["name"], moved)
        # The card holds its returns to 12 digits: the recomputation agrees to rounding.
        assert moved == pytest.approx(card["single_episode_influence"], rel=1e-6, abs=1e-6)


def test_the_board_lists_methods_over_their_seeds_without_duplicates() -> None:
    text = board(_cards())
    rows = [line for line in text.splitlines() if line.startswith("| ") and "`" in line]
    methods = [row.split("|")[2].strip() for row in rows]
    assert any(m.startswith("`ppo`") for m in methods)
    assert any(m.startswith("`sac`") for m in methods)
    assert not any("seed" in m.split("(")[0] for m in methods)
    ppo = next(row for row in rows if row.split("|")[2].strip().startswith("`ppo`"))
    assert ppo.split("|")[4].strip() == "5"  # its five training seeds
    # The shipped reference is PPO's seed 0: one controller, folded into the method's row.
    assert "`reference` is `ppo-seed0`" in ppo
    # The methods trained on the -v1 ids: one row each, its interval over its three seeds.
    for method, seeds in (("ppo-v1", 3), ("ppo-asymmetric-v1", 3), ("rma-student-v1", 3),
                          ("ppo-suite-v1", 3), ("sac-v1", 3), ("ppo-swept-v1", 5),
                          ("ppo-lstm-v1", 3), ("tqc-v1", 5), ("ppo-swept-suite-v1", 3),
                          ("ppo-lstm-suite-v1", 3)):
        row = next(row for row in rows if row.split("|")[2].strip() == f"`{method}`")
        assert row.split("|")[4].strip() == str(seeds), method


def test_force_actions_are_refused_by_the_dissipators_protocol() -> None:
    contestant = resolve("constant:0.5", {"action_type": "force"})
    with pytest.raises(ValueError, match="inject energy"):
        probe_contestant(contestant, get_protocol("v4"))
    probe_contestant(contestant, get_protocol("v4-force"))  # its own track
    probe_contestant(contestant, get_protocol("v2"))  # v2 scores it, as it always did
    assert get_protocol("v4-force").as_dict()["env_ids"] == get_protocol("v4").as_dict()["env_ids"]


def test_the_tuned_constant_is_tuned_by_the_protocols_statistic() -> None:
    record = json.loads(references_path("v4").read_text())
    from haptic_gym.evaluation.episodes import env_kwargs_for, tune_constant

    protocol = get_protocol("v4")
    env_id = "HapticGym/WallContact-v1"
    seeds = range(protocol.tuning_seed, protocol.tuning_seed + 8)
    by_iqm = tune_constant(env_kwargs_for(env_id, "validation"), seeds, statistic="iqm")
    assert by_iqm["statistic"] == "iqm"
    assert by_iqm["iqm_returns"][by_iqm["grid"].index(by_iqm["action"])] == \
        max(by_iqm["iqm_returns"])
    assert set(record["tuned_actions"]) == set(protocol.env_ids)
