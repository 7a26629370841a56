"""A law added from the template in a module outside the package runs everywhere a built-in does.

The guide (``docs/adding_a_law.md``) says a law is declared once. This test holds it to that: the
template (``docs/law_template.py``) is copied into a temporary module, named in
``HAPTIC_GYM_PC_LAWS`` for a fresh process (with its own numba cache, so nothing compiled for the
built-ins alone is reused), and in that process the law is registered, rolled out, run in the env
and as a baseline policy, and printed in the tables; the registry refuses a late registration.
The registry's own rules are tested in process.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from haptic_gym.sim.laws import (
    LawParameter,
    PCLaw,
    law,
    pc_code,
    pc_laws,
    pc_names,
    register_pc_law,
)

REPO = Path(__file__).resolve().parents[1]
TEMPLATE = REPO / "docs" / "law_template.py"

_SCRIPT = textwrap.dedent("""
    import json, subprocess, sys
    import gymnasium as gym
    import numpy as np
    from gymnasium.utils.env_checker import check_env

    import haptic_gym
    from haptic_gym.sim.laws import LawParameter, PCLaw, law, pc_code, pc_names, register_pc_law
    from haptic_gym.sim.passivity import pc_zero_threshold
    from haptic_gym.controllers.policies import BaselinePolicy, env_pc_for
    from haptic_gym.tasks.contact.scenarios import make_scenario
    from haptic_gym.tasks.contact.rollout import rollout
    from haptic_gym.sim.records import params_dtype

    out = {"names": list(pc_names()), "code": pc_code("threshold"),
           "field": "threshold_energy" in params_dtype(4).names}
    # The rollout: its PC force is the template's equation on the rollout's own record.
    record = rollout([make_scenario("wall-contact")], "threshold")
    expected = pc_zero_threshold(record["observed_energy"] + 1e-4, record["ve_force"],
                                 record["displacement"])
    out["acts"] = int(np.count_nonzero(record["pc_force"]))
    out["equation"] = bool(np.array_equal(record["pc_force"], expected))
    zero = rollout([make_scenario("wall-contact")], "zero")
    out["differs_from_zero"] = bool(not np.array_equal(zero["pc_force"], record["pc_force"]))
    # The env, as its plug and as a baseline policy through the action.
    env = gym.make("HapticGym/WallContact-v0", pc="threshold")
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample() * 0 - 1)
        total += reward
        done = terminated or truncated
    out["plug_return"] = float(total)
    out["env_pc_for"] = env_pc_for("threshold")
    env = gym.make("HapticGym/WallContact-v0", pc=env_pc_for("threshold"))
    policy = BaselinePolicy("threshold", env)
    obs, _ = env.reset(seed=0)
    total, done, acted = 0.0, False, 0
    while not done:
        action, _ = policy.predict(obs)
        acted += int(action[0] > -1.0)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        done = terminated or truncated
    out["policy_return"], out["policy_acted"] = float(total), acted
    # The tables.
    table = subprocess.run([sys.executable, "-m", "baselines.evaluate", "--scenario",
                            "wall-contact", "--pc", "zero", "threshold", "--seeds", "2",
                            "--no-progress"], capture_output=True, text=True, check=True)
    out["table_rows"] = [line for line in table.stdout.splitlines()
                         if line.startswith("| wall-contact | threshold |")]
    # A late registration is refused.
    try:
        register_pc_law(PCLaw(name="late", summary="", force=law("zero").force))
        out["late"] = "registered"
    except RuntimeError as exc:
        out["late"] = str(exc)
    print("RESULT " + json.dumps(out))
""")


def test_a_law_from_the_template_runs_through_rollout_the_env_and_the_tables(tmp_path):
    shutil.copy(TEMPLATE, tmp_path / "my_threshold_law.py")
    env = dict(os.environ, HAPTIC_GYM_PC_LAWS="my_threshold_law",
               PYTHONPATH=os.pathsep.join([str(tmp_path), str(REPO)]),
               NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    done = subprocess.run([sys.executable, "-c", _SCRIPT], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-4000:]
    line = next(line for line in done.stdout.splitlines() if line.startswith("RESULT "))
    import json

    out = json.loads(line.removeprefix("RESULT "))
    built_in = list(pc_names())
    assert out["names"] == [*built_in, "threshold"]  # plugins after the built-ins
    assert out["code"] == len(built_in) and out["field"]
    assert out["acts"] > 0 and out["equation"] and out["differs_from_zero"]
    assert np.isfinite(out["plug_return"]) and np.isfinite(out["policy_return"])
    assert out["env_pc_for"] == "none" and out["policy_acted"] > 0
    assert len(out["table_rows"]) == 1
    assert "HAPTIC_GYM_PC_LAWS" in out["late"]


def test_the_registry_derives_codes_and_refuses_bad_declarations():
    names = pc_names()
    assert [pc_code(name) for name in names] == list(range(len(names)))
    assert names[0] == "none" and len(set(names)) == len(names)
    fields = [p.field for known in pc_laws() for p in known.parameters]
    assert len(set(fields)) == len(fields)
    with pytest.raises(ValueError, match="unknown pc 'nope'"):
        law("nope")
    zero = law("zero")
    with pytest.raises(ValueError, match="store"):
        PCLaw(name="x", summary="", force=zero.force, store="elsewhere")
    with pytest.raises(ValueError, match="device's or repeated"):
        PCLaw(name="x", summary="", force=zero.force,
              parameters=(LawParameter("max_force", "N", "", lambda config: 1.0),))
    with pytest.raises(ValueError, match="no policy form"):
        PCLaw(name="x", summary="", force=zero.force, store="pc_energy",
              policy_damping=zero.policy_damping)
    with pytest.raises(RuntimeError, match="HAPTIC_GYM_PC_LAWS"):
        register_pc_law(PCLaw(name="late", summary="", force=zero.force))
    # Which laws run only as the plug follows from what each declares.
    for known in pc_laws():
        assert known.plug_only == (known.store is not None or not known.damper)
