"""The native vector env: the same batched core as the single env, ``num_envs`` rows at once."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from haptic_gym import checks
from haptic_gym.envs.config import EnvConfig
from haptic_gym.envs.core import HapticCore
from haptic_gym.envs.haptic_env import validate_action
from haptic_gym.task import DEFAULT_ALPHA_MAX, INFO_KEYS, RewardWeights, decode_outputs

__all__ = ["HapticVectorEnv", "autoreset_mode_of"]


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


class HapticVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~haptic_gym.envs.haptic_env.HapticEnv` stepped as one batch.

    Same arguments, observation, action, reward and info as the single env (see its docstring),
    plus ``num_envs`` and ``autoreset_mode``, each of Gymnasium's three, step for step what
    ``SyncVectorEnv`` of the single env does in the same mode
    (``tests/test_envs_vector_autoreset.py``):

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
    with ``seed + i``.

    Raises:
        ValueError: on an unknown or out-of-range argument (:class:`EnvConfig`), a
            ``num_envs`` below 1, ``render_mode`` or an unknown ``autoreset_mode``; at ``reset``
            a ``reset_mask`` of the wrong shape or the wrong number of seeds; at ``step`` a NaN,
            infinite or misshaped action.
        RuntimeError: on ``step`` before ``reset``, or (autoreset ``DISABLED``) with ended envs
            not reset.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [],
                                          "autoreset_mode": AutoresetMode.NEXT_STEP}
    #: The keys of a step's ``info`` (each an array over the envs).
    info_keys: ClassVar[tuple[str, ...]] = INFO_KEYS

    def __init__(self, num_envs: int = 1, scenario: str = "wall-contact", split: str = "train",
                 randomize_hand: bool = False, pc: str = "none",
                 weights: RewardWeights | dict | None = None, privileged: bool = False,
                 informed: bool = False,
                 history: int = 1, alpha_max: float = DEFAULT_ALPHA_MAX, device: str = "phantom",
                 observer: str = "commanded", action_repeat: int = 1,
                 action_type: str = "damping", computation_delay: float | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None) -> None:
        checks.whole("num_envs", num_envs, 1)
        if render_mode is not None:
            raise ValueError("the vector env does not render; use the single env's rgb_array")
        mode = autoreset_mode_of(autoreset_mode)
        self.env_config = config = EnvConfig(
            scenario=scenario, split=split, randomize_hand=randomize_hand, pc=pc,
            weights=weights, privileged=privileged, informed=informed, history=history,
            alpha_max=alpha_max,
            device=device, observer=observer, action_repeat=action_repeat,
            action_type=action_type, computation_delay=computation_delay)
        self.weights, self.alpha_max = config.weights, config.alpha_max
        self.action_type = action_type
        self.feature_names = config.feature_names
        self._batch(HapticCore(num_envs, config, probe_rng=np.random.default_rng(0)),
                    config.observation_space, config.action_space, mode)

    def _batch(self, core: Any, observation_space: Any, action_space: Any,
               mode: AutoresetMode) -> None:
        """The batch's state: its core (``reset_envs``, ``observed``; stepped by
        :meth:`_advance`), the spaces of one env and of the batch, the autoreset mode, the
        per-env generators and the reset flags. A vector env of another task calls it with its
        own core."""
        num_envs = core.num_envs
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.num_envs = num_envs
        self.core = core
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

    def _advance(self, actions: np.ndarray):
        """Step the core with validated ``actions``; the step's :class:`~haptic_gym.task.
        StepOutputs` (arrays over the envs)."""
        self.core.step(actions)
        return decode_outputs(self.core.outputs.copy())  # one copy; its rows are the outputs

    @property
    def servo_dt(self) -> float:
        """Servo period [s] (one env step)."""
        return self.core.servo_dt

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
        a = validate_action(actions, self._action_shape, clip=False)  # the step clips (or not)
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._needs_reset.any():
            raise RuntimeError("some envs ended and were not reset (autoreset DISABLED): call "
                               "reset(options={'reset_mask': mask}) first")
        core = self.core
        outputs = self._advance(a)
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
