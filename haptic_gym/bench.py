"""Throughput benchmark, side by side with Gymnasium's classic-control envs, in one run.

    python -m haptic_gym.bench [--json PATH] [--seconds S]

Measures single-env steps/s of ``HapticGym/WallContact-v0`` against ``Pendulum-v1`` and
``CartPole-v1``, and vector env-steps/s at 1, 64 and 1024 envs against Gymnasium's
``CartPoleVectorEnv`` and against ``SyncVectorEnv`` of our own single env, and prints the ratios.
The machines this runs on are noisy: compare the ratios of one run, not absolute numbers across
runs. Within a run the contenders are measured in alternating rounds and the median round is
reported for each, so that a drift in the machine's speed falls on all of them alike. The envs are
unwrapped (no checker wrappers), actions fixed, resets on episode end.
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
    count, start = 0, time.perf_counter()
    while True:
        count += step()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return count / elapsed


def _interleaved(steppers: dict[str, Callable[[], int]], seconds: float,
                 rounds: int) -> dict[str, float]:
    """Median env-steps/s of each stepper, measured in ``rounds`` alternating rounds.

    The machine's speed drifts during a run; alternating short rounds exposes every stepper to
    the same drift, so their ratios are fairer than those of back-to-back measurements.
    """
    for step in steppers.values():
        step()  # warm up
    samples: dict[str, list[float]] = {name: [] for name in steppers}
    for _ in range(rounds):
        for name, step in steppers.items():
            samples[name].append(_rate(step, seconds / rounds))
    return {name: float(np.median(rates)) for name, rates in samples.items()}


def single_env_stepper(env_id: str, action: np.ndarray | int) -> Callable[[], int]:
    """100 steps of one unwrapped env per call, resetting at episode ends."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)

    def step() -> int:
        for _ in range(100):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return 100

    return step


def vector_env_stepper(envs: gym.vector.VectorEnv, action: np.ndarray) -> Callable[[], int]:
    """10 steps of a vector env per call (autoreset inside)."""
    envs.reset(seed=0)
    actions = np.broadcast_to(action, (envs.num_envs, *np.shape(action))).copy()

    def step() -> int:
        for _ in range(10):
            envs.step(actions)
        return 10 * envs.num_envs

    return step


def run(seconds: float, vector_sizes: Sequence[int] = (1, 64, 1024), rounds: int = 5) -> dict:
    """All measurements and ratios (``seconds`` per env, split into ``rounds``)."""
    haptic_action = np.array([-1.0], dtype=np.float32)
    result: dict = {"single": {}, "vector": {}, "rounds": rounds}
    single = _interleaved({
        "haptic": single_env_stepper(ENV_ID, haptic_action),
        "Pendulum-v1": single_env_stepper("Pendulum-v1", np.array([0.0], dtype=np.float32)),
        "CartPole-v1": single_env_stepper("CartPole-v1", 0),
    }, seconds, rounds)
    single["ratio_vs_Pendulum-v1"] = single["haptic"] / single["Pendulum-v1"]
    single["ratio_vs_CartPole-v1"] = single["haptic"] / single["CartPole-v1"]
    result["single"] = single
    for n in vector_sizes:
        envs = {
            "haptic_native": gym.make_vec(ENV_ID, num_envs=n,
                                          vectorization_mode="vector_entry_point"),
            "CartPoleVectorEnv": gym.make_vec("CartPole-v1", num_envs=n,
                                              vectorization_mode="vector_entry_point"),
            "haptic_SyncVectorEnv": gym.vector.SyncVectorEnv(
                [lambda: gym.make(ENV_ID).unwrapped for _ in range(n)]),
        }
        actions = {"haptic_native": haptic_action, "CartPoleVectorEnv": np.int64(0),
                   "haptic_SyncVectorEnv": haptic_action}
        row = _interleaved({name: vector_env_stepper(e, actions[name]) for name, e in envs.items()},
                           seconds, rounds)
        for e in envs.values():
            e.close()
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
    parser.add_argument("--seconds", type=float, default=2.0,
                        help="time per measurement [s], split into --rounds")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds per comparison")
    parser.add_argument("--readme", type=Path, help="also replace the README's bench block")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        print("error: --seconds must be > 0", file=sys.stderr)
        return 2
    if args.rounds < 1:
        print("error: --rounds must be >= 1", file=sys.stderr)
        return 2
    result = run(args.seconds, rounds=args.rounds)
    print(report(result))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    if args.readme:
        replace_block(args.readme, "bench", report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
