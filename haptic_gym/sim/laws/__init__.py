"""The PC laws: the registry (:mod:`haptic_gym.sim.laws.registry`) and the built-in laws
(:mod:`haptic_gym.sim.laws.builtin`), registered when this package is imported, before any
plugin (the registry's docstring says how a plugin names its module).
"""

from haptic_gym.sim.laws import builtin  # noqa: F401  (registers the built-in laws, in order)
from haptic_gym.sim.laws.registry import (
    STORES,
    LawOption,
    LawParameter,
    LoopConfiguration,
    ObservedSignals,
    PCLaw,
    law,
    law_options,
    pc_code,
    pc_laws,
    pc_names,
    plug_laws,
    register_pc_law,
)

__all__ = [
    "STORES",
    "LawOption",
    "LawParameter",
    "LoopConfiguration",
    "ObservedSignals",
    "PCLaw",
    "law",
    "law_options",
    "pc_code",
    "pc_laws",
    "pc_names",
    "plug_laws",
    "register_pc_law",
]
