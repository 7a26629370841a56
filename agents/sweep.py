"""Hyperparameter sweeps on Optuna: any number of workers, on any number of machines, join one
study through a shared storage.

    python -m agents.sweep --algo {ppo,sac,ppo-large-batch} --trials N --n-timesteps STEPS
                           --storage PATH_OR_URL --study-name NAME
                           [--env HapticGym/Randomized-v0] [--evaluations 4]
                           [--eval-episodes 32] [--conf BASE.yml] [--summary FILE.json]
                           [--write-conf FILE.yml]

``--storage`` is an Optuna journal file when it is a plain path (one machine: every worker
appends to the same file under a lock), and an RDB URL when it has a scheme
(``postgresql://user:pass@host/db``, ``mysql+pymysql://...``, ``sqlite:///sweep.db``), which
workers on several machines share. Start the same command once per worker. ``--trials`` is the
size of the whole study: the study ends with exactly that many finished (complete or pruned)
trials, whoever ran them (a worker handed a trial beyond them records it as a surplus, never
run, and stops). ``--env-kwargs`` sets env options for every trial (``action_repeat:10``).
``--algo`` names a search space (:data:`SEARCH_SPACES`): an algorithm's, or
``ppo-large-batch``, PPO's batch settings on 64 envs over the shipped agent's hyperparameters.

Each trial trains for ``--n-timesteps`` env-steps on the training split with hyperparameters
drawn from :data:`SEARCH_SPACES` (narrowed from rl-zoo3's for the budget of a 2-core machine),
over the base entry of ``agents/hyperparams/{algo}.yml``. Its objective is the mean return on
the validation split (the same episodes at each of ``--evaluations`` evaluations), and a median
pruner stops trials that trail the others at the same evaluation. The held-out test split is
never touched. ``--summary`` writes the study's trials and best parameters as JSON,
``--write-conf`` an rl-zoo3 hyperparameter file with the best trial's parameters that
``agents.train --conf`` (or rl-zoo3) reads. ``optuna-dashboard PATH_OR_URL`` shows the study
live (``pip install optuna-dashboard``; not a dependency).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

import haptic_gym
from agents.train import (
    EVAL_SEED,
    evaluate_string,
    load_hyperparams,
    make_training,
    parse_env_kwargs,
    validation_callback,
)

__all__ = ["SEARCH_SPACES", "SPACE_ALGOS", "make_storage", "run_worker", "sample_ppo",
           "sample_ppo_large_batch", "sample_sac",
           "study_summary"]


def _net_arch(trial: Any) -> list[int]:
    return {"small": [64, 64], "medium": [128, 128]}[
        trial.suggest_categorical("net_arch", ["small", "medium"])]


def sample_ppo(trial: Any) -> dict[str, Any]:
    """PPO's space: rl-zoo3's ``sample_ppo_params`` narrowed around this task's defaults."""
    gamma = trial.suggest_categorical("gamma", [0.99, 0.995, 0.999])
    n_steps = trial.suggest_categorical("n_steps", [256, 512, 1024])
    arch = _net_arch(trial)
    log_std_init = trial.suggest_float("log_std_init", -2.5, -0.5)
    return {
        "n_steps": n_steps,
        "batch_size": trial.suggest_categorical("batch_size", [256, 512, 1024]),
        "n_epochs": trial.suggest_categorical("n_epochs", [3, 5, 10]),
        "gamma": gamma,
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-3, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
        "normalize": f"{{'norm_obs': True, 'norm_reward': True, 'gamma': {gamma}}}",
        "policy_kwargs": f"dict(net_arch=dict(pi={arch}, vf={arch}), "
                         f"log_std_init={log_std_init:.4f})",
    }


def sample_sac(trial: Any) -> dict[str, Any]:
    """SAC's space: rl-zoo3's ``sample_sac_params`` narrowed around this task's defaults."""
    gamma = trial.suggest_categorical("gamma", [0.99, 0.995, 0.999])
    arch = {"small": [64, 64], "medium": [256, 256]}[
        trial.suggest_categorical("net_arch", ["small", "medium"])]
    log_std_init = trial.suggest_float("log_std_init", -3.0, -1.0)
    return {
        "gamma": gamma,
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [128, 256, 512]),
        "tau": trial.suggest_categorical("tau", [0.005, 0.01, 0.02]),
        # At most one gradient step per 16 transitions (4 envs): a denser ratio made a trial
        # of 200k decisions take over half an hour on 2 cores.
        "train_freq": trial.suggest_categorical("train_freq", [8, 16]),
        "gradient_steps": trial.suggest_categorical("gradient_steps", [1, 2]),
        "normalize": f"{{'norm_obs': True, 'norm_reward': True, 'gamma': {gamma}}}",
        "policy_kwargs": f"dict(net_arch={arch}, log_std_init={log_std_init:.4f})",
    }


def sample_ppo_large_batch(trial: Any) -> dict[str, Any]:
    """PPO on 64 envs: only what the batch's size changes (the rollout per env, the
    minibatch, the epochs, the step size and the clip), the rest the base entry's (the
    shipped agent's, ``--conf agents/hyperparams/ppo.yml``): a small sweep that asks whether a
    batch eight times wider learns as well per decision."""
    return {
        "n_envs": 64,
        "n_steps": trial.suggest_categorical("n_steps", [64, 128, 256]),
        "batch_size": trial.suggest_categorical("batch_size", [2048, 4096, 8192]),
        "n_epochs": trial.suggest_categorical("n_epochs", [3, 5, 10]),
        "learning_rate": trial.suggest_float("learning_rate", 2e-4, 3e-3, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
    }


#: The search spaces: a function of an Optuna trial returning the hyperparameters that
#: replace the base entry's, and the algorithm it trains.
SEARCH_SPACES: dict[str, Callable[[Any], dict[str, Any]]] = {
    "ppo": sample_ppo, "sac": sample_sac, "ppo-large-batch": sample_ppo_large_batch}
#: The algorithm each search space trains.
SPACE_ALGOS = {"ppo": "ppo", "sac": "sac", "ppo-large-batch": "ppo"}


def make_storage(storage: str) -> Any:
    """An Optuna storage: a journal file for a plain path, an RDB for a URL with a scheme.

    Raises:
        ValueError: on an empty storage string.
    """
    import optuna

    if not storage:
        raise ValueError("--storage must be a file path or a database URL")
    if "://" in storage:
        from sqlalchemy.exc import IntegrityError, ProgrammingError

        # Workers that start together on an empty database race to create Optuna's tables
        # and types: the losers find them made (a unique-key or duplicate-object error) and
        # connect again, when creating them is a no-op.
        for attempt in range(6):
            try:
                return optuna.storages.RDBStorage(storage)
            except (IntegrityError, ProgrammingError):
                if attempt == 5:
                    raise
                time.sleep(0.1 * 2**attempt)
    from optuna.storages.journal import JournalFileBackend

    Path(storage).parent.mkdir(parents=True, exist_ok=True)
    return optuna.storages.JournalStorage(JournalFileBackend(str(storage)))


def objective(trial: Any, algo: str, env_id: str, n_timesteps: int, evaluations: int,
              eval_episodes: int, seed: int, conf: Path | None = None,
              env_kwargs: dict | None = None) -> float:
    """Train one trial and return its last mean validation return.

    Raises:
        optuna.TrialPruned: when the pruner stops it.
    """
    import optuna

    trained = SPACE_ALGOS[algo]
    hyper = {**load_hyperparams(trained, env_id, conf), **SEARCH_SPACES[algo](trial)}
    n_envs = int(hyper.get("n_envs", 1))
    model, venv, eval_venv = make_training(trained, env_id, hyper, seed, n_envs,
                                           dict(env_kwargs or {}), eval_episodes, None)
    callback = validation_callback(eval_venv, None, max(1, n_timesteps // evaluations // n_envs),
                                   eval_episodes, EVAL_SEED, trial=trial,
                                   max_evaluations=evaluations)
    start = time.perf_counter()
    try:
        model.learn(total_timesteps=n_timesteps, callback=callback)
    finally:
        venv.close()
        eval_venv.close()
    trial.set_user_attr("wall_time_s", time.perf_counter() - start)
    trial.set_user_attr("worker_pid", os.getpid())
    if callback.pruned:
        raise optuna.TrialPruned()
    return float(callback.last_mean_reward)


def run_worker(algo: str, env_id: str, trials: int, n_timesteps: int, storage: str,
               study_name: str, evaluations: int = 4, eval_episodes: int = 32, seed: int = 0,
               progress_bar: bool = True, conf: Path | None = None,
               env_kwargs: dict | None = None) -> Any:
    """Join (or create) the study and run trials until it holds ``trials`` finished ones.

    Exactly ``trials``, however many workers join: the storage numbers trials as they are
    asked for, atomically, and a worker that is handed number ``trials`` or beyond (the
    others hold the rest) records it as a ``surplus`` failed trial, never run, and stops.

    Raises:
        ValueError: on an unknown algorithm or env id, or non-positive counts.
    """
    import optuna
    from optuna.trial import TrialState

    if algo not in SEARCH_SPACES:
        raise ValueError(f"no search space for {algo!r}; choose one of "
                         f"{', '.join(SEARCH_SPACES)}")
    if env_id not in haptic_gym.ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; choose one of "
                         f"{', '.join(haptic_gym.ENV_IDS)}")
    if min(trials, n_timesteps, evaluations, eval_episodes) < 1:
        raise ValueError("--trials, --n-timesteps, --evaluations and --eval-episodes must be "
                         ">= 1")
    # Parallel workers must not draw the same points: the sampler's seed mixes in the process.
    sampler = optuna.samplers.TPESampler(n_startup_trials=5, seed=seed * 100_003 + os.getpid())
    pruner = optuna.pruners.MedianPruner(n_startup_trials=3,
                                         n_warmup_steps=max(1, evaluations // 2))
    study = optuna.create_study(study_name=study_name, storage=make_storage(storage),
                                direction="maximize", sampler=sampler, pruner=pruner,
                                load_if_exists=True)
    study.set_user_attr("algo", algo)
    study.set_user_attr("env_id", env_id)
    study.set_user_attr("n_timesteps", n_timesteps)
    if env_kwargs:
        study.set_user_attr("env_kwargs", dict(env_kwargs))
    finished = (TrialState.COMPLETE, TrialState.PRUNED)
    from tqdm.auto import tqdm

    bar = tqdm(total=trials, disable=not progress_bar, desc=f"{study_name} trials")
    while True:
        done = len(study.get_trials(deepcopy=False, states=finished))
        bar.n = done
        bar.refresh()
        if done >= trials:
            break
        trial = study.ask()
        if trial.number >= trials:  # the other workers hold every remaining trial
            trial.set_user_attr("surplus", True)
            study.tell(trial, state=TrialState.FAIL)
            break
        try:
            value = objective(trial, algo, env_id, n_timesteps, evaluations, eval_episodes,
                              seed, conf, env_kwargs)
        except optuna.TrialPruned:
            study.tell(trial, state=TrialState.PRUNED)
        except BaseException:
            study.tell(trial, state=TrialState.FAIL)
            raise
        else:
            study.tell(trial, value)
    bar.close()
    return study


def study_summary(study: Any) -> dict[str, Any]:
    """The study as JSON: every trial's state, value, parameters and worker, and the best."""
    from optuna.trial import TrialState

    trials = [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params,
               "wall_time_s": t.user_attrs.get("wall_time_s"),
               "worker_pid": t.user_attrs.get("worker_pid")} for t in study.trials
              if not t.user_attrs.get("surplus")]
    complete = [t for t in study.trials if t.state == TrialState.COMPLETE]
    out: dict[str, Any] = {"study_name": study.study_name, **study.user_attrs,
                           "trials": trials,
                           "counts": {s.name: sum(t.state == s for t in study.trials)
                                      for s in (TrialState.COMPLETE, TrialState.PRUNED,
                                                TrialState.FAIL, TrialState.RUNNING)}}
    out["counts"]["FAIL"] -= sum(bool(t.user_attrs.get("surplus")) for t in study.trials)
    if complete:
        best = study.best_trial
        out["best"] = {"number": best.number, "value": best.value, "params": best.params}
    return out


def best_hyperparams(study: Any, algo: str) -> dict[str, Any]:
    """The best trial's hyperparameters, as the search space turns them into an entry."""
    trial = study.best_trial

    class _Replay:   # the search space read back from a finished trial's parameters
        def __getattr__(self, name: str):
            if name.startswith("suggest_"):
                return lambda key, *args, **kwargs: trial.params[key]
            raise AttributeError(name)

    return SEARCH_SPACES[algo](_Replay())


def _version(env_id: str) -> str:
    return env_id.rsplit("-", 1)[-1]


def write_conf(path: Path, study: Any, algo: str, command: str,
               conf: Path | None = None, env_id: str | None = None) -> None:
    """An rl-zoo3 hyperparameter file: the base entries with the best trial's parameters,
    headed by the study it came from. Given the study's ``env_id``, only the base's ids of its
    version (``-v1``) are written: a study of one task version says nothing of another's
    reward.

    Raises:
        ValueError: when the base holds no id of ``env_id``'s version.
    """
    entry = best_hyperparams(study, algo)
    base = yaml.safe_load((conf or Path(__file__).parent / "hyperparams"
                           / f"{SPACE_ALGOS[algo]}.yml")
                          .read_text())
    if env_id is not None:
        base = {k: v for k, v in base.items() if _version(k) == _version(env_id)}
        if not base:
            raise ValueError(f"the base hyperparameters hold no {_version(env_id)} id "
                             f"(the study's env is {env_id})")
    table = {k: {**dict(values), **entry} for k, values in base.items()}
    for values in table.values():   # checks that the file will build a model
        evaluate_string(values["policy_kwargs"])
    header = (f"# {SPACE_ALGOS[algo].upper()} hyperparameters from Optuna study "
              f"{study.study_name!r}, best trial {study.best_trial.number}\n# (mean "
              f"validation return {study.best_value:.4g}), written by:\n#   {command}\n")
    env_kwargs = study.user_attrs.get("env_kwargs")
    if env_kwargs:
        items = " ".join(f"{k}:{v}" for k, v in env_kwargs.items())
        header += (f"# The study's env options (not hyperparameters: give them to agents.train "
                   f"or rl_zoo3.train as --env-kwargs {items}).\n")
    path.write_text(header + yaml.safe_dump(table, sort_keys=False))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", required=True, choices=tuple(SEARCH_SPACES))
    parser.add_argument("--env", default="HapticGym/Randomized-v0")
    parser.add_argument("--trials", type=int, required=True, help="finished trials in the study")
    parser.add_argument("--n-timesteps", type=int, required=True, help="training steps/trial")
    parser.add_argument("--storage", required=True, help="journal file path or database URL")
    parser.add_argument("--study-name", required=True)
    parser.add_argument("--evaluations", type=int, default=4, help="validation evaluations "
                        "per trial (the pruner's checkpoints)")
    parser.add_argument("--eval-episodes", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0, help="training seed of every trial")
    parser.add_argument("--conf", type=Path, help="base hyperparameter file (rl-zoo3 format; "
                        "default agents/hyperparams/ALGO.yml)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per worker")
    parser.add_argument("--summary", type=Path, help="write the study as JSON")
    parser.add_argument("--write-conf", type=Path, help="write the best trial as an rl-zoo3 "
                        "hyperparameter file")
    parser.add_argument("--env-kwargs", nargs="*", metavar="KEY:VALUE",
                        help="env options of every trial, rl-zoo3's syntax (action_repeat:10)")
    parser.add_argument("--enqueue", type=Path, metavar="SUMMARY.json",
                        help="first try the best parameters of an earlier study (its --summary "
                             "file), scored like every other trial")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    import optuna
    import torch

    if args.threads < 1:
        print("error: --threads must be >= 1", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        if args.enqueue:
            best = json.loads(args.enqueue.read_text()).get("best")
            if not best:
                raise ValueError(f"{args.enqueue} holds no best trial to enqueue")
            optuna.create_study(study_name=args.study_name, storage=make_storage(args.storage),
                                direction="maximize", load_if_exists=True).enqueue_trial(
                best["params"], skip_if_exists=True)
        study = run_worker(args.algo, args.env, args.trials, args.n_timesteps, args.storage,
                           args.study_name, args.evaluations, args.eval_episodes, args.seed,
                           progress_bar=not args.no_progress, conf=args.conf,
                           env_kwargs=parse_env_kwargs(args.env_kwargs))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    summary = study_summary(study)
    if args.summary:
        summary["command"] = " ".join(["python -m agents.sweep", *(argv or sys.argv[1:])])
        args.summary.write_text(json.dumps(summary, indent=1) + "\n")
    if args.write_conf:
        if "best" not in summary:
            print("error: no complete trial to write", file=sys.stderr)
            return 2
        try:
            write_conf(args.write_conf, study, args.algo,
                       " ".join(["python -m agents.sweep", *(argv or sys.argv[1:])]),
                       args.conf, args.env)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    print(json.dumps({"counts": summary["counts"], "best": summary.get("best")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
