"""Batched evaluation: every seed a row of the native vector env, each row's episode the one a
single env plays for that seed, to the bit, for every kind of policy the score takes; and every
registered law scored as ``baseline:LAW`` is the law itself, ``gym.make(id, pc=LAW)``."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import haptic_gym
from haptic_gym.controllers.policies import PLUG_LAWS, ConstantPolicy, RandomPolicy, RowConstants
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import (
    RowwisePolicy,
    env_kwargs_for,
    evaluate_policy,
    is_batch_invariant,
    run_episode,
    run_episodes,
)
from haptic_gym.score import PROTOCOL, get_protocol, resolve
from haptic_gym.sim.laws import pc_names

# Randomized-v0's episodes last from about 4.8k to 5.6k ticks: rows end at different ticks,
# and with an action repeat of 10 inside a repeat.
RANDOMIZED = "HapticGym/Randomized-v0"
SEEDS = [0, 1, 2, 3]


def _same(a: dict, b: dict) -> list[str]:
    """The keys on which two episode records differ (NaN equal to NaN)."""
    assert a.keys() == b.keys()
    return [k for k in a if not (a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k])
                                                   and math.isnan(b[k])))]


def _single_loop(contestant, env_id: str, seeds: list[int]) -> list[dict]:
    """The reference: one single env, one episode after another (:func:`run_episode`)."""
    protocol = get_protocol(PROTOCOL)
    env = HapticEnv(**env_kwargs_for(env_id, "test", **contestant.env_kwargs))
    policy = contestant.make_policy(env, env_id, protocol)
    return [run_episode(env, policy, seed) for seed in seeds]


def _batched(contestant, env_id: str, seeds: list[int]) -> list[dict]:
    protocol = get_protocol(PROTOCOL)
    kwargs = env_kwargs_for(env_id, "test", **contestant.env_kwargs)
    return run_episodes(kwargs, lambda env: contestant.make_policy(env, env_id, protocol),
                        seeds)


# A policy given as package.module:factory: a plain callable, and an object with predict().
def plain_callable():
    return lambda obs: np.tanh(float(np.asarray(obs).ravel()[0])) - 0.5


class _Predictor:
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float32)
        return np.array([0.2 * np.sin(obs[0]) - 0.1], dtype=np.float32), state


def predictor():
    return _Predictor()


KINDS = {
    "sb3 zip": ("agents/reference/model.zip", {}),
    "numpy export": ("agents/reference/policy_numpy.npz", {}),
    "run folder": ("agents/runs/sac-seed0", {}),
    "module:factory callable": ("tests.test_evaluation_batched:plain_callable", {}),
    "module:factory predict": ("tests.test_evaluation_batched:predictor", {}),
    "controller": ("haptic_gym.controllers.classical:EnergyTankController", {}),
    "constant": ("constant:-0.2", {}),
    "random": ("random", {}),
    "random, action repeat 10": ("random", {"action_repeat": 10}),
    "damping form": ("damping-form:model", {}),
    "law": ("baseline:zero", {}),
}


@pytest.mark.parametrize("kind", list(KINDS))
def test_batched_evaluation_is_the_single_env_loop_to_the_bit(kind) -> None:
    spec, env_kwargs = KINDS[kind]
    contestant = resolve(spec, env_kwargs)
    single = _single_loop(contestant, RANDOMIZED, SEEDS)
    batched = _batched(resolve(spec, env_kwargs), RANDOMIZED, SEEDS)
    assert len({r["steps"] for r in single}) > 1  # rows end at different steps
    for seed, a, b in zip(SEEDS, single, batched, strict=True):
        assert not _same(a, b), (kind, seed, _same(a, b))


def test_episodes_that_end_inside_an_action_repeat_keep_only_their_own_ticks() -> None:
    # 5042 ticks at a repeat of 10: the last step took 2 ticks while longer rows took 10.
    kwargs = env_kwargs_for(RANDOMIZED, "test", action_repeat=10)
    records = run_episodes(kwargs, lambda env: ConstantPolicy(0.0), SEEDS)
    env = HapticEnv(**kwargs)
    ticks = []
    for seed, record in zip(SEEDS, records, strict=True):
        alone = run_episode(env, ConstantPolicy(0.0), seed)
        env.log_ticks(True)
        env.reset(seed=seed)
        done = False
        while not done:
            *_, terminated, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
            done = terminated or truncated
        ticks.append(len(env.logged_rollout()["time"]))
        assert record["steps"] == alone["steps"]
        assert not _same(alone, record)
    assert any(t % 10 for t in ticks) and len(set(ticks)) > 1


def test_a_batch_invariant_policy_is_called_once_per_step_for_every_row() -> None:
    calls: list[int] = []

    class Counting(ConstantPolicy):
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            calls.append(np.asarray(observation).shape[0])
            return super().predict(observation, state, episode_start, deterministic)

    kwargs = env_kwargs_for(RANDOMIZED, "test", action_repeat=10)
    records = run_episodes(kwargs, lambda env: Counting(0.0), SEEDS)
    assert set(calls) == {len(SEEDS)}
    assert len(calls) == max(r["steps"] for r in records)


def test_a_policy_of_unknown_batch_behaviour_runs_row_by_row_with_its_own_state() -> None:
    seen: list[tuple] = []

    class Recurrent:
        """Counts its steps in its state; returns it, scaled, as the action."""

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            assert np.asarray(observation).ndim == 1  # one row, as the single loop gives it
            state = 0 if state is None or bool(episode_start[0]) else state + 1
            seen.append((state, bool(episode_start[0])))
            return np.array([min(state, 100) / 100.0 - 1.0], dtype=np.float32), state

    assert not is_batch_invariant(Recurrent())
    kwargs = env_kwargs_for(RANDOMIZED, "test", action_repeat=10)
    batched = run_episodes(kwargs, lambda env: Recurrent(), SEEDS)
    env = HapticEnv(**kwargs)
    policy = Recurrent()
    for seed, record in zip(SEEDS, batched, strict=True):
        assert not _same(run_episode(env, policy, seed), record)
    assert sum(start for _, start in seen) == 2 * len(SEEDS)  # one start per episode, each loop


def test_rowwise_refuses_an_action_of_several_numbers() -> None:
    class Two:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros(2), state

    with pytest.raises(ValueError, match="shape"):
        RowwisePolicy(Two()).predict(np.zeros((3, 9)))


def test_row_constants_hold_one_action_per_row() -> None:
    policy = RowConstants([-1.0, 0.0, 0.2])
    actions, _ = policy.predict(np.zeros((3, 9)))
    np.testing.assert_array_equal(actions[:, 0], np.float32([-1.0, 0.0, 0.2]))
    with pytest.raises(ValueError, match="3 actions, got 2 rows"):
        policy.predict(np.zeros((2, 9)))
    with pytest.raises(ValueError, match="constant action"):
        RowConstants([2.0])


def test_each_random_episode_draws_from_its_own_generator() -> None:
    # Episode j draws from default_rng([seed, j]), whatever the episodes before it did.
    policy = RandomPolicy(7)
    first = [policy.predict(np.zeros(9), episode_start=np.array([t == 0]))[0][0]
             for t in range(5)]
    second = [policy.predict(np.zeros(9), episode_start=np.array([t == 0]))[0][0]
              for t in range(3)]
    expected = np.random.default_rng([7, 1]).uniform(-1.0, 1.0, 3)
    np.testing.assert_array_equal(np.float32(second), np.float32(expected))
    np.testing.assert_array_equal(np.float32(first),
                                  np.float32(np.random.default_rng([7, 0]).uniform(-1, 1, 5)))
    # Two rows in one call are episodes 0 and 1, as two episodes in turn are.
    rows = [RandomPolicy(7)]
    both = [rows[0].predict(np.zeros((2, 9)))[0][:, 0] for _ in range(3)]
    np.testing.assert_array_equal(np.array(both)[:, 1], np.float32(expected))


@pytest.mark.parametrize("law_name", pc_names())
def test_each_law_scored_as_baseline_is_gym_make_with_that_pc(law_name) -> None:
    """``baseline:LAW``'s episodes are ``gym.make(id, pc=LAW)`` stepped with no damping added
    (``action_space.low``), to the bit: the leaderboard scores the law, not an approximation."""
    contestant = resolve(f"baseline:{law_name}")
    assert contestant.kind == "law"
    seeds = [0, 1]
    for env_id in ("HapticGym/WallContact-v0", RANDOMIZED):
        records = evaluate_policy(law_name, env_kwargs_for(env_id, "test",
                                                           **contestant.env_kwargs),
                                  lambda env, c=contestant, e=env_id: c.make_policy(env, e, None),
                                  seeds, env_id)
        # The protocol's options beyond the id's own (the held-out split, random hands).
        registered = haptic_gym.ENV_IDS[env_id]
        base = {k: v for k, v in env_kwargs_for(env_id, "test").items()
                if registered.get(k, None) != v}
        for seed, record in zip(seeds, records, strict=True):
            env = gym.make(env_id, pc=law_name, **base)
            env.reset(seed=seed)
            total, steps, done = 0.0, 0, False
            while not done:
                _, reward, terminated, truncated, _ = env.step(env.action_space.low)
                total += reward
                steps += 1
                done = terminated or truncated
            assert (record["return"], record["steps"]) == (total, steps), (env_id, seed)


def test_the_damping_form_is_its_own_kind_and_refused_for_plug_laws() -> None:
    form = resolve("damping-form:zero")
    assert (form.kind, form.name) == ("damping-form", "zero-damping-form")
    assert resolve("baseline:zero").name == "zero"
    for law_name in PLUG_LAWS:
        with pytest.raises(ValueError, match="no damping form"):
            resolve(f"damping-form:{law_name}")
    with pytest.raises(ValueError, match="unknown PC law"):
        resolve("damping-form:nonsense")


def test_the_exact_law_and_its_damping_form_differ_where_the_cap_binds() -> None:
    # The reason the two are named apart: on the stiff wall the zero PC's impulses need more
    # damping than alpha_max allows (and the form reads a float32 observation).
    kwargs = env_kwargs_for("HapticGym/WallContact-v0", "test")
    law = run_episodes({**kwargs, "pc": "zero"}, lambda env: ConstantPolicy(-1.0), [2])
    form_contestant = resolve("damping-form:zero")
    form = run_episodes({**kwargs, **form_contestant.env_kwargs},
                        lambda env: form_contestant.make_policy(env, "", None), [2])
    assert law[0]["return"] != form[0]["return"]
