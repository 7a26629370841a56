"""haptic-gym: a benchmark of controllers that keep haptic interaction stable.

Importing the package registers the Gymnasium ids (:data:`ENV_IDS`)::

    import gymnasium as gym
    import haptic_gym  # noqa: F401

    env = gym.make("HapticGym/WallContact-v0")
    envs = gym.make_vec("HapticGym/Randomized-v0", num_envs=64)
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from haptic_gym import _compile_cache

# Before any compiled function of the package is defined: its cache is this package's own
# (haptic_gym._compile_cache), and nobody else's is touched.
_compile_cache.install()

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
