"""The score card: every POLICY kind scores on a tiny protocol, the card's schema, determinism,
comparability, the references' own scores, and bad input (a clear error, nothing written)."""

from __future__ import annotations

import copy
import json
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

from haptic_gym import score as scoring
from haptic_gym.score import (
    ScoreProtocol,
    compare,
    contestants,
    leaderboard,
    load_card,
    resolve,
    running,
    score,
    validate_card,
    write_card,
)

ROOT = Path(__file__).resolve().parents[1]
#: A card keeps 12 significant digits (``haptic_gym.score.CARD_DIGITS``): what a number
#: recomputed from its rounded episodes agrees with it to.
CARD_PRECISION = 10.0 ** (1 - scoring.CARD_DIGITS)
#: Two held-out episodes of one scenario, the constant tuned on two validation episodes.
TINY = ScoreProtocol("tiny", ("HapticGym/WallContact-v0",), episodes=2, tuning_episodes=2,
                     bootstrap_reps=100)

FACTORIES = '''
import numpy as np


class Held:
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.array([-0.5], dtype=np.float32), state


def held():
    return Held()


def callable_policy():
    return lambda observation: np.array([-0.5])


def two_actions():
    return lambda observation: np.array([0.0, 0.0])


def nan_action():
    return lambda observation: np.array([np.nan])


class LateNan:
    def __init__(self):
        self.calls = 0

    def __call__(self, observation):
        self.calls += 1
        return np.array([np.nan if self.calls > 50 else -1.0])


def late_nan():
    return LateNan()


def nothing():
    return 42
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch) -> str:
    name = f"user_policies_{tmp_path.name.replace('-', '_')}"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(FACTORIES))
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


@pytest.fixture(scope="module")
def zero_card() -> dict:
    return score("baseline:zero", TINY)


def _returns(card: dict) -> list[float]:
    return [episode["return"] for episode in card["episodes"]]


def test_a_baseline_card_is_valid_and_scoring_twice_gives_the_same_card(zero_card) -> None:
    validate_card(zero_card)
    again = score("baseline:zero", TINY)
    assert json.dumps(again, sort_keys=True) == json.dumps(zero_card, sort_keys=True)
    assert zero_card["protocol"]["name"] == "tiny"
    assert zero_card["scenarios"]["HapticGym/WallContact-v0"]["seeds"] == [0, 1]
    assert len(zero_card["episodes"]) == 2


def test_the_references_score_0_and_100_and_the_scale_is_linear(zero_card) -> None:
    entry = zero_card["scenarios"]["HapticGym/WallContact-v0"]
    lower, upper = entry["references"]["random"], entry["references"]["tuned-constant"]
    assert upper > lower
    mean = float(np.mean(_returns(zero_card)))
    assert entry["mean_return"][0] == pytest.approx(mean, rel=CARD_PRECISION)
    assert entry["normalized_score"][0] == pytest.approx(100 * (mean - lower) / (upper - lower),
                                                         rel=CARD_PRECISION)
    assert score("random", TINY)["normalized_score"][0] == pytest.approx(0.0, abs=1e-9)
    assert score("tuned-constant", TINY)["normalized_score"][0] == pytest.approx(100.0,
                                                                                 abs=1e-9)


@pytest.mark.parametrize("spec", ["agents/runs/ppo-seed0", "agents/runs/sac-seed0/policy_numpy.npz",
                                  "constant:-0.5"])
def test_files_and_named_policies_score(spec: str) -> None:
    card = score(str(ROOT / spec) if "/" in spec else spec, TINY)
    assert np.isfinite(card["normalized_score"]).all()
    if spec.startswith("agents/"):
        # The env options a run was trained with come from its agent.json.
        assert card["controller"]["env_kwargs"] == {"action_repeat": 10, "history": 4}


def test_a_bare_sb3_archive_scores_with_its_algorithm_read_from_the_archive(tmp_path) -> None:
    shutil.copy(ROOT / "agents/reference/model.zip", tmp_path / "agent.zip")
    card = score(str(tmp_path / "agent.zip"), TINY,
                 env_kwargs={"history": 4, "action_repeat": 10})
    assert card["controller"]["kind"] == "sb3"
    assert contestants._sb3_algo(tmp_path / "agent.zip") == "ppo"


def test_a_predict_object_and_the_same_callable_score_alike(user_module: str) -> None:
    held = score(f"{user_module}:held", TINY)
    plain = score(f"{user_module}:callable_policy", TINY)
    assert (held["controller"]["kind"], plain["controller"]["kind"]) == ("predict", "callable")
    assert _returns(held) == _returns(plain)


def test_the_guide_s_controller_example_scores(tmp_path, monkeypatch) -> None:
    # The example of the guide "Bring your own controller", as a user would save it.
    guide = (ROOT / "docs" / "guides" / "own-controller.md").read_text()
    block = guide.split("<!-- score-example:start -->")[1].split("<!-- score-example:end -->")[0]
    code = block.split("```python")[1].split("```")[0]
    assert len(code.strip().splitlines()) <= 15
    name = f"my_law_{tmp_path.name.replace('-', '_')}"
    (tmp_path / f"{name}.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    card = score(f"{name}:make", TINY)
    assert card["controller"]["kind"] == "controller"
    assert card["controller"]["env_kwargs"]["action_type"] == "newtons"
    assert np.isfinite(card["normalized_score"]).all()


def test_two_workers_give_the_card_one_worker_gives() -> None:
    one = score("constant:-0.2", TINY)
    running._REFERENCES.clear()  # the references are played again, on the workers
    two = score("constant:-0.2", TINY, workers=2)
    assert json.dumps(one, sort_keys=True) == json.dumps(two, sort_keys=True)


def test_cards_of_other_protocols_episodes_or_versions_refuse_to_compare(zero_card) -> None:
    other = score("baseline:zero", ScoreProtocol("tiny", ("HapticGym/WallContact-v0",),
                                                 episodes=3, tuning_episodes=2,
                                                 bootstrap_reps=100))
    with pytest.raises(ValueError, match="protocols differ"):
        compare([zero_card, other])
    moved = copy.deepcopy(zero_card)
    moved["episodes_fingerprint"] = "0" * 64
    with pytest.raises(ValueError, match="episodes differ"):
        compare([zero_card, moved])
    older = copy.deepcopy(zero_card)
    older["package_version"] = "0.0.1"
    with pytest.raises(ValueError, match="package versions differ"):
        compare([zero_card, older])


def test_the_leaderboard_ranks_by_normalised_score(zero_card) -> None:
    cards = [score("random", TINY), zero_card, score("tuned-constant", TINY)]
    table = leaderboard(cards)
    ranked = [line.split("`")[1] for line in table.splitlines() if line.startswith("| ") and
              line[2].isdigit()]
    expected = [c["controller"]["name"] for c in
                sorted(cards, key=lambda c: -c["normalized_score"][0])]
    assert ranked == expected
    assert "Protocol tiny" in table


def test_the_schema_names_what_is_wrong(zero_card) -> None:
    broken = copy.deepcopy(zero_card)
    del broken["scenarios"]["HapticGym/WallContact-v0"]["iqm"]["pc_impulse"]
    with pytest.raises(ValueError, match="scenarios/HapticGym/WallContact-v0/iqm"):
        validate_card(broken)
    broken = copy.deepcopy(zero_card)
    broken["normalized_score"] = [1.0, 2.0]
    with pytest.raises(ValueError, match="normalized_score"):
        validate_card(broken)


def test_a_written_card_loads_back(zero_card, tmp_path) -> None:
    write_card(zero_card, tmp_path / "zero")
    assert load_card(tmp_path / "zero") == zero_card
    assert (tmp_path / "zero" / "card.md").read_text().startswith("# Score card: `zero`")
    assert sorted(p.name for p in (tmp_path / "zero").iterdir()) == ["card.json", "card.md"]


@pytest.mark.parametrize(("spec", "match"), [
    ("no/such/run", "not an existing folder"),
    ("missing.npz", "no such file"),
    ("baseline:nonsense", "unknown PC law"),
    ("constant:2", r"in \[-1, 1\]"),
    ("constant:x", "needs a number"),
])
def test_bad_policy_strings_are_refused(spec: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        resolve(spec)


def test_module_errors_are_refused(user_module: str) -> None:
    with pytest.raises(ValueError, match="cannot import module"):
        resolve("no_such_module_anywhere:make")
    with pytest.raises(ValueError, match="has no callable 'absent'"):
        resolve(f"{user_module}:absent")
    with pytest.raises(ValueError, match="returned int"):
        resolve(f"{user_module}:nothing")


def test_the_protocol_s_env_options_cannot_be_overridden() -> None:
    with pytest.raises(ValueError, match="scenario is fixed by the protocol"):
        resolve("random", {"scenario": "active-wall"})


@pytest.mark.parametrize(("factory", "match"), [("two_actions", r"shape \(2,\)"),
                                                ("nan_action", "non-finite"),
                                                ("late_nan", "finite")])
def test_bad_actions_fail_the_command_and_write_nothing(user_module: str, factory: str,
                                                        match: str, tmp_path, capsys,
                                                        monkeypatch) -> None:
    monkeypatch.setitem(scoring.PROTOCOLS, "tiny", TINY)
    out = tmp_path / "card"
    code = scoring.main([f"{user_module}:{factory}", "--protocol", "tiny", "--out", str(out),
                         "--no-progress"])
    assert code == 2
    assert pytest.importorskip("re").search(match, capsys.readouterr().err)
    assert not out.exists()


def test_the_command_refuses_an_unknown_protocol_and_bad_env_kwargs(capsys) -> None:
    assert scoring.main(["random", "--protocol", "v0"]) == 2
    assert "unknown protocol 'v0'" in capsys.readouterr().err
    assert scoring.main(["random", "--env-kwargs", "{history: 4"]) == 2
    assert "--env-kwargs is not JSON" in capsys.readouterr().err


def test_the_command_writes_the_card_and_compares_cards(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setitem(scoring.PROTOCOLS, "tiny", TINY)
    for name, spec in (("a", "constant:-1"), ("b", "constant:-0.3")):
        assert scoring.main([spec, "--protocol", "tiny", "--out", str(tmp_path / name),
                             "--name", name, "--no-progress"]) == 0
    capsys.readouterr()
    assert scoring.main(["--compare", str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    assert "| 1 |" in capsys.readouterr().out
