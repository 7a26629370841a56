"""``action_repeat``: one step holds the agent's damping for k servo ticks.

A step of k ticks must be exactly k steps of one tick with the same action: the same records,
the same observation after it, the reward and its terms the sum of the k one-tick values (in
tick order, so to the bit), the episode ending at the tick it ends on; single and vector envs
still agree bit for bit, and both checkers pass.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from haptic_gym.tasks.contact.core import HapticCore
from haptic_gym.tasks.contact.options import EnvConfig
from haptic_gym.tasks.contact.splits import RandomizedWallSampler
from haptic_gym.tasks.contact.task import INFO_KEYS, OUTPUT_KEYS, REWARD_TERMS
from tests.test_envs_core import WEIGHTS, ShortEpisodes, assert_same_record

SUMMED = ("reward", *REWARD_TERMS, "cost")


def _core(sampler, num_envs: int, action_repeat: int) -> HapticCore:
    config = EnvConfig(pc="zero", weights=WEIGHTS, privileged=True, history=2,
                       action_repeat=action_repeat)
    return HapticCore(num_envs, config, probe_rng=np.random.default_rng(0), sampler=sampler)


@pytest.mark.parametrize("repeat", [3, 7])
def test_a_held_step_is_its_ticks_one_by_one_and_sums_the_reward(repeat: int) -> None:
    # Episodes of unequal length and runaway walls: some steps end inside their block. Each
    # row of a held batch against a one-env, one-tick core stepped tick by tick.
    sampler = ShortEpisodes(RandomizedWallSampler("train"), (0.2, 0.27), runaway_every=3)
    n = 3
    held = _core(sampler, n, repeat)
    singles = [_core(sampler, 1, 1) for _ in range(n)]
    held_rngs = [np.random.default_rng(i) for i in range(n)]
    single_rngs = [np.random.default_rng(i) for i in range(n)]
    held.reset_envs(np.arange(n), held_rngs)
    for env, core in enumerate(singles):
        core.reset_envs(np.array([0]), [single_rngs[env]])
    actions = np.random.default_rng(5).uniform(-1.0, 0.5, (700, n))
    short_blocks = ended = 0
    previous, previous_done = held.observation.copy(), np.ones(n, dtype=bool)
    for step in range(700):
        held.step(actions[step])
        for env, core in enumerate(singles):
            total = np.zeros(len(OUTPUT_KEYS))
            for tick in range(repeat):
                core.step(actions[step, env : env + 1])
                assert_same_record(held.records[tick, env], core.last_tick_records[0],
                                   f"step {step} env {env} tick {tick}")
                values = core.outputs[:, 0]
                total = values.copy() if tick == 0 else total + values  # tick order
                if core.terminated[0] or core.truncated[0]:
                    break
            assert held.ticks[env] == tick + 1
            short_blocks += held.ticks[env] < repeat
            for key, name in enumerate(OUTPUT_KEYS):
                expected = total[key] if name in SUMMED else values[key]
                assert held.outputs[key, env] == expected, (step, env, name)
            # The newest frame is the tick's; frames are stacked once a step (a decision), so
            # the one behind it is the last step's newest.
            d = held.config.frame_dim
            np.testing.assert_array_equal(held.observation[env, :d], core.observation[0, :d])
            if not previous_done[env]:
                np.testing.assert_array_equal(held.observation[env, d:], previous[env, :d])
        previous_done = held.terminated | held.truncated
        done = np.nonzero(previous_done)[0]
        ended += done.size
        held.reset_envs(done, [held_rngs[i] for i in done])
        previous = held.observation.copy()
        for env in done:
            singles[env].reset_envs(np.array([0]), [single_rngs[env]])
    assert ended >= 6 and short_blocks >= 2  # some episodes ended inside a block


def test_the_damping_is_held_for_the_whole_block() -> None:
    env = gym.make("HapticGym/WallContact-v0", action_repeat=10).unwrapped
    env.log_ticks(True)
    env.reset(seed=0)
    for action in (-0.2, 0.3, -1.0):
        env.step(np.array([action], np.float32))
    recorded = env.logged_rollout()
    assert recorded["position"].shape[0] == 30
    from haptic_gym.sim.passivity import damping_force
    from haptic_gym.tasks.contact.task import action_to_damping

    alpha = np.repeat(action_to_damping(np.array([-0.2, 0.3, -1.0]), env.alpha_max), 10)
    np.testing.assert_array_equal(
        recorded["pc_force"][:, 0],
        damping_force(alpha, recorded["displacement"][:, 0], env.servo_dt))


def test_an_episodes_return_does_not_depend_on_the_repeat_but_for_rounding() -> None:
    returns = []
    for repeat in (1, 4):
        env = gym.make("HapticGym/Randomized-v0", action_repeat=repeat)
        env.reset(seed=3)
        total, steps = 0.0, 0
        while True:
            _, reward, terminated, truncated, _ = env.step(np.array([0.0], np.float32))
            total += reward
            steps += 1
            if terminated or truncated:
                break
        returns.append((total, steps))
    (one, steps_one), (four, steps_four) = returns
    assert steps_four == -(-steps_one // 4)
    assert four == pytest.approx(one, rel=1e-12)


@pytest.mark.parametrize("env_id", ["HapticGym/Randomized-v0", "HapticGym/ActiveDisplay-v0"])
def test_vector_env_with_repeat_is_bit_identical_to_single_envs(env_id: str) -> None:
    num_envs, seed, repeat, steps = 3, 11, 8, 700
    actions = np.random.default_rng(1).uniform(-1, 0.2, (steps, num_envs, 1)).astype(np.float32)
    venv = gym.make_vec(env_id, num_envs=num_envs, action_repeat=repeat,
                        autoreset_mode="SameStep")
    v_obs, _ = venv.reset(seed=seed)
    history, rewards, dones = [v_obs], [], []
    for t in range(steps):
        v_obs, r, term, trunc, _ = venv.step(actions[t])
        history.append(v_obs)
        rewards.append(r)
        dones.append(term | trunc)
    assert np.any(dones)  # every env autoresets at least once in 700 steps of 8 ticks
    for i in range(num_envs):
        env = gym.make(env_id, action_repeat=repeat)
        obs, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs, history[0][i])
        for t in range(steps):
            obs, r, term, trunc, _ = env.step(actions[t, i])
            assert r == rewards[t][i]
            if term or trunc:
                obs, _ = env.reset()
            np.testing.assert_array_equal(obs, history[t + 1][i])


def test_both_checkers_pass_with_a_repeat() -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium warns at make that a newer version of a frozen -v0 id exists: true, and
        # not the checkers' business (the -v0 ids are kept on purpose).
        warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
        gym_check_env(gym.make("HapticGym/Randomized-v0", action_repeat=10).unwrapped)
        sb3_check_env(gym.make("HapticGym/WallContact-v0", action_repeat=10).unwrapped,
                      warn=True)


@pytest.mark.parametrize("value", [0, -2, 1.5, 2.0, True, "4", None])
def test_a_bad_repeat_is_a_value_error_naming_it(value) -> None:
    with pytest.raises(ValueError, match="action_repeat"):
        gym.make("HapticGym/WallContact-v0", action_repeat=value)
    with pytest.raises(ValueError, match="action_repeat"):
        gym.make_vec("HapticGym/WallContact-v0", num_envs=2, action_repeat=value)


def test_info_keys_of_a_held_step_are_the_single_envs() -> None:
    env = gym.make("HapticGym/WallContact-v0", action_repeat=5)
    env.reset(seed=0)
    info = env.step(np.array([0.0], np.float32))[-1]
    assert tuple(info) == INFO_KEYS
