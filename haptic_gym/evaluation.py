"""One evaluation loop for every dissipator, classical or learned.

Any object with stable-baselines3's ``predict(obs, state, episode_start, deterministic)`` drives a
:class:`~haptic_gym.envs.haptic_env.HapticEnv` for an episode per seed; the episode's servo
records go through :func:`haptic_gym.metrics.episode_metrics`, so a table of agents and PC
baselines compares like with like: same scenarios (the seed draws them), same metrics, same
reward.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from haptic_gym.envs.core import REWARD_TERMS
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.metrics import episode_metrics
from haptic_gym.policies import BaselinePolicy

__all__ = ["Policy", "baseline_factory", "evaluate_policy", "run_episode"]


class Policy(Protocol):
    """SB3's prediction protocol."""

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]: ...


def run_episode(env: HapticEnv, policy: Policy, seed: int) -> dict[str, Any]:
    """One episode from ``reset(seed=seed)``: return, summed reward terms, metrics, length."""
    env.record(True)
    obs, _ = env.reset(seed=seed)
    state, start = None, np.ones(1, dtype=bool)
    total, terms = 0.0, dict.fromkeys(REWARD_TERMS, 0.0)
    unstable = False
    steps = 0
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        for key in REWARD_TERMS:
            terms[key] += info[key]
        if terminated or truncated:
            unstable = bool(info["unstable"])
            break
    metrics = episode_metrics(env.recording(), [env.scenario])[0]
    env.record(False)
    if unstable:
        metrics["stable"] = False
        metrics["stability"] = "unstable"
    return {"return": total, "steps": steps, "terminated_unstable": unstable,
            **{f"reward_{k}": v for k, v in terms.items()}, **metrics}


def baseline_factory(pc: str) -> Callable[[HapticEnv], Policy]:
    """Build :class:`BaselinePolicy` ``pc`` for a given env."""
    return lambda env: BaselinePolicy(pc, env)


def evaluate_policy(name: str, make_env: Callable[[], HapticEnv],
                    make_policy: Callable[[HapticEnv], Policy], seeds: Sequence[int],
                    scenario_label: str) -> list[dict[str, Any]]:
    """Records ``{scenario, controller, seed, return, reward_*, ...metrics}`` per seed."""
    env = make_env()
    policy = make_policy(env)
    records = []
    for seed in seeds:
        result = run_episode(env, policy, int(seed))
        records.append({"scenario": scenario_label, "controller": name, "seed": int(seed),
                        **result})
    return records
