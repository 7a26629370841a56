"""A card plays only its contestant: the protocols' references (random, the tuned constant)
come from a shipped file tied to the episodes fingerprint, refused for other episodes, and the
file is what playing them gives (pinned by replaying some of its episodes here)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from haptic_gym.controllers.policies import ConstantPolicy
from haptic_gym.evaluation.episodes import env_kwargs_for, evaluate_policy
from haptic_gym.score import ScoreProtocol, cli, running, score
from haptic_gym.score.contestants import _tuned_action, resolve
from haptic_gym.score.protocol import PROTOCOLS, episodes_fingerprint

TINY = ScoreProtocol("tiny-references", ("HapticGym/WallContact-v0",), episodes=3,
                     tuning_episodes=2, bootstrap_reps=100)


@pytest.fixture
def reference_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(running, "REFERENCE_FOLDER", tmp_path)
    monkeypatch.setattr(running, "_REFERENCES", {})
    return tmp_path


def _played_jobs(monkeypatch) -> list[tuple[str, str]]:
    jobs: list[tuple[str, str]] = []
    real_run = running._run

    def run(job_list, protocol, workers, show_progress):
        jobs.extend((c.name, env_id) for c, env_id in job_list)
        return real_run(job_list, protocol, workers, show_progress)

    monkeypatch.setattr(running, "_run", run)
    return jobs


def test_a_card_from_the_file_is_the_card_from_playing_the_references(reference_folder,
                                                                      monkeypatch) -> None:
    played_card = score("constant:-0.4", TINY)  # no file: the references are played
    record = running.compute_references(TINY)
    assert record["episodes_fingerprint"] == episodes_fingerprint(TINY)
    assert set(record["tuned_actions"]) == set(TINY.env_ids)
    running.references_path(TINY.name).write_text(json.dumps(record))
    running._REFERENCES.clear()
    jobs = _played_jobs(monkeypatch)
    card = score("constant:-0.4", TINY)
    assert {name for name, _ in jobs} == {"constant:-0.4"}  # only the contestant was played
    assert json.dumps(card, sort_keys=True) == json.dumps(played_card, sort_keys=True)


def test_a_file_made_for_other_episodes_or_references_is_refused(reference_folder) -> None:
    path = running.references_path(TINY.name)
    record = running.compute_references(TINY)
    path.write_text(json.dumps({**record, "episodes_fingerprint": "0" * 64}))
    with pytest.raises(ValueError, match=r"other episodes.*--write-references"):
        score("constant:-0.4", TINY)
    path.write_text(json.dumps({**record, "references": {"random": record["references"]
                                                          ["random"]}}))
    with pytest.raises(ValueError, match="does not hold"):
        running.load_references(TINY)


def test_the_cli_writes_the_file_and_refuses_the_teleoperation_protocol(reference_folder,
                                                                       monkeypatch,
                                                                       capsys) -> None:
    monkeypatch.setitem(PROTOCOLS, TINY.name, TINY)
    assert cli.main(["--write-references", "--protocol", TINY.name, "--no-progress"]) == 0
    record = json.loads(running.references_path(TINY.name).read_text())
    assert record["command"] == (f"python -m haptic_gym.score --write-references --protocol "
                                 f"{TINY.name}")
    assert cli.main(["--write-references", "--protocol", "v3"]) == 2
    assert "ships no references file" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["v1", "v2"])
def test_the_shipped_files_are_for_the_protocols_episodes(name) -> None:
    protocol = PROTOCOLS[name]
    record = json.loads(running.references_path(name).read_text())
    assert record["episodes_fingerprint"] == episodes_fingerprint(protocol)
    references = running.load_references(protocol)
    for env_id in protocol.env_ids:
        for by_name in references.values():
            assert [r["seed"] for r in by_name[env_id]] == protocol.seeds(env_id)


def test_the_shipped_v2_references_are_what_playing_them_gives() -> None:
    # What would change if the simulation changed under an unchanged fingerprint: the tuned
    # constant's choice (re-tuned on one id), its episodes (three per id, replayed with the
    # file's action), and the random policy's (one id's, played whole: its draws depend on
    # the batch).
    protocol = PROTOCOLS["v2"]
    record = json.loads(running.references_path("v2").read_text())
    tuned = record["tuned_actions"]
    assert _tuned_action("HapticGym/WallContact-v0", protocol.tuning_seed,
                         protocol.tuning_episodes) == tuned["HapticGym/WallContact-v0"]
    for env_id in protocol.env_ids:
        shipped = record["references"]["tuned-constant"][env_id][:3]
        action = tuned[env_id]
        replayed = evaluate_policy("tuned-constant", env_kwargs_for(env_id, protocol.split),
                                   lambda env, a=action: ConstantPolicy(a),
                                   [r["seed"] for r in shipped], env_id)
        for mine, theirs in zip(replayed, shipped, strict=True):
            assert mine["return"] == theirs["return"], (env_id, theirs["seed"])
            assert mine["stability"] == theirs["stability"]
    random_records = running._play(resolve("random"), "HapticGym/WallContact-v0", protocol)
    assert [r["return"] for r in random_records] == [
        r["return"] for r in record["references"]["random"]["HapticGym/WallContact-v0"]]
    assert np.isfinite([r["return"] for r in random_records]).all()


#: The one-port cards whose first episodes are replayed: the seed paper's laws, a successor,
#: a damping form, the classical adaptive controller and the shipped reference agent.
ONE_PORT_CARDS = ("none", "zero", "model", "model-free", "energy-tank", "zero-damping-form",
                  "identify-then-damp", "reference")


@pytest.mark.parametrize("name", ONE_PORT_CARDS)
def test_a_shipped_one_port_card_s_first_episodes_replay(name) -> None:
    """Seed 0 of each id, played again as its card's controller, gives the card's return and
    every metric (a card keeps 12 digits; CPUs of another kind differ in the last of them)."""
    root = running.REFERENCE_FOLDER.parents[1]
    card = json.loads((root / "baselines/results/cards" / name / "card.json").read_text())
    protocol = PROTOCOLS[card["protocol"]["name"]]
    controller = card["controller"]
    contestant = resolve(controller["source"], controller["env_kwargs"], controller["name"])
    for env_id in protocol.env_ids:
        shipped = next(e for e in card["episodes"] if e["env_id"] == env_id)
        replayed = evaluate_policy(
            contestant.name, env_kwargs_for(env_id, protocol.split, **contestant.env_kwargs),
            lambda env, e=env_id: contestant.make_policy(env, e, protocol), [shipped["seed"]],
            env_id)[0]
        assert replayed["stability"] == shipped["stability"], env_id
        for key, value in shipped.items():
            if isinstance(value, float):
                assert replayed[key] == pytest.approx(value, rel=1e-9, abs=1e-15), (env_id, key)
