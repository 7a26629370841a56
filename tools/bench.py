"""Throughput benchmark, side by side with Gymnasium's classic-control envs, in one run.

    python -m tools.bench [--json PATH] [--seconds S] [--scaling N ...] [--main-job]
    python -m tools.bench --fractional-delay [--json PATH] [--readme README.md]
    python -m tools.bench --scoring [--json PATH] [--readme README.md]
    python -m tools.bench --teleop [--json PATH] [--readme README.md]

Measures single-env steps/s of ``HapticGym/WallContact-v0`` against ``Pendulum-v1`` and
``CartPole-v1``, and vector env-steps/s at 1, 64 and 1024 envs against Gymnasium's
``CartPoleVectorEnv`` and against ``SyncVectorEnv`` of our own single env, and prints the ratios.
The machines this runs on are noisy: compare the ratios of one run, not absolute numbers across
runs. Within a run the contenders are measured in alternating rounds and the median round is
reported for each, so that a drift in the machine's speed falls on all of them alike. The envs are
unwrapped (no checker wrappers), actions fixed, resets on episode end. Our envs act with
``a = -1`` (no learned damping) and, in the vector table's last columns, with ``a = 0`` (9.9 N s/m,
where stick-slip events are frequent and each costs a bisection, the cost a training run pays).

Also, each in a fresh process: the envs' fork-safe threads against numba's ``prange`` at
1024 envs (:mod:`haptic_gym._threads`); the first step's wall time with numba's on-disk
cache cold (an empty ``NUMBA_CACHE_DIR``: everything is compiled) and warm (the same directory
again); resident memory, reset time and throughput of ``HapticGym/Randomized-v0`` at
``--scaling`` batch sizes (memory per env is the growth of the resident set over the batch,
divided by its size; the throughput is stepped within the first episodes, resets apart); and
with ``--main-job`` the wall time of the main job's baseline half (``python -m
baselines.benchmark``, into a temporary directory). ``--fractional-delay`` times the tick with
a delay of 1.3 samples against the calibrated one sample instead, side by side.
``--teleop`` times the teleoperation ids beside ``HapticGym/WallContact-v0`` at the same
decision period (10 servo samples a step), one env and 64 and 1024 native vector envs.
``--scoring`` times the scoring of a policy (:data:`SCORING_POLICIES`) with the batched
evaluation against the single-env loop it replaced, side by side.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import haptic_gym  # noqa: F401  (registers the ids)
from baselines.reporting import replace_block
from haptic_gym.envs.teleop import DEFAULT_ACTION_REPEAT

#: The native vector envs are timed with same-step autoreset, as SB3 drives them.
SAME_STEP = AutoresetMode.SAME_STEP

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


def single_env_stepper(env_id: str, action: np.ndarray | int, **kwargs) -> Callable[[], int]:
    """100 steps of one unwrapped env (made with ``kwargs``) per call, resetting at episode
    ends."""
    env = gym.make(env_id, **kwargs).unwrapped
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
    haptic_action = np.array([-1.0], dtype=np.float32)  # no learned damping
    # Mid-range learned damping (9.9 N s/m): the actuator creeps and sticks, so friction events
    # (each bisected over the sub-period transitions) are frequent, as in training.
    damped_action = np.array([0.0], dtype=np.float32)
    import numba

    result: dict = {"single": {}, "vector": {}, "rounds": rounds,
                    "threads": numba.config.NUMBA_NUM_THREADS}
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
            "haptic_native": gym.make_vec(ENV_ID, num_envs=n, autoreset_mode=SAME_STEP,
                                          vectorization_mode="vector_entry_point"),
            "haptic_native_damped": gym.make_vec(ENV_ID, num_envs=n, autoreset_mode=SAME_STEP,
                                                 vectorization_mode="vector_entry_point"),
            "CartPoleVectorEnv": gym.make_vec("CartPole-v1", num_envs=n,
                                              vectorization_mode="vector_entry_point"),
            "haptic_SyncVectorEnv": gym.vector.SyncVectorEnv(
                [lambda: gym.make(ENV_ID).unwrapped for _ in range(n)]),
        }
        actions = {"haptic_native": haptic_action, "haptic_native_damped": damped_action,
                   "CartPoleVectorEnv": np.int64(0), "haptic_SyncVectorEnv": haptic_action}
        row = _interleaved({name: vector_env_stepper(e, actions[name]) for name, e in envs.items()},
                           seconds, rounds)
        for e in envs.values():
            e.close()
        row["ratio_vs_CartPoleVectorEnv"] = row["haptic_native"] / row["CartPoleVectorEnv"]
        row["damped_ratio_vs_CartPoleVectorEnv"] = (row["haptic_native_damped"]
                                                    / row["CartPoleVectorEnv"])
        row["ratio_vs_SyncVectorEnv"] = row["haptic_native"] / row["haptic_SyncVectorEnv"]
        result["vector"][str(n)] = row
    return result


#: The fractional delay the tick is timed with, in samples: 1.3, whose switch point (0.3 of a
#: period) is no binary fraction, so a part with a friction event in it is bisected the long way.
FRACTIONAL_DELAY_SAMPLES = 1.3


def fractional_delay(seconds: float, rounds: int,
                     vector_sizes: Sequence[int] = (1024,)) -> dict:
    """The tick with a fractional delay against the calibrated whole-sample one, side by side
    in alternating rounds: one env and ``vector_sizes`` envs, at ``a = -1`` and at ``a = 0``
    (frequent stick-slip events)."""
    from haptic_gym.sim.params import PHANTOM_TIMING

    tau = FRACTIONAL_DELAY_SAMPLES * PHANTOM_TIMING.servo_dt
    result: dict = {"delay_samples": FRACTIONAL_DELAY_SAMPLES, "rows": []}
    for label, value in (("a = -1", -1.0), ("a = 0", 0.0)):
        action = np.array([value], dtype=np.float32)
        rates = _interleaved({"whole": single_env_stepper(ENV_ID, action),
                              "fractional": single_env_stepper(ENV_ID, action,
                                                               computation_delay=tau)},
                             seconds, rounds)
        result["rows"].append({"envs": 1, "action": label, **rates})
        for n in vector_sizes:
            envs = {"whole": gym.make_vec(ENV_ID, num_envs=n, autoreset_mode=SAME_STEP,
                                          vectorization_mode="vector_entry_point"),
                    "fractional": gym.make_vec(ENV_ID, num_envs=n, computation_delay=tau,
                                               autoreset_mode=SAME_STEP,
                                               vectorization_mode="vector_entry_point")}
            rates = _interleaved({k: vector_env_stepper(e, action) for k, e in envs.items()},
                                 seconds, rounds)
            for e in envs.values():
                e.close()
            result["rows"].append({"envs": n, "action": label, **rates})
    for row in result["rows"]:
        row["ratio"] = row["fractional"] / row["whole"]
    return result


#: The teleoperation ids, timed beside the one-port id at the same decision period.
TELEOP_BENCH_IDS = ("HapticGym/Teleop-WallContact-v0", "HapticGym/Teleop-Randomized-v0")
#: The teleoperation envs' default action_repeat, for every id of the comparison.
TELEOP_BENCH_REPEAT = DEFAULT_ACTION_REPEAT


def teleop_throughput(seconds: float, rounds: int,
                      vector_sizes: Sequence[int] = (64, 1024)) -> dict:
    """The teleoperation ids beside ``HapticGym/WallContact-v0``, side by side in alternating
    rounds, each holding its action for 10 servo samples (the teleoperation envs' default), with
    no learned damping: one env, then ``vector_sizes`` envs of the native vector envs."""
    kwargs = {"action_repeat": TELEOP_BENCH_REPEAT}
    actions = {ENV_ID: np.array([-1.0], dtype=np.float32),
               **{i: np.array([-1.0, -1.0], dtype=np.float32) for i in TELEOP_BENCH_IDS}}
    result: dict = {"action_repeat": TELEOP_BENCH_REPEAT, "rows": []}
    rates = _interleaved({i: single_env_stepper(i, a, **kwargs) for i, a in actions.items()},
                         seconds, rounds)
    result["rows"].append({"envs": 1, **rates})
    for n in vector_sizes:
        envs = {i: gym.make_vec(i, num_envs=n, vectorization_mode="vector_entry_point",
                                autoreset_mode=SAME_STEP, **kwargs) for i in actions}
        rates = _interleaved({i: vector_env_stepper(e, actions[i]) for i, e in envs.items()},
                             seconds, rounds)
        for e in envs.values():
            e.close()
        result["rows"].append({"envs": n, **rates})
    return result


def teleop_report(result: dict) -> str:
    """Markdown table of :func:`teleop_throughput`: env-steps/s, and each teleoperation id's
    ratio to the one-port id's."""
    head = " | ".join(f"{i} [env-steps/s] | ratio" for i in TELEOP_BENCH_IDS)
    lines = [f"| envs | {ENV_ID} [env-steps/s] | {head} |",
             "|---|---|" + "---|---|" * len(TELEOP_BENCH_IDS)]
    for row in result["rows"]:
        cells = " | ".join(f"{row[i]:.0f} | {row[i] / row[ENV_ID]:.2f}"
                           for i in TELEOP_BENCH_IDS)
        lines.append(f"| {row['envs']} | {row[ENV_ID]:.0f} | {cells} |")
    lines.append("")
    lines.append(f"Each env-step is {result['action_repeat']} servo samples (5 ms) for every id; "
                 "medians of alternating rounds on one machine, so read the ratios.")
    return "\n".join(lines)


def fractional_delay_report(result: dict) -> str:
    """Markdown table of :func:`fractional_delay`."""
    lines = [f"| {ENV_ID} | action | one sample [env-steps/s] | "
             f"{result['delay_samples']} samples [env-steps/s] | fractional / whole |",
             "|---|---|---|---|---|"]
    for row in result["rows"]:
        lines.append(f"| {row['envs']} env{'s' if row['envs'] > 1 else ''} | {row['action']} | "
                     f"{row['whole']:.0f} | {row['fractional']:.0f} | {row['ratio']:.2f} |")
    return "\n".join(lines)


_FIRST_STEP = textwrap.dedent("""
    import time
    start = time.perf_counter()
    import gymnasium as gym
    import numpy as np
    import haptic_gym
    env = gym.make("HapticGym/WallContact-v0")
    env.reset(seed=0)
    env.step(np.array([0.0], dtype=np.float32))
    venv = gym.make_vec("HapticGym/WallContact-v0", num_envs=512,
                        vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    venv.step(np.zeros((512, 1), dtype=np.float32))
    print(time.perf_counter() - start)
""")

_THREADS = textwrap.dedent("""
    # Our fork-safe threads against numba's prange (the OpenMP layer GNU OpenMP gives here),
    # alternating rounds in one process; a process of its own, since a process whose OpenMP
    # threads ran cannot fork a child that lives (this benchmark forks the others).
    import sys, json
    import numba
    import numpy as np
    from tools.bench import _interleaved, vector_env_stepper
    from haptic_gym.tasks.contact.core import step_one_env
    from haptic_gym.envs.vector import HapticVectorEnv

    @numba.njit(parallel=True)
    def step_envs_prange(loop, task, params, state, episodes, actions, observation, outputs,
                         records, ticks):
        for env in numba.prange(state.shape[0]):
            ticks[env] = step_one_env(loop[0], task[0], params[env], state[env], episodes[env],
                                   actions[env], observation[env].values, records, outputs,
                                   env)

    n, seconds, rounds = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    threads = HapticVectorEnv(num_envs=n, autoreset_mode="SameStep")
    prange = HapticVectorEnv(num_envs=n, autoreset_mode="SameStep")
    core = prange.core
    core._chunk_args = [(core.loop, core.task, core.params, core.state, core.episodes,
                         core.actions, core._observation_rows, core.outputs, core.records,
                         core.ticks)]
    core._compiled_step = step_envs_prange
    action = np.array([0.0], dtype=np.float32)
    rates = _interleaved({"threads": vector_env_stepper(threads, action),
                          "prange": vector_env_stepper(prange, action)}, seconds, rounds)
    rates["layer"] = numba.threading_layer()
    print(json.dumps(rates))
""")

_SCALING = textwrap.dedent("""
    import sys, time
    import numpy as np
    from haptic_gym.envs.vector import HapticVectorEnv

    def resident() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096

    n, seconds = int(sys.argv[1]), float(sys.argv[2])
    # compiled before measuring
    warm = HapticVectorEnv(num_envs=256, scenario="randomized", autoreset_mode="SameStep")
    warm.reset(seed=0)
    warm.step(np.zeros((256, 1), dtype=np.float32))
    del warm
    before = resident()
    envs = HapticVectorEnv(num_envs=n, scenario="randomized", autoreset_mode="SameStep")
    start = time.perf_counter()
    envs.reset(seed=0)
    reset = time.perf_counter() - start
    actions = np.full((n, 1), -0.5, dtype=np.float32)
    envs.step(actions)
    # Within the first episodes: the batch starts together, so its autoresets would come as
    # one wave of n resets (the reset column's cost) at a batch-size-dependent point of the run.
    last = int(envs.core.episodes["num_steps"].min()) - 2
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds and steps < last:
        envs.step(actions)
        steps += 1
    rate = steps * n / (time.perf_counter() - start)
    after = resident()
    print(after, (after - before) / n, reset, rate)
""")


#: The repository's root: the fresh interpreters import this module's package from it.
_REPO = Path(__file__).resolve().parents[1]


def _python(source: str, *args: str, env: dict | None = None) -> str:
    """Run ``source`` in a fresh interpreter (at the repository's root); its last line of
    output."""
    out = subprocess.run([sys.executable, "-c", source, *args], check=True, capture_output=True,
                         text=True, env=env, cwd=_REPO)
    return out.stdout.strip().splitlines()[-1]


def threads_against_prange(num_envs: int, seconds: float, rounds: int) -> dict:
    """Env-steps/s of the native vector env at ``num_envs`` (``a = 0``) on this package's
    fork-safe threads and on numba's ``prange`` over the same per-env step, in one fresh
    process, alternating rounds; and their ratio."""
    rates = json.loads(_python(_THREADS, str(num_envs), str(seconds), str(rounds)))
    rates["ratio"] = rates["threads"] / rates["prange"]
    return rates


def first_step_times() -> dict[str, float]:
    """Wall time [s] from a fresh interpreter to the first step of a single and a 512-env vector
    env, with numba's on-disk cache cold (empty) and then warm."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        env.pop("NUMBA_DISABLE_JIT", None)
        cold = float(_python(_FIRST_STEP, env=env))
        warm = float(_python(_FIRST_STEP, env=env))
    return {"cold_cache": cold, "warm_cache": warm}


def scaling(sizes: Sequence[int], seconds: float) -> dict[str, dict[str, float]]:
    """Resident memory, memory per env, reset time and env-steps/s of ``Randomized-v0`` at each
    batch size, each in a fresh process."""
    out = {}
    for n in sizes:
        resident, per_env, reset, rate = map(float, _python(_SCALING, str(n), str(seconds))
                                             .split())
        out[str(n)] = {"resident_bytes": resident, "bytes_per_env": per_env,
                       "reset_seconds": reset, "env_steps_per_second": rate}
    return out


def main_job_time() -> float:
    """Wall time [s] of ``python -m baselines.benchmark`` (the main job's baseline half) in a
    fresh process, writing into a temporary directory."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "baselines.benchmark", "--out", out,
                        "--no-progress"], check=True, capture_output=True)
        return time.perf_counter() - start


def report(result: dict) -> str:
    """Markdown tables of a :func:`run` (and of the optional measurements in ``result``)."""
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
        "| native / CartPoleVectorEnv | native / SyncVectorEnv | native, a = 0 "
        "| native, a = 0 / CartPoleVectorEnv |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for n, row in result["vector"].items():
        lines.append(f"| {n} | {row['haptic_native']:.0f} | {row['CartPoleVectorEnv']:.0f} | "
                     f"{row['haptic_SyncVectorEnv']:.0f} | {row['ratio_vs_CartPoleVectorEnv']:.2f}"
                     f" | {row['ratio_vs_SyncVectorEnv']:.1f} | {row['haptic_native_damped']:.0f}"
                     f" | {row['damped_ratio_vs_CartPoleVectorEnv']:.2f} |")
    if "threads" in result.get("stepping", {}):
        t = result["stepping"]
        lines += ["", f"| {t['num_envs']} envs, a = 0 | env-steps/s |", "|---|---|",
                  f"| fork-safe threads (the envs' own) | {t['threads']:.0f} |",
                  f"| numba prange ({t['layer']} layer) | {t['prange']:.0f} |",
                  f"| threads / prange | {t['ratio']:.2f} |"]
    if "first_step" in result:
        t = result["first_step"]
        lines += ["", "| first step of a fresh process | wall time [s] |", "|---|---|",
                  f"| numba cache cold (everything compiled) | {t['cold_cache']:.1f} |",
                  f"| numba cache warm | {t['warm_cache']:.1f} |"]
    if "scaling" in result:
        lines += ["", "| Randomized-v0 envs | resident memory [MB] | per env [KB] | reset [s] "
                  "| env-steps/s |", "|---|---|---|---|---|"]
        for n, row in result["scaling"].items():
            lines.append(f"| {n} | {row['resident_bytes'] / 1e6:.0f} | "
                         f"{row['bytes_per_env'] / 1e3:.1f} | {row['reset_seconds']:.1f} | "
                         f"{row['env_steps_per_second']:.0f} |")
    if "main_job_baselines_seconds" in result:
        lines += ["", f"`python -m baselines.benchmark` (the main job's baseline half): "
                      f"{result['main_job_baselines_seconds']:.0f} s"]
    lines += ["", f"threads: {result.get('threads', 1)}"]
    return "\n".join(lines)


#: The policies ``--scoring`` times: the shipped agent (NumPy export, a decision every 10
#: ticks), a law itself and its damping form (a decision every tick).
SCORING_POLICIES = ("agents/reference", "baseline:zero", "damping-form:zero")


def _single_env_evaluate(name: str, env_kwargs: dict, make_policy: Callable, seeds: Sequence,
                         scenario_label: str) -> list[dict]:
    """The loop the batched evaluation replaced, the peer of ``--scoring``: one single env,
    one episode after another (:func:`haptic_gym.evaluation.episodes.run_episode`)."""
    from haptic_gym.envs.haptic_env import HapticEnv
    from haptic_gym.evaluation.episodes import run_episode

    env = HapticEnv(**env_kwargs)
    policy = make_policy(env)
    return [{"scenario": scenario_label, "controller": name, "seed": int(seed),
             **run_episode(env, policy, int(seed))} for seed in seeds]


def scoring_times(specs: Sequence[str] = SCORING_POLICIES, rounds: int = 1) -> dict:
    """Seconds to score each policy under protocol v1 (its episodes, then the whole card) with
    the batched evaluation and with the single-env loop, alternating, in one process (the
    references read from the protocol's shipped file, once). Each pair's cards must be the
    same card (checked), so the two time the same work. Then, in fresh interpreters, the wall
    time of the command a user runs, ``python -m haptic_gym.score agents/reference``, under
    v1 and under v2 (imports, the compiled kernels' load and the episodes fingerprint
    included)."""
    from unittest import mock

    from haptic_gym import score as scoring

    # v1, the protocol these measurements were first made under.
    protocol = scoring.get_protocol("v1")
    scoring.score_many([scoring.resolve("constant:-1")], protocol)  # compiled kernels, refs
    out: dict = {"episodes": sum(len(protocol.seeds(e)) for e in protocol.env_ids),
                 "policies": {}}
    for spec in specs:
        contestant = scoring.resolve(spec)
        jobs = [(contestant, env_id) for env_id in protocol.env_ids]
        times: dict[str, dict[str, list[float]]] = {"batched": {"episodes": [], "card": []},
                                                    "single": {"episodes": [], "card": []}}
        cards = {}
        for _ in range(rounds):
            for mode in ("single", "batched"):
                patch = (mock.patch.object(scoring.running, "evaluate_policy", _single_env_evaluate)
                         if mode == "single" else contextlib.nullcontext())
                with patch:
                    started = time.perf_counter()
                    scoring.running._run(jobs, protocol, 1, False)
                    times[mode]["episodes"].append(time.perf_counter() - started)
                    started = time.perf_counter()
                    cards[mode] = scoring.score(contestant, protocol)
                    times[mode]["card"].append(time.perf_counter() - started)
        same = json.dumps(cards["single"], sort_keys=True) == json.dumps(cards["batched"],
                                                                          sort_keys=True)
        if not same:
            raise RuntimeError(f"{spec}: the batched card differs from the single loop's")
        out["policies"][spec] = {mode: {part: float(np.median(v)) for part, v in parts.items()}
                                 for mode, parts in times.items()}
    out["command"] = {}
    for name in ("v1", "v2"):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "haptic_gym.score", "agents/reference",
                        "--protocol", name, "--no-progress"], check=True, cwd=_REPO,
                       capture_output=True)
        out["command"][name] = time.perf_counter() - started
    return out


def scoring_report(times: dict) -> str:
    """The ``scoring-bench`` block: per policy, single-env loop against batched evaluation,
    and the scoring command's wall time."""
    lines = [f"Scoring one policy under protocol v1 ({times['episodes']} held-out episodes; "
             "the references read from the protocol's shipped file), the single-env loop "
             "against the batched evaluation, in one run (`python -m tools.bench --scoring "
             "--readme README.md`; the same card both ways, checked):", "",
             "| policy | episodes: single loop [s] | episodes: batched [s] | ratio | "
             "card: single loop [s] | card: batched [s] | ratio |",
             "|---|---|---|---|---|---|---|"]
    for spec, modes in times["policies"].items():
        single, batched = modes["single"], modes["batched"]
        lines.append(f"| `{spec}` | {single['episodes']:.1f} | {batched['episodes']:.1f} | "
                     f"{single['episodes'] / batched['episodes']:.1f} | "
                     f"{single['card']:.1f} | {batched['card']:.1f} | "
                     f"{single['card'] / batched['card']:.1f} |")
    lines += ["", "A card's time beyond its episodes is the statistics (rliable's stratified "
                  "bootstrap, 2000 replications of every interval), the same both ways. The "
                  "whole command, `python -m haptic_gym.score agents/reference`, in a fresh "
                  "interpreter (imports, the compiled kernels' load and the episodes "
                  "fingerprint included; only the agent's episodes played): "
                  + "; ".join(f"{name} {seconds:.1f} s"
                              for name, seconds in times["command"].items()) + "."]
    return "\n".join(lines)


def publish(args: argparse.Namespace, result: dict, text: str, block: str) -> None:
    """Print a measurement's table; write its JSON (``--json``) and its block (``--readme``)."""
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    if args.readme:
        replace_block(args.readme, block, text)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, help="write the measurements here")
    # Rounds of a second each, alternating: this machine's speed drifts over seconds.
    parser.add_argument("--seconds", type=float, default=6.0,
                        help="time per measurement [s], split into --rounds")
    parser.add_argument("--rounds", type=int, default=6, help="alternating rounds per comparison")
    parser.add_argument("--readme", type=Path, help="also replace the README's bench block")
    parser.add_argument("--scaling", type=int, nargs="*", default=[1024, 16384, 65536],
                        help="Randomized-v0 batch sizes for memory and throughput (none: skip)")
    parser.add_argument("--no-first-step", action="store_true",
                        help="skip the fresh-process first-step (compile) times")
    parser.add_argument("--main-job", action="store_true",
                        help="also time python -m baselines.benchmark")
    parser.add_argument("--scoring", action="store_true",
                        help="only the time to score a policy, batched evaluation against the "
                             "single-env loop (the scoring-bench block with --readme)")
    parser.add_argument("--teleop", action="store_true",
                        help="only the teleoperation ids beside the one-port id (the README's "
                             "teleop-bench block with --readme)")
    parser.add_argument("--fractional-delay", action="store_true",
                        help="only the tick with a fractional delay against the whole-sample "
                             "one (the README's delay-bench block with --readme)")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        print("error: --seconds must be > 0", file=sys.stderr)
        return 2
    if args.rounds < 1:
        print("error: --rounds must be >= 1", file=sys.stderr)
        return 2
    if any(n < 1 for n in args.scaling):
        print("error: --scaling sizes must be >= 1", file=sys.stderr)
        return 2
    if args.scoring:
        times = scoring_times()
        publish(args, times, scoring_report(times), "scoring-bench")
        return 0
    if args.teleop:
        teleop = teleop_throughput(args.seconds, args.rounds)
        publish(args, teleop, teleop_report(teleop), "teleop-bench")
        return 0
    if args.fractional_delay:
        delay = fractional_delay(args.seconds, args.rounds)
        publish(args, delay, fractional_delay_report(delay), "delay-bench")
        return 0
    result = run(args.seconds, rounds=args.rounds)
    result["stepping"] = {"num_envs": 1024,
                          **threads_against_prange(1024, args.seconds, args.rounds)}
    if not args.no_first_step:
        result["first_step"] = first_step_times()
    if args.scaling:
        result["scaling"] = scaling(args.scaling, args.seconds)
    if args.main_job:
        result["main_job_baselines_seconds"] = main_job_time()
    publish(args, result, report(result), "bench")
    return 0


if __name__ == "__main__":
    sys.exit(main())
