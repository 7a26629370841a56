"""One evaluation loop for every dissipator, classical or learned.

Any object with stable-baselines3's ``predict(obs, state, episode_start, deterministic)`` drives a
:class:`~haptic_gym.envs.haptic_env.HapticEnv` for an episode per seed; the episode's servo
records go through :func:`haptic_gym.tasks.contact.metrics.episode_metrics`, so a table of agents
and PC
baselines compares like with like: same scenarios (the seed draws them), same metrics, same
reward.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

import haptic_gym
from haptic_gym.controllers.policies import CONSTANT_GRID, BaselinePolicy
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.tasks.contact.metrics import STABILITY_CLASSES, episode_metrics
from haptic_gym.tasks.contact.task import REWARD_TERMS

__all__ = ["PHYSICAL_METRICS", "Policy", "RowwisePolicy", "baseline_factory",
           "constant_returns", "dominance_pairs", "env_kwargs_for", "episode_seeds",
           "evaluate_policy", "hindsight_constants", "is_batch_invariant", "run_episode",
           "run_episodes", "schedule_returns", "tune_constant"]

#: The physical metrics a reward must respect, each lower-is-better, from an evaluation record:
#: the stability class (its rank in STABILITY_CLASSES), the active energy generated beyond the
#: model reference (J), the PC impulse (N s), the internal-mode excitation (J) and the
#: transparency error (N).
PHYSICAL_METRICS: dict[str, Callable[[dict], float]] = {
    "stability": lambda r: float(STABILITY_CLASSES.index(r["stability"])),
    "active_energy": lambda r: float(r["active_energy"]),
    "pc_impulse": lambda r: float(r["pc_impulse"]),
    "mode_excitation": lambda r: float(r["mode_excitation"]),
    "transparency_error": lambda r: float(r["transparency_error"]),
}


class Policy(Protocol):
    """SB3's prediction protocol."""

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]: ...


def run_episode(env: HapticEnv, policy: Policy, seed: int) -> dict[str, Any]:
    """One episode from ``reset(seed=seed)``: return, summed reward terms, metrics, length."""
    env.log_ticks(True)
    obs, _ = env.reset(seed=seed)
    state, start = None, np.ones(1, dtype=bool)
    total, terms = 0.0, dict.fromkeys(REWARD_TERMS, 0.0)
    unstable = False
    steps = 0
    peak_generated = 0.0
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        peak_generated = max(peak_generated, info["generated_energy"])
        for key in REWARD_TERMS:
            terms[key] += info[key]
        if terminated or truncated:
            unstable = bool(info["unstable"])
            break
    metrics = episode_metrics(env.logged_rollout(), [env.scenario])[0]
    env.log_ticks(False)
    if unstable:
        metrics["stable"] = False
        metrics["stability"] = "unstable"
    return {"return": total, "steps": steps, "terminated_unstable": unstable,
            "peak_generated_energy": float(peak_generated),
            **{f"reward_{k}": v for k, v in terms.items()}, **metrics}


def baseline_factory(pc: str) -> Callable[[Any], Policy]:
    """Build :class:`BaselinePolicy` ``pc`` (the law's damping form) for a given env."""
    return lambda env: BaselinePolicy(pc, env)


def is_batch_invariant(policy: Any) -> bool:
    """Whether ``policy`` gives each row of a batch the action it gives that row alone, to the
    bit, so one ``predict`` call can serve every row of the evaluation: the package's own
    policies say so (``batch_invariant = True``); anything else is called row by row."""
    return bool(getattr(policy, "batch_invariant", False))


class RowwisePolicy:
    """A policy of unknown batch behaviour (an SB3 model, a user's object) behind one batched
    ``predict``: each row gets its own call with its own observation ``(obs_dim,)``, recurrent
    state and ``episode_start``, exactly what the single-env loop gives it.

    Why not one call for the batch: torch's CPU kernels take another path for a batch of one
    than for twenty (the shipped PPO's actions differ by up to 6e-8 between the two), and a
    plain callable may not accept a batch at all; a rounding difference in an action can grow
    over an unstable episode, so a batched call would not reproduce the single-env loop.
    """

    batch_invariant = True

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        self._states: list[Any] | None = None

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        rows = obs.shape[0]
        if self._states is None or len(self._states) != rows:
            self._states = [None] * rows
        starts = np.ones(rows, dtype=bool) if episode_start is None else episode_start
        actions = np.empty((rows, 1), dtype=np.float64)
        for row in range(rows):
            action, self._states[row] = self.policy.predict(
                obs[row], state=self._states[row], episode_start=starts[row:row + 1],
                deterministic=deterministic)
            values = np.asarray(action, dtype=np.float64).reshape(-1)
            if values.size != 1:
                raise ValueError(f"the policy returned an action of shape {np.shape(action)} "
                                 f"for one observation; the env takes shape (1,)")
            actions[row] = values
        return actions, None


def _row_rollout(recorded: np.ndarray, row: int, ticks: int, servo_dt: float,
                 scenario: Any) -> dict[str, np.ndarray]:
    """Row ``row``'s first ``ticks`` servo records of a batch's log ``(T, num_envs)`` as a
    one-env rollout, the arrays :meth:`haptic_gym.tasks.contact.core.HapticCore.logged_rollout`
    gives a
    single env."""
    mine = recorded[:ticks, row:row + 1]
    out = {key: np.ascontiguousarray(mine[key]) for key in mine.dtype.names}
    out["time"] = np.arange(ticks) * servo_dt
    out["intent"] = scenario.intent.position(out["time"])[:, None]
    return out


def run_episodes(env_kwargs: dict[str, Any], make_policy: Callable[[Any], Policy],
                 seeds: Sequence[int]) -> list[dict[str, Any]]:
    """One episode per seed, all of them rows of one native vector env
    (:class:`~haptic_gym.envs.vector.HapticVectorEnv`, row ``i`` from ``reset(seed=seeds[i])``),
    one ``predict`` call per step for every row: each row's result is what :func:`run_episode`
    gives for that seed in a single env, to the bit (``tests/test_evaluation_batched.py``).

    ``make_policy(venv)`` builds the policy for the vector env; a policy that is not
    :func:`is_batch_invariant` runs row by row (:class:`RowwisePolicy`). A row whose episode has
    ended is reset (its new episode is played but never counted) until every row has ended.

    Raises:
        ValueError: on no seeds, or a non-finite or misshaped action.
    """
    from gymnasium.vector import AutoresetMode

    from haptic_gym.envs.vector import HapticVectorEnv

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("run_episodes needs at least one seed")
    n = len(seeds)
    venv = HapticVectorEnv(num_envs=n, autoreset_mode=AutoresetMode.DISABLED, **env_kwargs)
    policy = make_policy(venv)
    if not is_batch_invariant(policy):
        policy = RowwisePolicy(policy)
    venv.core.tick_log = []
    obs, _ = venv.reset(seed=seeds)
    scenarios = list(venv.core.scenarios)
    state, start = None, np.ones(n, dtype=bool)
    totals, steps, ticks = np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    terms = {key: np.zeros(n) for key in REWARD_TERMS}
    unstable = np.zeros(n, dtype=bool)
    peak_generated = np.zeros(n)
    active = np.ones(n, dtype=bool)
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start,
                                       deterministic=True)
        start = np.zeros(n, dtype=bool)
        obs, rewards, terminated, truncated, info = venv.step(action)
        # Each row's sums in the single loop's order; a finished row adds nothing (+ 0.0
        # leaves a sum as it is).
        totals += np.where(active, rewards, 0.0)
        for key in REWARD_TERMS:
            terms[key] += np.where(active, info[key], 0.0)
        steps += active
        peak_generated = np.where(active, np.maximum(peak_generated, info["generated_energy"]),
                                  peak_generated)
        ticks += np.where(active, venv.core.ticks, 0)
        ended = active & (terminated | truncated)
        unstable |= ended & (info["unstable"] != 0)
        active &= ~ended
        if not active.any():
            break
        finished = terminated | truncated  # a counted episode, or an uncounted one after it
        if finished.any():
            obs, _ = venv.reset(options={"reset_mask": finished})
    # Each step logged the ticks the longest row took; a row that took fewer (its episode
    # ended inside an action repeat) ended there, so its ticks are the first of the log.
    recorded = np.concatenate(venv.core.tick_log)
    results = []
    for row, scenario in enumerate(scenarios):
        rollout = _row_rollout(recorded, row, int(ticks[row]), venv.servo_dt, scenario)
        metrics = episode_metrics(rollout, [scenario])[0]
        if unstable[row]:
            metrics["stable"] = False
            metrics["stability"] = "unstable"
        results.append({"return": float(totals[row]), "steps": int(steps[row]),
                        "terminated_unstable": bool(unstable[row]),
                        "peak_generated_energy": float(peak_generated[row]),
                        **{f"reward_{k}": float(v[row]) for k, v in terms.items()}, **metrics})
    venv.close()
    return results


def evaluate_policy(name: str, env_kwargs: dict[str, Any],
                    make_policy: Callable[[Any], Policy], seeds: Sequence[int],
                    scenario_label: str) -> list[dict[str, Any]]:
    """Records ``{scenario, controller, seed, return, reward_*, ...metrics}`` per seed, the
    seeds played together as rows of the native vector env made with ``env_kwargs``
    (:func:`run_episodes`; ``make_policy`` receives that vector env)."""
    seeds = [int(s) for s in seeds]
    return [{"scenario": scenario_label, "controller": name, "seed": seed, **result}
            for seed, result in zip(seeds, run_episodes(env_kwargs, make_policy, seeds),
                                    strict=True)]


def dominance_pairs(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every pair of controllers on one seed where one dominates the other physically.

    ``better`` dominates ``worse`` when it is at least as good on every metric of
    :data:`PHYSICAL_METRICS` and strictly better on one. A valid reward scores every such
    ``better`` higher: ``reward_agrees`` says whether it does.

    Returns:
        ``{seed, better, worse, better_return, worse_return, reward_agrees}`` per pair.
    """
    by_seed: dict[int, list[dict[str, Any]]] = {}
    for record in records:
        by_seed.setdefault(int(record["seed"]), []).append(record)
    pairs = []
    for seed, group in sorted(by_seed.items()):
        values = [{k: f(r) for k, f in PHYSICAL_METRICS.items()} for r in group]
        for a, ra in enumerate(group):
            for b, rb in enumerate(group):
                if a == b:
                    continue
                no_worse = all(values[a][k] <= values[b][k] for k in PHYSICAL_METRICS)
                better = any(values[a][k] < values[b][k] for k in PHYSICAL_METRICS)
                if no_worse and better:
                    pairs.append({"seed": seed, "better": ra["controller"],
                                  "worse": rb["controller"], "better_return": ra["return"],
                                  "worse_return": rb["return"],
                                  "reward_agrees": bool(ra["return"] > rb["return"])})
    return pairs


def constant_returns(env_kwargs: dict[str, Any], actions: Sequence[float],
                     seeds: Sequence[int]) -> np.ndarray:
    """The return of every constant action on every seed's episode, ``(len(actions),
    len(seeds))``: the episodes :func:`run_episode` plays (``reset(seed=seed)`` of an env made
    with ``env_kwargs``) and the same sums, to the bit, stepped as one native vector env of
    every (action, seed) pair (a constant needs no observation, so one batch plays them all;
    its rows are independent, so each row's sum is its single episode's).

    Raises:
        ValueError: on an empty ``actions`` or ``seeds``, or an action outside [-1, 1].
    """
    seeds = [int(s) for s in seeds]
    if not seeds or not len(actions):
        raise ValueError("constant_returns needs at least one action and one seed")
    if not all(-1.0 <= a <= 1.0 for a in actions):
        raise ValueError(f"constant actions must be in [-1, 1], got {list(actions)}")
    # Row r * len(seeds) + j holds action r on seed j's episode: a schedule of one segment.
    held = np.repeat(np.asarray(actions, dtype=np.float64), len(seeds))[:, None]
    out = schedule_returns(env_kwargs, seeds * len(actions), held,
                           int(env_kwargs.get("action_repeat", 1)))
    return out.reshape(len(actions), len(seeds))


def schedule_returns(env_kwargs: dict[str, Any], seeds: Sequence[int], schedules: np.ndarray,
                     decision_ticks: int = 1) -> np.ndarray:
    """The return of row ``i``'s schedule on seed ``seeds[i]``'s episode, every row a row of
    one native vector env made with ``env_kwargs`` (autoreset disabled).

    ``schedules`` is ``(rows, segments)`` of actions in [-1, 1]: the episode's decision periods
    (``decision_ticks`` servo ticks each; ``K`` of them cover its ``num_steps`` ticks) are cut
    into ``segments`` equal runs, period ``k`` in segment ``k * segments // K``, each run
    holding its action. The env's ``action_repeat`` must divide ``decision_ticks``: then each
    step lies inside one period, and the episode is the same whatever the repeat (its return
    the same but for the rounding of the reward's sums). One segment is a constant held for
    the whole episode, the same sum :func:`constant_returns` gives.

    Raises:
        ValueError: on shapes that do not match, actions outside [-1, 1] or not finite, or an
            ``action_repeat`` that does not divide ``decision_ticks``.
    """
    from gymnasium.vector import AutoresetMode

    from haptic_gym.envs.vector import HapticVectorEnv

    seeds = [int(s) for s in seeds]
    plan = np.asarray(schedules, dtype=np.float64)
    if plan.ndim != 2 or plan.shape[0] != len(seeds) or plan.shape[1] < 1 or not seeds:
        raise ValueError(f"schedules must be (rows, segments) with one row per seed "
                         f"({len(seeds)}), got shape {plan.shape}")
    if not np.isfinite(plan).all() or np.abs(plan).max() > 1.0:
        raise ValueError("schedule actions must be finite and in [-1, 1]")
    repeat = int(env_kwargs.get("action_repeat", 1))
    if isinstance(decision_ticks, bool) or int(decision_ticks) < 1 or decision_ticks % repeat:
        raise ValueError(f"the env's action_repeat ({repeat}) must divide decision_ticks "
                         f"({decision_ticks!r})")
    rows, segments = plan.shape
    actions = plan.astype(np.float32)  # what a policy's float32 action would carry
    venv = HapticVectorEnv(num_envs=rows, autoreset_mode=AutoresetMode.DISABLED, **env_kwargs)
    venv.reset(seed=seeds)
    periods = -(-venv.core.episodes["num_steps"].astype(np.int64) // decision_ticks)
    elapsed = np.zeros(rows, dtype=np.int64)  # ticks each counted episode has run
    out = np.zeros(rows)
    done = np.zeros(rows, dtype=bool)
    index = np.arange(rows)
    while not done.all():
        segment = np.minimum(segments - 1, (elapsed // decision_ticks) * segments // periods)
        _, rewards, terminated, truncated, _ = venv.step(actions[index, segment][:, None])
        out += np.where(done, 0.0, rewards)  # + 0.0 leaves a finished sum as it is
        elapsed += np.where(done, 0, venv.core.ticks)
        ended = terminated | truncated
        done |= ended
        if ended.any() and not done.all():
            venv.reset(options={"reset_mask": ended})  # a new episode, never summed
    venv.close()
    return out


def tune_constant(env_kwargs: dict[str, Any], seeds: Sequence[int],
                  grid: Sequence[float] = CONSTANT_GRID,
                  statistic: str = "mean") -> dict[str, Any]:
    """The constant damper tuned on the validation split: the action of ``grid`` with the
    best return over the ``seeds``' validation episodes by ``statistic`` (``"mean"`` or
    ``"iqm"``, the one the protocol scores with; the lowest damping among equals).

    Returns:
        ``{action, damping, grid, mean_returns, split, seeds}`` (and ``iqm_returns``, ``statistic``
        by the IQM): the choice and its record.

    Raises:
        ValueError: when ``env_kwargs`` do not select the validation split (the held-out test
            split never chooses anything), or on another statistic.
    """
    if statistic not in ("mean", "iqm"):
        raise ValueError(f"statistic must be 'mean' or 'iqm', got {statistic!r}")
    from haptic_gym.tasks.contact.task import DEFAULT_ALPHA_MAX, action_to_damping

    if env_kwargs.get("split") != "validation":
        raise ValueError(f"the constant is tuned on the validation split, got split="
                         f"{env_kwargs.get('split')!r}")
    returns = constant_returns(env_kwargs, grid, seeds)
    mean = returns.mean(axis=1)
    chosen = mean
    if statistic == "iqm":
        from haptic_gym.evaluation.statistics import trimmed_mean

        chosen = trimmed_mean(returns)
    best = int(np.argmax(chosen))  # the first maximum: the grid ascends in damping
    alpha_max = float(env_kwargs.get("alpha_max", DEFAULT_ALPHA_MAX))
    out = {"action": float(grid[best]),
           "damping": float(action_to_damping(float(grid[best]), alpha_max)),
           "grid": [float(a) for a in grid], "mean_returns": mean.tolist(),
           "split": "validation", "seeds": [int(s) for s in seeds]}
    if statistic == "iqm":
        out.update(statistic="iqm", iqm_returns=chosen.tolist())
    return out


def hindsight_constants(env_kwargs: dict[str, Any], seeds: Sequence[int],
                        grid: Sequence[float] = CONSTANT_GRID) -> dict[int, float]:
    """The oracle's choice: for each seed's episode, the action of ``grid`` that scored best
    on that very episode, chosen after seeing it. Not a controller (it needs the return it is
    about to earn); the headroom a policy that only recognised the episode and held one
    damping could reach. Never used to choose anything."""
    returns = constant_returns(env_kwargs, grid, seeds)
    return {int(s): float(grid[int(np.argmax(returns[:, j]))]) for j, s in enumerate(seeds)}


def _canonical(value: Any) -> Any:
    """A scenario's content as plain JSON values: each dataclass a mapping of its fields (its
    class named, a field left at ``None`` dropped, so that a new optional field changes no
    fingerprint), arrays as lists, floats exact (JSON writes their shortest round trip)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)
                  if getattr(value, f.name) is not None}
        return {"class": type(value).__name__, **fields}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return _canonical(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def episode_fingerprint(env: HapticEnv, seed: int) -> str:
    """What makes an episode, hashed: the whole scenario, but for the kinematic probe (Fig. 7),
    whose motion is imposed, only its VE, intention and timing (a drawn hand and device play no
    part in it); the numbers themselves (:func:`_canonical`), not their repr."""
    env.reset(seed=seed)
    scenario = env.scenario
    what = ((scenario.ve, scenario.intent, scenario.timing) if scenario.kinematic
            else scenario)
    text = json.dumps(_canonical(what), sort_keys=True, allow_nan=True)
    return hashlib.sha1(text.encode()).hexdigest()


def episode_seeds(env_id: str, seeds: Sequence[int]) -> list[int]:
    """The seeds to evaluate ``env_id`` on: all of them when they draw distinct episodes, the
    first alone when the scenario has one episode only (the kinematic probe): repeated
    identical episodes are never counted as independent.

    Raises:
        ValueError: when some but not all seeds repeat an episode.
    """
    env = HapticEnv(**env_kwargs_for(env_id, "test", privileged=True))
    prints = [episode_fingerprint(env, s) for s in seeds]
    if len(set(prints)) == len(prints):
        return list(seeds)
    if len(set(prints)) == 1:
        return [next(iter(seeds))]
    raise ValueError(f"{env_id}: {len(prints)} seeds draw only {len(set(prints))} distinct "
                     f"episodes; they are not independent")


def env_kwargs_for(env_id: str, split: str, **extra) -> dict:
    """Constructor kwargs of the evaluation env for a registered id: its hands drawn within
    ``split`` (the presets' too).

    Raises:
        ValueError: on an unknown env id.
    """
    if env_id not in haptic_gym.ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; choose one of "
                         f"{', '.join(haptic_gym.ENV_IDS)}")
    kwargs = dict(haptic_gym.ENV_IDS[env_id], **extra)
    kwargs["split"] = split
    if kwargs["scenario"] != "randomized":
        # A preset draws no hand of its own: without random hands every seed would replay one
        # episode, and ten seeds would pose as ten independent episodes.
        kwargs["randomize_hand"] = True
    return kwargs
