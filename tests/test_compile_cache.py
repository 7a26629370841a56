"""numba's cache for this package only: other code's caching untouched, an edited law never
runs from a stale cache, a read-only install works and says where it caches, and two processes
starting cold at once both succeed. Each check runs a fresh interpreter on a copy of the
package (``PYTHONPATH`` puts it before the installed one)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import haptic_gym

PACKAGE = Path(haptic_gym.__file__).resolve().parent

# One env step through the compiled tick, and the zero PC's force on a fixed deficit.
_STEP = textwrap.dedent("""
    import logging, sys
    logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="%(message)s")
    import numpy as np
    import haptic_gym
    from haptic_gym.envs.haptic_env import HapticEnv
    from haptic_gym.sim.passivity import pc_zero_threshold
    env = HapticEnv(scenario="wall-contact", pc="zero")
    env.reset(seed=0)
    total, done = 0.0, False
    while not done:  # the whole contact: the zero PC acts in it
        *_, terminated, truncated, info = env.step(np.array([-1.0], np.float32))
        total, done = total + abs(info["pc_force"]), terminated or truncated
    print("force", float(pc_zero_threshold(-1e-3, 0.0, 1e-4)))
    print("tick", total)
    print("package", haptic_gym.__file__)
""")


# A law's force only: one small cached function compiles, not the tick.
_LAW = textwrap.dedent("""
    import logging, sys
    logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="%(message)s")
    import haptic_gym
    from haptic_gym.sim.passivity import pc_zero_threshold
    print("force", float(pc_zero_threshold(-1e-3, 0.0, 1e-4)))
    print("package", haptic_gym.__file__)
""")


def _copy_package(root: Path, with_cache: bool = False) -> Path:
    """A copy of the package under ``root``; ``with_cache`` copies its compile cache too (the
    same source, so the same cache directory, and the sources' times kept: a warm start)."""
    ignore = None if with_cache else shutil.ignore_patterns("__pycache__")
    shutil.copytree(PACKAGE, root / "haptic_gym", ignore=ignore)
    return root


def _run(root: Path, source: str = _STEP, extra_env: dict | None = None,
         prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR",
                                                             "NUMBA_DISABLE_JIT")}
    env.update(PYTHONPATH=str(root), **(extra_env or {}))
    return subprocess.run([*prefix, sys.executable, "-c", source], capture_output=True,
                          text=True, env=env, cwd=root, timeout=600)


def _ok(out: subprocess.CompletedProcess) -> str:
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Traceback" not in out.stderr, out.stderr[-3000:]
    return out.stdout


def _value(out: str, key: str) -> float:
    """The number a run printed after ``key``."""
    return float(next(line.split()[1] for line in out.splitlines()
                      if line.startswith(key + " ")))


def test_a_users_own_cached_function_is_cached_where_numba_would_put_it(tmp_path) -> None:
    # Importing the package once pointed numba's process-wide CACHE_DIR at its own
    # __pycache__: a user's @njit(cache=True) function landed there too.
    root = _copy_package(tmp_path)
    user = tmp_path / "user_module"
    user.mkdir()
    (user / "mine.py").write_text("import numba\n\n@numba.njit(cache=True)\n"
                                  "def twice(x):\n    return 2.0 * x\n")
    source = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(user)!r})
        import numba
        import haptic_gym
        import mine
        assert mine.twice(3.0) == 6.0
        print("cache_dir", repr(numba.config.CACHE_DIR))
    """)
    out = _ok(_run(root, source))
    assert "cache_dir ''" in out
    assert list((user / "__pycache__").glob("mine.twice-*.nbi"))  # numba's own place for it
    assert not list((root / "haptic_gym").rglob("mine.twice-*"))


def test_an_edited_law_never_runs_from_a_stale_cache(tmp_path) -> None:
    # Warm from the installed package's cache where it has one: only the edit compiles.
    root = _copy_package(tmp_path, with_cache=True)
    first = _ok(_run(root))
    law = root / "haptic_gym" / "sim" / "passivity.py"
    text = law.read_text()
    edited = text.replace("    numerator = -deficit if act else 0.0",
                          "    numerator = -2.0 * deficit if act else 0.0")
    assert edited != text
    law.write_text(edited)
    second = _ok(_run(root))
    # The law itself and the tick compiled in sim/tick.py (which inlines it) both see the edit.
    assert _value(second, "force") == pytest.approx(2.0 * _value(first, "force"))
    assert _value(first, "force") == pytest.approx(10.0)
    assert _value(second, "tick") != _value(first, "tick")


def _read_only(path: Path) -> tuple[str, ...]:
    """A command prefix that runs its command with ``path`` read-only: a read-only bind mount
    in a mount namespace of its own as root (root writes through file modes), file modes
    otherwise."""
    if os.geteuid() != 0:
        for p in [path, *path.rglob("*")]:
            p.chmod(p.stat().st_mode & ~0o222)
        return ()
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) to make a directory read-only for root")
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"unshare -m is not permitted here: {probe.stderr.decode()[:200]}")
    return ("unshare", "-m", "sh", "-c",
            f'mount --bind "{path}" "{path}" && mount -o remount,bind,ro "{path}" && exec "$0" '
            f'"$@"')


def test_a_read_only_install_caches_user_wide_or_compiles_and_says_which(tmp_path) -> None:
    root = _copy_package(tmp_path / "site")
    prefix = _read_only(root)
    user_cache = tmp_path / "cache"
    out = _ok(_run(root, _LAW, extra_env={"XDG_CACHE_HOME": str(user_cache)}, prefix=prefix))
    assert "numba cache in the user-wide cache" in out
    assert str(root / "haptic_gym") in out  # the read-only copy ran
    assert _value(out, "force") == pytest.approx(10.0)
    assert list((user_cache / "haptic-gym").rglob("passivity.*.nbi"))
    assert not (root / "haptic_gym" / "__pycache__").exists()
    # Nothing writable at all: it compiles in a directory of its own, and still computes.
    nowhere = tmp_path / "nowhere"
    nowhere.write_text("")  # a file: no cache directory can be made under it
    out = _ok(_run(root, _LAW, prefix=prefix,
                   extra_env={"XDG_CACHE_HOME": str(nowhere), "HOME": str(nowhere)}))
    assert "a directory of this process's own" in out
    assert _value(out, "force") == pytest.approx(10.0)


def test_two_processes_starting_cold_at_once_both_succeed(tmp_path) -> None:
    root = _copy_package(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(tmp_path / "cold"))
    env.pop("NUMBA_DISABLE_JIT", None)
    procs = [subprocess.Popen([sys.executable, "-c", _STEP], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env, cwd=root)
             for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (stdout, stderr) in zip(procs, outs, strict=True):
        assert p.returncode == 0, stderr[-3000:]
        assert "numba cache inside NUMBA_CACHE_DIR" in stdout
    assert outs[0][0].split("package")[0] == outs[1][0].split("package")[0]  # same numbers
