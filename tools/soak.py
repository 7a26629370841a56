"""Soak: randomised vector envs stepped with random actions for a while, watching for what a
long training run would trip on.

    python -m tools.soak [--minutes 10] [--seed 0] [--configurations 16] [--json PATH]
                             [--readme README.md]

Round after round it builds a native vector env of a registered id with options (batch size,
``pc``, ``observer``, ``history``, ``action_repeat``, ``device``, ``privileged``) drawn from a
pool of ``--configurations`` random configurations, steps it with uniform random actions
(same-step autoreset) for a few seconds (at least one step) with fresh seeds, and closes it.
It counts env-steps, servo ticks, episodes and runaway terminations, and every non-finite
observation, reward or info value (there must be none), and samples the resident memory every
``--sample`` seconds.
The first pass goes once through the pool (each configuration's first use compiles and caches
what it needs: a cost per configuration, paid once); after it, rounds draw from the pool at
random and the resident memory must not grow (``--max-growth`` MB/min; the exit status says).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

import haptic_gym
from haptic_gym.sim.laws import pc_names


def resident_bytes() -> int:
    """This process's resident set [bytes] (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


class _Bar:
    """A tqdm bar of elapsed seconds when tqdm is installed and wanted; nothing otherwise."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm
            except ImportError:  # tqdm comes with the train extra
                return
            self.bar = tqdm(total=total, desc="soak [s]", leave=False)

    def update(self, elapsed: float) -> None:
        if self.bar is not None:
            self.bar.n = min(int(elapsed), self.bar.total)
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def random_options(rng: np.random.Generator) -> tuple[str, dict]:
    """A registered id and random constructor options for it."""
    env_id = str(rng.choice(list(haptic_gym.ENV_IDS)))
    options = {"num_envs": int(rng.choice([1, 4, 32, 300])),
               "pc": str(rng.choice(pc_names())),
               "observer": str(rng.choice(["commanded", "delivered"])),
               "history": int(rng.integers(1, 4)),
               "action_repeat": int(rng.choice([1, 4, 10])),
               "device": str(rng.choice(["phantom", "rigid"])),
               "privileged": bool(rng.integers(2)),
               "autoreset_mode": "SameStep"}  # the soak's counts read same-step episodes
    if haptic_gym.ENV_IDS[env_id]["scenario"] != "randomized":
        options["randomize_hand"] = bool(rng.integers(2))
    return env_id, options


def soak(minutes: float, seed: int = 0, round_seconds: float = 4.0,
         sample_seconds: float = 10.0, show_progress: bool = True,
         configurations: int = 16) -> dict:
    """Soak for ``minutes`` over a pool of ``configurations`` random configurations; returns
    the counts, the memory samples ``[(t [s], bytes)]``, the end of the first pass over the
    pool ``warmup_s`` (None when the soak ended before it) and :func:`memory_growth` after it."""
    rng = np.random.default_rng(seed)
    pool = [random_options(rng) for _ in range(configurations)]
    warmup_s = None
    counts = {"rounds": 0, "env_steps": 0, "servo_ticks": 0, "episodes": 0,
              "terminated_unstable": 0, "non_finite": 0}
    samples: list[tuple[float, int]] = []
    start = next_sample = time.perf_counter()
    end = start + 60.0 * minutes
    bar = _Bar(int(60 * minutes), show_progress)
    while time.perf_counter() < end:
        first_pass = counts["rounds"] < len(pool)
        env_id, options = pool[counts["rounds"] if first_pass else rng.integers(len(pool))]
        envs = gym.make_vec(env_id, **options)
        n = options["num_envs"]
        obs, _ = envs.reset(seed=int(rng.integers(2**31)))
        counts["non_finite"] += int(np.count_nonzero(~np.isfinite(obs)))
        # A round steps at least once: a cold compile cache can make building and resetting
        # an env outlast the soak's end, and a round that never steps measures nothing.
        stop = min(end, time.perf_counter() + round_seconds)
        while True:
            obs, rewards, terminated, truncated, infos = envs.step(
                rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32))
            counts["env_steps"] += n
            counts["servo_ticks"] += int(envs.unwrapped.core.ticks.sum())
            done = terminated | truncated
            counts["episodes"] += int(done.sum())
            counts["terminated_unstable"] += int(terminated.sum())
            counts["non_finite"] += int(np.count_nonzero(~np.isfinite(obs))
                                        + np.count_nonzero(~np.isfinite(rewards)))
            for key, value in infos.items():
                if not key.startswith(("_", "final")) and value.dtype.kind == "f":
                    counts["non_finite"] += int(np.count_nonzero(~np.isfinite(value)))
            now = time.perf_counter()
            if now >= next_sample:
                samples.append((now - start, resident_bytes()))
                next_sample = now + sample_seconds
            if now >= stop:
                break
        envs.close()
        del envs
        counts["rounds"] += 1
        if counts["rounds"] == len(pool):
            warmup_s = time.perf_counter() - start
        bar.update(time.perf_counter() - start)
    bar.close()
    samples.append((time.perf_counter() - start, resident_bytes()))
    return {**counts, "minutes": minutes, "seed": seed, "configurations": configurations,
            "warmup_s": warmup_s, "memory_samples": samples,
            **memory_growth(samples, warmup_s if warmup_s is not None else samples[-1][0])}


def memory_growth(samples: Sequence[tuple[float, int]], after: float | None = None) -> dict:
    """Resident memory after the warm-up (from ``after`` seconds on; by default the first
    fifth of the soak) and at the end, and the growth between them as a slope [MB/min] of a
    least-squares line through the later samples (0 with fewer than two)."""
    times = np.array([t for t, _ in samples])
    sizes = np.array([b for _, b in samples], dtype=float)
    later = times >= (times[-1] / 5.0 if after is None else after)
    if later.sum() < 2:
        return {"resident_after_warmup_mb": float(sizes[-1] / 1e6),
                "resident_end_mb": float(sizes[-1] / 1e6), "growth_mb_per_min": 0.0}
    slope = np.polyfit(times[later] / 60.0, sizes[later] / 1e6, 1)[0]
    return {"resident_after_warmup_mb": float(sizes[later][0] / 1e6),
            "resident_end_mb": float(sizes[-1] / 1e6), "growth_mb_per_min": float(slope)}


def report(result: dict) -> str:
    """The soak's figures as text."""
    if result["warmup_s"] is None:
        memory = (f"the soak ended before its first pass over the {result['configurations']} "
                  f"configurations, so no memory growth is measured.")
    else:
        memory = (f"resident memory {result['resident_after_warmup_mb']:.0f} MB after the first "
                  f"pass over the {result['configurations']} configurations "
                  f"({result['warmup_s']:.0f} s), {result['resident_end_mb']:.0f} MB at the end "
                  f"({result['growth_mb_per_min']:+.2f} MB/min over the rest).")
    return (f"Soak of {result['minutes']:g} min (seed {result['seed']}): {result['rounds']} "
            f"random vector envs, {result['env_steps']:,} env-steps ({result['servo_ticks']:,} "
            f"servo ticks), {result['episodes']:,} episodes, {result['terminated_unstable']:,} "
            f"ended unstable, {result['non_finite']} non-finite values; " + memory)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.soak", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--round-seconds", type=float, default=4.0)
    parser.add_argument("--sample", type=float, default=10.0, help="memory sample period [s]")
    parser.add_argument("--configurations", type=int, default=16,
                        help="size of the pool of random configurations")
    parser.add_argument("--max-growth", type=float, default=1.0,
                        help="resident memory growth after the warm-up that fails [MB/min]")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--readme", type=Path, help="also replace the README's soak block")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if not (args.minutes > 0 and args.round_seconds > 0 and args.sample > 0
            and args.configurations >= 1):
        print("error: --minutes, --round-seconds and --sample must be > 0 and "
              "--configurations >= 1", file=sys.stderr)
        return 2
    result = soak(args.minutes, args.seed, args.round_seconds, args.sample,
                  show_progress=not args.no_progress, configurations=args.configurations)
    text = report(result)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    if args.readme:
        from baselines.reporting import replace_block

        replace_block(args.readme, "soak", f"`python -m tools.soak --minutes "
                                            f"{args.minutes:g} --seed {args.seed}`: {text}")
    grew = result["warmup_s"] is not None and result["growth_mb_per_min"] > args.max_growth
    if grew:
        print(f"error: resident memory grew {result['growth_mb_per_min']:.2f} MB/min after "
              f"the warm-up (more than --max-growth {args.max_growth:g})", file=sys.stderr)
    return 0 if result["non_finite"] == 0 and not grew else 1


if __name__ == "__main__":
    sys.exit(main())
