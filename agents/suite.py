"""PPO trained on the whole suite: a training distribution over the scenarios' intents.

    python -m agents.suite --seeds 0 1 2 [--timesteps 2000000] [--out DIR] [--ship agents/runs-v1]
    python -m agents.suite --conf agents/hyperparams/ppo_tuned_v1.yml --method ppo-swept-suite ...
    python -m agents.suite --algo ppo_lstm --method ppo-lstm-suite ...

The rows trained on ``HapticGym/Randomized-v1`` alone meet contact only: scored on
``ActiveDisplay-v1``, where the VE releases stored energy on purpose, they damp the release. Here
the training envs are rows of every id the v4 aggregate weighs, in equal numbers
(:data:`SUITE`: 2 of 8 each), the presets drawing their hands from the training split
(``randomize_hand``); checkpoints are selected on the same mix of validation episodes (8 of each
id's validation split, the mean return over the 32). The test split plays no part.

The hyperparameters are by default v0's tuned PPO's (``agents/hyperparams/ppo_tuned.yml``,
untuned for this mix), shipped as ``agents/runs-v1/ppo-suite-seedN`` (rows
``ppo-suite-v1-seedN``). ``--conf agents/hyperparams/ppo_tuned_v1.yml --method ppo-swept-suite``
trains the -v1 study's best trial on the same mix instead (``ppo-swept-suite-seedN``, rows
``ppo-swept-suite-v1-seedN``): the entry swept on Randomized-v1 alone, not swept again here. The
observation is the shipped agents' (the last 4 frames, one decision per 10 servo ticks).

``--algo ppo_lstm`` trains sb3-contrib's RecurrentPPO instead, with ``ppo_lstm.yml``'s
Randomized-v1 entry (the LSTM row ``ppo-lstm-v1``'s, untuned for this mix) on single frames
(:data:`RECURRENT_ENV_KWARGS`: its memory is the LSTM's), shipped as its SB3 archive (the NumPy
export has no LSTM).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

import haptic_gym

__all__ = ["ENV_KWARGS", "SUITE", "ConcatVecEnv", "make_suite_env", "train_suite"]

#: Training rows per id, of the 8 the tuned PPO runs: each id the v4 aggregate weighs,
#: equally.
SUITE = {"HapticGym/WallContact-v1": 2, "HapticGym/Resetting-v1": 2,
         "HapticGym/ActiveDisplay-v1": 2, "HapticGym/Randomized-v1": 2}
#: The observation and decision period (the shipped agents').
ENV_KWARGS = {"action_repeat": 10, "history": 4}
#: A recurrent policy's: one frame, the past in its LSTM state (``ppo-lstm-v1``'s).
RECURRENT_ENV_KWARGS = {"action_repeat": 10, "history": 1}
#: The algorithms the suite trains, each with its default hyperparameter file and observation.
SUITE_ALGOS = {"ppo": (Path(__file__).parent / "hyperparams" / "ppo_tuned.yml", ENV_KWARGS),
               "ppo_lstm": (Path(__file__).parent / "hyperparams" / "ppo_lstm.yml",
                            RECURRENT_ENV_KWARGS)}
#: Validation episodes per id at each evaluation.
VALIDATION_PER_ID = 8
#: A method's name, as a row's prefix: ``<method>-v1-seedN``.
METHOD_NAME = re.compile(r"[a-z][a-z0-9-]*")


class ConcatVecEnv(VecEnv):
    """Several SB3 ``VecEnv``s of one observation and action space as one, their rows in order
    (``seed(s)`` seeds row ``i`` with ``s + i``, as one vector env's rows)."""

    def __init__(self, envs: Sequence[VecEnv]) -> None:
        if not envs:
            raise ValueError("ConcatVecEnv needs at least one env")
        first = envs[0]
        for env in envs[1:]:
            if env.observation_space != first.observation_space \
                    or env.action_space != first.action_space:
                raise ValueError("ConcatVecEnv's envs must share observation and action spaces")
        self.envs = list(envs)
        self.starts = np.cumsum([0] + [env.num_envs for env in envs])
        super().__init__(int(self.starts[-1]), first.observation_space, first.action_space)

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        for env, start in zip(self.envs, self.starts, strict=False):
            env.seed(None if seed is None else int(seed) + int(start))
        return [None if seed is None else int(seed) + i for i in range(self.num_envs)]

    def reset(self) -> np.ndarray:
        return np.concatenate([env.reset() for env in self.envs])

    def step_async(self, actions: np.ndarray) -> None:
        for env, lo, hi in zip(self.envs, self.starts[:-1], self.starts[1:], strict=True):
            env.step_async(actions[lo:hi])

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = zip(*(env.step_wait() for env in self.envs), strict=True)
        return (np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones),
                [info for group in infos for info in group])

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _split(self, indices: VecEnvIndices) -> list[tuple[VecEnv, list[int]]]:
        rows = list(self._get_indices(indices))
        out = []
        for env, lo, hi in zip(self.envs, self.starts[:-1], self.starts[1:], strict=True):
            mine = [int(i - lo) for i in rows if lo <= i < hi]
            if mine:
                out.append((env, mine))
        return out

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [v for env, rows in self._split(indices) for v in env.get_attr(attr_name, rows)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env, rows in self._split(indices):
            env.set_attr(attr_name, value, rows)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return [v for env, rows in self._split(indices)
                for v in env.env_method(method_name, *method_args, indices=rows,
                                        **method_kwargs)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [v for env, rows in self._split(indices)
                for v in env.env_is_wrapped(wrapper_class, rows)]


def make_suite_env(split: str, rows_per_id: dict[str, int], seed: int,
                   env_kwargs: dict[str, Any] | None = None) -> ConcatVecEnv:
    """One env of ``rows_per_id[id]`` rows of each id on ``split`` (the presets drawing their
    hands there), seeded with ``seed``.

    Raises:
        ValueError: on the test split (the score's), or an id that is not a contact id.
    """
    from haptic_gym.envs.sb3 import make_sb3_vec_env
    from haptic_gym.tasks import task_of

    if split not in ("train", "validation"):
        raise ValueError(f"the suite trains and selects on train and validation, not {split!r}")
    kwargs = dict(ENV_KWARGS if env_kwargs is None else env_kwargs)
    envs = []
    for env_id, rows in rows_per_id.items():
        if task_of(env_id).name != "contact":
            raise ValueError(f"{env_id} is not a contact id")
        preset = haptic_gym.ENV_IDS[env_id].get("scenario") != "randomized"
        extra = {"split": split, **({"randomize_hand": True} if preset else {})}
        envs.append(make_sb3_vec_env(env_id, rows, **kwargs, **extra))
    env = ConcatVecEnv(envs)
    env.seed(seed)
    return env


def train_suite(seed: int, timesteps: int, out: Path, eval_freq: int = 100_000,
                hyperparams: Path | None = None, method: str = "ppo-suite",
                algo: str = "ppo") -> Path:
    """One ``algo`` run (:data:`SUITE_ALGOS`) on :data:`SUITE` with ``hyperparams``'
    Randomized-v1 entry (by default the algorithm's file), its checkpoint selected on the
    validation mix; returns the run folder (``agents.train``'s layout), its ``agent.json``
    naming ``method``.

    Raises:
        ValueError: on an algorithm the suite does not train, a method name that cannot name a
            row, or hyperparameters for another number of envs than the suite's rows.
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.train import (
        EVAL_SEED,
        build_model,
        evaluate_string,
        load_hyperparams,
        save_run,
        validation_callback,
    )

    if algo not in SUITE_ALGOS:
        raise ValueError(f"the suite trains {', '.join(SUITE_ALGOS)}, not {algo!r}")
    if not METHOD_NAME.fullmatch(method):
        raise ValueError(f"method {method!r} is not a lower-case name of letters, digits and '-'")
    default_conf, env_kwargs = SUITE_ALGOS[algo]
    hyperparams = default_conf if hyperparams is None else Path(hyperparams)
    hyper = load_hyperparams(algo, "HapticGym/Randomized-v1", hyperparams)
    n_envs = sum(SUITE.values())
    if int(hyper["n_envs"]) != n_envs:
        raise ValueError(f"the suite has {n_envs} rows, the hyperparameters {hyper['n_envs']}")
    run_dir = out / f"suite__{method}__{seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir.mkdir(parents=True, exist_ok=True)
    validation = {env_id: VALIDATION_PER_ID for env_id in SUITE}
    episodes = sum(validation.values())
    norm = evaluate_string(hyper["normalize"])
    venv = VecNormalize(VecMonitor(make_suite_env("train", SUITE, seed, env_kwargs)), **norm)
    eval_venv = VecNormalize(VecMonitor(make_suite_env("validation", validation, EVAL_SEED,
                                                       env_kwargs)),
                             training=False, norm_reward=False,
                             **{k: v for k, v in norm.items() if k != "norm_reward"})
    model = build_model(algo, venv, hyper, seed, run_dir)
    callback = validation_callback(eval_venv, run_dir, max(1, eval_freq // n_envs), episodes,
                                   EVAL_SEED)
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=callback, progress_bar=False,
                tb_log_name="tensorboard")
    wall = time.perf_counter() - start
    callback.evaluate_final()
    save_run(run_dir / "last", model, model.get_vec_normalize_env())
    chosen = run_dir / "best" if (run_dir / "best").is_dir() else run_dir / "last"
    for name in ("model.zip", "obs_normalization.npz"):
        if (chosen / name).is_file():
            shutil.copy2(chosen / name, run_dir / name)
    shutil.rmtree(run_dir / "best", ignore_errors=True)
    meta = {"algo": algo, "method": method, "env_id": "HapticGym/Randomized-v1",
            "suite": SUITE,
            "env_kwargs": env_kwargs, "seed": seed, "timesteps": int(model.num_timesteps),
            "timesteps_asked": timesteps, "n_envs": n_envs, "wall_time_s": wall,
            "servo_ticks_per_step": int(env_kwargs["action_repeat"]),
            "selected": {"split": "validation", "episodes": episodes,
                         "per_id": validation, "eval_seed": EVAL_SEED,
                         "step": callback.best_step, "mean_return": callback.best_mean_reward,
                         "evaluations": callback.evaluations},
            "hyperparams": {k: (v if isinstance(v, (int, float, str, bool)) else str(v))
                            for k, v in hyper.items()},
            "command": f"python -m agents.suite --seeds {seed} --timesteps {timesteps} "
                       f"--eval-freq {eval_freq} --out {out}"
                       + ("" if algo == "ppo" else f" --algo {algo}")
                       + ("" if hyperparams == default_conf and method == "ppo-suite"
                          else f" --conf {hyperparams} --method {method}")}
    (run_dir / "agent.json").write_text(json.dumps(meta, indent=1) + "\n")
    venv.close()
    eval_venv.close()
    return run_dir


def ship(run: Path, to: Path) -> Path:
    """``to/<method>-seedN``: the run's NumPy actor (a recurrent run's SB3 archive and
    observation statistics: the export has no LSTM), validation log and ``agent.json``."""
    from agents.export import export_agent
    from agents.policy import load_agent
    from agents.report import NOT_EXPORTABLE

    agent = load_agent(run)
    folder = to / f"{agent.meta.get('method', 'ppo-suite')}-seed{agent.meta['seed']}"
    folder.mkdir(parents=True, exist_ok=True)
    if agent.meta["algo"] in NOT_EXPORTABLE:
        for name in ("model.zip", "obs_normalization.npz"):
            shutil.copy2(run / name, folder / name)
    else:
        export_agent(agent).save(folder / "policy_numpy.npz")
    shutil.copy2(run / "evaluations.npz", folder / "evaluations.npz")
    (folder / "agent.json").write_text(json.dumps(agent.meta, indent=1) + "\n")
    return folder


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.suite", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--timesteps", type=int, default=2_000_000)
    parser.add_argument("--eval-freq", type=int, default=100_000)
    parser.add_argument("--out", type=Path, default=Path("runs"))
    parser.add_argument("--ship", type=Path, help="also ship each run here")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--algo", default="ppo", choices=sorted(SUITE_ALGOS))
    parser.add_argument("--conf", type=Path, default=None,
                        help="hyperparameter file whose HapticGym/Randomized-v1 entry is trained "
                             "(default: the algorithm's, agents/hyperparams/ppo_tuned.yml or "
                             "ppo_lstm.yml)")
    parser.add_argument("--method", default="ppo-suite",
                        help="the method's name in agent.json and the shipped folder")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads)
    try:
        for seed in args.seeds:
            run = train_suite(seed, args.timesteps, args.out, args.eval_freq, args.conf,
                              args.method, args.algo)
            print(run, flush=True)
            if args.ship:
                print(ship(run, args.ship), flush=True)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
