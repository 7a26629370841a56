"""The PC laws: the registry (:mod:`haptic_gym.sim.laws.registry`) and the built-in laws
(:mod:`haptic_gym.sim.laws.builtin`), registered when this package is imported, before any
plugin (the registry's docstring says how a plugin names its module). The registry's names are
this package's.
"""

from haptic_gym.sim.laws import (
    builtin,  # noqa: F401  (registers the built-in laws, in order)
    registry,
)
from haptic_gym.sim.laws.registry import *  # noqa: F403  (the registry's names, re-exported)

__all__ = list(registry.__all__)
