"""The tasks, each a plug-in: a package that declares one :class:`~haptic_gym.tasks.spec.
TaskSpec` and registers it here (:func:`register_task`). Registration with Gymnasium, ``python
-m haptic_gym``, the score command, training and the pipeline iterate over
:func:`task_specs` and find an id's task with :func:`task_of`; none of them names a task's ids.

The built-in tasks, registered by ``import haptic_gym``: ``contact`` (:mod:`haptic_gym.tasks.
contact`, the paper's one-port wall contact) and ``teleop`` (:mod:`haptic_gym.tasks.teleop`,
delayed bilateral teleoperation). A third is one package and one call::

    from haptic_gym.tasks import register_task
    register_task(MY_SPEC)   # its ids are then gymnasium.make-able, checkable and scoreable
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from haptic_gym.tasks.spec import TaskSpec

# TaskSpec is importable from here too; it is documented in haptic_gym.tasks.spec.
__all__ = ["all_env_ids", "register_task", "task_of", "task_specs", "unregister_task"]

_TASKS: dict[str, TaskSpec] = {}


def register_task(spec: TaskSpec) -> TaskSpec:
    """Register ``spec`` and its Gymnasium ids (each with the spec's single and native
    vector env as entry points and its registration options as kwargs). Registering the same
    spec again does nothing.

    Raises:
        ValueError: when another task has the name, or an id is another task's or is already
            registered with Gymnasium by someone else.
    """
    if not isinstance(spec, TaskSpec):
        raise ValueError(f"register_task takes a TaskSpec, got {spec!r}")
    known = _TASKS.get(spec.name)
    if known is not None:
        if known is spec:
            return spec
        raise ValueError(f"a task named {spec.name!r} is registered already")
    for env_id in spec.env_ids:
        owner = next((t.name for t in _TASKS.values() if env_id in t.env_ids), None)
        if owner is not None:
            raise ValueError(f"{env_id} is task {owner!r}'s already")
        if env_id in registry:
            raise ValueError(f"{env_id} is registered with Gymnasium by someone else")
    for env_id, kwargs in spec.env_ids.items():
        register(id=env_id, entry_point=spec.env, vector_entry_point=spec.vector_env,
                 kwargs=dict(kwargs))
    _TASKS[spec.name] = spec
    return spec


def unregister_task(name: str) -> None:
    """Remove a task and its Gymnasium ids (a test's plug-in task, when it is done).

    Raises:
        ValueError: on a name that is not registered.
    """
    if name not in _TASKS:
        raise ValueError(f"no task named {name!r}; registered: {', '.join(_TASKS)}")
    for env_id in _TASKS.pop(name).env_ids:
        registry.pop(env_id, None)


def task_specs() -> tuple[TaskSpec, ...]:
    """The registered tasks, in registration order."""
    return tuple(_TASKS.values())


def task_of(env_id: str) -> TaskSpec:
    """The task an id belongs to.

    Raises:
        ValueError: on an id no registered task has, naming every id.
    """
    for spec in _TASKS.values():
        if env_id in spec.env_ids:
            return spec
    raise ValueError(f"unknown env id {env_id!r}; choose one of {', '.join(all_env_ids())}")


def all_env_ids() -> tuple[str, ...]:
    """Every registered task's ids, task by task."""
    return tuple(env_id for spec in _TASKS.values() for env_id in spec.env_ids)
