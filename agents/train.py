"""Train an SB3 dissipation policy on the native vector env.

    python -m agents.train --algo {ppo,sac,td3} --env HapticGym/Randomized-v0
                           [--timesteps N] [--seed S | --seeds S ...] [--n-envs K] [--out DIR]
                           [--env-kwargs action_repeat:10 ...]

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` (rl-zoo3's format; ``--timesteps``
and ``--n-envs`` override it), env options from ``agents/hyperparams/env_kwargs.yml`` (each
``--env-kwargs`` item replaces its key): with no options, ``--algo ppo`` trains the shipped
reference agent's setup (``agents/reference/agent.json``). Observations are normalised
(VecNormalize, statistics saved with the model). Checkpoints are selected on the validation
split (:func:`validation_env_kwargs`): the held-out test split is left to ``python -m
agents.report``. ``--seeds 0 1 2 3 4`` trains one run per seed. TensorBoard logs, the
selected and the last model and ``agent.json`` go under
``runs/{env_id}__{algo}__{seed}__{timestamp}/`` (``tensorboard --logdir runs``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import haptic_gym  # noqa: F401  (registers the tasks)
from agents.policy import ALGOS, algo_class, save_normalization
from haptic_gym.tasks import all_env_ids, task_of

HYPERPARAMS = Path(__file__).parent / "hyperparams"


def load_hyperparams(algo: str, env_id: str, conf: Path | None = None) -> dict[str, Any]:
    """The rl-zoo3-style entry for ``env_id`` in ``agents/hyperparams/{algo}.yml``."""
    path = conf or HYPERPARAMS / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"no hyperparameter file {path}")
    table = yaml.safe_load(path.read_text())
    if env_id not in table:
        raise ValueError(f"{path} has no entry for {env_id}")
    return dict(table[env_id])


def default_env_kwargs(env_id: str) -> dict[str, Any]:
    """The env options ``env_id`` trains with unless told otherwise
    (``agents/hyperparams/env_kwargs.yml``: the shipped agents')."""
    table = yaml.safe_load((HYPERPARAMS / "env_kwargs.yml").read_text())
    return dict(table.get(env_id) or {})


def parse_env_kwargs(items: Sequence[str] | None) -> dict[str, Any]:
    """``--env-kwargs`` in rl-zoo3's syntax, ``key:value`` items (``action_repeat:10
    history:4``), each value read as YAML (numbers, booleans, strings).

    Raises:
        ValueError: on an item without a ``:`` or with an empty key.
    """
    kwargs: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise ValueError(f"--env-kwargs takes key:value items, got {item!r}")
        kwargs[key] = yaml.safe_load(value)
    return kwargs


def evaluate_string(value: Any) -> Any:
    """rl-zoo3 stores policy_kwargs and normalize as Python expressions in strings."""
    if not isinstance(value, str):
        return value
    import torch

    return eval(value, {"__builtins__": {}}, {"dict": dict, "nn": torch.nn})


def _schedule(value: str):
    """rl-zoo3's ``lin_X``: a schedule falling linearly from ``X`` to 0 over training (SB3
    passes the remaining progress, 1 at the start, 0 at the end).

    Raises:
        ValueError: on a string that is not ``lin_`` and a positive number.
    """
    prefix, _, number = value.partition("_")
    try:
        initial = float(number)
    except ValueError:
        initial = float("nan")
    if prefix != "lin" or not initial > 0:
        raise ValueError(f"a schedule is 'lin_X' with X > 0, got {value!r}")
    return lambda progress_remaining: progress_remaining * initial


def build_model(algo: str, venv: Any, hyper: dict[str, Any], seed: int, log_dir: Path | None):
    """The SB3 model for ``algo`` on ``venv`` from an rl-zoo3 hyperparameter entry."""
    from stable_baselines3.common.noise import NormalActionNoise

    kwargs = dict(hyper)
    for key in ("n_envs", "n_timesteps", "normalize", "env_wrapper", "frame_stack"):
        kwargs.pop(key, None)
    policy = kwargs.pop("policy", "MlpPolicy")
    if algo == "ppo_lstm" and policy == "WholeSequenceMlpLstmPolicy":
        # sb3-contrib's MlpLstmPolicy, its training pass one LSTM call per sequence
        from haptic_gym.controllers.recurrent_policy import WholeSequenceMlpLstmPolicy

        policy = WholeSequenceMlpLstmPolicy
    for key in ("learning_rate", "clip_range"):
        if isinstance(kwargs.get(key), str):
            kwargs[key] = _schedule(kwargs[key])
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = evaluate_string(kwargs["policy_kwargs"])
    noise_type, noise_std = kwargs.pop("noise_type", None), kwargs.pop("noise_std", 0.1)
    if noise_type == "normal":
        dim = venv.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(dim), noise_std * np.ones(dim))
    return algo_class(algo)(policy, venv, seed=seed, device="cpu", verbose=0,
                             tensorboard_log=str(log_dir) if log_dir else None, **kwargs)


def validation_env_kwargs(env_id: str, env_kwargs: dict) -> dict:
    """The validation env's kwargs: the ``validation`` hand split, carved from the training
    distribution (:data:`haptic_gym.tasks.contact.splits.SPLITS`); a preset draws its hands there.
    The
    held-out ``test`` split is never seen in training or selection."""
    return task_of(env_id).validation_options(env_id, env_kwargs)


def validation_callback(eval_venv: Any, run_dir: Path | None, eval_freq: int,
                        eval_episodes: int, eval_seed: int, trial: Any = None,
                        max_evaluations: int | None = None):
    """An ``EvalCallback`` that evaluates the same ``eval_episodes`` validation episodes every
    time (the eval env is reseeded with ``eval_seed`` first, so checkpoints are compared on one
    set of episodes), saves the best checkpoint *with* the observation statistics it was
    evaluated under, and, given an Optuna ``trial``, reports each evaluation's mean return and
    stops training when the pruner says so. ``max_evaluations`` caps the count (an on-policy
    rollout may run past a short trial's budget)."""
    from stable_baselines3.common.callbacks import EvalCallback

    class _Validation(EvalCallback):
        def __init__(self) -> None:
            super().__init__(eval_venv, n_eval_episodes=eval_episodes, eval_freq=eval_freq,
                             log_path=str(run_dir) if run_dir else None,
                             best_model_save_path=None, deterministic=True, verbose=0)
            self.evaluations = 0
            self.pruned = False
            self.best_step: int | None = None

        def _on_step(self) -> bool:
            if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
                return True
            if max_evaluations is not None and self.evaluations >= max_evaluations:
                return True
            self.eval_env.seed(eval_seed)
            previous_best = self.best_mean_reward
            keep_going = super()._on_step()
            self.evaluations += 1
            if self.last_mean_reward > previous_best:
                self.best_step = self.num_timesteps
                if run_dir is not None:
                    save_run(run_dir / "best", self.model, self.model.get_vec_normalize_env())
            if trial is not None:
                trial.report(self.last_mean_reward, self.evaluations)
                if trial.should_prune():
                    self.pruned = True
                    return False
            return keep_going

        def evaluate_final(self) -> None:
            """Evaluate the final model too, unless the last step just did."""
            if self.n_calls % self.eval_freq != 0:
                self.n_calls = self.eval_freq * (self.n_calls // self.eval_freq + 1)
                self._on_step()

    return _Validation()


def save_run(folder: Path, model: Any, vec_normalize: Any) -> None:
    """``model.zip`` and, if observations are normalised, ``obs_normalization.npz``."""
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.zip")
    if vec_normalize is not None:
        rms = vec_normalize.obs_rms
        save_normalization(folder / "obs_normalization.npz", rms.mean, rms.var,
                           vec_normalize.clip_obs, vec_normalize.epsilon)


def make_training(algo: str, env_id: str, hyper: dict[str, Any], seed: int, n_envs: int,
                  env_kwargs: dict, eval_episodes: int, log_dir: Path | None):
    """``(model, venv, eval_venv)``: the model on ``n_envs`` training envs (train split) and
    ``eval_episodes`` validation envs, both normalised as ``hyper["normalize"]`` says."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from haptic_gym.envs.sb3 import make_sb3_vec_env

    venv = VecMonitor(make_sb3_vec_env(env_id, n_envs, seed=seed, **env_kwargs))
    eval_venv = VecMonitor(make_sb3_vec_env(env_id, eval_episodes, seed=EVAL_SEED,
                                            **validation_env_kwargs(env_id, env_kwargs)))
    normalize = evaluate_string(hyper.get("normalize", False))
    norm_kwargs = normalize if isinstance(normalize, dict) else {}
    if normalize:
        venv = VecNormalize(venv, **norm_kwargs)
        eval_venv = VecNormalize(eval_venv, training=False, norm_reward=False,
                                 **{k: v for k, v in norm_kwargs.items() if k != "norm_reward"})
    return build_model(algo, venv, hyper, seed, log_dir), venv, eval_venv


def _default_repeat(env_id: str) -> int:
    """The servo ticks per step an id takes without ``action_repeat``: its task's default
    (one for the contact ids, the teleoperation envs' 10)."""
    return task_of(env_id).default_action_repeat


#: The seed of the validation episodes every evaluation replays (disjoint from the report's
#: held-out seeds by split, not by seed).
EVAL_SEED = 20_000


def train(algo: str, env_id: str, timesteps: int | None = None, seed: int = 0,
          n_envs: int | None = None, out: Path = Path("runs"), env_kwargs: dict | None = None,
          eval_freq: int = 100_000, eval_episodes: int = 32, progress_bar: bool = True,
          conf: Path | None = None, overrides: dict[str, Any] | None = None) -> Path:
    """Train, select the checkpoint on the validation split, and save; returns the run folder.

    The run folder's ``model.zip`` and ``obs_normalization.npz`` are the checkpoint with the
    best mean validation return (evaluated every ``eval_freq`` env-steps and at the end on the
    same ``eval_episodes`` episodes); ``last/`` holds the final model. ``agent.json`` says which.
    ``overrides`` replace entries of the hyperparameter file (the diagnosis's one change).
    ``env_kwargs`` are the env options exactly; ``None`` (the default) takes the id's
    (:func:`default_env_kwargs`). The budget and ``eval_freq`` count agent steps; with
    ``action_repeat`` each is that many servo ticks (``servo_ticks`` in ``agent.json``).

    Raises:
        ValueError: on an unknown algorithm or env id, or a non-positive budget.
    """
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGOS)}")
    task_of(env_id)  # raises ValueError naming every registered id
    hyper = {**load_hyperparams(algo, env_id, conf), **(overrides or {})}
    n_envs = int(n_envs or hyper.get("n_envs", 1))
    timesteps = int(timesteps or float(hyper.get("n_timesteps", 1e5)))
    if n_envs < 1 or timesteps < 1 or eval_episodes < 1 or eval_freq < 1:
        raise ValueError("--n-envs, --timesteps, --eval-episodes and --eval-freq must be >= 1")
    env_kwargs = default_env_kwargs(env_id) if env_kwargs is None else dict(env_kwargs)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = out / f"{env_id.replace('/', '_')}__{algo}__{seed}__{stamp}"
    run_dir.mkdir(parents=True, exist_ok=True)

    model, venv, eval_venv = make_training(algo, env_id, hyper, seed, n_envs, env_kwargs,
                                           eval_episodes, run_dir)
    callback = validation_callback(eval_venv, run_dir, max(1, eval_freq // n_envs),
                                   eval_episodes, EVAL_SEED)
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=callback, progress_bar=progress_bar,
                tb_log_name="tensorboard")
    wall = time.perf_counter() - start
    callback.evaluate_final()
    save_run(run_dir / "last", model, model.get_vec_normalize_env())
    # The selected checkpoint; the last model if no evaluation gave a finite return.
    chosen = run_dir / "best" if (run_dir / "best").is_dir() else run_dir / "last"
    for name in ("model.zip", "obs_normalization.npz"):
        if (chosen / name).is_file():
            shutil.copy2(chosen / name, run_dir / name)
    shutil.rmtree(run_dir / "best", ignore_errors=True)
    # What was trained: an on-policy learner finishes its last rollout, so it may take more
    # steps than asked (``timesteps_asked``).
    meta = {"algo": algo, "env_id": env_id, "env_kwargs": env_kwargs, "seed": seed,
            "timesteps": int(model.num_timesteps), "timesteps_asked": timesteps,
            "n_envs": n_envs, "wall_time_s": wall,
            "servo_ticks_per_step": int(env_kwargs.get("action_repeat", _default_repeat(env_id))),
            "selected": {"split": "validation", "episodes": eval_episodes,
                         "eval_seed": EVAL_SEED, "step": callback.best_step,
                         "mean_return": callback.best_mean_reward,
                         "evaluations": callback.evaluations},
            "hyperparams": {k: (v if isinstance(v, (int, float, str, bool)) else str(v))
                            for k, v in hyper.items()},
            "command": " ".join(["python -m agents.train", *sys.argv[1:]])}
    (run_dir / "agent.json").write_text(json.dumps(meta, indent=1) + "\n")
    venv.close()
    eval_venv.close()
    return run_dir


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.train", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", required=True, choices=ALGOS)
    parser.add_argument("--env", default="HapticGym/Randomized-v0",
                        help="env id (" + ", ".join(all_env_ids()) + ")")
    parser.add_argument("--timesteps", type=int, help="override n_timesteps")
    seeds = parser.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=int, default=0)
    seeds.add_argument("--seeds", type=int, nargs="+", help="train one run per seed, in turn")
    parser.add_argument("--n-envs", type=int, help="override n_envs")
    parser.add_argument("--out", type=Path, default=Path("runs"))
    parser.add_argument("--conf", type=Path, help="hyperparameter file (rl-zoo3 format)")
    parser.add_argument("--env-kwargs", nargs="*", metavar="KEY:VALUE",
                        help="env options, rl-zoo3's syntax (e.g. action_repeat:10), over "
                             "agents/hyperparams/env_kwargs.yml's for the id")
    parser.add_argument("--eval-freq", type=int, default=100_000,
                        help="env-steps between validation evaluations")
    parser.add_argument("--eval-episodes", type=int, default=32,
                        help="validation episodes per evaluation")
    parser.add_argument("--threads", type=int, help="torch threads (1 when runs share cores)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.threads is not None:
        if args.threads < 1:
            print("error: --threads must be >= 1", file=sys.stderr)
            return 2
        import torch

        torch.set_num_threads(args.threads)
    try:
        # The id's default options, each --env-kwargs item replacing its key.
        env_kwargs = {**default_env_kwargs(args.env), **parse_env_kwargs(args.env_kwargs)}
        for seed in args.seeds or [args.seed]:
            run_dir = train(args.algo, args.env, args.timesteps, seed, args.n_envs, args.out,
                            env_kwargs=env_kwargs, eval_freq=args.eval_freq,
                            eval_episodes=args.eval_episodes,
                            progress_bar=not args.no_progress, conf=args.conf)
            print(run_dir, flush=True)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
