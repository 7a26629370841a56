"""Training throughput, before and after, side by side in one run, quiet and under contention.

    python -m tools.bench_training [--before REV] [--decisions N] [--load 2]
                                   [--json PATH] [--readme README.md]
    python -m tools.bench_training --compare-runs LABEL=GLOB ... [--readme README.md]

The peer is this repository at ``--before`` (default :data:`BEFORE`, the commit before the
throughput work), checked out into a temporary worktree; the same measurements run on it and on
the working tree, each in a fresh interpreter, alternating, once on a quiet machine and once
with ``--load`` busy processes beside it (two by default: several seeds at once on two cores,
the case a shared workstation is in). Measured:

- **episode starts**: the median wall time of a ``HapticGym/Randomized-v0`` reset (the plant's
  discretisation and the friction tables), one env;
- **rendering**: steps/s of an unrendered ``render_mode="rgb_array"`` single env against
  ``render_mode=None`` (what SB3's ``make_vec_env`` asks for);
- **training**: decisions/s of ``model.learn`` (no validation callback), the share of the wall
  time in the native vector env's step (``env``), in the adapter and SB3's vector wrappers
  (``adapter``: ``VecMonitor``, ``VecNormalize``), in ``train()`` (``learner``) and the rest of
  the rollout (``inference``: the policy's forward pass and the buffer); each through
  :func:`agents.train.make_training`, the code ``python -m agents.train`` runs, torch on one
  thread (``--threads 1``, as the shipped agents were trained). Setups: the shipped one (8 envs,
  the shipped agent's hyperparameters, 10 ticks a decision, 4 frames), the large batch of
  ``agents/hyperparams/ppo_large_batch.yml`` at 64 envs and at 256 (there with 64 steps a
  rollout per env, the same rollout of 16,384 decisions), and 8 envs through SB3's
  ``make_vec_env`` and ``DummyVecEnv``; and sb3-contrib's RecurrentPPO
  (``agents/hyperparams/ppo_lstm.yml``, one frame, 32,768 decisions) after only, with
  sb3-contrib's policy and with the same policy's training pass in one LSTM call a sequence
  (:data:`RECURRENT_SETUPS`; their ratio in the same run under the table).

A rate is of one run on a noisy machine: compare the ratios within a run.

``--compare-runs`` reads training runs instead (``agents.train`` folders, a glob per label):
their validation returns (the same 32 episodes at every evaluation) at equal decisions, mean
and spread over seeds, the selected checkpoint's return and the wall time per run; it is how
a setup is shown to learn as well per decision as another (the ``training-compare`` block).
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Iterator, Sequence
from pathlib import Path

from tools.bench import publish

ROOT = Path(__file__).resolve().parents[1]
#: The commit before the throughput work: the peer.
BEFORE = "79022e4"
ENV_ID = "HapticGym/Randomized-v0"
#: The shipped agent's env options (agents/reference/agent.json).
SHIPPED_ENV_KWARGS = {"action_repeat": 10, "history": 4}

_RESETS = textwrap.dedent("""
    import json, time
    import numpy as np, gymnasium as gym, haptic_gym
    env = gym.make("HapticGym/Randomized-v0").unwrapped
    env.reset(seed=0)
    times = []
    for seed in range(1, 61):
        start = time.perf_counter()
        env.reset(seed=seed)
        times.append(time.perf_counter() - start)
    print(json.dumps({"reset_ms": 1e3 * float(np.median(times))}))
""")

_RENDER = textwrap.dedent("""
    import json, time
    import numpy as np, gymnasium as gym, haptic_gym
    action = np.array([0.0], dtype=np.float32)
    rates = {"none": [], "rgb_array": []}
    for _ in range(3):
        for mode in ("none", "rgb_array"):
            env = gym.make("HapticGym/Randomized-v0", action_repeat=10,
                           render_mode=None if mode == "none" else mode).unwrapped
            env.reset(seed=0)
            for _ in range(50):
                env.step(action)
            count, start = 0, time.perf_counter()
            while time.perf_counter() - start < 1.0:
                _, _, terminated, truncated, _ = env.step(action)
                count += 1
                if terminated or truncated:
                    env.reset()
            rates[mode].append(count / (time.perf_counter() - start))
    print(json.dumps({mode: float(np.median(v)) for mode, v in rates.items()}))
""")

_TRAIN = textwrap.dedent("""
    import json, sys, time
    from pathlib import Path
    import torch
    torch.set_num_threads(1)
    from agents.train import build_model, load_hyperparams, make_training
    conf, overrides, n_envs, decisions, vec, env_kwargs, algo = (
        sys.argv[1], json.loads(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5],
        json.loads(sys.argv[6]), sys.argv[7])
    hyper = {**load_hyperparams(algo, "HapticGym/Randomized-v0", Path(conf)), **overrides}
    if vec == "native":
        model, venv, _ = make_training(algo, "HapticGym/Randomized-v0", hyper, 0, n_envs,
                                       env_kwargs, 1, None)
        inner = model.env
        while not hasattr(inner, "core"):
            inner = inner.venv
        simulated = inner
    else:
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import VecNormalize
        import haptic_gym
        venv = VecNormalize(make_vec_env("HapticGym/Randomized-v0", n_envs=n_envs, seed=0,
                                         env_kwargs=env_kwargs), gamma=0.995)
        model = build_model("ppo", venv, hyper, 0, None)
        simulated = None
    times = {"env": 0.0, "step": 0.0, "learner": 0.0}

    def timed(function, key):
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                times[key] += time.perf_counter() - start
        return wrapper

    if simulated is not None:
        simulated.step = timed(simulated.step, "env")
    model.env.step = timed(model.env.step, "step")
    model.train = timed(model.train, "learner")
    start = time.perf_counter()
    model.learn(total_timesteps=decisions)
    wall = time.perf_counter() - start
    out = {"decisions": int(model.num_timesteps), "seconds": wall,
           "decisions_per_second": model.num_timesteps / wall,
           "learner": times["learner"] / wall,
           "inference": (wall - times["step"] - times["learner"]) / wall}
    if simulated is not None:
        out["env"] = times["env"] / wall
        out["adapter"] = (times["step"] - times["env"]) / wall
    else:
        out["env_and_adapter"] = times["step"] / wall
    print(json.dumps(out))
""")


#: RecurrentPPO's two policies, side by side in one run: sb3-contrib's, whose training pass
#: steps the LSTM one time step at a time, and the same function in one LSTM call a sequence
#: (``haptic_gym.controllers.recurrent_policy``).
RECURRENT_SETUPS = {
    "MlpLstmPolicy": "RecurrentPPO (LSTM 64), 8 envs, native, sb3-contrib's stepwise loop",
    "WholeSequenceMlpLstmPolicy": "RecurrentPPO (LSTM 64), 8 envs, native, one LSTM call a "
                                  "sequence",
}


def setups(decisions: int) -> list[dict]:
    """The training setups: label, hyperparameter file, overrides, envs, vectorisation."""
    large = "agents/hyperparams/ppo_large_batch.yml"
    return [
        {"label": "shipped, 8 envs, native", "conf": "agents/hyperparams/ppo_tuned.yml",
         "overrides": {}, "n_envs": 8, "vec": "native"},
        {"label": "large batch, 64 envs, native", "conf": large, "overrides": {},
         "n_envs": 64, "vec": "native", "after_only": True},
        {"label": "large batch, 256 envs, native", "conf": large,
         "overrides": {"n_steps": 64}, "n_envs": 256, "vec": "native", "after_only": True},
        {"label": "shipped, 8 envs, make_vec_env + DummyVecEnv",
         "conf": "agents/hyperparams/ppo_tuned.yml", "overrides": {}, "n_envs": 8,
         "vec": "dummy"},
        *({"label": label, "algo": "ppo_lstm", "conf": "agents/hyperparams/ppo_lstm.yml",
           "overrides": {"policy": policy}, "n_envs": 8, "vec": "native", "after_only": True,
           "env_kwargs": {"action_repeat": 10, "history": 1}, "decisions": 32_768}
          for policy, label in RECURRENT_SETUPS.items()),
    ]


def recurrent_ratios(result: dict) -> dict[str, float]:
    """Per machine condition, RecurrentPPO's decisions/s with the one-call policy over
    sb3-contrib's, both measured in the same run."""
    stepwise, whole = RECURRENT_SETUPS.values()
    out = {}
    for condition, rows in result["conditions"].items():
        rate = {row["label"]: row["after"]["decisions_per_second"] for row in rows["training"]}
        if stepwise in rate and whole in rate:
            out[condition] = rate[whole] / rate[stepwise]
    return out


@contextlib.contextmanager
def worktree(rev: str) -> Iterator[Path]:
    """This repository at ``rev``, checked out into a temporary folder (removed after)."""
    folder = Path(tempfile.mkdtemp(prefix="haptic-gym-before-"))
    subprocess.run(["git", "worktree", "add", "--detach", "--quiet", str(folder), rev],
                   cwd=ROOT, check=True)
    try:
        yield folder
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(folder)], cwd=ROOT,
                       check=False)


@contextlib.contextmanager
def busy(count: int) -> Iterator[None]:
    """``count`` processes spinning on a core each, for as long as the block runs."""
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                for _ in range(count)]
    try:
        yield
    finally:
        for process in spinners:
            process.kill()
            process.wait()


def _child(root: Path, source: str, *args: str) -> dict:
    """Run ``source`` in a fresh interpreter importing the package from ``root``."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    env["PYTHONPATH"] = str(root)
    out = subprocess.run([sys.executable, "-c", source, *args], check=True,
                         capture_output=True, text=True, cwd=root, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(roots: dict[str, Path], decisions: int, load: int) -> dict:
    """Every measurement on every root, quiet and loaded, alternating roots."""
    for root in roots.values():  # compile each tree's tick into its own cache first
        _child(root, _RESETS)
    result: dict = {"decisions": decisions, "load": load, "conditions": {}}
    for condition, spinners in (("quiet", 0), ("loaded", load)):
        rows: dict = {"resets": {}, "render": {}, "training": []}
        with busy(spinners):
            for name, root in roots.items():
                rows["resets"][name] = _child(root, _RESETS)["reset_ms"]
                rows["render"][name] = _child(root, _RENDER)
            for setup in setups(decisions):
                row = {"label": setup["label"]}
                for name, root in roots.items():
                    if setup.get("after_only") and name != "after":
                        continue
                    conf = setup["conf"]
                    if name == "after" and conf.endswith("ppo_tuned.yml"):
                        conf = "agents/hyperparams/ppo.yml"  # the same values, now the default
                    row[name] = _child(
                        root, _TRAIN, conf, json.dumps(setup["overrides"]),
                        str(setup["n_envs"]), str(min(decisions, setup.get("decisions",
                                                                            decisions))),
                        setup["vec"], json.dumps(setup.get("env_kwargs", SHIPPED_ENV_KWARGS)),
                        setup.get("algo", "ppo"))
                rows["training"].append(row)
        result["conditions"][condition] = rows
    return result


def _shares(row: dict) -> str:
    if "env" in row:
        return (f"{row['env']:.0%} / {row['adapter']:.0%} / {row['inference']:.0%} / "
                f"{row['learner']:.0%}")
    return (f"{row['env_and_adapter']:.0%} (env + adapter) / {row['inference']:.0%} / "
            f"{row['learner']:.0%}")


def report(result: dict, before: str) -> str:
    """The ``training-bench`` block."""
    shipped_before = result["conditions"]["loaded"]["training"][0]["before"][
        "decisions_per_second"]
    lines = [f"Training throughput before (`{before}`) and after, in one run of `python -m "
             f"tools.bench_training --readme README.md` ({result['decisions']:,} decisions a "
             f"setup, PPO, torch on one thread; loaded: {result['load']} busy processes "
             f"beside it on this 2-core machine). Shares of the wall time: env / adapter and "
             f"SB3's wrappers / inference and buffer / learner.", "",
             "| machine | setup | before [decisions/s] | after [decisions/s] | after / "
             "shipped before (loaded) | after: shares |", "|---|---|---|---|---|---|"]
    for condition, rows in result["conditions"].items():
        for row in rows["training"]:
            after = row["after"]["decisions_per_second"]
            old = row.get("before", {}).get("decisions_per_second")
            lines.append(f"| {condition} | {row['label']} | "
                         f"{f'{old:,.0f}' if old else '-'} | {after:,.0f} | "
                         f"{after / shipped_before:.1f}x | {_shares(row['after'])} |")
    ratios = recurrent_ratios(result)
    if ratios:
        lines += ["", "RecurrentPPO with its training pass in one LSTM call a sequence, against "
                      "sb3-contrib's stepwise loop (the same function), in this run: "
                  + ", ".join(f"{ratio:.1f}x {condition}"
                              for condition, ratio in ratios.items()) + "."]
    lines += ["", "| machine | reset, before [ms] | reset, after [ms] | unrendered rgb_array / "
                  "render_mode=None, before | after |", "|---|---|---|---|---|"]
    for condition, rows in result["conditions"].items():
        render = {k: v["rgb_array"] / v["none"] for k, v in rows["render"].items()}
        lines.append(f"| {condition} | {rows['resets']['before']:.1f} | "
                     f"{rows['resets']['after']:.1f} | {render['before']:.2f} | "
                     f"{render['after']:.2f} |")
    return "\n".join(lines)


def compare_runs(groups: dict[str, list[Path]]) -> dict:
    """Per label: the runs' validation curves (decisions, mean return over the 32 episodes),
    their selected returns and wall times."""
    import numpy as np

    out: dict = {"references": _validation_references()}
    for label, runs in groups.items():
        curves, selected, walls, episodes, decisions = [], [], [], [], None
        for run in sorted(runs):
            with np.load(run / "evaluations.npz") as log:
                steps, returns = log["timesteps"], log["results"].mean(axis=1)
            meta = json.loads((run / "agent.json").read_text())
            # Evaluations every 100k decisions (a rollout may overshoot the mark), then one at
            # the end of training (-1 here).
            marks = np.round(steps / 1e5).astype(int) * 100_000
            if len(marks) > 1 and marks[-1] == marks[-2]:
                marks[-1] = -1
            decisions = marks if decisions is None else decisions
            if not np.array_equal(marks, decisions):
                raise ValueError(f"{run}: evaluated at other decisions than the label's first")
            curves.append(returns.tolist())
            selected.append(float(meta["selected"]["mean_return"]))
            # The selected evaluation's 32 episodes, for their IQM.
            best = int(np.argmax(returns))
            with np.load(run / "evaluations.npz") as log:
                episodes.append(log["results"][best].tolist())
            walls.append(float(meta["wall_time_s"]))
        out[label] = {"runs": [str(r) for r in sorted(runs)], "decisions": decisions.tolist(),
                      "curves": curves, "selected": selected, "wall_time_s": walls,
                      "selected_episodes": episodes,
                      "n_envs": meta["n_envs"]}
    return out


def _validation_references() -> dict:
    """The trivial policies on the 32 validation episodes every evaluation replays (seeds
    ``EVAL_SEED ..``, the validation split; a constant's return does not depend on the action
    repeat but for rounding): per episode, the constant of the grid best on their mean (the
    tuned constant, chosen on these same episodes) and each episode's best constant in
    hindsight (an oracle)."""
    import numpy as np

    from agents.train import EVAL_SEED, validation_env_kwargs
    from haptic_gym.controllers.policies import CONSTANT_GRID
    from haptic_gym.evaluation.episodes import constant_returns

    kwargs = validation_env_kwargs(ENV_ID, {**haptic_gym_env_kwargs(ENV_ID),
                                            **SHIPPED_ENV_KWARGS})
    returns = constant_returns(kwargs, CONSTANT_GRID, range(EVAL_SEED, EVAL_SEED + 32))
    tuned = int(np.argmax(returns.mean(axis=1)))
    return {"tuned-constant": returns[tuned].tolist(), "tuned_action": CONSTANT_GRID[tuned],
            "hindsight-constant": returns.max(axis=0).tolist()}


def haptic_gym_env_kwargs(env_id: str) -> dict:
    """The registered id's constructor kwargs."""
    import haptic_gym

    return dict(haptic_gym.ENV_IDS[env_id])


def compare_report(result: dict, command: str) -> str:
    """The ``training-compare`` block (``command``: the one that wrote it)."""
    import numpy as np

    from haptic_gym.evaluation.statistics import iqm

    references = result["references"]
    labels = [label for label in result if label != "references"]
    lines = ["Validation return (the same 32 episodes at every evaluation) at equal decisions, "
             f"mean ± std over seeds (`{command}`; each run's validation curve and "
             "`agent.json` are shipped there, from `python -m agents.train --algo ppo --seeds "
             "0 1 2 --threads 1`, and the same with `--conf "
             "agents/hyperparams/ppo_large_batch.yml`):", "",
             "| decisions | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    decisions = result[labels[0]]["decisions"]
    for i, mark in enumerate(decisions):
        cells = []
        for label in labels:
            values = np.array([c[i] for c in result[label]["curves"]])
            cells.append(f"{values.mean():.1f} ± {values.std():.1f}")
        lines.append(f"| {'end of training' if mark < 0 else f'{mark:,}'} | "
                     + " | ".join(cells) + " |")
    selected = [np.array(result[label]["selected"]) for label in labels]
    lines.append("| selected (best evaluation) | " + " | ".join(
        f"{v.mean():.1f} ± {v.std():.1f}" for v in selected) + " |")
    lines.append("| selected, IQM of its 32 episodes (mean over seeds) | " + " | ".join(
        f"{np.mean([iqm(np.array(e))[0] for e in result[label]['selected_episodes']]):.1f}"
        for label in labels) + " |")
    lines.append("| wall time per run [s] | " + " | ".join(
        f"{np.mean(result[label]['wall_time_s']):.0f} ({result[label]['n_envs']} envs)"
        for label in labels) + " |")
    tuned, hindsight = (np.array(references[k]) for k in ("tuned-constant",
                                                           "hindsight-constant"))
    lines += ["", f"On the same 32 episodes, the trivial policies: the constant damper best on "
              f"their mean (action {references['tuned_action']:g}, chosen on these very "
              f"episodes) {tuned.mean():.1f} (IQM {iqm(tuned)[0]:.1f}); each episode's best "
              f"constant in hindsight, an oracle, {hindsight.mean():.1f} (IQM "
              f"{iqm(hindsight)[0]:.1f})."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.bench_training", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", default=BEFORE, help="the peer's commit")
    parser.add_argument("--decisions", type=int, default=65_536,
                        help="decisions each training setup learns for")
    parser.add_argument("--load", type=int, default=2, help="busy processes when loaded")
    parser.add_argument("--json", type=Path, help="write the measurements here")
    parser.add_argument("--readme", type=Path, help="replace the training-bench block (or, "
                        "with --compare-runs, the training-compare block)")
    parser.add_argument("--compare-runs", nargs="+", metavar="LABEL=GLOB",
                        help="compare training runs' validation curves instead")
    args = parser.parse_args(argv)
    if args.compare_runs:
        groups = {}
        for item in args.compare_runs:
            label, sep, pattern = item.partition("=")
            runs = [Path(p) for p in sorted(glob.glob(pattern)) if Path(p, "agent.json").is_file()]
            if not sep or not runs:
                print(f"error: {item!r} is not LABEL=GLOB naming run folders", file=sys.stderr)
                return 2
            groups[label] = runs
        try:
            compared = compare_runs(groups)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        command = "python -m tools.bench_training --compare-runs " + " ".join(
            f"'{item}'" for item in args.compare_runs)
        publish(args, compared, compare_report(compared, command), "training-compare")
        return 0
    if args.decisions < 16_384 or args.load < 1:
        print("error: --decisions must be >= 16384 (one large-batch rollout) and --load >= 1",
              file=sys.stderr)
        return 2
    with worktree(args.before) as old:
        result = measure({"before": old, "after": ROOT}, args.decisions, args.load)
    result["before"] = args.before
    publish(args, result, report(result, args.before), "training-bench")
    return 0


if __name__ == "__main__":
    sys.exit(main())
