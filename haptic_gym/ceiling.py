"""A ceiling that is one: the per-episode hindsight planner over every shipped controller.

The env is deterministic given the seed, so what a controller did on an episode can be replayed
servo tick by servo tick, and improved on after the fact. This module's planner searches, per
episode, a space that holds every shipped row of the dissipators' board as one of its points:

    plan = (plug, a(t)),   the episode played with the PC law ``plug`` in the loop (``none``
                           for a bare wall) and the series damping action ``a(t)`` in [-1, 1]
                           at every servo tick on top of it.

A law's row (``baseline:LAW``) is ``(LAW, a = -1)``; every damping-action row (a learned
agent, a damping form, identify-then-damp, the constants, random) is ``(none, its own actions,
each held for its action repeat)``. Its actions are recorded as it plays
(:func:`played_traces`) and replayed (:func:`trace_returns`), the replay checked equal to the
row's own return.

The search (:func:`plan_episodes`), per episode:

1. **warm starts**: every row's plan, the episode's hindsight constant (the best constant of
   the grid, ``plug = none``) and, where one was shipped, the previous ceiling's own plan of the
   episode; the best of them is the search's origin ``(p*, a*(t))``;
2. **refinement**: CMA-ES (Hansen's ``cma``) over ``segments`` offsets ``d_s`` in
   ``[-offset_bound, offset_bound]``, the candidate ``a(t) = clip(a*(t) + d_s(t), -1, 1)`` in
   the origin's plug, ``s(t)`` the equal segment of the episode tick ``t`` falls in. ``d = 0``
   is the origin; ``d_s = +-2`` overrides a segment with full or no damping;
3. **the ceiling** is the best return of everything evaluated, so it is at or above every
   row on every episode by construction (``tests/test_ceiling.py`` checks the shipped file
   against every shipped card). Its plan (the plug and ``a(t)`` at every tick) is returned
   beside it, so a later search can start from it: a ceiling warm-started from the previous
   one's plans is at or above it on every episode, whichever rows are shipped then.

Convergence is shown, not assumed: the record keeps the best after half the iterations beside
the best after all of them, so the move of the mean and the IQM when the budget doubles is read
from the same run (CMA-ES's first half is the same run whatever its iteration limit).

What it is, and is not: a **reference read after the fact**, never a contestant (it reads the
return it is about to earn); a lower bound of the true optimum over that plan space, tight as
far as doubling the budget shows. The plan space is what a causal controller of the board can
reach (a law's own PC and a series damping), so a row above the ceiling is impossible, not a
sign that the search fell short.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["CeilingSettings", "PlayedTraces", "WarmStart", "plan_episodes", "played_traces",
           "trace_returns"]


@dataclass(frozen=True)
class CeilingSettings:
    """The refinement's budget and parametrisation (module docstring, step 2).

    Attributes:
        segments: equal pieces of the episode, each with one offset of the action.
        population: CMA-ES candidates per iteration.
        iterations: CMA-ES iterations; the record also keeps the best after
            ``iterations // 2``, so the budget-doubling move is read from one run.
        sigma0: CMA-ES's initial step size, in action units (the box is [-1, 1]).
        offset_bound: the largest offset [action units]; 2 reaches either end of the box from
            anywhere in it.
        seed: CMA-ES's seed (``cma``'s), ``seed + j`` for the ``j``-th episode searched.
    """

    segments: int = 16
    population: int = 8
    iterations: int = 128
    sigma0: float = 0.5
    offset_bound: float = 2.0
    seed: int = 1

    def __post_init__(self) -> None:
        for name in ("segments", "population", "iterations", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"CeilingSettings.{name} must be a positive integer, "
                                 f"got {value!r}")
        if self.population < 2:
            raise ValueError("CeilingSettings.population must be at least 2 (CMA-ES ranks "
                             "two candidates at least)")
        if self.iterations < 2:
            raise ValueError("CeilingSettings.iterations must be at least 2 (the record "
                             "compares the best at half the budget with the best at all of it)")
        for name in ("sigma0", "offset_bound"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"CeilingSettings.{name} must be a positive number, "
                                 f"got {value!r}")

    @property
    def evaluations(self) -> int:
        """Episodes the refinement plays per episode searched."""
        return self.population * self.iterations


@dataclass(frozen=True)
class PlayedTraces:
    """What a controller did on each seed's episode, servo tick by servo tick.

    Attributes:
        returns: each episode's return as the controller's own env summed it.
        actions: per seed, the damping action at every servo tick the episode ran (the action
            of each step held for the ticks the step took), clipped to the action box as the
            env clips it.
    """

    returns: np.ndarray
    actions: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class WarmStart:
    """One plan per seed to start the search from: a shipped row, or the hindsight constant.

    Attributes:
        name: the row's name (a card's) or ``hindsight-constant``.
        plug: the PC law in the loop (``none`` for the bare wall and damping-action rows).
        actions: per seed, the action at every servo tick.
        returns: per seed, the return the row itself earned (its card's); the planner checks
            its replay against it. NaN where the start has no plan for that seed's episode (a
            previous ceiling's plans in one plug cover only the episodes planned in it): such
            an episode is neither replayed nor started from it.
    """

    name: str
    plug: str
    actions: tuple[np.ndarray, ...]
    returns: np.ndarray


def played_traces(env_kwargs: dict[str, Any], make_policy: Callable[[Any], Any],
                  seeds: Sequence[int]) -> PlayedTraces:
    """Play a controller on each seed's episode, rows of one native vector env as the score
    runner plays them (:func:`haptic_gym.evaluation.episodes.run_episodes`: the same batch, the
    same sums), and record the action it took at every servo tick.

    ``make_policy(venv)`` builds the policy for the vector env (a policy that is not batch
    invariant runs row by row).

    Raises:
        ValueError: on no seeds, or a controller whose actions are not one finite number a row.
    """
    from gymnasium.vector import AutoresetMode

    from haptic_gym.envs.vector import HapticVectorEnv
    from haptic_gym.evaluation.episodes import RowwisePolicy, is_batch_invariant

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("played_traces needs at least one seed")
    n = len(seeds)
    venv = HapticVectorEnv(num_envs=n, autoreset_mode=AutoresetMode.DISABLED, **env_kwargs)
    policy = make_policy(venv)
    if not is_batch_invariant(policy):
        policy = RowwisePolicy(policy)
    obs, _ = venv.reset(seed=seeds)
    state, start = None, np.ones(n, dtype=bool)
    totals = np.zeros(n)
    pieces: list[list[np.ndarray]] = [[] for _ in range(n)]
    active = np.ones(n, dtype=bool)
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start,
                                       deterministic=True)
        start = np.zeros(n, dtype=bool)
        sent = np.asarray(action)
        if sent.shape not in ((n,), (n, 1)) or not np.isfinite(sent).all():
            raise ValueError(f"a damping controller gives one finite action per row; got "
                             f"shape {sent.shape}")
        obs, rewards, terminated, truncated, _ = venv.step(action)
        totals += np.where(active, rewards, 0.0)  # the score runner's sums, to the bit
        held = np.clip(sent.reshape(n).astype(np.float64), -1.0, 1.0)
        for row in np.flatnonzero(active):
            pieces[row].append(np.full(int(venv.core.ticks[row]), held[row]))
        ended = active & (terminated | truncated)
        active &= ~ended
        if not active.any():
            break
        finished = terminated | truncated
        if finished.any():
            obs, _ = venv.reset(options={"reset_mask": finished})
    venv.close()
    return PlayedTraces(totals, tuple(np.concatenate(p) for p in pieces))


def trace_returns(env_kwargs: dict[str, Any], seeds: Sequence[int],
                  actions: Sequence[np.ndarray]) -> np.ndarray:
    """The return of row ``i``'s per-tick actions on seed ``seeds[i]``'s episode, every row a
    row of one native vector env stepped one servo tick at a time (``action_repeat=1``; any
    repeat in ``env_kwargs`` is replaced). A row whose actions run out before its episode ends
    holds no damping (-1) from there.

    Raises:
        ValueError: on a count of action arrays other than of seeds, or actions not finite or
            outside [-1, 1].
    """
    from gymnasium.vector import AutoresetMode

    from haptic_gym.envs.vector import HapticVectorEnv

    seeds = [int(s) for s in seeds]
    if not seeds or len(actions) != len(seeds):
        raise ValueError(f"give one action array per seed ({len(seeds)}), got {len(actions)}")
    rows = len(seeds)
    longest = max(len(a) for a in actions)
    plan = np.full((rows, longest + 1), -1.0)
    for row, row_actions in enumerate(actions):
        values = np.asarray(row_actions, dtype=np.float64)
        if values.ndim != 1 or not np.isfinite(values).all() or np.abs(values).max(
                initial=0.0) > 1.0:
            raise ValueError(f"row {row}'s actions must be finite numbers in [-1, 1]")
        plan[row, :len(values)] = values
    venv = HapticVectorEnv(num_envs=rows, autoreset_mode=AutoresetMode.DISABLED,
                           **{**env_kwargs, "action_repeat": 1})
    venv.reset(seed=seeds)
    out = np.zeros(rows)
    done = np.zeros(rows, dtype=bool)
    tick = 0
    while not done.all():
        _, rewards, terminated, truncated, _ = venv.step(plan[:, min(tick, longest)][:, None])
        out += np.where(done, 0.0, rewards)  # + 0.0 leaves a finished sum as it is
        tick += 1
        ended = terminated | truncated
        done |= ended
        if ended.any() and not done.all():
            venv.reset(options={"reset_mask": ended})  # a new episode, never summed
    venv.close()
    return out


def _segment_of(ticks: int, segments: int) -> np.ndarray:
    """The equal segment each of an episode's ``ticks`` falls in."""
    return np.minimum(segments - 1, np.arange(ticks) * segments // max(ticks, 1))


def plan_episodes(env_kwargs: dict[str, Any], seeds: Sequence[int],
                  warm_starts: Sequence[WarmStart],
                  settings: CeilingSettings = CeilingSettings(),
                  replay_tolerance: float = 1e-9) -> list[dict[str, Any]]:
    """The planner's best plan for each seed's episode (module docstring).

    Every warm start is replayed tick by tick in its plug on the episodes it has a plan for
    (its return not NaN); its replay must give the return the row earned (to
    ``replay_tolerance``, relative, for the sums' rounding), else the row's recorded actions are
    not what it played. The best warm start of each episode is refined by
    one CMA-ES per episode, every candidate of an iteration a row of one vector env per plug.
    The global NumPy generator ``cma`` draws from is restored after.

    Returns:
        per seed: ``return`` (the best of everything, a row's own return included),
        ``return_half_budget`` (the same after ``iterations // 2``), ``origin`` (the warm
        start refined: the best row on the episode, the hindsight constant counting as one),
        its ``plug`` and ``origin_return``, ``offsets`` (the best candidate's, all 0 when no
        candidate beat the origin), ``improved``, ``replay_error``: the largest relative
        difference, over the warm starts, between a replay and the row's own return, and
        ``actions``: the best plan's action at every servo tick (an array, played in
        ``plug``; the origin's own actions when nothing beat it).

    Raises:
        ImportError: without ``cma`` (the ``train`` extra).
        ValueError: on no warm starts, a warm start without one entry per seed, an episode
            no warm start has a plan for, or a replay that does not give the row's own return.
    """
    try:
        import cma
    except ImportError as exc:
        raise ImportError("the ceiling's planner needs cma: pip install "
                          "'haptic-gym[train]'") from exc
    seeds = [int(s) for s in seeds]
    if not warm_starts:
        raise ValueError("plan_episodes needs at least one warm start")
    for warm in warm_starts:
        if len(warm.actions) != len(seeds) or np.shape(warm.returns) != (len(seeds),):
            raise ValueError(f"warm start {warm.name!r} has no plan for every seed "
                             f"({len(seeds)})")
    own = np.array([w.returns for w in warm_starts], dtype=np.float64)  # (starts, seeds)
    covered = ~np.isnan(own)
    if not covered.any(axis=0).all():
        j = int(np.argmin(covered.any(axis=0)))
        raise ValueError(f"no warm start has a plan for seed {seeds[j]}")
    replay_error = np.zeros(len(seeds))
    for i, warm in enumerate(warm_starts):
        mine = np.flatnonzero(covered[i])
        replayed = trace_returns({**env_kwargs, "pc": warm.plug}, [seeds[j] for j in mine],
                                 [warm.actions[j] for j in mine])
        error = np.abs(replayed - own[i, mine]) / np.maximum(1.0, np.abs(own[i, mine]))
        replay_error[mine] = np.maximum(replay_error[mine], error)
        off = error > replay_tolerance
        if off.any():
            j = int(mine[np.argmax(off)])
            raise ValueError(f"warm start {warm.name!r}: replaying its actions on seed "
                             f"{seeds[j]} gives {replayed[np.argmax(off)]!r}, not its own "
                             f"return {own[i, j]!r}")
    s = settings
    # The origin of each episode: its best warm start, the first of equals (rows come first).
    first = np.argmax(np.where(covered, own, -np.inf), axis=0)
    origin_return = own[first, np.arange(len(seeds))]
    best, best_half = origin_return.copy(), origin_return.copy()
    best_offsets = np.zeros((len(seeds), s.segments))
    origins = [warm_starts[first[j]] for j in range(len(seeds))]
    base = [np.asarray(origins[j].actions[j], dtype=np.float64) for j in range(len(seeds))]
    which = [_segment_of(len(a), s.segments) for a in base]
    saved = np.random.get_state()  # noqa: NPY002 (cma draws from the legacy generator)
    try:
        searches = [cma.CMAEvolutionStrategy(
            np.zeros(s.segments), s.sigma0,
            {"bounds": [-s.offset_bound, s.offset_bound], "popsize": s.population,
             "seed": s.seed + j, "verbose": -9, "maxiter": s.iterations})
            for j in range(len(seeds))]
        for iteration in range(s.iterations):
            asked = [search.ask() for search in searches]
            offsets = np.clip(np.array(asked, dtype=np.float64), -s.offset_bound,
                              s.offset_bound)  # (seeds, population, segments)
            returns = np.empty((len(seeds), s.population))
            for plug in sorted({o.plug for o in origins}):
                mine = [j for j in range(len(seeds)) if origins[j].plug == plug]
                rows = [(j, c) for j in mine for c in range(s.population)]
                plans = [np.clip(base[j] + offsets[j, c][which[j]], -1.0, 1.0)
                         for j, c in rows]
                played = trace_returns({**env_kwargs, "pc": plug}, [seeds[j] for j, _ in rows],
                                       plans)
                for (j, c), value in zip(rows, played, strict=True):
                    returns[j, c] = value
            for j, search in enumerate(searches):
                search.tell(asked[j], list(-returns[j]))  # cma minimises
                top = int(np.argmax(returns[j]))
                if returns[j, top] > best[j]:
                    best[j], best_offsets[j] = returns[j, top], offsets[j, top]
            if iteration + 1 == s.iterations // 2:
                best_half = best.copy()
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    names = [w.name for w in warm_starts]
    # d = 0 is the origin itself, played as it is (clip of a plan already in the box).
    plans = [np.clip(base[j] + best_offsets[j][which[j]], -1.0, 1.0)
             for j in range(len(seeds))]
    return [{"seed": seed, "return": float(best[j]), "return_half_budget": float(best_half[j]),
             "origin": names[first[j]], "plug": origins[j].plug,
             "origin_return": float(origin_return[j]), "replay_error": float(replay_error[j]),
             "offsets": [float(d) for d in best_offsets[j]],
             "improved": bool(best[j] > origin_return[j]), "actions": plans[j]}
            for j, seed in enumerate(seeds)]
