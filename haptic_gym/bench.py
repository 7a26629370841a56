"""Throughput benchmark, side by side with Gymnasium's classic-control envs, in one run.

    python -m haptic_gym.bench [--json PATH] [--seconds S]

Measures single-env steps/s of ``HapticGym/WallContact-v0`` against ``Pendulum-v1`` and
``CartPole-v1``, and vector env-steps/s at 1, 64 and 1024 envs against Gymnasium's
``CartPoleVectorEnv`` and against ``SyncVectorEnv`` of our own single env, and prints the ratios.
The machines this runs on are noisy: compare the ratios of one run, not absolute numbers across
runs. The envs are unwrapped (no checker wrappers), actions fixed, resets on episode end.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

import haptic_gym  # noqa: F401  (registers the ids)
from haptic_gym.reporting import replace_block

ENV_ID = "HapticGym/WallContact-v0"


def _rate(step: Callable[[], int], seconds: float) -> float:
    """Env-steps per second of ``step`` (which returns how many env-steps it took)."""
    step()  # warm up
    count, start = 0, time.perf_counter()
    while True:
        count += step()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return count / elapsed


def single_env_rate(env_id: str, seconds: float, action: np.ndarray | int) -> float:
    """Steps/s of one unwrapped env."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)

    def step() -> int:
        for _ in range(100):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return 100

    return _rate(step, seconds)


def vector_env_rate(make: Callable[[], gym.vector.VectorEnv], num_envs: int, seconds: float,
                    action: np.ndarray) -> float:
    """Env-steps/s of a vector env (autoreset inside)."""
    envs = make()
    envs.reset(seed=0)
    actions = np.broadcast_to(action, (num_envs, *np.shape(action))).copy()

    def step() -> int:
        for _ in range(10):
            envs.step(actions)
        return 10 * num_envs

    rate = _rate(step, seconds)
    envs.close()
    return rate


def run(seconds: float, vector_sizes: Sequence[int] = (1, 64, 1024)) -> dict:
    """All measurements and ratios."""
    haptic_action = np.array([-1.0], dtype=np.float32)
    result: dict = {"single": {}, "vector": {}}
    single = result["single"]
    single["haptic"] = single_env_rate(ENV_ID, seconds, haptic_action)
    single["Pendulum-v1"] = single_env_rate("Pendulum-v1", seconds,
                                            np.array([0.0], dtype=np.float32))
    single["CartPole-v1"] = single_env_rate("CartPole-v1", seconds, 0)
    single["ratio_vs_Pendulum-v1"] = single["haptic"] / single["Pendulum-v1"]
    single["ratio_vs_CartPole-v1"] = single["haptic"] / single["CartPole-v1"]
    for n in vector_sizes:
        row = {
            "haptic_native": vector_env_rate(
                lambda n=n: gym.make_vec(ENV_ID, num_envs=n,
                                         vectorization_mode="vector_entry_point"),
                n, seconds, haptic_action),
            "CartPoleVectorEnv": vector_env_rate(
                lambda n=n: gym.make_vec("CartPole-v1", num_envs=n,
                                         vectorization_mode="vector_entry_point"),
                n, seconds, np.int64(0)),
            "haptic_SyncVectorEnv": vector_env_rate(
                lambda n=n: gym.vector.SyncVectorEnv(
                    [lambda: gym.make(ENV_ID).unwrapped for _ in range(n)]),
                n, seconds, haptic_action),
        }
        row["ratio_vs_CartPoleVectorEnv"] = row["haptic_native"] / row["CartPoleVectorEnv"]
        row["ratio_vs_SyncVectorEnv"] = row["haptic_native"] / row["haptic_SyncVectorEnv"]
        result["vector"][str(n)] = row
    return result


def report(result: dict) -> str:
    """Markdown tables of a :func:`run`."""
    s = result["single"]
    lines = [
        "| single env | steps/s | ratio |", "|---|---|---|",
        f"| {ENV_ID} | {s['haptic']:.0f} | 1 |",
        f"| Pendulum-v1 | {s['Pendulum-v1']:.0f} | haptic / Pendulum = "
        f"{s['ratio_vs_Pendulum-v1']:.2f} |",
        f"| CartPole-v1 | {s['CartPole-v1']:.0f} | haptic / CartPole = "
        f"{s['ratio_vs_CartPole-v1']:.2f} |",
        "",
        "| num_envs | native haptic [env-steps/s] | CartPoleVectorEnv | SyncVectorEnv(haptic) "
        "| native / CartPoleVectorEnv | native / SyncVectorEnv |",
        "|---|---|---|---|---|---|",
    ]
    for n, row in result["vector"].items():
        lines.append(f"| {n} | {row['haptic_native']:.0f} | {row['CartPoleVectorEnv']:.0f} | "
                     f"{row['haptic_SyncVectorEnv']:.0f} | {row['ratio_vs_CartPoleVectorEnv']:.2f}"
                     f" | {row['ratio_vs_SyncVectorEnv']:.1f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m haptic_gym.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, help="write the measurements here")
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement [s]")
    parser.add_argument("--readme", type=Path, help="also replace the README's bench block")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        print("error: --seconds must be > 0", file=sys.stderr)
        return 2
    result = run(args.seconds)
    print(report(result))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    if args.readme:
        replace_block(args.readme, "bench", report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
