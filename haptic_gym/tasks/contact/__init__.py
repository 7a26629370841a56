"""The contact task: a hand pushes a flexible haptic device into a stiff virtual environment
rendered by a sampled-data loop (the paper's one-port setting), the agent a series PC.

Its parts: the scenarios and their ids (:mod:`haptic_gym.tasks.contact.scenarios`), the hands'
splits
(:mod:`haptic_gym.tasks.contact.splits`), the observation, reward and termination
(:mod:`haptic_gym.tasks.contact.task`),
the options record (:class:`~haptic_gym.tasks.contact.options.EnvConfig`), the batched core
(:class:`haptic_gym.tasks.contact.core.HapticCore`), the episode metrics
(:mod:`haptic_gym.tasks.contact.metrics`)
and the protocols ``v1`` and ``v2`` (:mod:`haptic_gym.score`). :data:`SPEC` declares them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from haptic_gym.tasks.contact.options import EnvConfig
from haptic_gym.tasks.contact.scenarios import ENV_IDS
from haptic_gym.tasks.contact.task import INFO_KEYS, REWARD_TABLE
from haptic_gym.tasks.spec import TaskSpec

__all__ = ["SPEC", "validation_options"]


def validation_options(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The options of an id's validation episodes: the ``validation`` hand split, carved from
    the training distribution (:data:`haptic_gym.tasks.contact.splits.SPLITS`); a preset draws its
    hands
    there. The held-out ``test`` split is never seen in training or selection."""
    extra: dict[str, Any] = {"split": "validation"}
    if ENV_IDS[env_id]["scenario"] != "randomized":
        extra["randomize_hand"] = True
    return {**env_kwargs, **extra}


#: The contact task.
SPEC = TaskSpec(
    name="contact",
    summary="the paper's one-port wall contact: a series PC on a flexible PHANToM",
    env_ids=ENV_IDS,
    options=EnvConfig,
    core="haptic_gym.tasks.contact.core:HapticCore",
    env="haptic_gym.envs.haptic_env:HapticEnv",
    vector_env="haptic_gym.envs.vector:HapticVectorEnv",
    reward_table=REWARD_TABLE,
    info_keys=INFO_KEYS,
    episode_metrics="haptic_gym.tasks.contact.metrics:episode_metrics",
    scoring="haptic_gym.score.running:SCORING",
    validation_options=validation_options,
)
