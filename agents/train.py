"""Train an SB3 dissipation policy on the native vector env.

    python -m agents.train --algo {ppo,sac,td3} --env HapticGym/Randomized-v0
                           [--timesteps N] [--seed S] [--n-envs K] [--out DIR]

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` (rl-zoo3's format; ``--timesteps``
and ``--n-envs`` override it). Observations are normalised (VecNormalize, statistics saved with
the model); an ``EvalCallback`` evaluates on the held-out split (``split="test"`` for
``HapticGym/Randomized-v0``; the same scenario otherwise). TensorBoard logs, the best and final
models and ``agent.json`` go under ``runs/{env_id}__{algo}__{seed}__{timestamp}/``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import haptic_gym
from agents.policy import ALGOS, _algo_class, save_normalization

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


def _evaluate_string(value: Any) -> Any:
    """rl-zoo3 stores policy_kwargs and normalize as Python expressions in strings."""
    if not isinstance(value, str):
        return value
    import torch

    return eval(value, {"__builtins__": {}}, {"dict": dict, "nn": torch.nn})


def build_model(algo: str, venv: Any, hyper: dict[str, Any], seed: int, log_dir: Path | None):
    """The SB3 model for ``algo`` on ``venv`` from an rl-zoo3 hyperparameter entry."""
    from stable_baselines3.common.noise import NormalActionNoise

    kwargs = dict(hyper)
    for key in ("n_envs", "n_timesteps", "normalize", "env_wrapper", "frame_stack"):
        kwargs.pop(key, None)
    policy = kwargs.pop("policy", "MlpPolicy")
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = _evaluate_string(kwargs["policy_kwargs"])
    noise_type, noise_std = kwargs.pop("noise_type", None), kwargs.pop("noise_std", 0.1)
    if noise_type == "normal":
        dim = venv.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(dim), noise_std * np.ones(dim))
    return _algo_class(algo)(policy, venv, seed=seed, device="cpu", verbose=0,
                             tensorboard_log=str(log_dir) if log_dir else None, **kwargs)


def eval_env_kwargs(env_id: str, env_kwargs: dict) -> dict:
    """The held-out evaluation env's kwargs."""
    if env_id == "HapticGym/Randomized-v0":
        return {**env_kwargs, "split": "test"}
    return dict(env_kwargs)


def train(algo: str, env_id: str, timesteps: int | None = None, seed: int = 0,
          n_envs: int | None = None, out: Path = Path("runs"), env_kwargs: dict | None = None,
          eval_freq: int = 250_000, eval_episodes: int = 5, progress_bar: bool = True,
          conf: Path | None = None) -> Path:
    """Train and save; returns the run folder."""
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from haptic_gym.envs.sb3 import make_sb3_vec_env

    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGOS)}")
    if env_id not in haptic_gym.ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; choose one of "
                         f"{', '.join(haptic_gym.ENV_IDS)}")
    hyper = load_hyperparams(algo, env_id, conf)
    n_envs = int(n_envs or hyper.get("n_envs", 1))
    timesteps = int(timesteps or float(hyper.get("n_timesteps", 1e5)))
    if n_envs < 1 or timesteps < 1:
        raise ValueError("--n-envs and --timesteps must be >= 1")
    env_kwargs = dict(env_kwargs or {})
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = out / f"{env_id.replace('/', '_')}__{algo}__{seed}__{stamp}"
    run_dir.mkdir(parents=True, exist_ok=True)

    venv = VecMonitor(make_sb3_vec_env(env_id, n_envs, seed=seed, **env_kwargs))
    eval_venv = VecMonitor(make_sb3_vec_env(env_id, 1, seed=10_000 + seed,
                                            **eval_env_kwargs(env_id, env_kwargs)))
    normalize = _evaluate_string(hyper.get("normalize", False))
    norm_kwargs = normalize if isinstance(normalize, dict) else {}
    if normalize:
        venv = VecNormalize(venv, **norm_kwargs)
        eval_venv = VecNormalize(eval_venv, training=False, norm_reward=False,
                                 **{k: v for k, v in norm_kwargs.items() if k != "norm_reward"})
    model = build_model(algo, venv, hyper, seed, run_dir)
    callback = EvalCallback(eval_venv, n_eval_episodes=eval_episodes,
                            eval_freq=max(1, eval_freq // n_envs), log_path=str(run_dir),
                            best_model_save_path=str(run_dir / "best"), deterministic=True,
                            verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=callback, progress_bar=progress_bar,
                tb_log_name="tensorboard")
    wall = time.perf_counter() - start
    model.save(run_dir / "model.zip")
    if normalize:
        rms = venv.obs_rms
        save_normalization(run_dir / "obs_normalization.npz", rms.mean, rms.var,
                           venv.clip_obs, venv.epsilon)
    meta = {"algo": algo, "env_id": env_id, "env_kwargs": env_kwargs, "seed": seed,
            "timesteps": timesteps, "n_envs": n_envs, "wall_time_s": wall,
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
                        help=f"env id ({', '.join(haptic_gym.ENV_IDS)})")
    parser.add_argument("--timesteps", type=int, help="override n_timesteps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, help="override n_envs")
    parser.add_argument("--out", type=Path, default=Path("runs"))
    parser.add_argument("--conf", type=Path, help="hyperparameter file (rl-zoo3 format)")
    parser.add_argument("--eval-freq", type=int, default=250_000, help="env-steps between evals")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        run_dir = train(args.algo, args.env, args.timesteps, args.seed, args.n_envs, args.out,
                        eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
                        progress_bar=not args.no_progress, conf=args.conf)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(run_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
