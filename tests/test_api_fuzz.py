"""A hypothesis state machine over ``reset`` / ``step`` / ``close`` of every registered id,
single and vector, with valid and invalid actions, options and seeds: only the documented
errors (ValueError for bad input, RuntimeError for a step out of turn), observations finite
and inside the box, and two envs driven alike staying bit-identical (determinism under a seed).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

import haptic_gym

ENV_IDS = list(haptic_gym.ENV_IDS)
SETTINGS = settings(max_examples=12, stateful_step_count=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

seeds = st.one_of(st.none(), st.integers(0, 2**31 - 1))
good_actions = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)  # clipped to [-1, 1]
bad_values = st.sampled_from([float("nan"), float("inf"), -float("inf")])
# Long holds make episodes end within a run: the end of an episode is fuzzed too.
repeats = st.sampled_from([1, 7, 400])


def _assert_same(a, b) -> None:
    np.testing.assert_array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


class SingleEnvMachine(RuleBasedStateMachine):
    """Two single envs of one id driven by the same calls."""

    @initialize(env_id=st.sampled_from(ENV_IDS), repeat=repeats)
    def make(self, env_id: str, repeat: int) -> None:
        self.envs = [gym.make(env_id, action_repeat=repeat).unwrapped for _ in range(2)]
        self.space = self.envs[0].observation_space
        self.started = False
        self.over = False

    def _check(self, obs) -> None:
        assert obs.dtype == np.float32 and np.all(np.isfinite(obs))
        assert self.space.contains(obs)

    @rule(seed=seeds)
    def reset(self, seed) -> None:
        if seed is None and not self.started:
            seed = 0  # the two envs must start from one seed
        out = [env.reset(seed=seed) for env in self.envs]
        _assert_same(out[0][0], out[1][0])
        self._check(out[0][0])
        self.started, self.over = True, False

    @precondition(lambda self: self.started and not self.over)
    @rule(action=good_actions, shape=st.sampled_from([(1,), (), (1, 1)]))
    def step(self, action: float, shape: tuple) -> None:
        a = np.full(shape, action, dtype=np.float32)
        out = [env.step(a) for env in self.envs]
        (obs, reward, terminated, truncated, info), other = out
        _assert_same(obs, other[0])
        assert reward == other[1] and np.isfinite(reward)
        assert (terminated, truncated) == (other[2], other[3])
        assert all(isinstance(v, (bool, float)) for v in info.values())
        self._check(obs)
        self.over = terminated or truncated

    @precondition(lambda self: self.started and not self.over)
    @rule(value=bad_values)
    def step_non_finite(self, value: float) -> None:
        for env in self.envs:
            with pytest.raises(ValueError, match="finite"):
                env.step(np.array([value], dtype=np.float32))

    @precondition(lambda self: self.started and not self.over)
    @rule(size=st.sampled_from([0, 2, 3]))
    def step_wrong_shape(self, size: int) -> None:
        for env in self.envs:
            with pytest.raises(ValueError, match="shape"):
                env.step(np.zeros(size, dtype=np.float32))

    @precondition(lambda self: not self.started or self.over)
    @rule()
    def step_out_of_turn(self) -> None:
        for env in self.envs:
            with pytest.raises(RuntimeError, match="reset"):
                env.step(np.zeros(1, dtype=np.float32))

    @rule()
    def close(self) -> None:
        for env in self.envs:
            env.close()  # holds nothing external: the env stays usable

    @invariant()
    def same_state(self) -> None:
        if self.started:
            _assert_same(self.envs[0].core.state["plant"], self.envs[1].core.state["plant"])


class VectorEnvMachine(RuleBasedStateMachine):
    """Two native vector envs of one id driven by the same calls (same-step autoreset)."""

    @initialize(env_id=st.sampled_from(ENV_IDS), num_envs=st.integers(1, 3), repeat=repeats)
    def make(self, env_id: str, num_envs: int, repeat: int) -> None:
        self.n = num_envs
        # Same-step autoreset asked for by name (the native envs default to next-step, which
        # reports no final observation).
        self.envs = [gym.make_vec(env_id, num_envs=num_envs, action_repeat=repeat,
                                  autoreset_mode=AutoresetMode.SAME_STEP)
                     for _ in range(2)]
        self.space = self.envs[0].single_observation_space
        self.started = False

    def _check(self, obs) -> None:
        assert obs.shape == (self.n, *self.space.shape) and np.all(np.isfinite(obs))
        assert all(self.space.contains(row) for row in obs)

    @rule(seed=st.integers(0, 2**31 - 1), mask=st.booleans())
    def reset(self, seed: int, mask: bool) -> None:
        options = ({"reset_mask": np.arange(self.n) % 2 == 0} if mask and self.started
                   else None)
        out = [env.reset(seed=seed, options=options) for env in self.envs]
        _assert_same(out[0][0], out[1][0])
        self._check(out[0][0])
        self.started = True

    @precondition(lambda self: self.started)
    @rule(data=st.data())
    def step(self, data) -> None:
        actions = np.array(data.draw(st.lists(good_actions, min_size=self.n, max_size=self.n)),
                           dtype=np.float32)[:, None]
        out = [env.step(actions) for env in self.envs]
        (obs, rewards, terminated, truncated, infos), other = out
        _assert_same(obs, other[0])
        _assert_same(rewards, other[1])
        assert np.all(np.isfinite(rewards))
        _assert_same(terminated, other[2])
        _assert_same(truncated, other[3])
        self._check(obs)
        if np.any(terminated | truncated):
            for i in np.nonzero(terminated | truncated)[0]:
                assert np.all(np.isfinite(infos["final_obs"][i]))

    @precondition(lambda self: self.started)
    @rule(value=bad_values, where=st.integers(0, 2))
    def step_non_finite(self, value: float, where: int) -> None:
        actions = np.zeros((self.n, 1), dtype=np.float32)
        actions[min(where, self.n - 1)] = value
        for env in self.envs:
            with pytest.raises(ValueError, match="finite"):
                env.step(actions)

    @precondition(lambda self: self.started)
    @rule()
    def step_wrong_shape(self) -> None:
        for env in self.envs:
            with pytest.raises(ValueError, match="shape"):
                env.step(np.zeros((self.n + 1, 1), dtype=np.float32))

    @rule(seeds_given=st.integers(0, 5))
    def reset_with_the_wrong_number_of_seeds(self, seeds_given: int) -> None:
        if seeds_given == self.n:
            return
        for env in self.envs:
            with pytest.raises(ValueError, match="one seed per env"):
                env.reset(seed=list(range(seeds_given)))

    @rule()
    def reset_with_a_bad_mask(self) -> None:
        for env in self.envs:
            with pytest.raises(ValueError, match="reset_mask"):
                env.reset(seed=0, options={"reset_mask": np.ones(self.n + 1, dtype=bool)})

    @precondition(lambda self: not self.started)
    @rule()
    def step_before_reset(self) -> None:
        for env in self.envs:
            with pytest.raises(RuntimeError, match="reset"):
                env.step(np.zeros((self.n, 1), dtype=np.float32))

    @rule()
    def close(self) -> None:
        for env in self.envs:
            env.close()


TestSingleEnv = SingleEnvMachine.TestCase
TestSingleEnv.settings = SETTINGS
TestVectorEnv = VectorEnvMachine.TestCase
TestVectorEnv.settings = SETTINGS


def test_the_soak_counts_what_it_stepped_and_finds_nothing_non_finite() -> None:
    from tools.soak import memory_growth, report, soak

    result = soak(minutes=0.04, seed=3, round_seconds=0.5, sample_seconds=0.5,
                  show_progress=False, configurations=2)
    assert result["rounds"] >= 1 and result["env_steps"] > 0
    # The warm-up ends with the first pass over the pool (a cold compile cache can outlast a
    # soak this short: then no growth is measured, and the report says so).
    if result["rounds"] >= 2:
        assert result["warmup_s"] is not None
    else:
        assert result["warmup_s"] is None and "no memory growth" in report(result)
    assert result["servo_ticks"] >= result["env_steps"]
    assert result["non_finite"] == 0
    assert "non-finite values" in report(result)
    assert "no memory growth is measured" in report({**result, "warmup_s": None})
    assert report({**result, "warmup_s": None}).startswith("Soak of 0.04 min (seed 3)")
    # The growth estimate is the slope of the later samples.
    flat = memory_growth([(float(t), 100_000_000) for t in range(10)])
    rising = memory_growth([(60.0 * t, 100_000_000 + 2_000_000 * t) for t in range(10)])
    assert flat["growth_mb_per_min"] == pytest.approx(0.0, abs=1e-9)
    assert rising["growth_mb_per_min"] == pytest.approx(2.0)
    # Growth during the warm-up (first uses) is not counted; growth after it is.
    step = [(60.0 * t, 100_000_000 + (50_000_000 if t >= 2 else 0)) for t in range(10)]
    assert memory_growth(step, after=120.0)["growth_mb_per_min"] == pytest.approx(0.0, abs=1e-9)
    assert memory_growth(step, after=0.0)["growth_mb_per_min"] > 1.0
