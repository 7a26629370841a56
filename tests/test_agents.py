"""Tiny training smoke runs, reload reproducibility, export, and bad input (agents issue)."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.evaluate import main as evaluate_main
from agents.export import NumpyPolicy, export_agent
from agents.policy import AgentLoadError, load_agent
from agents.train import train
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import run_episode

ENV_ID = "HapticGym/ActiveDisplay-v0"  # the shortest PHANToM episode (4600 steps)

TINY_CONF = """
HapticGym/ActiveDisplay-v0:
  n_envs: 2
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  {extra}
"""
EXTRA = {
    "ppo": "n_steps: 64\n  batch_size: 64\n  n_epochs: 1\n  policy_kwargs: \"dict(net_arch=[16])\"",
    "sac": "learning_starts: 100\n  batch_size: 32\n  buffer_size: 1000\n"
           "  policy_kwargs: \"dict(net_arch=[16])\"",
    "td3": "learning_starts: 100\n  batch_size: 32\n  buffer_size: 1000\n  noise_type: 'normal'\n"
           "  noise_std: 0.1\n  policy_kwargs: \"dict(net_arch=[16])\"",
    "tqc": "learning_starts: 100\n  batch_size: 32\n  buffer_size: 1000\n"
           "  policy_kwargs: \"dict(net_arch=[16], n_quantiles=5)\"",
    "ppo_lstm": "n_steps: 64\n  batch_size: 64\n  n_epochs: 1\n"
                "  policy_kwargs: \"dict(net_arch=[16], lstm_hidden_size=8)\"",
}
#: The policy class each algorithm's tiny run names.
POLICY = {"ppo_lstm": "MlpLstmPolicy"}


@pytest.fixture(scope="module", params=["ppo", "sac", "td3", "tqc", "ppo_lstm"])
def trained(request, tmp_path_factory) -> tuple[str, Path]:
    algo = request.param
    tmp = tmp_path_factory.mktemp(algo)
    conf = tmp / f"{algo}.yml"
    conf.write_text(TINY_CONF.replace("{extra}", EXTRA[algo])
                    .replace("'MlpPolicy'", f"'{POLICY.get(algo, 'MlpPolicy')}'"))
    run = train(algo, ENV_ID, timesteps=300, seed=1, out=tmp / "runs", eval_freq=10**9,
                eval_episodes=1, progress_bar=False, conf=conf)
    return algo, run


def test_training_saves_a_loadable_agent(trained) -> None:
    algo, run = trained
    for name in ("model.zip", "agent.json", "obs_normalization.npz"):
        assert (run / name).is_file()
    agent = load_agent(run)
    assert agent.meta["algo"] == algo and agent.env_id == ENV_ID
    # What was trained is recorded: an on-policy run ends its last rollout (2 envs x 64).
    with zipfile.ZipFile(run / "last" / "model.zip") as archive:
        trained_steps = json.loads(archive.read("data"))["num_timesteps"]
    assert agent.meta["timesteps"] == trained_steps >= 300
    assert agent.meta["timesteps_asked"] == 300
    if algo in ("ppo", "ppo_lstm"):
        assert agent.meta["timesteps"] == 384
    # The id's default env options (agents/hyperparams/env_kwargs.yml), as trained.
    assert agent.meta["env_kwargs"] == {"action_repeat": 10, "history": 4}
    assert agent.meta["servo_ticks_per_step"] == 10


@pytest.mark.parametrize("folder", ["agents/reference", "agents/teleop/ppo-seed0"])
def test_the_default_training_setup_is_the_shipped_agent_s(folder) -> None:
    from agents.train import default_env_kwargs, load_hyperparams

    meta = json.loads((Path(__file__).resolve().parents[1] / folder / "agent.json").read_text())
    default = load_hyperparams(meta["algo"], meta["env_id"])
    shipped = dict(meta["hyperparams"])
    # The budget the agent was trained for (its command's --timesteps) is the default's.
    assert float(default.pop("n_timesteps")) == meta["timesteps"]
    shipped.pop("n_timesteps")
    assert {k: (v if isinstance(v, (int, float, str, bool)) else str(v))
            for k, v in default.items()} == shipped
    assert default_env_kwargs(meta["env_id"]) == meta["env_kwargs"]


def test_reloaded_agent_reproduces_its_evaluation_exactly(trained) -> None:
    _, run = trained
    results = []
    for _ in range(2):
        agent = load_agent(run)
        env = HapticEnv(scenario="active-display", **agent.env_kwargs)
        results.append(run_episode(env, agent, seed=3))
    for key, value in results[0].items():
        other = results[1][key]
        assert value == other or (value != value and other != other), key


def test_numpy_export_matches_sb3_actions(trained) -> None:
    algo, run = trained
    agent = load_agent(run)
    if algo == "ppo_lstm":  # an LSTM's state is not an MLP's: it runs through SB3
        with pytest.raises(ValueError, match="cannot export"):
            export_agent(agent)
        return
    policy = export_agent(agent)
    path = run / "policy_numpy.npz"
    policy.save(path)
    loaded = NumpyPolicy.load(path)
    env = HapticEnv(scenario="active-display", **agent.env_kwargs)
    obs, _ = env.reset(seed=0)
    for _ in range(500):
        expected, _ = agent.predict(obs, deterministic=True)
        np.testing.assert_allclose(loaded(obs), expected, atol=1e-5)
        obs, _, terminated, truncated, _ = env.step(expected)
        if terminated or truncated:
            break


def test_the_shipped_reference_s_numpy_export_is_its_model_s() -> None:
    # A folder with both files must hold one agent: the score card runs the export, the report
    # the archive (a stale export of an earlier agent once sat beside a retrained model).
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "agents" / "reference"
    agent = load_agent(folder)
    shipped = NumpyPolicy.load(folder / "policy_numpy.npz")
    fresh = export_agent(agent)
    obs = np.random.default_rng(0).uniform(-3, 3, (64, agent.obs_mean.size)).astype(np.float32)
    assert [w.shape for w, _, _ in shipped.layers] == [w.shape for w, _, _ in fresh.layers]
    np.testing.assert_array_equal(shipped(obs), fresh(obs))


@pytest.mark.parametrize("run", ["agents/reference", "agents/runs/sac-seed0"])
def test_numpy_policy_is_the_plain_formula_to_the_bit(run) -> None:
    # The per-call shortcuts (in-place updates, min/max for clip)
    # must not change a single bit of the action the score cards were computed with.
    folder = Path(__file__).resolve().parents[1] / run
    policy = NumpyPolicy.load(folder / "policy_numpy.npz")

    def plain(obs: np.ndarray) -> np.ndarray:
        x = np.clip((obs.astype(np.float64) - policy.obs_mean) * policy.obs_scale,
                    -policy.clip_obs, policy.clip_obs).astype(np.float32).astype(np.float64)
        for w, b, act in policy.layers:
            x = x @ w.T + b
            x = np.tanh(x) if act == "tanh" else np.maximum(x, 0.0) if act == "relu" else x
        return np.clip(x, -1.0, 1.0) if policy.squash == "clip" else np.tanh(x)

    obs = np.random.default_rng(2).normal(0, 4, (256, policy.obs_mean.size)).astype(np.float32)
    np.testing.assert_array_equal(np.array([policy(o) for o in obs]),
                                  np.array([plain(o) for o in obs]))
    np.testing.assert_array_equal(policy(obs), plain(obs))


def test_missing_and_corrupt_model_files_give_clear_errors(tmp_path, trained) -> None:
    _, run = trained
    with pytest.raises(AgentLoadError, match="no agent folder"):
        load_agent(tmp_path / "nope")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "agent.json").write_text((run / "agent.json").read_text())
    (broken / "model.zip").write_bytes(b"not a zip at all")
    with pytest.raises(AgentLoadError, match="corrupt"):
        load_agent(broken)
    (broken / "model.zip").write_bytes((run / "model.zip").read_bytes()[:200])
    with pytest.raises(AgentLoadError):
        load_agent(broken)
    assert evaluate_main(["--agent", str(tmp_path / "nope"), "--seeds", "1", "--pc"]) == 2


def test_unknown_algorithm_or_env_id_is_a_value_error(tmp_path) -> None:
    with pytest.raises(ValueError, match="unknown algorithm"):
        train("a2c", ENV_ID, timesteps=10, out=tmp_path)
    with pytest.raises(ValueError, match="unknown env id"):
        train("ppo", "HapticGym/Moon-v0", timesteps=10, out=tmp_path)


def test_per_seed_note_counts_wins_seed_by_seed() -> None:
    from agents.evaluate import per_seed_note

    def record(controller: str, seed: int, ret: float, stability: str, peak: float) -> dict:
        return {"controller": controller, "seed": seed, "return": ret, "stability": stability,
                "pc_peak_force": peak}

    records = [record("zero", 0, -5.0, "stable", 10.0),
               record("zero", 1, -1.0, "limit-cycle", 12.0),
               record("agent:ppo:a", 0, -2.0, "unstable", 1.0),
               record("agent:ppo:a", 1, -3.0, "limit-cycle", 3.0)]
    note = per_seed_note(records)
    assert "best of all controllers on 1;" in note and "`zero` 1." in note
    assert "`unstable` on seeds [0] (baselines also `unstable` there: 0: 0 of 1)" in note
    assert "every controller ends in a limit cycle: [1]" in note
    assert "`zero` 11 N, `agent:ppo:a` 2 N" in note


def test_a_shipped_run_scores_as_its_own_checkpoint(trained, tmp_path) -> None:
    """``agents.select --ship`` writes a folder the score runner plays: the NumPy export of an
    MLP, the SB3 archive of a recurrent policy (whose LSTM state the export cannot carry),
    and either plays the run's own actions."""
    from agents.select import ship_runs
    from haptic_gym.score.contestants import resolve

    algo, run = trained
    shipped = ship_runs([run], tmp_path)[0]
    assert shipped.name == f"{algo}-seed1"
    contestant = resolve(str(shipped))
    assert contestant.kind == ("sb3" if algo == "ppo_lstm" else "numpy")
    agent = load_agent(run)
    env = HapticEnv(scenario="active-display", **agent.env_kwargs)
    policy = contestant.make_policy(env, ENV_ID, None)
    obs, _ = env.reset(seed=0)
    state, own_state, start = None, None, np.ones(1, dtype=bool)
    for _ in range(200):
        expected, own_state = agent.predict(obs, state=own_state, episode_start=start,
                                            deterministic=True)
        played, state = policy.predict(obs, state=state, episode_start=start,
                                       deterministic=True)
        np.testing.assert_allclose(np.asarray(played).reshape(-1),
                                   np.asarray(expected).reshape(-1), atol=1e-5)
        obs, _, terminated, truncated, _ = env.step(expected)
        start = np.zeros(1, dtype=bool)
        if terminated or truncated:
            break


def test_a_bare_archive_is_read_as_its_own_algorithm(trained) -> None:
    """A ``model.zip`` given without its ``agent.json`` is loaded by the algorithm its
    ``data`` names: each of :data:`ALGOS`, the recurrent policy (whose policy class lives in
    ``sb3_contrib.common.recurrent``) included."""
    from haptic_gym.score.contestants import _sb3_algo

    algo, run = trained
    assert _sb3_algo(run / "model.zip") == algo


def test_predict_runs_torch_on_one_thread_and_restores_the_caller_s(trained) -> None:
    """A small policy's inference never goes through torch's pool (its spin-waits take the
    other scoring processes' cores), and the setting is scoped to the call."""
    import torch

    from haptic_gym.controllers.saved_agent import SavedAgent

    _, run = trained
    agent = load_agent(run)
    seen = []

    class Recording:
        def predict(self, *args, **kwargs):
            seen.append(torch.get_num_threads())
            return agent.model.predict(*args, **kwargs)

    wrapped = SavedAgent(model=Recording(), meta=agent.meta, obs_mean=agent.obs_mean,
                         obs_var=agent.obs_var, clip_obs=agent.clip_obs, epsilon=agent.epsilon)
    previous = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        obs, _ = HapticEnv(scenario="active-display", **agent.env_kwargs).reset(seed=0)
        action, _ = wrapped.predict(obs, deterministic=True)
        assert seen == [1]
        assert torch.get_num_threads() == 2
        expected, _ = agent.predict(obs, deterministic=True)
        np.testing.assert_array_equal(action, expected)
    finally:
        torch.set_num_threads(previous)
