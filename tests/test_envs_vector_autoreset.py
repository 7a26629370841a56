"""Every autoreset mode Gymnasium defines, on the native vector env: step for step what
``SyncVectorEnv`` of the single env does in the same mode (observations, rewards, flags and
infos with their masks), and Gymnasium's vector wrappers running on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import vector as vector_wrappers

import haptic_gym
from haptic_gym.envs.teleop import TeleopVectorEnv
from haptic_gym.envs.vector import HapticVectorEnv

# Short episodes (about 100 steps of 50 ticks; 61 for the teleoperator), so a few hundred steps
# cross several resets, at different steps in different rows.
ENV_ID = "HapticGym/Randomized-v0"
TELEOP_ID = "HapticGym/Teleop-Randomized-v0"
OPTIONS = {"action_repeat": 50}
NUM_ENVS, SEED, STEPS = 3, 5, 330


def _pair(mode: AutoresetMode, env_id: str = ENV_ID) -> tuple[HapticVectorEnv, SyncVectorEnv]:
    if env_id == TELEOP_ID:
        native = TeleopVectorEnv(num_envs=NUM_ENVS, autoreset_mode=mode,
                                 **haptic_gym.TELEOP_ENV_IDS[env_id], **OPTIONS)
    else:
        native = HapticVectorEnv(num_envs=NUM_ENVS, autoreset_mode=mode,
                                 **haptic_gym.ENV_IDS[env_id], **OPTIONS)
    sync = SyncVectorEnv([lambda: gym.make(env_id, **OPTIONS) for _ in range(NUM_ENVS)],
                         autoreset_mode=mode)
    return native, sync


def _assert_infos_equal(native: dict, sync: dict, where: str) -> None:
    """The same keys and masks, and the same values wherever a mask says a row reports one
    (Gymnasium's convention: a value under a False mask means nothing)."""
    assert set(native) == set(sync), (where, set(native) ^ set(sync))
    for key, value in sync.items():
        if key.startswith("_"):
            np.testing.assert_array_equal(native[key], value, err_msg=f"{where}: {key}")
            continue
        mask = sync[f"_{key}"]
        if isinstance(value, dict):
            _assert_infos_equal(native[key], value, f"{where}/{key}")
        elif value.dtype == object:  # final_obs: an array of observations
            for i in np.flatnonzero(mask):
                np.testing.assert_array_equal(native[key][i], value[i], err_msg=where)
        else:
            assert native[key].dtype == value.dtype, (where, key)
            np.testing.assert_array_equal(native[key][mask], value[mask],
                                          err_msg=f"{where}: {key}")


@pytest.mark.parametrize("env_id", [ENV_ID, TELEOP_ID])
@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_each_autoreset_mode_is_sync_vector_envs_step_for_step(mode: AutoresetMode,
                                                               env_id: str) -> None:
    native, sync = _pair(mode, env_id)
    assert native.metadata["autoreset_mode"] == mode
    obs_n, info_n = native.reset(seed=SEED)
    obs_s, info_s = sync.reset(seed=SEED)
    np.testing.assert_array_equal(obs_n, obs_s)
    _assert_infos_equal(info_n, info_s, "reset")
    width = native.single_action_space.shape[0]
    actions = np.random.default_rng(0).uniform(-1, 0.3, (STEPS, NUM_ENVS, width)).astype(
        np.float32)
    resets = 0
    for t in range(STEPS):
        obs_n, rew_n, term_n, trunc_n, info_n = native.step(actions[t])
        obs_s, rew_s, term_s, trunc_s, info_s = sync.step(actions[t])
        np.testing.assert_array_equal(obs_n, obs_s, err_msg=f"step {t}")
        np.testing.assert_array_equal(rew_n, rew_s, err_msg=f"step {t}")
        np.testing.assert_array_equal(term_n, term_s)
        np.testing.assert_array_equal(trunc_n, trunc_s)
        _assert_infos_equal(info_n, info_s, f"step {t}")
        done = term_n | trunc_n
        if done.any():
            resets += int(done.sum())
            if mode == AutoresetMode.DISABLED:
                obs_n, info_n = native.reset(options={"reset_mask": done})
                obs_s, info_s = sync.reset(options={"reset_mask": done.copy()})
                np.testing.assert_array_equal(obs_n, obs_s)
    assert resets >= 2 * NUM_ENVS  # every row crossed at least two resets


def test_next_step_discards_the_step_after_an_episode_ends() -> None:
    native, _ = _pair(AutoresetMode.NEXT_STEP)
    native.reset(seed=SEED)
    action = np.full((NUM_ENVS, 1), -0.5, dtype=np.float32)
    for _ in range(STEPS):
        _, _, term, trunc, _ = native.step(action)
        if (term | trunc).any():
            break
    ended = term | trunc
    _, rewards, term, trunc, infos = native.step(np.full((NUM_ENVS, 1), np.float32(0.9)))
    assert (rewards[ended] == 0.0).all() and not (term | trunc)[ended].any()
    assert not infos["_position"][ended].any() and infos["_position"][~ended].all()


def test_an_unknown_autoreset_mode_is_refused() -> None:
    with pytest.raises(ValueError, match="autoreset_mode"):
        HapticVectorEnv(num_envs=2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="autoreset_mode"):
        HapticVectorEnv(num_envs=2, autoreset_mode=1)


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_every_string_form_of_a_mode_names_it(mode) -> None:
    # The enum's value ("NextStep"), its name ("NEXT_STEP", as Gymnasium's docs write it),
    # lower case and with a hyphen: one mode, on both tasks' vector envs.
    forms = (mode, mode.value, mode.name, mode.name.lower(), mode.name.lower().replace("_", "-"))
    for form in forms:
        assert HapticVectorEnv(num_envs=1, autoreset_mode=form).autoreset_mode is mode, form
        assert TeleopVectorEnv(num_envs=1, autoreset_mode=form).autoreset_mode is mode, form


def _wrapped(env: gym.vector.VectorEnv, mode: AutoresetMode) -> gym.vector.VectorEnv:
    env = vector_wrappers.ClipAction(env)
    if mode == AutoresetMode.NEXT_STEP:  # Gymnasium's normalisers take NEXT_STEP only
        env = vector_wrappers.NormalizeObservation(env)
        env = vector_wrappers.NormalizeReward(env)
    return vector_wrappers.RecordEpisodeStatistics(env)


def test_gymnasiums_vector_wrappers_run_on_it_as_on_sync_vector_env() -> None:
    # RecordEpisodeStatistics, NormalizeObservation, NormalizeReward and ClipAction: the
    # wrappers CleanRL-style loops put on every vector env (NEXT_STEP: the normalisers refuse
    # the other modes); the same numbers as on SyncVectorEnv of the single env (episode
    # times aside: they are wall-clock).
    mode = AutoresetMode.NEXT_STEP
    native, sync = (_wrapped(env, mode) for env in _pair(mode))
    obs_n, _ = native.reset(seed=SEED)
    obs_s, _ = sync.reset(seed=SEED)
    np.testing.assert_array_equal(obs_n, obs_s)
    # Out of the box on purpose: ClipAction must bring them back.
    actions = np.random.default_rng(1).uniform(-2, 2, (STEPS, NUM_ENVS, 1)).astype(np.float32)
    episodes = 0
    for t in range(STEPS):
        obs_n, rew_n, _, _, info_n = native.step(actions[t])
        obs_s, rew_s, _, _, info_s = sync.step(actions[t])
        np.testing.assert_array_equal(obs_n, obs_s, err_msg=f"step {t}")
        np.testing.assert_array_equal(rew_n, rew_s, err_msg=f"step {t}")
        assert ("episode" in info_n) == ("episode" in info_s)
        if "episode" in info_s:
            mask = info_s["_episode"]
            np.testing.assert_array_equal(info_n["_episode"], mask)
            for key in ("r", "l"):
                np.testing.assert_array_equal(info_n["episode"][key][mask],
                                              info_s["episode"][key][mask])
            episodes += int(mask.sum())
    assert episodes >= NUM_ENVS


@pytest.mark.parametrize("env_id", [*haptic_gym.ENV_IDS, *haptic_gym.TELEOP_ENV_IDS])
def test_the_first_loop_a_researcher_writes_runs_on_every_id_without_options(env_id) -> None:
    # Gymnasium's default autoreset (NEXT_STEP) is the native vector env's default too, so its
    # observation wrappers (which refuse any other mode) take every id as it comes.
    envs = vector_wrappers.NormalizeObservation(vector_wrappers.RecordEpisodeStatistics(
        gym.make_vec(env_id, 4, vectorization_mode="vector_entry_point")))
    assert envs.unwrapped.autoreset_mode is AutoresetMode.NEXT_STEP
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    obs, _ = envs.reset(seed=0)
    for _ in range(3):
        obs, *_ = envs.step(envs.action_space.sample())
    assert obs.shape == envs.observation_space.shape and np.isfinite(obs).all()
    envs.close()


def test_record_episode_statistics_with_autoreset_disabled() -> None:
    # Not compared with SyncVectorEnv here: its reset pops "reset_mask" from the options the
    # wrapper passes down, so the wrapper then zeroes every row's statistics (Gymnasium
    # 1.4); the native env leaves the options as they are, so the wrapper sees the mask. The
    # reference is each episode's own sum of the rewards the wrapper returned.
    native = vector_wrappers.RecordEpisodeStatistics(
        vector_wrappers.ClipAction(_pair(AutoresetMode.DISABLED)[0]))
    native.reset(seed=SEED)
    actions = np.random.default_rng(1).uniform(-2, 2, (STEPS, NUM_ENVS, 1)).astype(np.float32)
    sums, lengths, episodes = np.zeros(NUM_ENVS), np.zeros(NUM_ENVS, dtype=int), 0
    for t in range(STEPS):
        _, rewards, terminated, truncated, infos = native.step(actions[t])
        sums += rewards
        lengths += 1
        done = terminated | truncated
        if done.any():
            np.testing.assert_array_equal(infos["_episode"], done)
            np.testing.assert_array_equal(infos["episode"]["r"][done], sums[done])
            np.testing.assert_array_equal(infos["episode"]["l"][done], lengths[done])
            episodes += int(done.sum())
            sums[done], lengths[done] = 0.0, 0
            native.reset(options={"reset_mask": done})
    assert episodes >= 2 * NUM_ENVS


@pytest.mark.parametrize("env_id", [ENV_ID, TELEOP_ID])
def test_the_sb3_adapter_keeps_same_step_and_builds_only_what_sb3_reads(env_id) -> None:
    pytest.importorskip("stable_baselines3")
    from haptic_gym.envs.sb3 import SB3VecEnv

    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(HapticVectorEnv(num_envs=2, autoreset_mode=AutoresetMode.NEXT_STEP))
    native, _ = _pair(AutoresetMode.SAME_STEP, env_id)
    with pytest.raises(ValueError, match="not info keys"):
        SB3VecEnv(native, info_keys=("costs",))
    adapter = SB3VecEnv(native, info_keys=("cost",))
    adapter.seed(SEED)
    first = adapter.reset()
    singles = [gym.make(env_id, **OPTIONS) for _ in range(NUM_ENVS)]
    starts = [env.reset(seed=SEED + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(first, np.stack(starts))
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(STEPS):
        actions = rng.uniform(-1, 1, (NUM_ENVS, *singles[0].action_space.shape)).astype(
            np.float32)
        adapter.step_async(actions)
        obs, rewards, dones, infos = adapter.step_wait()
        for i, env in enumerate(singles):
            single_obs, reward, term, trunc, info = env.step(actions[i])
            assert rewards[i] == np.float32(reward) and dones[i] == (term or trunc)
            if not dones[i]:
                # A running episode's dict carries the asked keys only.
                assert infos[i] == {"cost": info["cost"]}
                np.testing.assert_array_equal(obs[i], single_obs)
                continue
            ended += 1
            # An ended one's: its last step's whole info, the terminal observation, and
            # whether the time limit (not an instability) ended it, then the next episode.
            assert {k: v for k, v in infos[i].items()
                    if k not in ("terminal_observation", "TimeLimit.truncated")} == info
            assert infos[i]["TimeLimit.truncated"] == (trunc and not term)
            np.testing.assert_array_equal(infos[i]["terminal_observation"], single_obs)
            np.testing.assert_array_equal(obs[i], env.reset()[0])
    assert ended >= NUM_ENVS
