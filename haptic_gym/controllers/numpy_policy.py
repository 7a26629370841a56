"""A trained policy as plain NumPy: what a real 2 kHz servo loop would run, loaded with NumPy
alone (``policy_numpy.npz``, written by ``python -m agents.export``); it gives SB3's
deterministic action to 1e-5."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["NumpyPolicy"]

_ACTIVATIONS = ("tanh", "relu", "identity")


class NumpyPolicy:
    """``action = squash(W_n act(... act(W_1 normalise(obs) + b_1) ...) + b_n)``.

    Args:
        layers: ``[(W, b, activation)]`` with ``W`` shaped ``(out, in)``.
        squash: ``"clip"`` (PPO's deterministic mean clipped to [-1, 1]) or ``"tanh"``
            (SAC's squashed mean; TD3's last layer already ends in tanh).
        obs_mean, obs_var, clip_obs, epsilon: VecNormalize's statistics (``None``: none).
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray, str]], squash: str,
                 obs_mean: np.ndarray | None = None, obs_var: np.ndarray | None = None,
                 clip_obs: float = 10.0, epsilon: float = 1e-8) -> None:
        for _, _, act in layers:
            if act not in _ACTIVATIONS:
                raise ValueError(f"unknown activation {act!r}")
        if squash not in ("clip", "tanh"):
            raise ValueError(f"unknown squash {squash!r}")
        self.layers = [(np.ascontiguousarray(w, dtype=np.float64),
                        np.asarray(b, dtype=np.float64), act) for w, b, act in layers]
        self.squash = squash
        self.obs_mean = None if obs_mean is None else np.asarray(obs_mean, dtype=np.float64)
        self.obs_scale = None if obs_var is None else 1.0 / np.sqrt(
            np.asarray(obs_var, dtype=np.float64) + epsilon)
        self.clip_obs = float(clip_obs)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action for one observation ``(obs_dim,)`` (or a batch ``(n, obs_dim)``)."""
        x = np.asarray(obs, dtype=np.float64)
        if self.obs_mean is not None:
            x = (x - self.obs_mean) * self.obs_scale
            # np.minimum/np.maximum rather than np.clip: the same values (NaN stays NaN) at
            # about half the call overhead.
            np.minimum(np.maximum(x, -self.clip_obs, out=x), self.clip_obs, out=x)
            # SB3 feeds the normalised observation to torch as float32.
            x = x.astype(np.float32).astype(np.float64)
        # In place after the first product of each layer: at 2 kHz the per-call overhead of
        # NumPy's small operations, not the arithmetic, is the budget.
        for w, b, act in self.layers:
            x = x @ w.T
            x += b
            if act == "tanh":
                np.tanh(x, out=x)
            elif act == "relu":
                np.maximum(x, 0.0, out=x)
        if self.squash == "clip":
            return np.minimum(np.maximum(x, -1.0, out=x), 1.0, out=x)
        return np.tanh(x, out=x)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3's prediction protocol (:class:`haptic_gym.evaluation.episodes.Policy`): the
        deterministic action, so the export plugs into the evaluation harness."""
        return self(observation).astype(np.float32), state

    def save(self, path: Path) -> None:
        """Write an ``.npz`` that :meth:`load` reads with NumPy alone."""
        arrays: dict[str, np.ndarray] = {"squash": np.array(self.squash),
                                         "activations": np.array([a for *_, a in self.layers]),
                                         "clip_obs": np.array(self.clip_obs)}
        for i, (w, b, _) in enumerate(self.layers):
            arrays[f"w{i}"], arrays[f"b{i}"] = w, b
        if self.obs_mean is not None:
            arrays["obs_mean"], arrays["obs_scale"] = self.obs_mean, self.obs_scale
        np.savez(path, **arrays)

    @classmethod
    def load(cls, path: Path) -> NumpyPolicy:
        """Read a file written by :meth:`save`."""
        with np.load(path) as data:
            acts = [str(a) for a in data["activations"]]
            layers = [(data[f"w{i}"], data[f"b{i}"], a) for i, a in enumerate(acts)]
            policy = cls(layers, str(data["squash"]), clip_obs=float(data["clip_obs"]))
            if "obs_mean" in data:
                policy.obs_mean, policy.obs_scale = data["obs_mean"], data["obs_scale"]
        return policy
