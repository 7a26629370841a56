"""Saved agents: moved to :mod:`haptic_gym.controllers.saved_agent` (the library loads them, so that
``python -m haptic_gym.score`` can score an SB3 run from a wheel); imported here for the tools."""

from haptic_gym.controllers.saved_agent import (
    ALGOS,
    AgentLoadError,
    SavedAgent,
    algo_class,
    load_agent,
    save_normalization,
)

__all__ = ["ALGOS", "AgentLoadError", "SavedAgent", "algo_class", "load_agent",
           "save_normalization"]
