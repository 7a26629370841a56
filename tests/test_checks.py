"""The validation rules (haptic_gym.checks), each written once, and the layers that share them:
the same bad value gets the same message from the env's configuration and from the loop below."""

from __future__ import annotations

import math

import numpy as np
import pytest

from haptic_gym import checks
from haptic_gym.sim.params import TimingParams
from haptic_gym.sim.plant import kinematic_probe
from haptic_gym.sim.tick import ServoConfig
from haptic_gym.sim.virtual_env import SpringDamperWall
from haptic_gym.tasks.contact.options import EnvConfig


def test_each_rule_accepts_its_range_and_names_what_it_refuses():
    assert checks.choice("observer", "commanded", ("commanded", "delivered")) == "commanded"
    with pytest.raises(ValueError, match="unknown observer 'port'; choose one of commanded, "
                                         "delivered"):
        checks.choice("observer", "port", ("commanded", "delivered"))
    checks.positive("servo_dt", 5e-4, "s")
    checks.positive("max_force", np.array([1.0, 2.0]), "N")
    for bad in (0.0, -1.0, math.nan, math.inf, np.array([1.0, 0.0]), True, "fast"):
        with pytest.raises(ValueError, match=r"servo_dt must be"):
            checks.positive("servo_dt", bad, "s")
    checks.nonnegative("coulomb_friction", 0.0, "N")
    for bad in (-1e-9, math.nan, np.array([0.0, -1.0])):
        with pytest.raises(ValueError, match=r"coulomb_friction must be finite and >= 0 \[N\]"):
            checks.nonnegative("coulomb_friction", bad, "N")
    assert checks.whole("history", np.int64(3), 1) == 3
    for bad in (0, 1.0, 1.5, True, "2", None):
        with pytest.raises(ValueError, match="history must be a whole number >= 1"):
            checks.whole("history", bad, 1)


def test_the_config_and_the_loop_refuse_the_same_value_with_the_same_rule():
    def loop(**kwargs) -> ServoConfig:
        return ServoConfig(plant=kinematic_probe(1e-3), ve=SpringDamperWall(),
                           **{"servo_dt": 1e-3, **kwargs})

    for make in (lambda: EnvConfig(observer="port"), lambda: loop(observer="port")):
        with pytest.raises(ValueError, match="unknown observer 'port'; choose one of"):
            make()
    for make in (lambda: EnvConfig(pc="zer0"), lambda: loop(pc="zer0")):
        with pytest.raises(ValueError, match="unknown pc 'zer0'; choose one of none, zero"):
            make()
    for make in (lambda: TimingParams(servo_dt=-1.0), lambda: loop(servo_dt=-1.0)):
        with pytest.raises(ValueError, match=r"servo_dt must be finite and > 0 \[s\]"):
            make()
    for make in (lambda: TimingParams(delay_steps=-1), lambda: loop(delay_steps=-1)):
        with pytest.raises(ValueError, match="delay_steps must be a whole number >= 0"):
            make()
    with pytest.raises(ValueError, match="action_repeat must be a whole number >= 1"):
        EnvConfig(action_repeat=0)
    with pytest.raises(ValueError, match=r"alpha_max must be finite and > 0 \[N s/m\]"):
        EnvConfig(alpha_max=math.inf)
