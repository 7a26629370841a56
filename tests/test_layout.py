"""The layout: the library holds the library, the repository's tools live beside it, the old
flat modules and their aliases are gone (the CHANGELOG's migration table names each new home),
and a law's own setting is an option it declares."""

from __future__ import annotations

import importlib
import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The modules of the flat layout before the simulation package (0.1.0.dev).
OLD_MODULES = ("batch", "friction", "kernel", "laws", "params", "passivity", "physics",
               "servo", "virtual_env", "_moved")


def test_the_repository_tools_are_not_in_the_library():
    for module in ("haptic_gym.bench", "haptic_gym.reporting"):
        assert importlib.util.find_spec(module) is None, module
    assert importlib.util.find_spec("tools.bench") is not None


@pytest.mark.parametrize("module", OLD_MODULES)
def test_the_flat_modules_are_gone_and_the_migration_table_names_their_new_home(module):
    assert importlib.util.find_spec(f"haptic_gym.{module}") is None
    if module == "_moved":
        return
    table = (ROOT / "CHANGELOG.md").read_text()
    row = re.search(rf"^\| `haptic_gym\.{module}(\.[A-Za-z_]+)?`[^|]*\| `(haptic_gym\.[a-z_.]+)",
                    table, flags=re.M)
    assert row is not None, f"no migration row for haptic_gym.{module}"
    new_home = row.group(2).rsplit(".", 1)[0] if row.group(1) else row.group(2)
    assert importlib.util.find_spec(new_home) is not None, new_home


@pytest.mark.parametrize(("module", "name"), [("haptic_gym.tasks.contact.task", "SPLITS"),
                                              ("haptic_gym.tasks.contact.task", "check_split"),
                                              ("haptic_gym.tasks.contact.scenarios", "rollout"),
                                              ("haptic_gym.sim.tick", "step"),
                                              ("haptic_gym.sim.plant", "fill"),
                                              ("haptic_gym.sim.passivity", "PC_NAMES")])
def test_the_deprecated_aliases_are_gone(module, name):
    with pytest.raises(AttributeError):
        getattr(importlib.import_module(module), name)


def test_the_env_keeps_only_the_tick_log_names():
    from haptic_gym.envs.haptic_env import HapticEnv

    assert not hasattr(HapticEnv, "record") and not hasattr(HapticEnv, "recording")
    assert callable(HapticEnv.log_ticks) and callable(HapticEnv.logged_rollout)


def test_the_coupling_margins_are_options_of_their_laws():
    from haptic_gym.sim.laws import law, law_options
    from haptic_gym.tasks.contact.rollout import batch_config
    from haptic_gym.tasks.contact.scenarios import make_scenario

    assert [o.name for o in law("coupling").options] == ["colgate_schenkel_margin"]
    assert [o.name for o in law("virtual-coupling").options] == ["virtual_coupling_margin"]
    assert set(law_options()) == {"colgate_schenkel_margin", "virtual_coupling_margin"}
    scenario = make_scenario("wall-contact")
    dt = scenario.timing.servo_dt
    default = batch_config([scenario])
    assert default.law_option("colgate_schenkel_margin") == 1.5
    config = batch_config([scenario], law_options={"colgate_schenkel_margin": 3.0,
                                                   "virtual_coupling_margin": 2.0})
    damping = float(np.asarray(config.law_parameter("colgate_schenkel_damping")).ravel()[0])
    stiffness = float(np.asarray(config.law_parameter("virtual_coupling_stiffness")).ravel()[0])
    assert damping == pytest.approx(3.0 * 5000.0 * dt / 2)
    b = scenario.device.ground_dampings[0]
    assert stiffness == pytest.approx(2 * b / (2.0 * dt))


@pytest.mark.parametrize(("options", "message"), [
    ({"virtual_coupling_margin": 0.5}, "'virtual_coupling_margin' must be finite and >= 1"),
    ({"colgate_schenkel_margin": 0.0}, "'colgate_schenkel_margin' must be finite and > 0"),
    ({"colgate_schenkel_margin": float("nan")}, "'colgate_schenkel_margin' must be finite"),
    ({"colgate_schenkel_margin": "wide"}, "'colgate_schenkel_margin' must be a number"),
    ({"coupling_margin": 1.5}, "unknown law option 'coupling_margin'"),
])
def test_a_bad_law_option_is_refused_by_name(options, message):
    from haptic_gym.tasks.contact.rollout import batch_config
    from haptic_gym.tasks.contact.scenarios import make_scenario

    with pytest.raises(ValueError, match=re.escape(message)):
        batch_config([make_scenario("wall-contact")], law_options=options)
