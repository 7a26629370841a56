"""The teleoperation protocol (:mod:`haptic_gym.score.teleop`): its episodes, its references'
scale, its contestants and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from haptic_gym.controllers.policies import CONSTANT_GRID, ConstantPolicy
from haptic_gym.envs.teleop import TeleopEnv
from haptic_gym.score.cli import main as score_main
from haptic_gym.score.protocol import PROTOCOLS
from haptic_gym.score.teleop import (
    TELEOP_PROTOCOL_ENV_IDS,
    TELEOP_PROTOCOLS,
    TeleopProtocol,
    play_teleop,
    score_teleop,
    teleop_contestant,
)

# A small protocol of the same ids: 3 held-out episodes, 2 tuning ones.
SMALL = TeleopProtocol("small-test", TELEOP_PROTOCOL_ENV_IDS, 3, tuning_episodes=2,
                       bootstrap_reps=50)


def test_v3_is_the_teleoperation_ids_and_leaves_the_one_port_protocols_alone() -> None:
    assert TELEOP_PROTOCOLS["v3"].env_ids == ("HapticGym/Teleop-WallContact-v0",
                                              "HapticGym/Teleop-Randomized-v0")
    assert set(PROTOCOLS) == {"v1", "v2", "v4", "v4-force"}
    assert not any("Teleop" in i for p in PROTOCOLS.values() for i in p.env_ids)
    # The fixed contact draws nothing: it plays its one episode.
    assert TELEOP_PROTOCOLS["v3"].seeds("HapticGym/Teleop-WallContact-v0") == [0]
    assert TELEOP_PROTOCOLS["v3"].seeds("HapticGym/Teleop-Randomized-v0") == list(range(100))


def test_a_batch_of_episodes_is_each_seed_played_alone() -> None:
    seeds = [3, 4, 5]
    batch = play_teleop(lambda n, env_id: ConstantPolicy(-0.5, width=2),
                        "HapticGym/Teleop-Randomized-v0", seeds, "test")
    for seed, episode in zip(seeds, batch, strict=True):
        env = TeleopEnv(scenario="randomized", split="test")
        env.reset(seed=seed)
        total = 0.0
        while True:
            _, reward, terminated, truncated, _ = env.step(np.array([-0.5, -0.5]))
            total += reward
            if terminated or truncated:
                break
        assert episode["return"] == total


def test_the_references_span_the_normalised_scale() -> None:
    """The tuned constant scores 100 and random 0 on every id, by the card's definition."""
    tuned = score_teleop(teleop_contestant("tuned-constant", protocol=SMALL), SMALL)
    random = score_teleop(teleop_contestant("random", protocol=SMALL), SMALL)
    for env_id in SMALL.env_ids:
        assert tuned["scenarios"][env_id]["normalized_score"][0] == pytest.approx(100.0)
        assert random["scenarios"][env_id]["normalized_score"][0] == pytest.approx(0.0,
                                                                                   abs=1e-9)
    assert tuned["episodes_fingerprint"] == random["episodes_fingerprint"]
    stabiliser = score_teleop(teleop_contestant("stabiliser:tdpn", protocol=SMALL), SMALL)
    assert stabiliser["controller"]["env_kwargs"] == {"stabiliser": "tdpn"}
    # The time-domain passivity network generates no energy on any episode.
    assert all(e["active_energy"] <= 1e-12 for e in stabiliser["episodes"])


def test_a_tuned_constant_is_tuned_under_the_options_it_plays_in() -> None:
    """A ``tuned-constant`` contestant given an architecture and a stabiliser holds the grid's
    best constant on the validation episodes played in them, not the references' (position-force,
    no stabiliser): on these episodes position-force needs damping and position-position none."""
    randomized = "HapticGym/Teleop-Randomized-v0"
    seeds = list(range(SMALL.tuning_seed, SMALL.tuning_seed + SMALL.tuning_episodes))

    def best_constant(options: dict) -> float:
        returns = {a: np.mean([e["return"] for e in play_teleop(
            lambda n, i, a=a: ConstantPolicy(a, width=2), randomized, seeds, "validation",
            options)]) for a in CONSTANT_GRID}
        return max(returns, key=returns.get)

    for options in ({}, {"architecture": "position-position"},
                    {"architecture": "position-position", "stabiliser": "tdpn"}):
        contestant = teleop_contestant("tuned-constant", options, protocol=SMALL)
        assert contestant.env_kwargs == options
        assert contestant.make_policy(1, randomized).action == best_constant(options)
    position_force = teleop_contestant("tuned-constant", protocol=SMALL)
    position_position = teleop_contestant("tuned-constant", {"architecture": "position-position"},
                                          protocol=SMALL)
    assert position_force.make_policy(1, randomized).action > -1.0
    assert position_position.make_policy(1, randomized).action == -1.0


@pytest.mark.parametrize(("spec", "kwargs", "match"), [
    ("stabiliser:magic", {}, "unknown stabiliser"),
    ("constant:x", {}, "constant:A"),
    ("constant:2", {}, "constant"),
    ("nonsense", {}, "is not random"),
    ("random", {"split": "train"}, "split"),
])
def test_bad_contestants_raise_naming_what_is_wrong(spec, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        teleop_contestant(spec, kwargs)


def test_the_command_line_scores_under_v3_and_refuses_an_unknown_protocol(tmp_path,
                                                                          capsys) -> None:
    assert score_main(["random", "--protocol", "v9"]) == 2
    assert "unknown protocol" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown teleoperation id"):
        TeleopProtocol("bad", ("HapticGym/WallContact-v0",), 3)
    card_dir = tmp_path / "card"
    from haptic_gym.score import teleop as module

    module.TELEOP_PROTOCOLS["small-test"] = SMALL
    try:
        assert score_main(["constant:-1", "--protocol", "small-test", "--out",
                           str(card_dir)]) == 0
    finally:
        del module.TELEOP_PROTOCOLS["small-test"]
    card = json.loads((card_dir / "card.json").read_text())
    assert card["format"] == "haptic-gym-teleop-card/1"
    assert set(card["scenarios"]) == set(TELEOP_PROTOCOL_ENV_IDS)
    assert (card_dir / "card.md").read_text().startswith("# constant:-1")
