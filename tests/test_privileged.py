"""The dissipators that train with the episode's parameters and act without them
(:mod:`agents.privileged`): the asymmetric actor is blind and its critic is not; the teacher's
latent reads the parameters alone; the student reads no privileged input, and its NumPy chain
is the torch composition it was fitted as; the shipped rows are scored blind, over their seeds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch

from agents import privileged
from agents.privileged import (
    ADAPTATION_HISTORY,
    ASYMMETRIC_ENV_KWARGS,
    BASE_FRAMES,
    FRAME_DIM,
    INFORMED_DIM,
    TEACHER_ENV_KWARGS,
    AdaptationModule,
    AsymmetricActorCriticPolicy,
    TeacherExtractor,
)
from haptic_gym.controllers.numpy_policy import NumpyPolicy
from haptic_gym.envs.sb3 import make_sb3_vec_env

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "agents" / "runs-v1"
ENV_ID = "HapticGym/Randomized-v1"


class _Agent:
    """A :class:`agents.policy.SavedAgent`'s fields for an untrained model."""

    def __init__(self, model, env_kwargs: dict, rng: np.random.Generator) -> None:
        dim = model.observation_space.shape[0]
        self.model = model
        self.meta = {"env_id": ENV_ID, "env_kwargs": env_kwargs, "seed": 0}
        self.obs_mean = rng.normal(size=dim)
        self.obs_var = rng.uniform(0.5, 2.0, size=dim)
        self.clip_obs, self.epsilon = 10.0, 1e-8


def _ppo(policy, env_kwargs: dict, **policy_kwargs):
    from stable_baselines3 import PPO

    venv = make_sb3_vec_env(ENV_ID, 2, seed=0, **env_kwargs)
    torch.manual_seed(0)
    return PPO(policy, venv, n_steps=64, batch_size=64, seed=0, device="cpu",
               policy_kwargs=policy_kwargs)


@pytest.fixture(scope="module")
def asymmetric():
    return _ppo(AsymmetricActorCriticPolicy, ASYMMETRIC_ENV_KWARGS, log_std_init=-1.0)


@pytest.fixture(scope="module")
def teacher():
    return _ppo("MlpPolicy", TEACHER_ENV_KWARGS, features_extractor_class=TeacherExtractor)


def _informed_obs(model, rng: np.random.Generator, n: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Observations, and the same with only the informed block redrawn."""
    obs = rng.normal(scale=2.0, size=(n, model.observation_space.shape[0])).astype(np.float32)
    shaken = obs.copy()
    shaken[:, -INFORMED_DIM:] = rng.normal(scale=5.0, size=(n, INFORMED_DIM))
    return obs, shaken


def test_the_asymmetric_actor_is_blind_and_its_critic_is_not(asymmetric) -> None:
    rng = np.random.default_rng(1)
    # Give the informed columns of both first layers weight, as training could.
    with torch.no_grad():
        for p in asymmetric.policy.parameters():
            p.add_(torch.randn_like(p) * 0.3)
    obs, shaken = _informed_obs(asymmetric, rng)
    act, _ = asymmetric.predict(obs, deterministic=True)
    act_shaken, _ = asymmetric.predict(shaken, deterministic=True)
    np.testing.assert_array_equal(act, act_shaken)
    policy = asymmetric.policy
    with torch.no_grad():
        value = policy.predict_values(torch.as_tensor(obs)).numpy()
        value_shaken = policy.predict_values(torch.as_tensor(shaken)).numpy()
    assert np.abs(value - value_shaken).max() > 1e-3
    assert policy.pi_features_extractor is not policy.vf_features_extractor


def test_the_asymmetric_export_is_the_actor_on_the_blind_observation(asymmetric) -> None:
    rng = np.random.default_rng(2)
    agent = _Agent(asymmetric, ASYMMETRIC_ENV_KWARGS, rng)
    exported = privileged.export_asymmetric(agent)
    obs, _ = _informed_obs(asymmetric, rng)
    normalised = privileged._normalise(agent, obs)
    expected, _ = asymmetric.predict(normalised, deterministic=True)
    blind_dim = BASE_FRAMES * FRAME_DIM
    assert exported.layers[0][0].shape[1] == blind_dim == obs.shape[1] - INFORMED_DIM
    np.testing.assert_allclose(exported(obs[:, :blind_dim]), np.clip(expected, -1, 1),
                               atol=1e-5)


def test_the_teachers_latent_reads_the_parameters_alone(teacher) -> None:
    rng = np.random.default_rng(3)
    extractor = teacher.policy.features_extractor
    obs, shaken = _informed_obs(teacher, rng)
    frames_shaken = obs.copy()
    frames_shaken[:, :-INFORMED_DIM] = rng.normal(size=(len(obs), obs.shape[1] - INFORMED_DIM))
    with torch.no_grad():
        z = extractor.latent(torch.as_tensor(obs)).numpy()
        z_shaken = extractor.latent(torch.as_tensor(shaken)).numpy()
        z_frames = extractor.latent(torch.as_tensor(frames_shaken)).numpy()
        features = extractor(torch.as_tensor(obs)).numpy()
    np.testing.assert_array_equal(z, z_frames)
    assert np.abs(z - z_shaken).max() > 1e-3
    base = BASE_FRAMES * FRAME_DIM
    np.testing.assert_array_equal(features[:, :base], obs[:, :base])
    np.testing.assert_array_equal(features[:, base:], z)


def test_the_student_reads_no_privileged_input(teacher) -> None:
    """The observation it is given is the blind one, and redrawing the privileged features of
    the teacher's observation changes none of its actions."""
    rng = np.random.default_rng(4)
    torch.manual_seed(4)
    agent = _Agent(teacher, TEACHER_ENV_KWARGS, rng)
    module = AdaptationModule()
    student = privileged.export_student(agent, module)
    blind = make_sb3_vec_env(ENV_ID, 1, seed=0, **privileged.student_env_kwargs())
    assert "informed" not in privileged.student_env_kwargs()
    assert student.layers[0][0].shape[1] == blind.observation_space.shape[0] \
        == ADAPTATION_HISTORY * FRAME_DIM
    obs, shaken = _informed_obs(teacher, rng)
    with torch.no_grad():
        np.testing.assert_array_equal(module(torch.as_tensor(obs)).numpy(),
                                      module(torch.as_tensor(shaken)).numpy())
    np.testing.assert_array_equal(student(obs[:, :-INFORMED_DIM]),
                                  student(shaken[:, :-INFORMED_DIM]))


def test_the_student_chain_is_the_base_policy_on_the_adaptation_modules_latent(teacher) -> None:
    rng = np.random.default_rng(5)
    torch.manual_seed(5)
    agent = _Agent(teacher, TEACHER_ENV_KWARGS, rng)
    module = AdaptationModule()
    student = privileged.export_student(agent, module)
    obs, _ = _informed_obs(teacher, rng)
    x = torch.as_tensor(privileged._normalise(agent, obs))
    policy = teacher.policy
    base = BASE_FRAMES * FRAME_DIM
    with torch.no_grad():
        features = torch.cat([x[:, :base], module(x)], dim=1)
        expected = policy.action_net(policy.mlp_extractor.policy_net(features)).numpy()
    np.testing.assert_allclose(student(obs[:, :-INFORMED_DIM]), np.clip(expected, -1, 1),
                               atol=1e-5)
    # With the teacher's own latent in place of the module's, the chain is the teacher.
    with torch.no_grad():
        teacher_action = policy._predict(x, deterministic=True).numpy()
        features = torch.cat([x[:, :base], policy.features_extractor.latent(x)], dim=1)
        recomposed = policy.action_net(policy.mlp_extractor.policy_net(features)).numpy()
    np.testing.assert_allclose(teacher_action, recomposed, atol=1e-6)


def test_the_student_fits_on_the_train_and_validation_splits_only() -> None:
    with pytest.raises(ValueError, match="not 'test'"):
        privileged.collect_latents(None, "test", 1, seed=0)


def test_a_tiny_teacher_and_student_train_and_ship(tmp_path) -> None:
    """One rollout of a teacher, a student fitted on a few of its episodes: a blind row that
    the score protocol accepts and whose validation return is recorded."""
    from haptic_gym.score.contestants import resolve

    run = privileged.train_privileged("teacher", seed=0, timesteps=8192, out=tmp_path,
                                      eval_freq=8192)
    folder = privileged.make_student(run, tmp_path / "ship", train_episodes=16,
                                     validation_episodes=8, epochs=2)
    meta = json.loads((folder / "agent.json").read_text())
    assert meta["env_kwargs"] == privileged.student_env_kwargs()
    assert np.isfinite(meta["selected"]["mean_return"])
    assert meta["adaptation"]["train_episodes"] == 16
    contestant = resolve(str(folder), name="rma-student-v1-seed0")
    assert "informed" not in contestant.env_kwargs


def _shipped(prefix: str) -> list[Path]:
    return sorted(p for p in SHIPPED.glob(f"{prefix}-seed*") if p.is_dir())


@pytest.mark.parametrize("prefix", ["ppo-asymmetric", "rma-student"])
def test_the_shipped_privileged_rows_are_blind_and_three_seeds(prefix: str) -> None:
    from haptic_gym.score.contestants import resolve

    runs = _shipped(prefix)
    assert len(runs) >= 3, f"{prefix}: a learned method ships at least 3 seeds"
    seeds = set()
    for run in runs:
        meta = json.loads((run / "agent.json").read_text())
        seeds.add(meta["seed"])
        assert "informed" not in meta["env_kwargs"]
        assert meta["selected"]["split"] == "validation"
        policy = NumpyPolicy.load(run / "policy_numpy.npz")
        blind = make_sb3_vec_env(ENV_ID, 1, seed=0, **meta["env_kwargs"])
        assert policy.layers[0][0].shape[1] == blind.observation_space.shape[0]
        assert "informed" not in resolve(str(run)).env_kwargs
    assert len(seeds) == len(runs)


def test_the_latent_ablation_plays_the_teacher_and_only_swaps_its_latent(teacher) -> None:
    rng = np.random.default_rng(6)
    agent = _Agent(teacher, TEACHER_ENV_KWARGS, rng)
    obs, shaken = _informed_obs(teacher, rng)
    own, _ = privileged._TeacherPolicy(agent).predict(obs)
    expected, _ = teacher.predict(privileged._normalise(agent, obs), deterministic=True)
    np.testing.assert_allclose(own, np.clip(expected, -1, 1), atol=1e-6)
    fixed = privileged._TeacherPolicy(agent, np.zeros(privileged.LATENT_DIM, np.float32))
    # Told one latent, the teacher no longer reads the informed block.
    np.testing.assert_array_equal(fixed.predict(obs)[0], fixed.predict(shaken)[0])


def test_the_kept_teachers_are_the_students_teachers_and_replay_their_selection() -> None:
    """Each shipped student names the teacher kept beside it, whose own-latent validation
    return is its recorded selection (seed 0 replayed here; ``ablate`` prints all)."""
    teachers = sorted((ROOT / "agents" / "teachers-v1").glob("rma-teacher-seed*"))
    assert len(teachers) == len(_shipped("rma-student")) >= 3
    for folder in teachers:
        meta = json.loads((folder / "agent.json").read_text())
        student = json.loads((SHIPPED / f"rma-student-seed{meta['seed']}" / "agent.json")
                             .read_text())
        assert student["teacher"]["selected"] == meta["selected"]
        assert meta["env_kwargs"] == TEACHER_ENV_KWARGS
    from agents.policy import load_agent

    agent = load_agent(teachers[0])
    replayed = privileged.validation_return(privileged._TeacherPolicy(agent),
                                            dict(agent.meta["env_kwargs"]))
    assert replayed == pytest.approx(agent.meta["selected"]["mean_return"], rel=1e-6)
