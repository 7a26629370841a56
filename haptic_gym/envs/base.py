"""One single env and one native vector env over a task's batched core, for every task.

A task's core (:class:`BatchedCore`, named by its :class:`~haptic_gym.tasks.spec.TaskSpec`)
holds ``num_envs`` episodes as rows: it resets rows, steps every row with one action each,
observes, and reports each row's reward, end flags and ``info``. :class:`TaskEnv` is the core
with one row, :class:`TaskVectorEnv` the core with ``num_envs`` rows and each of Gymnasium's
autoreset modes; both take exactly the task's options record's fields
(:mod:`haptic_gym.tasks.options`). A task's env classes are these with its spec (``task =
SPEC``), and add only what is the task's own (the contact env's scope, a log's reader).
"""

from __future__ import annotations

import inspect
import math
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from haptic_gym import checks
from haptic_gym.tasks.options import make_options, options_doc, options_signature
from haptic_gym.tasks.spec import StepOutputs, TaskSpec

__all__ = ["BatchedCore", "StepOutputs", "TaskEnv", "TaskVectorEnv", "autoreset_mode_of",
           "validate_action", "validate_single_action"]


class BatchedCore(Protocol):
    """What a task's batched core does: ``num_envs`` episodes as rows, built as
    ``core(num_envs, options)``.

    Attributes:
        num_envs: the rows.
        servo_dt: the servo period [s].
        scenarios: each row's current scenario.
        tick_log: ``None``, or a list the core appends each step's servo records to.
    """

    num_envs: int
    servo_dt: float
    scenarios: list
    tick_log: list | None

    def reset_envs(self, index: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Start a new episode in each row of ``index``, drawn with its own generator."""

    def observed(self, row: int | None = None) -> np.ndarray:
        """A copy of every row's observation ``(num_envs, obs_dim)`` (one row's with ``row``)."""

    def advance(self, actions: np.ndarray) -> None:
        """Step every row with its (validated) action."""

    def step(self, actions: np.ndarray) -> StepOutputs:
        """:meth:`advance`, and the step's outputs as arrays the caller owns."""

    def row_outputs(self, row: int) -> tuple[float, bool, bool, dict[str, Any]]:
        """The last step's reward, flags and ``info`` of one row, as Python values."""


def validate_action(action: Any, shape: tuple[int, ...], clip: bool = True) -> np.ndarray:
    """The action as a float array of ``shape``, clipped to [-1, 1] unless ``clip`` is false
    (the core clips it itself).

    Raises:
        ValueError: on the wrong number of elements, or NaN or infinite entries.
    """
    a = np.asarray(action, dtype=float)
    if a.size != math.prod(shape):
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    a = a.reshape(shape)
    # One sum is finite only if every entry is (or, rarely, finite entries overflow it).
    if not math.isfinite(a.sum()) and not np.isfinite(a).all():
        raise ValueError(f"action must be finite, got {action!r}")
    return np.minimum(np.maximum(a, -1.0), 1.0) if clip else a


def validate_single_action(action: Any, clip: bool = True) -> float:
    """:func:`validate_action` of a one-element action, as a Python float.

    Raises:
        ValueError: as :func:`validate_action`.
    """
    if type(action) is np.ndarray and action.shape == (1,):
        value = float(action[0])
        if not math.isfinite(value):
            raise ValueError(f"action must be finite, got {action!r}")
        if not clip:
            return value
        return -1.0 if value < -1.0 else (1.0 if value > 1.0 else value)
    return float(validate_action(action, (1,), clip=clip)[0])


def autoreset_mode_of(value: AutoresetMode | str) -> AutoresetMode:
    """``value`` as one of Gymnasium's autoreset modes: the enum, its value (``"NextStep"``)
    or its name in any case, with ``_`` or ``-`` (``"NEXT_STEP"``, ``"next_step"``,
    ``"next-step"``).

    Raises:
        ValueError: naming the modes, on anything else.
    """
    if isinstance(value, AutoresetMode):
        return value
    if isinstance(value, str):
        for mode in AutoresetMode:
            if value in (mode.value, mode.name) or \
                    value.upper().replace("-", "_") == mode.name:
                return mode
    raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]} "
                     f"(or their names, {[m.name for m in AutoresetMode]}), got {value!r}")


_KEYWORD = inspect.Parameter.KEYWORD_ONLY
#: Where an env class's docstring takes its task's options (its Arguments section).
OPTIONS_PLACEHOLDER = "{options}"


def _fill_arguments(cls: type) -> None:
    """Write the task's options into the class docstring where it says
    :data:`OPTIONS_PLACEHOLDER` (on a line of its own): the options record is the one place
    they are declared."""
    doc = cls.__doc__ or ""
    for line in doc.splitlines():
        if line.strip() == OPTIONS_PLACEHOLDER:
            indent = line[: len(line) - len(line.lstrip())]
            cls.__doc__ = doc.replace(line, options_doc(cls.task.options, indent), 1)
            return


class TaskEnv(gym.Env):
    """The single env of a task: its core with one row. A subclass sets ``task``; its
    constructor takes ``render_mode`` and the task's options (:attr:`TaskSpec.options`).

    Raises:
        ValueError: on an unknown or out-of-range option, or a ``render_mode`` the class's
            metadata does not list; at ``step``, a NaN, infinite or misshaped action.
        RuntimeError: on ``step`` before ``reset`` or after the episode ended.
    """

    #: The task this env runs (set by each task's env class).
    task: ClassVar[TaskSpec]
    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "task" in cls.__dict__:
            _fill_arguments(cls)
            cls.__signature__ = options_signature(  # type: ignore[attr-defined]
                cls.task.options, after=[inspect.Parameter("render_mode", _KEYWORD,
                                                           default=None)])

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} "
                             f"or None, got {render_mode!r}")
        self.options = make_options(self.task.options, options, f"{type(self).__name__}")
        self.render_mode = render_mode
        self.core: Any = self.task.load("core")(1, self.options)
        self.observation_space = self.options.observation_space
        self.action_space = self.options.action_space
        self.feature_names = self.options.feature_names
        self._clip_actions = self.options.clips_actions
        self._action_shape = (1, *self.action_space.shape)
        self._single_action = self.action_space.shape == (1,)
        self._episode_over = True  # until the first reset

    @property
    def servo_dt(self) -> float:
        """Servo period [s]."""
        return self.core.servo_dt

    @property
    def scenario(self) -> Any:
        """The scenario of the current episode."""
        return self.core.scenarios[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.core.reset_envs(np.array([0]), [self.np_random])
        self._episode_over = False
        if self.core.tick_log is not None:
            self.core.tick_log.clear()
        self._on_reset()
        return self.core.observed(0), {}

    def _on_reset(self) -> None:
        """A subclass's own work after each reset (nothing here)."""

    def _after_step(self) -> None:
        """A subclass's own work after each step (nothing here)."""

    def step(self, action):
        if self._episode_over:
            raise RuntimeError("the episode has ended: call reset() before step()")
        core = self.core
        if self._single_action:
            core.advance(validate_single_action(action, self._clip_actions))
        else:
            core.advance(validate_action(action, self._action_shape, clip=self._clip_actions))
        reward, terminated, truncated, info = core.row_outputs(0)
        self._episode_over = terminated or truncated
        self._after_step()
        return core.observed(0), reward, terminated, truncated, info

    def log_ticks(self, enabled: bool = True) -> None:
        """Start (or stop) keeping every servo tick's record of the episode (the core's
        ``tick_log``, cleared at each reset)."""
        self.core.tick_log = [] if enabled else None


class TaskVectorEnv(VectorEnv):
    """The native vector env of a task: its core with ``num_envs`` rows, with each of
    Gymnasium's three autoreset modes, step for step what ``SyncVectorEnv`` of the single env
    does in the same mode (``tests/test_envs_vector_autoreset.py``):

    - ``NEXT_STEP`` (default, Gymnasium's; what its vector wrappers, e.g.
      ``RecordEpisodeStatistics`` and ``NormalizeObservation``, need): a finished env is reset
      on the next step, which ignores its action and returns the new episode's first
      observation, reward 0, neither flag and no info (its masks False).
    - ``SAME_STEP`` (what SB3 needs; :mod:`haptic_gym.envs.sb3` asks for it): a finished env
      is reset inside the step that finished it; its last observation and info are in
      ``infos["final_obs"]`` and ``infos["final_info"]`` (masks ``_final_obs``,
      ``_final_info``), and its ``_key`` masks at the top level are False (the values stay:
      they are the step's, as in ``final_info``).
    - ``DISABLED``: call ``reset(options={"reset_mask": mask})`` yourself.

    Env ``i`` seeded with ``seed + i`` follows exactly the trajectory of a single env seeded
    with ``seed + i``. A subclass sets ``task``; its constructor takes ``num_envs``,
    ``autoreset_mode``, ``render_mode`` (``None`` only) and the task's options.

    Raises:
        ValueError: on an unknown or out-of-range option, a ``num_envs`` below 1,
            ``render_mode`` or an unknown ``autoreset_mode``; at ``reset`` a ``reset_mask`` of
            the wrong shape or the wrong number of seeds; at ``step`` a NaN, infinite or
            misshaped action.
        RuntimeError: on ``step`` before ``reset``, or (autoreset ``DISABLED``) with ended envs
            not reset.
    """

    task: ClassVar[TaskSpec]
    #: The keys of a step's ``info`` (each an array over the envs): the task's.
    info_keys: ClassVar[tuple[str, ...]] = ()
    metadata: ClassVar[dict[str, Any]] = {"render_modes": [],
                                          "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "task" in cls.__dict__:
            cls.info_keys = cls.task.info_keys
            cls.__signature__ = options_signature(  # type: ignore[attr-defined]
                cls.task.options,
                before=[inspect.Parameter("num_envs", inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                          default=1, annotation=int)],
                after=[inspect.Parameter("autoreset_mode", _KEYWORD,
                                         default=AutoresetMode.NEXT_STEP),
                       inspect.Parameter("render_mode", _KEYWORD, default=None)])

    def __init__(self, num_envs: int = 1,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, **options: Any) -> None:
        checks.whole("num_envs", num_envs, 1)
        if render_mode is not None:
            raise ValueError("the vector env does not render; use the single env's rgb_array")
        mode = autoreset_mode_of(autoreset_mode)
        self.options = make_options(self.task.options, options, f"{type(self).__name__}")
        self.core: Any = self.task.load("core")(num_envs, self.options)
        self.feature_names = self.options.feature_names
        observation_space, action_space = self.options.observation_space, \
            self.options.action_space
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.num_envs = num_envs
        self.single_observation_space = observation_space
        self.single_action_space = action_space
        self.observation_space = batch_space(observation_space, num_envs)
        self.action_space = batch_space(action_space, num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._needs_reset = np.ones(num_envs, dtype=bool)
        self._every = np.ones(num_envs, dtype=bool)  # the info masks: shared, read-only
        self._every.flags.writeable = False
        self.render_mode = None
        # One action per env arrives as (num_envs,); several as (num_envs, width).
        self._action_shape: tuple[int, ...] = ((num_envs,) if action_space.shape == (1,)
                                               else (num_envs, *action_space.shape))

    @property
    def servo_dt(self) -> float:
        """Servo period [s]."""
        return self.core.servo_dt

    def log_ticks(self, enabled: bool = True) -> None:
        """Start (or stop) keeping every row's servo records (the core's ``tick_log``); meant
        for one episode per row (autoreset ``DISABLED``)."""
        self.core.tick_log = [] if enabled else None

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        mask = np.ones(self.num_envs, dtype=bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask must have shape ({self.num_envs},)")
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"give one seed per env ({self.num_envs}), got {len(seeds)}")
        if self._rngs is None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        else:
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i] = seeding.np_random(s)[0]
        index = np.nonzero(mask)[0]
        self.core.reset_envs(index, [self._rngs[i] for i in index])
        self._needs_reset[index] = False
        return self.core.observed(), {}

    def step(self, actions):
        if self._rngs is None:
            raise RuntimeError("call reset() before step()")
        a = validate_action(actions, self._action_shape, clip=False)  # the core clips (or not)
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._needs_reset.any():
            raise RuntimeError("some envs ended and were not reset (autoreset DISABLED): call "
                               "reset(options={'reset_mask': mask}) first")
        core = self.core
        outputs = core.step(a)
        rewards, terminated, truncated = outputs.rewards, outputs.terminated, outputs.truncated
        # Which rows report this step's info (Gymnasium's `_key` masks): every row, but a row
        # that is reset in this step reports its reset's info instead, which is empty.
        reporting = self._every
        if mode == AutoresetMode.NEXT_STEP and self._needs_reset.any():
            # The rows that ended on the last step start their next episode now, as
            # SyncVectorEnv does: their step is discarded (reward 0, neither flag), the new
            # episode's first observation is returned.
            index = np.nonzero(self._needs_reset)[0]
            core.reset_envs(index, [self._rngs[i] for i in index])
            rewards[index] = 0.0
            terminated, truncated = terminated.copy(), truncated.copy()
            terminated[index] = truncated[index] = False
            reporting = ~self._needs_reset
        done = terminated | truncated
        if mode == AutoresetMode.SAME_STEP and done.any():
            reporting = ~done
        infos: dict[str, Any] = {}
        if reporting.any():
            for key, value in outputs.info.items():
                infos[key] = value
                infos["_" + key] = reporting
        obs = core.observed()
        if mode == AutoresetMode.NEXT_STEP:
            self._needs_reset = done.copy()
        elif mode == AutoresetMode.DISABLED:
            self._needs_reset |= done
        elif done.any():
            # The finished rows' last observation and info, then their next episode.
            index = np.nonzero(done)[0]
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in index:
                final_obs[i] = obs[i].copy()
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            final_info: dict[str, Any] = {}
            for key, value in outputs.info.items():
                final_info[key] = value.copy()
                final_info["_" + key] = done.copy()
            infos["final_info"] = final_info
            infos["_final_info"] = done.copy()
            core.reset_envs(index, [self._rngs[i] for i in index])
            obs = core.observed()
        return obs, rewards, terminated.copy(), truncated, infos
