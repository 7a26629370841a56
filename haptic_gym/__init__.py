"""haptic-gym: a benchmark of controllers that keep haptic interaction stable.

Importing the package registers the Gymnasium ids (:data:`ENV_IDS`)::

    import gymnasium as gym
    import haptic_gym  # noqa: F401

    env = gym.make("HapticGym/WallContact-v0")
    envs = gym.make_vec("HapticGym/Randomized-v0", num_envs=64)
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

from gymnasium.envs.registration import register, registry


def _use_a_numba_cache_of_this_source() -> None:
    """Point numba's on-disk cache at a directory named by a hash of the package's source.

    numba checks a cached function against its own file only: a law edited in
    ``passivity.py`` would leave the tick cached from ``servo.py`` running the old law. One
    directory per version of the whole source cannot go stale; older ones are removed. An
    explicit ``NUMBA_CACHE_DIR`` is left alone.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    package = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    root = package / "__pycache__"
    target = root / f"numba-{digest.hexdigest()[:16]}"
    try:
        target.mkdir(parents=True, exist_ok=True)
        for old in root.glob("numba-*"):
            if old != target:
                shutil.rmtree(old, ignore_errors=True)
    except OSError:  # a read-only install: numba's own fallback locations apply
        return
    import numba

    numba.config.CACHE_DIR = str(target)


_use_a_numba_cache_of_this_source()

__version__ = "0.1.0"

#: Registered ids and the scenario each runs.
ENV_IDS: dict[str, dict[str, object]] = {
    "HapticGym/WallContact-v0": {"scenario": "wall-contact"},
    "HapticGym/ActiveWall-v0": {"scenario": "active-wall"},
    "HapticGym/Resetting-v0": {"scenario": "resetting"},
    "HapticGym/ActiveDisplay-v0": {"scenario": "active-display"},
    "HapticGym/Randomized-v0": {"scenario": "randomized"},
}

for _env_id, _kwargs in ENV_IDS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point="haptic_gym.envs.haptic_env:HapticEnv",
            vector_entry_point="haptic_gym.envs.vector:HapticVectorEnv",
            kwargs=dict(_kwargs),
        )

__all__ = ["ENV_IDS", "__version__"]
