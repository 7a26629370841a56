"""The learned teleoperation dissipators of the position-position architecture, alone and as a
residual on top of the time-domain passivity network: the block that compares them with the
rows they must beat, and the shipped runs and cards it reads."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from baselines.teleop import (
    CARDS_V5,
    POSITION_POSITION_BASE,
    POSITION_POSITION_LEARNED,
    POSITION_POSITION_ROWS,
    position_position_block,
)
from haptic_gym.controllers.policies import CONSTANT_GRID, ConstantPolicy
from haptic_gym.score.teleop import TELEOP_PROTOCOLS, hindsight_constant, play_teleop

ROOT = Path(__file__).resolve().parents[1]
RANDOMIZED, FIXED = "HapticGym/Teleop-Randomized-v1", "HapticGym/Teleop-WallContact-v1"
LEARNED = list(POSITION_POSITION_LEARNED)


def _card(name: str, returns: list[float], unstable: int = 0) -> dict:
    """A v5 card holding ``returns`` on the randomised id (seeds in order, the first
    ``unstable`` of them run away) and one episode of the fixed contact."""
    metrics = {"active_energy": 0.0, "actuator_active_energy": 0.002, "pc_impulse": 0.5,
               "force_rmse": 1.0, "contact_oscillation": 0.1}
    episodes = [{"env_id": RANDOMIZED, "seed": seed, "return": r, "unstable": seed < unstable,
                 **metrics} for seed, r in enumerate(returns)]
    episodes.append({"env_id": FIXED, "seed": 0, "return": -10.0, "unstable": False,
                     **metrics})
    return {"controller": {"name": name}, "episodes": episodes[::-1]}  # order not relied on


def _cards(learned_shift: float = 5.0) -> list[dict]:
    base = list(np.linspace(-200.0, -20.0, 12))
    cards = [_card("random", [r - 1000.0 for r in base])]
    for method, _ in POSITION_POSITION_ROWS:
        if method in LEARNED:
            cards += [_card(f"{method}-seed{s}", [r + learned_shift for r in base], unstable=s)
                      for s in range(3)]
        else:
            cards.append(_card(method, base))
    return cards


def _rows(block: str) -> dict[str, list[str]]:
    return {cells[0]: cells for line in block.splitlines() if line.startswith("| ")
            and not line.startswith("| row") for cells in
            [[c.strip() for c in line.strip("|").split("|")]]}


def test_the_block_pairs_each_row_with_tdpn_episode_by_episode() -> None:
    rows = _rows(position_position_block(_cards()))
    assert list(rows) == [m for m, _ in POSITION_POSITION_ROWS]
    # TDPN against itself ties on every episode; a row equal to it, too.
    assert rows[POSITION_POSITION_BASE][5].startswith("0.50 [0.50, 0.50]")
    assert rows[POSITION_POSITION_BASE][6] == "- / -"
    assert rows[POSITION_POSITION_BASE][7] == "0.00 / 0.00"
    for method in LEARNED:
        cells = rows[method]
        assert cells[2] == "3"  # its three training seeds
        # 5 better on every paired episode of every run: the probability is one.
        assert cells[5] == "1.00 [1.00, 1.00]"
        # The paired gain: +5 on every episode, none worse.
        assert cells[6] == "+5.0 / -"
        # Better than TDPN on every episode, its hardest quarter and the rest alike.
        assert cells[7] == "1.00 / 1.00"
        # Run-away episodes pooled over the runs: seed s's first s episodes.
        assert cells[8] == "3 of 36"
        assert float(cells[3]) == pytest.approx(np.mean(np.linspace(-200, -20, 12)) + 5, abs=0.05)
    worse = _rows(position_position_block(_cards(learned_shift=-5.0)))
    assert all(worse[m][5] == "0.00 [0.00, 0.00]" and worse[m][6] == "- / -5.0"
               for m in LEARNED)


def test_the_block_separates_tdpn_s_hardest_quarter_from_the_rest() -> None:
    """A row that wins big on TDPN's three lowest returns of twelve and loses a little on the
    others: a low probability of improvement, and the columns that say where it wins."""
    base = np.linspace(-200.0, -20.0, 12)
    shaped = [r + 50.0 if i < 3 else r - 2.0 for i, r in enumerate(base)]
    cards = [c for c in _cards() if not c["controller"]["name"].startswith(LEARNED[0])]
    cards += [_card(f"{LEARNED[0]}-seed{s}", shaped) for s in range(3)]
    cells = _rows(position_position_block(cards))[LEARNED[0]]
    assert cells[5].startswith("0.25 ")
    assert cells[6] == "+50.0 / -2.0"
    assert cells[7] == "1.00 / 0.00"


def test_a_hindsight_row_follows_as_one_run_and_must_hold_the_protocol_s_seeds() -> None:
    bound = _card("bound", list(np.linspace(-100.0, -10.0, 12)))
    randomized = [e for e in bound["episodes"] if e["env_id"] == RANDOMIZED]
    fixed = [e for e in bound["episodes"] if e["env_id"] == FIXED]
    rows = _rows(position_position_block(_cards(), hindsight=[("bound", "a bound", randomized,
                                                                 fixed)]))
    assert list(rows)[-1] == "bound" and rows["bound"][2] == "1"
    assert rows["bound"][5] == "1.00 [1.00, 1.00]"
    with pytest.raises(ValueError, match="held-out seeds"):
        position_position_block(_cards(), hindsight=[("bound", "a bound", randomized[1:],
                                                      fixed)])


def test_the_hindsight_constant_is_each_episode_s_best_constant() -> None:
    options = {"architecture": "position-position", "stabiliser": "tdpn"}
    seeds = [0, 1]
    best = hindsight_constant(RANDOMIZED, seeds, "test", options)
    for action in CONSTANT_GRID:
        played = play_teleop(lambda n, i, a=action: ConstantPolicy(a, width=2), RANDOMIZED,
                             seeds, "test", options)
        for mine, theirs in zip(best, played, strict=True):
            assert mine["seed"] == theirs["seed"]
            assert mine["return"] >= theirs["return"]
            if action == mine["action"]:
                assert mine["return"] == theirs["return"]


def test_the_block_names_a_row_it_has_no_card_of() -> None:
    cards = [c for c in _cards() if not c["controller"]["name"].startswith(LEARNED[1])]
    with pytest.raises(ValueError, match=LEARNED[1]):
        position_position_block(cards)


def _shipped() -> dict[str, list[Path]]:
    runs: dict[str, list[Path]] = {}
    for folder in sorted((ROOT / "agents/teleop").iterdir()):
        runs.setdefault(re.sub(r"-seed\d+$", "", folder.name), []).append(folder)
    return runs


@pytest.mark.parametrize(("method", "options"), [
    ("ppo-v1", {}),
    ("ppo-position-position-v1", {"architecture": "position-position"}),
    ("ppo-on-tdpn-position-position-v1", {"architecture": "position-position",
                                          "stabiliser": "tdpn"}),
])
def test_each_learned_method_is_three_seeds_trained_on_the_v1_id_in_its_options(
        method: str, options: dict) -> None:
    runs = _shipped()[method]
    assert len(runs) == 3
    for run in runs:
        meta = json.loads((run / "agent.json").read_text())
        assert meta["env_id"] == RANDOMIZED
        assert meta["env_kwargs"] == options
        assert meta["selected"]["split"] == "validation"
        assert (run / "policy_numpy.npz").is_file() and (run / "evaluations.npz").is_file()
        card = json.loads((ROOT / CARDS_V5 / run.name / "card.json").read_text())
        assert card["controller"]["env_kwargs"] == options
        if options.get("stabiliser") == "tdpn":
            # Whatever the residual adds, the network stays passive on every episode.
            assert max(e["active_energy"] for e in card["episodes"]) <= 1e-12


def test_the_v5_board_lists_each_learned_method_once_over_its_seeds() -> None:
    text = (ROOT / "docs/teleoperation.md").read_text()
    board = text.split("<!-- teleop-leaderboard-v5:start -->")[1].split(
        "<!-- teleop-leaderboard-v5:end -->")[0]
    rows = {cells[1]: cells for line in board.splitlines() if line.startswith("| ")
            for cells in [[c.strip() for c in line.strip("|").split("|")]]}
    for method in LEARNED:
        assert rows[method][3] == "3", method
    for trivial in ("tuned-constant-position-position",
                    "tuned-constant-on-tdpn-position-position"):
        assert rows[trivial][2] == "trivial"
    assert not any("seed" in name for name in rows)
    assert TELEOP_PROTOCOLS["v5"].aggregate_ids == (RANDOMIZED,)


@pytest.mark.parametrize("name", [
    "ppo-position-position-v1-seed0", "ppo-on-tdpn-position-position-v1-seed0",
    "tuned-constant-position-position", "tuned-constant-on-tdpn-position-position"])
def test_a_shipped_v5_card_s_episodes_replay(name: str) -> None:
    """The card's first episode of each id, played again from the shipped export and the
    options the card records, gives its return and metrics to the card's 12 digits."""
    from haptic_gym.score.teleop import teleop_contestant
    from haptic_gym.tasks.teleop.task import METRICS

    card = json.loads((ROOT / CARDS_V5 / name / "card.json").read_text())
    protocol = TELEOP_PROTOCOLS["v5"]
    controller = card["controller"]
    source = controller["source"]
    if not source.startswith(("tuned-constant", "stabiliser:", "constant:", "random")):
        source = str(ROOT / "agents/teleop" / Path(source).name)
    contestant = teleop_contestant(source, controller["env_kwargs"], controller["name"],
                                   protocol)
    for env_id in protocol.env_ids:
        shipped = next(e for e in card["episodes"] if e["env_id"] == env_id)
        replayed = play_teleop(contestant.make_policy, env_id, [shipped["seed"]],
                               protocol.split, contestant.env_kwargs)[0]
        assert replayed["unstable"] == shipped["unstable"]
        for key in ("return", *METRICS):
            assert replayed[key] == pytest.approx(shipped[key], rel=1e-9, abs=1e-12), \
                (env_id, key)
