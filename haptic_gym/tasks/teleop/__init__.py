"""The teleoperation task: a hand moves a master device whose motion a remote slave follows
across a delayed channel into a stiff wall; the agent damps at both ports.

Its parts: the scenarios, reward and observation (:mod:`haptic_gym.tasks.teleop.task`), the two-port
physics (:mod:`haptic_gym.sim.teleop`), the options record
(:class:`~haptic_gym.tasks.teleop.options.TeleopOptions`), the batched core
(:class:`haptic_gym.tasks.teleop.core.TeleopCore`) and the protocol ``v3``
(:mod:`haptic_gym.score.teleop`). :data:`SPEC` declares them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from haptic_gym.tasks.spec import TaskSpec
from haptic_gym.tasks.teleop.options import TeleopOptions
from haptic_gym.tasks.teleop.task import TELEOP_INFO_KEYS, TELEOP_REWARD_TABLE, TELEOP_SCENARIOS

__all__ = ["ENV_IDS", "SPEC", "validation_options"]

#: The task's ids and the options each registers with: each scenario's ``-v0`` id (frozen) and
#: its ``-v1`` id (``task_version=1``: bounded costs).
ENV_IDS: dict[str, dict[str, Any]] = {
    **{env_id: {"scenario": name} for name, (_, env_id) in TELEOP_SCENARIOS.items()},
    **{env_id.replace("-v0", "-v1"): {"scenario": name, "task_version": 1}
       for name, (_, env_id) in TELEOP_SCENARIOS.items()}}


def validation_options(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The options of an id's validation episodes: the randomised mix draws its hands in the
    ``validation`` split; the fixed contact has one episode, which validation replays."""
    randomized = ENV_IDS[env_id]["scenario"] == "randomized"
    return {**env_kwargs, **({"split": "validation"} if randomized else {})}


#: The teleoperation task.
SPEC = TaskSpec(
    name="teleop",
    summary="delayed bilateral teleoperation: a dissipator at both ports of a master and slave",
    env_ids=ENV_IDS,
    options=TeleopOptions,
    core="haptic_gym.tasks.teleop.core:TeleopCore",
    env="haptic_gym.envs.teleop:TeleopEnv",
    vector_env="haptic_gym.envs.teleop:TeleopVectorEnv",
    reward_table=TELEOP_REWARD_TABLE,
    info_keys=TELEOP_INFO_KEYS,
    episode_metrics="haptic_gym.tasks.teleop.task:episode_metrics",
    scoring="haptic_gym.score.teleop:SCORING",
    validation_options=validation_options,
)
