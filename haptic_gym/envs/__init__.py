"""Gymnasium environments of the haptic contact task (single, native vector, SB3 adapter)."""

from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.envs.vector import HapticVectorEnv

__all__ = ["HapticEnv", "HapticVectorEnv"]
