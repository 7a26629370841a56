"""The Gymnasium suite: checkers, determinism, single vs vector, copying, bad input."""

from __future__ import annotations

import copy
import functools
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode

import haptic_gym
from haptic_gym.controllers.policies import BaselinePolicy
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.sim.params import HandParams
from haptic_gym.tasks.contact.scenarios import make_scenario
from haptic_gym.tasks.contact.splits import FixedSampler, RandomizedWallSampler, split_of
from haptic_gym.tasks.contact.task import REWARD_TERMS, action_to_damping, damping_to_action

ENV_IDS = list(haptic_gym.ENV_IDS)


@pytest.mark.parametrize(("env_id", "device"), [(env_id, "phantom") for env_id in ENV_IDS]
                         + [("HapticGym/Randomized-v0", "rigid")])
def test_gymnasium_checker_passes_with_warnings_as_errors(env_id: str, device: str) -> None:
    env = gym.make(env_id, device=device)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium warns at make that a newer version of a frozen -v0 id exists: true, and
        # not the checkers' business (the -v0 ids are kept on purpose).
        warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
        gym_check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_checker_passes(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium warns at make that a newer version of a frozen -v0 id exists: true, and
        # not the checkers' business (the -v0 ids are kept on purpose).
        warnings.filterwarnings("ignore", r".*is out of date", DeprecationWarning)
        sb3_check_env(gym.make(env_id).unwrapped, warn=True)


def _run(env: gym.Env, actions: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            obs, _ = env.reset()
            observations.append(obs)
    return np.array(observations), np.array(rewards)


def test_same_seed_same_actions_same_trajectory() -> None:
    actions = np.random.default_rng(0).uniform(-1, 1, (800, 1)).astype(np.float32)
    a = _run(gym.make("HapticGym/Randomized-v0"), actions, seed=3)
    b = _run(gym.make("HapticGym/Randomized-v0"), actions, seed=3)
    c = _run(gym.make("HapticGym/Randomized-v0"), actions, seed=4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize(("env_id", "steps", "pc"), [("HapticGym/Randomized-v0", 5200, "none"),
                                                     ("HapticGym/Randomized-v0", 5200, "coupling"),
                                                     ("HapticGym/ActiveDisplay-v0", 4700, "none")])
def test_vector_env_is_bit_identical_to_single_envs_across_autoreset(env_id: str, steps: int,
                                                                      pc: str) -> None:
    # Long enough for every env to autoreset once; the held mass has VE state to carry, and the
    # coupling PC's damping is derived from each new episode's wall.
    num_envs, seed = 3, 11
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 0.2, (steps, num_envs, 1)).astype(np.float32)
    # Same-step autoreset: the single env below is reset on the step its episode ends.
    venv = gym.make_vec(env_id, num_envs=num_envs, pc=pc, autoreset_mode="SameStep")
    v_obs, _ = venv.reset(seed=seed)
    v_obs_hist, v_rew, v_done = [v_obs], [], []
    for t in range(steps):
        v_obs, r, term, trunc, _ = venv.step(actions[t])
        v_obs_hist.append(v_obs)
        v_rew.append(r)
        v_done.append(term | trunc)
    assert np.any(v_done)
    for i in range(num_envs):
        env = gym.make(env_id, pc=pc)
        obs, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs, v_obs_hist[0][i])
        for t in range(steps):
            obs, r, term, trunc, _ = env.step(actions[t, i])
            assert r == v_rew[t][i]
            if term or trunc:
                obs, _ = env.reset()
            np.testing.assert_array_equal(obs, v_obs_hist[t + 1][i])


def test_vector_env_same_step_autoreset_reports_final_observation() -> None:
    # final_obs must be the terminal observation: the one a single env with the same seed and
    # actions returns on its last step (and not the reset observation the vector env returns).
    venv = gym.make_vec("HapticGym/ActiveDisplay-v0", num_envs=2, autoreset_mode="SameStep")
    single = gym.make("HapticGym/ActiveDisplay-v0")
    venv.reset(seed=0)
    single.reset(seed=0)
    action = np.full((2, 1), -1.0, dtype=np.float32)
    for _ in range(10_000):
        obs, _, term, trunc, infos = venv.step(action)
        s_obs, _, s_term, s_trunc, s_info = single.step(action[0])
        if np.any(term | trunc):
            assert term[0] == s_term and trunc[0] == s_trunc
            np.testing.assert_array_equal(infos["final_obs"][0], s_obs)
            assert infos["final_info"]["position"][0] == s_info["position"]
            assert not np.array_equal(infos["final_obs"][0], obs[0])  # obs is the new episode's
            return
        np.testing.assert_array_equal(obs[0], s_obs)
    pytest.fail("no episode ended")


def test_vector_env_disabled_autoreset_requires_reset_mask() -> None:
    venv = gym.make_vec("HapticGym/WallContact-v0", num_envs=2,
                        autoreset_mode=AutoresetMode.DISABLED)
    venv.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, _ = venv.step(np.full((2, 1), -1.0, dtype=np.float32))
        steps += 1
        if np.any(term | trunc):
            break
    with pytest.raises(RuntimeError, match="reset_mask"):
        venv.step(np.zeros((2, 1), dtype=np.float32))
    venv.reset(options={"reset_mask": term | trunc})
    venv.step(np.zeros((2, 1), dtype=np.float32))


def test_env_survives_deepcopy_and_pickle() -> None:
    env = gym.make("HapticGym/Randomized-v0")
    env.reset(seed=5)
    for _ in range(50):
        env.step(np.array([0.0], dtype=np.float32))
    clones = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for _ in range(20):
        a = env.unwrapped.step(np.array([0.3]))
        for clone in clones:
            b = clone.unwrapped.step(np.array([0.3]))
            np.testing.assert_array_equal(a[0], b[0])
            assert a[1] == b[1]


def test_sb3_subproc_vec_env_runs_the_env() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # The env is pickled into fresh processes: the class travels by reference.
    vec = make_vec_env(functools.partial(HapticEnv, scenario="wall-contact"), n_envs=2,
                       vec_env_cls=SubprocVecEnv, vec_env_kwargs={"start_method": "spawn"})
    try:
        obs = vec.reset()
        obs, rewards, _, _ = vec.step(np.zeros((2, 1), dtype=np.float32))
        assert obs.shape == (2, 9) and rewards.shape == (2,)
    finally:
        vec.close()


def test_step_before_reset_or_after_the_end_raises() -> None:
    env = gym.make("HapticGym/ActiveDisplay-v0").unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0]))
    env.reset(seed=0)
    while True:
        *_, terminated, truncated, _ = env.step(np.array([-1.0]))
        if terminated or truncated:
            break
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0]))


def test_nan_action_raises_and_out_of_range_is_clipped() -> None:
    env = gym.make("HapticGym/WallContact-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.inf]))
    _, _, _, _, info = env.step(np.array([7.0]))
    assert info["agent_damping"] == pytest.approx(env.alpha_max)
    _, _, _, _, info = env.step(np.array([-3.0]))
    assert info["agent_damping"] == 0.0


def test_info_values_are_python_scalars_and_cost_is_the_active_energy_term() -> None:
    env = gym.make("HapticGym/WallContact-v0")
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.array([0.0], dtype=np.float32))
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert obs.dtype == np.float32
    for key, value in info.items():
        assert type(value) in (float, bool), key
    assert info["cost"] == info["active_energy"]


def test_rgb_array_render_is_a_labelled_scope_of_the_last_window() -> None:
    pytest.importorskip("matplotlib")
    env = gym.make("HapticGym/WallContact-v0", render_mode="rgb_array", pc="zero")
    assert env.unwrapped.render() is None  # nothing to show before a reset
    env.reset(seed=0)
    blank = env.render()
    infos = []
    for _ in range(700):
        infos.append(env.step(np.array([-1.0], dtype=np.float32))[4])
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (480, 640, 3)
    assert np.count_nonzero(np.any(frame != blank, axis=2)) > 5000  # the traces were drawn
    scope = env.unwrapped._renderer
    window = infos[-scope.samples:]
    (position,), (applied, pc), (reference, observed) = scope.lines
    wall = env.unwrapped.scenario.ve.wall_position
    np.testing.assert_allclose(position.get_ydata(),
                               [1e3 * (i["position"] - wall) for i in window])
    np.testing.assert_allclose(pc.get_ydata(), [i["pc_force"] for i in window])
    np.testing.assert_allclose(applied.get_ydata(), [i["applied_force"] for i in window])
    np.testing.assert_allclose(observed.get_ydata(), [1e3 * i["observed_energy"] for i in window])
    np.testing.assert_allclose(reference.get_ydata(), [1e3 * i["model_reference"] for i in window])
    assert position.get_xdata()[-1] == 0.0 and position.get_xdata()[0] == pytest.approx(
        -(scope.samples - 1) * env.unwrapped.servo_dt)
    assert scope.clock.get_text() == "wall-contact, pc=zero   t = 0.350 s"
    labels = [t.get_text() for ax in scope.axes for t in ax.get_legend().get_texts()]
    assert labels == ["device", "wall surface x_w", "delivered force f", "PC force f_PC",
                      "model reference E_ref", "observed E_obsv"]
    assert [ax.get_ylabel() for ax in scope.axes] == ["x - x_w [mm]", "force [N]",
                                                      "energy [mJ]"]
    for ax, panel in zip(scope.axes, scope.lines, strict=True):  # every trace inside its axes
        low, high = ax.get_ylim()
        assert all(low <= y.min() and y.max() <= high for y in
                   (np.asarray(line.get_ydata()) for line in panel))


def test_an_unrendered_rgb_array_env_draws_nothing_and_keeps_its_figure() -> None:
    pytest.importorskip("matplotlib")
    env = gym.make("HapticGym/WallContact-v0", render_mode="rgb_array", action_repeat=7)
    plain = gym.make("HapticGym/WallContact-v0", action_repeat=7)
    env.reset(seed=0)
    plain.reset(seed=0)
    scope = env.unwrapped._renderer
    infos = []
    for _ in range(120):  # 840 ticks: the ring (500) wraps, and a step straddles its end
        step = env.step(np.array([0.2], dtype=np.float32))
        infos.append(step[4])
        assert step[1] == plain.step(np.array([0.2], dtype=np.float32))[1]  # same episode
    assert scope.figure is None  # SB3's make_vec_env asks for rgb_array: nothing drawn
    env.render()
    figure = scope.figure
    assert figure is not None and scope.time == pytest.approx(840 * env.unwrapped.servo_dt)
    # The window's last tick is the last step's, as info reports it.
    (position,), (applied, pc), _ = scope.lines
    wall = env.unwrapped.scenario.ve.wall_position
    assert position.get_ydata()[-1] == pytest.approx(1e3 * (infos[-1]["position"] - wall))
    assert applied.get_ydata()[-1] == pytest.approx(infos[-1]["applied_force"])
    assert pc.get_ydata()[-1] == pytest.approx(infos[-1]["pc_force"])
    assert len(position.get_ydata()) == scope.samples
    # A step longer than the window (700 ticks against 500): the window is its newest ticks,
    # oldest first, whatever row of the ring the step began on.
    long = gym.make("HapticGym/WallContact-v0", render_mode="rgb_array", action_repeat=700)
    long.unwrapped.log_ticks()
    long.reset(seed=0)
    long.step(np.array([-0.5], dtype=np.float32))
    for _ in range(2):
        long.step(np.array([-0.5], dtype=np.float32))
        long.render()
        shown = long.unwrapped._renderer
        logged = long.unwrapped.logged_rollout()["position"][:, 0]
        assert np.ptp(logged[-shown.samples:]) > 1e-3  # the device moves in the window
        np.testing.assert_allclose(shown.data()[:, 0], logged[-shown.samples:] - wall,
                                   rtol=0, atol=1e-15)
        assert shown.time == pytest.approx(len(logged) * long.unwrapped.servo_dt)
    env.reset(seed=1)  # a new episode: the traces are forgotten, the figure kept
    assert scope.time == 0.0 and len(scope.data()) == 0
    env.render()
    assert scope.figure is figure


def test_record_video_writes_the_scope_to_a_video(tmp_path) -> None:
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("HapticGym/WallContact-v0", render_mode="rgb_array"),
                      str(tmp_path), episode_trigger=lambda episode: True, video_length=40,
                      name_prefix="scope")
    env.reset(seed=0)
    for _ in range(60):
        env.step(np.array([-1.0], dtype=np.float32))
    env.close()
    videos = list(tmp_path.glob("scope*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 5_000


def test_action_mapping_is_logarithmic_and_invertible() -> None:
    a = np.linspace(-1, 1, 41)
    alpha = action_to_damping(a, 1000.0)
    assert alpha[0] == 0.0 and alpha[-1] == pytest.approx(1000.0)
    assert np.all(np.diff(alpha) > 0)
    np.testing.assert_allclose(damping_to_action(alpha, 1000.0), a, atol=1e-9)


@pytest.mark.parametrize("pc", ["zero", "model", "model-free", "coupling", "pc-limited"])
def test_baseline_policy_reproduces_the_pc_plug(pc: str) -> None:
    """On the Fig. 7 probe (imposed motion, so the loop is not chaotic) a baseline acting
    through the action space gives the plug's energy trajectory to float32 precision."""
    plug = gym.make("HapticGym/ActiveWall-v0", pc=pc, privileged=True)
    agent = gym.make("HapticGym/ActiveWall-v0", privileged=True)
    policy = BaselinePolicy(pc, agent)
    plug.reset(seed=0)
    obs, _ = agent.reset(seed=0)
    e_plug, e_agent = [], []
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        _, _, t1, tr1, i1 = plug.step(np.array([-1.0], dtype=np.float32))
        obs, _, t2, tr2, i2 = agent.step(action)
        e_plug.append(i1["observed_energy"])
        e_agent.append(i2["observed_energy"])
        assert (t1 or tr1) == (t2 or tr2)
        if t1 or tr1:
            break
    e_plug, e_agent = np.array(e_plug), np.array(e_agent)
    assert np.max(np.abs(e_plug - e_agent)) <= 1e-5 * np.max(np.abs(e_plug))


def test_model_baseline_policy_requires_privileged_observation() -> None:
    with pytest.raises(ValueError, match="privileged"):
        BaselinePolicy("model", gym.make("HapticGym/WallContact-v0"))


def test_randomized_splits_are_disjoint_and_both_populated() -> None:
    rng = np.random.default_rng(0)
    for split in ("train", "test"):
        sampler = RandomizedWallSampler(split)
        hands = [sampler.sample(rng).hand for _ in range(40)]
        assert all(split_of(h) == split for h in hands)
    assert split_of(HandParams(mass=0.06, damping=0.6)) != split_of(
        HandParams(mass=0.06, damping=1.5))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"pc": "zer0"}, "unknown pc"),
    ({"scenario": "moon"}, "unknown scenario"),
    ({"split": "val"}, "split must be one of train, validation, test"),
    ({"history": 0}, "history"),
    ({"alpha_max": -1.0}, "alpha_max"),
    ({"weights": {"pc_rate": -1.0}}, "pc_rate"),
    ({"device": "stiff"}, "unknown device"),
])
def test_bad_arguments_raise_value_error(kwargs: dict, match: str) -> None:
    env_id = "HapticGym/Randomized-v0" if "split" in kwargs else "HapticGym/WallContact-v0"
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, **kwargs)


def test_unknown_keyword_raises() -> None:
    with pytest.raises(TypeError, match="wall_stifness"):
        gym.make("HapticGym/WallContact-v0", wall_stifness=1.0)


def test_unstable_episode_terminates_with_flag_and_penalty() -> None:
    env = gym.make("HapticGym/WallContact-v0").unwrapped
    # A strongly active wall (B = -100 N s/m) throws the device off: a runaway, not a time-out.
    env.core.sampler = FixedSampler(make_scenario("wall-contact", wall_damping=-100.0))
    env.reset(seed=0)
    steps = 0
    while steps < 20_000:
        _, reward, terminated, truncated, info = env.step(np.array([-1.0]))
        steps += 1
        if terminated or truncated:
            break
    assert terminated and not truncated and info["unstable"] is True
    remaining = env.scenario.num_steps - steps
    assert reward <= -env.weights.per_step_bound * remaining


def test_history_stacks_the_latest_frames_first() -> None:
    env = gym.make("HapticGym/WallContact-v0", history=3, privileged=True).unwrapped
    frame = len(env.feature_names)
    assert frame == 11 and env.observation_space.shape == (3 * frame,)
    obs0, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs0[frame:], 0.0)  # zero-padded at reset
    obs1, *_ = env.step(np.array([-1.0]))
    obs2, *_ = env.step(np.array([-1.0]))
    np.testing.assert_array_equal(obs2[frame : 2 * frame], obs1[:frame])
    np.testing.assert_array_equal(obs2[2 * frame :], obs0[:frame])


def test_reward_scores_every_physically_dominant_controller_higher() -> None:
    """Reward validity: on the first 5 held-out seeds, whenever one baseline is at least as
    good as another on every physical metric (stability class, active energy, PC impulse, mode
    excitation, transparency) and better on one, its return is higher. (The main job's
    ``agents.evaluate`` checks every controller's pairs, the trivial and learned ones too, on
    all 20 seeds: the learning page's reward-validity line.)"""
    from haptic_gym.controllers.policies import env_pc_for
    from haptic_gym.evaluation.episodes import baseline_factory, dominance_pairs, evaluate_policy
    from haptic_gym.sim.laws import pc_names

    kwargs = dict(haptic_gym.ENV_IDS["HapticGym/Randomized-v0"], privileged=True, split="test")
    records = []
    for pc in pc_names():
        records += evaluate_policy(pc, {**kwargs, "pc": env_pc_for(pc)}, baseline_factory(pc),
                                   range(5), "Randomized-v0[test]")
    pairs = dominance_pairs(records)
    assert len(pairs) >= 20  # the property is exercised, not vacuous
    wrong = [p for p in pairs if not p["reward_agrees"]]
    assert not wrong, wrong


def test_active_energy_term_sums_to_the_generated_energy_metric() -> None:
    env = HapticEnv(scenario="wall-contact", pc="zero", privileged=True)
    env.log_ticks(True)
    env.reset(seed=0)
    total = 0.0
    while True:
        _, _, terminated, truncated, info = env.step(np.array([-1.0], dtype=np.float32))
        total += info["active_energy"]
        if terminated or truncated:
            break
    from haptic_gym.tasks.contact.metrics import episode_metrics
    from haptic_gym.tasks.contact.task import energy_scale

    metric = episode_metrics(env.logged_rollout(), [env.scenario])[0]["active_energy"]
    assert metric > 0.0
    # The env's sum also counts the rise after the last recorded sample; nothing else differs.
    assert total * energy_scale(env.scenario) == pytest.approx(metric, rel=1e-3, abs=1e-9)


@pytest.mark.parametrize("options", [{}, {"privileged": True, "history": 3, "pc": "zero"}])
def test_one_env_vector_env_matches_a_row_of_a_larger_one_including_info(options: dict) -> None:
    # A batch of one and a batch of two: across autoreset, every output of
    # env 0 agrees, info included (an autoreset must not overwrite the step's info values).
    steps = 5400
    actions = np.random.default_rng(0).uniform(-1, 0.3, (steps, 2, 1)).astype(np.float32)
    one = gym.make_vec("HapticGym/Randomized-v0", num_envs=1, autoreset_mode="SameStep",
                       **options)
    two = gym.make_vec("HapticGym/Randomized-v0", num_envs=2, autoreset_mode="SameStep",
                       **options)
    obs_1, _ = one.reset(seed=7)
    obs_2, _ = two.reset(seed=7)
    np.testing.assert_array_equal(obs_1[0], obs_2[0])
    ended = 0
    for t in range(steps):
        obs_1, r_1, term_1, trunc_1, info_1 = one.step(actions[t, :1])
        obs_2, r_2, term_2, trunc_2, info_2 = two.step(actions[t])
        np.testing.assert_array_equal(obs_1[0], obs_2[0])
        assert (r_1[0], term_1[0], trunc_1[0]) == (r_2[0], term_2[0], trunc_2[0])
        # A finished row's step info is in final_info (Gymnasium's same-step convention; with
        # one row the top level then has no info at all, as SyncVectorEnv's).
        finished = term_1[0] or trunc_1[0]
        step_1 = info_1["final_info"] if finished else info_1
        step_2 = info_2["final_info"] if finished else info_2
        for key in (*REWARD_TERMS, "cost", "unstable", "pc_force", "position",
                    "observed_energy", "model_reference", "agent_damping"):
            assert step_1[key][0] == step_2[key][0] and step_1[key].dtype == step_2[key].dtype
            assert step_1["_" + key][0] and step_2["_" + key][0]
        if finished:
            ended += 1
            np.testing.assert_array_equal(info_1["final_obs"][0], info_2["final_obs"][0])
            assert "position" not in info_1 and not info_2["_position"][0]
            # An autoreset must not overwrite the step's info values.
            assert info_2["final_info"]["position"][0] == info_2["position"][0]
    assert ended >= 1


def test_bench_runs_and_reports_every_ratio() -> None:
    # A smoke test of the benchmark's plumbing (no timing is asserted: that is the bench's job).
    from tools.bench import report, run

    result = run(0.05, vector_sizes=(2,), rounds=2)
    assert result["single"]["haptic"] > 0 and result["single"]["ratio_vs_Pendulum-v1"] > 0
    row = result["vector"]["2"]
    assert row["haptic_native"] > 0 and row["ratio_vs_SyncVectorEnv"] > 0
    assert row["haptic_native_damped"] > 0 and row["damped_ratio_vs_CartPoleVectorEnv"] > 0
    assert "| 2 |" in report(result)
