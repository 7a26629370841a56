"""The package as a user installs it: ``pip install .`` (not editable), outside the repository.

The wheel carries ``haptic_gym`` alone (the repository's tools live in ``baselines/`` and
``agents/``). In a fresh virtual environment (it sees the dependencies the running interpreter
sees, so nothing is downloaded but the build backend) the installed copy, not the repository's, is
imported from a directory outside the repository; every registered id is made, single and
vector, and run for one episode; a score card is made; and the package's numba cache is its own
install's.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

import haptic_gym

REPO = Path(__file__).resolve().parents[1]

_SCRIPT = textwrap.dedent("""
    import json, sys
    import gymnasium as gym
    import numpy as np
    import haptic_gym
    from haptic_gym import _compile_cache

    out = {"file": haptic_gym.__file__, "cache": str(_compile_cache.cache_root()),
           "ids": {}}
    # The shipped references travel with the package (the v2 card reads them).
    from haptic_gym.score import get_protocol, running
    out["references"] = running.load_references(get_protocol("v2")) is not None
    for env_id in haptic_gym.ENV_IDS:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=0)
        steps, done = 0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
            steps, done = steps + 1, terminated or truncated
        vec = gym.make_vec(env_id, num_envs=2)
        vec_obs, _ = vec.reset(seed=0)
        vec_obs, *_ = vec.step(np.zeros((2, 1), dtype=np.float32))
        out["ids"][env_id] = {"steps": steps, "finite": bool(np.all(np.isfinite(obs))),
                              "vector_shape": list(vec_obs.shape)}
    # The score card is the library's own command: it runs from the wheel alone.
    from haptic_gym.score import ScoreProtocol, score
    tiny = ScoreProtocol("tiny", ("HapticGym/WallContact-v0",), 1, tuning_episodes=1,
                         bootstrap_reps=100)
    out["score"] = score("baseline:zero", tiny)["normalized_score"][0]
    print("RESULT " + json.dumps(out))
""")


def test_a_non_editable_install_outside_the_repository_makes_and_runs_every_id(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    # What a source distribution holds: the package, its metadata and the readme it names.
    shutil.copytree(REPO / "haptic_gym", source / "haptic_gym",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / name, source / name)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    # The dependencies are those the running interpreter sees: its own site directories
    # (a virtual environment's, with its base's where it includes them), added after the new
    # environment's own. ``--system-site-packages`` would give the base interpreter's, which
    # inside a virtual environment are not the ones installed.
    purelib = subprocess.run([str(python), "-c", "import sysconfig; "
                              "print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    seen = [*site.getsitepackages(), site.getusersitepackages()]
    Path(purelib, "_running_interpreter.pth").write_text("".join(
        f"import site; site.addsitedir({path!r})\n" for path in seen if Path(path).is_dir()))
    # The wheel is built by the running interpreter's pip (its build backend in isolation, as
    # a user's `pip install .` builds it), then installed into the new environment.
    wheels = tmp_path / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
                            "--wheel-dir", str(wheels), str(source)],
                           capture_output=True, text=True, cwd=tmp_path)
    assert build.returncode == 0, build.stderr[-3000:]
    install = subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--quiet",
                              *map(str, wheels.glob("haptic_gym-*.whl"))],
                             capture_output=True, text=True, cwd=tmp_path)
    assert install.returncode == 0, install.stderr[-3000:]
    shutil.rmtree(source)  # nothing may come from the copy it was built from
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    env = {key: value for key, value in os.environ.items()
           if key not in ("PYTHONPATH", "NUMBA_CACHE_DIR", "HAPTIC_GYM_PC_LAWS")}
    run = subprocess.run([str(python), "-c", _SCRIPT], capture_output=True, text=True,
                         cwd=outside, env=env)
    assert run.returncode == 0, run.stderr[-4000:]
    line = next(line for line in run.stdout.splitlines() if line.startswith("RESULT "))
    out = json.loads(line.removeprefix("RESULT "))
    installed = Path(out["file"]).resolve()
    assert venv.resolve() in installed.parents, installed
    assert REPO not in installed.parents
    assert venv.resolve() in Path(out["cache"]).resolve().parents
    assert set(out["ids"]) == set(haptic_gym.ENV_IDS)
    assert np.isfinite(out["score"])
    assert out["references"]
    for env_id, result in out["ids"].items():
        assert result["steps"] > 0 and result["finite"], env_id
        assert result["vector_shape"][0] == 2, env_id
