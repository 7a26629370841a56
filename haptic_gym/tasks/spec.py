"""What a task is: one record (:class:`TaskSpec`) that registration, the envs, the command
lines, training and scoring read, so that none of them names a task's ids.

A task is a plug-in (dm_control's suite domains, gymnax's environment families): a package that
declares one :class:`TaskSpec` and hands it to :func:`haptic_gym.tasks.register_task`. The spec
holds the task's ids and how each registers, its options record (the env options, declared
once: :mod:`haptic_gym.tasks.options`), its batched core (the one implementation under its
single and vector envs, :mod:`haptic_gym.envs.base`), its reward table, its ``info`` keys, its
episode metrics, the options of its validation episodes and its scoring (protocols, cards,
leaderboards). The heavier parts are named by entry point (``"module:attribute"``) and loaded
when first used, so declaring a task imports nothing above it.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from haptic_gym.tasks.options import option_defaults

__all__ = ["StepOutputs", "TaskSpec", "load_entry_point", "same_options"]


class StepOutputs(NamedTuple):
    """One step's outputs: arrays ``(num_envs,)`` for a batch (Python values for one env's
    row).

    Attributes:
        rewards: the rewards.
        terminated: whether the episode ended unstable (bool).
        truncated: whether the episode ran out of time (bool).
        info: ``{key: value}`` for the task's ``info_keys``.
    """

    rewards: Any
    terminated: Any
    truncated: Any
    info: dict[str, Any]


def load_entry_point(entry_point: str) -> Any:
    """The object an entry point ``"package.module:attribute"`` names.

    Raises:
        ValueError: on a string that is not of that form, or names nothing.
    """
    module, sep, attribute = entry_point.partition(":")
    if not sep or not module or not attribute:
        raise ValueError(f"an entry point is 'module:attribute', got {entry_point!r}")
    try:
        return getattr(importlib.import_module(module), attribute)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"entry point {entry_point!r} names nothing: {exc}") from None


def same_options(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The validation episodes' options of a task without splits: the training ones."""
    return dict(env_kwargs)


@dataclass(frozen=True)
class TaskSpec:
    """One task, declared once.

    Attributes:
        name: the task's name (``"contact"``, ``"teleop"``), unique among the registered.
        summary: one line on what it is, for ``python -m haptic_gym``.
        env_ids: every Gymnasium id of the task and the options it registers with
            (``{"HapticGym/WallContact-v0": {"scenario": "wall-contact"}}``).
        options: the options record, a frozen dataclass whose fields are the envs' options
            (:mod:`haptic_gym.tasks.options`); it validates them, and the single and vector
            constructors, the env pages' options table and ``python -m haptic_gym`` derive
            from its fields.
        core: entry point of the batched core class, ``core(num_envs, options)``
            (:class:`haptic_gym.envs.base.BatchedCore`).
        env: entry point of the single env (a :class:`haptic_gym.envs.base.TaskEnv`).
        vector_env: entry point of the native vector env (a
            :class:`haptic_gym.envs.base.TaskVectorEnv`).
        reward_table: the reward's terms (:class:`haptic_gym.tasks.reward.RewardTerm`), in the
            order they are summed.
        info_keys: the keys of every step's ``info``.
        episode_metrics: entry point of the function that turns one logged episode into its
            physical metrics, or ``None``.
        scoring: entry point of the task's scoring (:class:`haptic_gym.score.tasks.Scoring`:
            its protocols, cards and leaderboard), or ``None`` for a task nothing scores.
        validation_options: ``f(env_id, env_kwargs) -> env_kwargs``: the options of the
            validation episodes a training run selects its checkpoint on (the ``validation``
            split where the task has splits); the same options by default.
    """

    name: str
    summary: str
    env_ids: Mapping[str, Mapping[str, Any]]
    options: type
    core: str
    env: str
    vector_env: str
    reward_table: tuple[Any, ...]
    info_keys: tuple[str, ...]
    episode_metrics: str | None = None
    scoring: str | None = None
    validation_options: Callable[[str, Mapping[str, Any]], dict[str, Any]] = field(
        default=same_options, compare=False)

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ValueError(f"a task's name is a non-empty string, got {self.name!r}")
        if not self.env_ids:
            raise ValueError(f"task {self.name!r} declares no env id")
        if not dataclasses.is_dataclass(self.options):
            raise ValueError(f"task {self.name!r}: options must be a dataclass, "
                             f"got {self.options!r}")
        known = {f.name for f in dataclasses.fields(self.options)}
        for env_id, kwargs in self.env_ids.items():
            unknown = sorted(set(kwargs) - known)
            if unknown:
                raise ValueError(f"task {self.name!r}: {env_id} registers with unknown "
                                 f"option(s) {', '.join(unknown)}")
        names = [term.name for term in self.reward_table]
        missing = [name for name in names if name not in self.info_keys]
        if len(set(names)) != len(names) or missing:
            raise ValueError(f"task {self.name!r}: reward terms must be unique and each an "
                             f"info key; missing from info_keys: {missing}")

    @property
    def option_names(self) -> tuple[str, ...]:
        """The envs' options, in the record's order."""
        return tuple(f.name for f in dataclasses.fields(self.options))

    @property
    def default_options(self) -> dict[str, Any]:
        """Each option's default."""
        return option_defaults(self.options)

    @property
    def default_action_repeat(self) -> int:
        """The servo ticks a step holds its action for when the options do not say: the
        task's decision period in servo periods."""
        return int(self.default_options.get("action_repeat", 1))

    def load(self, part: str) -> Any:
        """One of the parts named by entry point (``"core"``, ``"env"``, ``"vector_env"``,
        ``"episode_metrics"``, ``"scoring"``), loaded.

        Raises:
            ValueError: when the task has no such part.
        """
        entry_point = getattr(self, part, None)
        if part not in ("core", "env", "vector_env", "episode_metrics", "scoring") or \
                entry_point is None:
            raise ValueError(f"task {self.name!r} has no {part!r}")
        return load_entry_point(entry_point)
