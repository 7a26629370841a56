"""haptic-gym: a benchmark of controllers that keep haptic interaction stable.

Importing the package registers every task's Gymnasium ids (:func:`haptic_gym.tasks.
task_specs`; :data:`ENV_IDS` the contact task's, :data:`TELEOP_ENV_IDS` the teleoperation
task's)::

    import gymnasium as gym
    import haptic_gym  # noqa: F401

    env = gym.make("HapticGym/WallContact-v0")
    envs = gym.make_vec("HapticGym/Randomized-v0", num_envs=64)
    teleop = gym.make("HapticGym/Teleop-Randomized-v0")
"""

from __future__ import annotations

from haptic_gym import _compile_cache

# Before any compiled function of the package is defined: its cache is this package's own
# (haptic_gym._compile_cache), and nobody else's is touched.
_compile_cache.install()

__version__ = "0.1.0"

# The built-in tasks, each declared once by its package (after the cache is installed).
from haptic_gym.tasks import register_task  # noqa: E402
from haptic_gym.tasks.contact import SPEC as _CONTACT  # noqa: E402
from haptic_gym.tasks.teleop import SPEC as _TELEOP  # noqa: E402

for _spec in (_CONTACT, _TELEOP):
    register_task(_spec)

#: The contact task's ids and the options each registers with.
ENV_IDS: dict[str, dict[str, object]] = _CONTACT.env_ids  # type: ignore[assignment]
#: The teleoperation task's ids and the options each registers with.
TELEOP_ENV_IDS: dict[str, dict[str, str]] = _TELEOP.env_ids  # type: ignore[assignment]

__all__ = ["ENV_IDS", "TELEOP_ENV_IDS", "__version__"]
