"""Saved agents: the run folder layout, loading, and a ``predict()`` that applies the saved
observation normalisation, so an agent plugs into :mod:`haptic_gym.evaluation.episodes` like a
baseline.
Loading a model needs stable-baselines3 (the ``train`` extra).

A run folder (``runs/{env_id}__{algo}__{seed}__{timestamp}/``) holds ``model.zip`` (SB3),
``obs_normalization.npz`` (the running mean and variance of the observation, if normalised)
and ``agent.json`` (algorithm, env id and env kwargs, hyperparameters, timesteps, wall time).
"""

from __future__ import annotations

import contextlib
import json
import sys
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ALGOS", "AgentLoadError", "SavedAgent", "algo_class", "load_agent",
           "one_torch_thread", "save_normalization"]

#: The algorithms a run may be trained with: stable-baselines3's PPO, SAC and TD3, and
#: sb3-contrib's recurrent PPO (``ppo_lstm``, rl-zoo3's name) and TQC.
ALGOS = ("ppo", "sac", "td3", "ppo_lstm", "tqc")


class AgentLoadError(ValueError):
    """A saved agent is missing, incomplete or corrupt."""


def algo_class(name: str) -> type:
    """The SB3 (or sb3-contrib) class of an algorithm of :data:`ALGOS` by name.

    Raises:
        AgentLoadError: when stable-baselines3 (or, for ``ppo_lstm`` and ``tqc``,
            sb3-contrib) is not installed.
        ValueError: on an unknown name.
    """
    try:
        from stable_baselines3 import PPO, SAC, TD3
    except ImportError as exc:
        raise AgentLoadError("loading an SB3 model needs stable-baselines3: pip install "
                             "'haptic-gym[train]'") from exc

    if name not in ALGOS:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {', '.join(ALGOS)}")
    if name in ("ppo_lstm", "tqc"):
        try:
            from sb3_contrib import TQC, RecurrentPPO
        except ImportError as exc:
            raise AgentLoadError(f"{name} needs sb3-contrib: pip install "
                                 f"'haptic-gym[train]'") from exc
        return {"ppo_lstm": RecurrentPPO, "tqc": TQC}[name]
    return {"ppo": PPO, "sac": SAC, "td3": TD3}[name]


def save_normalization(path: Path, mean: np.ndarray, var: np.ndarray, clip: float,
                       epsilon: float) -> None:
    """Store VecNormalize's observation statistics as plain arrays (no pickle)."""
    np.savez(path, mean=mean, var=var, clip=np.array(clip), epsilon=np.array(epsilon))


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """Torch's intra-op pool at one thread for the enclosed calls, the caller's setting
    restored after. A policy of a few small layers gains nothing from the pool but its
    spin-waits, which take the cores of the other scoring processes; the setting is scoped,
    so a caller's own torch (a training run in the same process) keeps its threads."""
    torch = sys.modules.get("torch")  # loaded with the model; absent, nothing to set
    previous = torch.get_num_threads() if torch is not None else 1
    if previous == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@dataclass
class SavedAgent:
    """A trained agent with SB3's ``predict`` on raw env observations.

    Attributes:
        model: the SB3 model.
        meta: the run's ``agent.json``.
        obs_mean, obs_var: observation statistics (``None``: no normalisation).
        clip_obs, epsilon: VecNormalize's clipping and epsilon.
    """

    model: Any
    meta: dict
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None
    clip_obs: float = 10.0
    epsilon: float = 1e-8

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Observation as the policy saw it in training."""
        if self.obs_mean is None:
            return np.asarray(obs, dtype=np.float32)
        z = (np.asarray(obs, dtype=np.float64) - self.obs_mean) / np.sqrt(
            self.obs_var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3's protocol on raw observations, torch on one thread (:func:`one_torch_thread`)."""
        with one_torch_thread():
            return self.model.predict(self.normalize(observation), state=state,
                                      episode_start=episode_start,
                                      deterministic=deterministic)

    @property
    def env_id(self) -> str:
        """The env id it was trained on."""
        return str(self.meta["env_id"])

    @property
    def env_kwargs(self) -> dict:
        """The env kwargs it was trained with (observation layout, weights, ...)."""
        return dict(self.meta.get("env_kwargs", {}))


def load_agent(path: str | Path) -> SavedAgent:
    """Load a run folder (or its ``model.zip``).

    Raises:
        AgentLoadError: the folder or a file is missing, or the model cannot be read.
    """
    path = Path(path)
    folder = path.parent if path.suffix == ".zip" else path
    model_path, meta_path = folder / "model.zip", folder / "agent.json"
    if not folder.is_dir():
        raise AgentLoadError(f"no agent folder at {folder}")
    for required in (model_path, meta_path):
        if not required.is_file():
            raise AgentLoadError(f"agent folder {folder} has no {required.name}")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise AgentLoadError(f"{meta_path} is not valid JSON: {exc}") from exc
    algo = meta.get("algo")
    if algo not in ALGOS:
        raise AgentLoadError(f"{meta_path} names an unknown algorithm {algo!r}")
    if not zipfile.is_zipfile(model_path):
        raise AgentLoadError(f"{model_path} is not an SB3 model archive (corrupt or truncated)")
    try:
        model = algo_class(algo).load(model_path, device="cpu")
    except Exception as exc:  # SB3 raises many types for a damaged archive
        raise AgentLoadError(f"could not load {model_path}: {exc}") from exc
    agent = SavedAgent(model=model, meta=meta)
    norm_path = folder / "obs_normalization.npz"
    if norm_path.is_file():
        with np.load(norm_path) as data:
            agent.obs_mean, agent.obs_var = data["mean"], data["var"]
            agent.clip_obs, agent.epsilon = float(data["clip"]), float(data["epsilon"])
    return agent
