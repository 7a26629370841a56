"""The scenario suite: builders registered with their tags beside them, the ids derived from
the registrations, and protocols that a new registration does not change."""

from __future__ import annotations

import gymnasium as gym
import pytest

import haptic_gym
from haptic_gym.tasks.contact import scenarios
from haptic_gym.tasks.contact.scenarios import (
    ENV_IDS,
    SCENARIO_NAMES,
    SUITE,
    register_scenario,
    tagged,
)


def test_the_ids_derive_from_the_suite_and_are_all_registered() -> None:
    assert haptic_gym.ENV_IDS is ENV_IDS
    assert {k: v for k, v in ENV_IDS.items() if k.endswith("-v0")} == {
        e.env_id: {"scenario": e.name} for e in SUITE.values() if e.env_id}
    assert {k: v for k, v in ENV_IDS.items() if k.endswith("-v1")} == {
        e.env_id.replace("-v0", "-v1"): {"scenario": e.name, "task_version": 1}
        for e in SUITE.values() if e.env_id}
    assert len(ENV_IDS) == 2 * sum(1 for e in SUITE.values() if e.env_id)
    for env_id, kwargs in ENV_IDS.items():
        assert gym.spec(env_id).kwargs == kwargs
    assert set(SCENARIO_NAMES) == {n for n, e in SUITE.items() if e.build is not None}
    assert tagged("paper") == ("wall-contact", "active-wall", "resetting", "active-display")
    assert tagged("training") == ("randomized",)


def test_a_new_registration_changes_no_protocol(monkeypatch) -> None:
    """With a new id registered (and in ``ENV_IDS``), the protocols built again from their
    module's source name the same ids: they would not if they were derived from the suite."""
    import runpy

    from haptic_gym.score import PROTOCOLS, protocol

    before = {name: p.env_ids for name, p in PROTOCOLS.items()}
    monkeypatch.setattr(scenarios, "SUITE", dict(SUITE))
    register_scenario("wall-contact-copy", "extension",
                      env_id="HapticGym/WallContactCopy-v0")(SUITE["wall-contact"].build)
    grown = {**ENV_IDS, "HapticGym/WallContactCopy-v0": {"scenario": "wall-contact-copy"}}
    monkeypatch.setattr(scenarios, "ENV_IDS", grown)
    monkeypatch.setattr(haptic_gym, "ENV_IDS", grown)
    rebuilt = runpy.run_path(protocol.__file__)["PROTOCOLS"]
    assert {name: p.env_ids for name, p in rebuilt.items()} == before


@pytest.mark.parametrize(("name", "env_id", "tags"), [
    ("wall-contact", None, ("paper",)),
    ("fresh", "HapticGym/WallContact-v0", ("paper",)),
    ("fresh", None, ()),
])
def test_a_bad_registration_is_refused(name, env_id, tags) -> None:
    with pytest.raises(ValueError, match=r"registered already|at least one tag"):
        register_scenario(name, *tags, env_id=env_id)
