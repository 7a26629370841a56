"""Adapter from the native vector env to stable-baselines3's ``VecEnv`` (needs the train extra).

SB3 expects same-step autoreset: a finished env is reset inside ``step_wait``, its last
observation is ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` says
whether the episode was cut by the time limit rather than ended by instability. The native
vector env in ``SAME_STEP`` mode has exactly these semantics, so the adapter only re-packs.

SB3 wants one ``dict`` per env per step, and building a dict of every ``info`` key for every
env costs more than stepping the simulation. The adapter builds only what SB3 and its
callbacks read: an empty dict for an env whose episode goes on, and, for an env whose episode
ended, its last step's whole ``info`` (every key of the single env's, which ``VecMonitor``,
``EvalCallback`` and the evaluation read) with ``terminal_observation`` and
``TimeLimit.truncated``. ``info_keys`` names keys to copy into every step's dicts as well (a
callback that logs ``cost`` each step, Safety-Gymnasium's convention).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from haptic_gym.envs.vector import HapticVectorEnv

__all__ = ["SB3VecEnv", "make_sb3_vec_env"]


class SB3VecEnv(VecEnv):
    """A :class:`HapticVectorEnv` (``SAME_STEP`` autoreset) seen as an SB3 ``VecEnv``.

    Args:
        venv: the native vector env.
        info_keys: ``info`` keys to copy into every step's dicts (default none: an env's
            dict is empty until its episode ends, then holds its last step's whole ``info``).

    Raises:
        ValueError: when the vector env does not autoreset ``SAME_STEP``, or on an
            ``info_keys`` entry that is not one of its info keys.
        RuntimeError: on ``step_wait`` without ``step_async``.
    """

    def __init__(self, venv: HapticVectorEnv, info_keys: Sequence[str] = ()) -> None:
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("SB3VecEnv needs a HapticVectorEnv with autoreset_mode SAME_STEP")
        known = venv.info_keys
        unknown = [key for key in info_keys if key not in known]
        if unknown:
            raise ValueError(f"info_keys {unknown} are not info keys of this env; choose from "
                             f"{', '.join(known)}")
        self.venv = venv
        #: The info keys every step's dicts carry (an ended episode's dict carries them all).
        self.info_keys = tuple(info_keys)
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed_next: int | list[int | None] | None = None

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs, -1)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async must be called before step_wait")
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if self.info_keys:
            # Each key's values over the batch as Python scalars in one call, not one .item()
            # per env. A finished env's entry is its last step's, as the single env's is.
            # (When every env ended, only the final info holds the step's values.)
            source = infos if self.info_keys[0] in infos else infos["final_info"]
            for key in self.info_keys:
                for info, value in zip(out, source[key].tolist(), strict=True):
                    info[key] = value
        if dones.any():
            final = {key: value.tolist() for key, value in infos["final_info"].items()
                     if not key.startswith("_")}
            for i in np.flatnonzero(dones).tolist():
                info = out[i]
                for key, values in final.items():
                    info[key] = values[i]
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                info["terminal_observation"] = infos["final_obs"][i]
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def make_sb3_vec_env(env_id: str, num_envs: int, seed: int | None = None,
                     info_keys: Sequence[str] = (), **env_kwargs: Any) -> SB3VecEnv:
    """``gym.make_vec(env_id, num_envs)`` through the native vector env, as an SB3 ``VecEnv``
    (``info_keys``: as :class:`SB3VecEnv`)."""
    import gymnasium as gym

    import haptic_gym  # noqa: F401  (registers the ids)

    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
    vec = SB3VecEnv(venv.unwrapped if hasattr(venv, "unwrapped") else venv, info_keys)
    if seed is not None:
        vec.seed(seed)
    return vec
