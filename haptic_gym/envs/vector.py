"""The contact task's native vector env: its batched core with ``num_envs`` rows
(:class:`~haptic_gym.envs.base.TaskVectorEnv`)."""

from __future__ import annotations

from typing import Any

from haptic_gym.envs.base import TaskVectorEnv, autoreset_mode_of
from haptic_gym.tasks.contact import SPEC as CONTACT

__all__ = ["HapticVectorEnv", "autoreset_mode_of"]


class HapticVectorEnv(TaskVectorEnv):
    """``num_envs`` copies of :class:`~haptic_gym.envs.haptic_env.HapticEnv` stepped as one
    batch: the same options, observation, action, reward and info as the single env (see its
    docstring), plus ``num_envs`` and ``autoreset_mode`` (each of Gymnasium's three, as
    :class:`~haptic_gym.envs.base.TaskVectorEnv` says; ``NEXT_STEP`` by default). Env ``i``
    seeded with ``seed + i`` follows exactly the trajectory of a single env seeded with
    ``seed + i``.

    Raises:
        ValueError: as :class:`~haptic_gym.envs.base.TaskVectorEnv`.
        RuntimeError: as :class:`~haptic_gym.envs.base.TaskVectorEnv`.
    """

    task = CONTACT

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        #: The options (:class:`~haptic_gym.tasks.contact.options.EnvConfig`).
        self.env_config = config = self.options
        self.weights, self.alpha_max = config.weights, config.alpha_max
        self.action_type = config.action_type
