"""Dissipators that train with the episode's parameters and act without them.

    python -m agents.privileged asymmetric --seeds 0 1 2 [--timesteps 2000000] [--out DIR]
    python -m agents.privileged teacher    --seeds 0 1 2 [--timesteps 2000000] [--out DIR]
    python -m agents.privileged student TEACHER_RUN [--episodes 800] [--out DIR] [--teachers DIR]
    python -m agents.privileged ship RUN [RUN ...] --to agents/runs-v1
    python -m agents.privileged ablate TEACHER_RUN [...]   # does the teacher use its latent?

Both methods see the ``informed`` block (:data:`haptic_gym.tasks.contact.task.INFORMED_FEATURES`:
the hand's mass, stiffness and damping, the device's mass and link, the wall) while they train,
and neither reads it when it acts, so both score as blind controllers:

- **An asymmetric actor-critic** (Pinto et al., 2018, with PPO as the learner): the critic reads
  the stacked frames and the informed block; the actor reads the frames alone (its copy of the
  informed block is zeroed before its first layer, so no weight of the actor ever multiplies it).
  Named ``ppo-asymmetric``: PPO's update, an asymmetric value function.
- **A teacher and its student in the manner of RMA** (Kumar, Fu, Pathak and Malik, 2021): the
  teacher is PPO whose policy reads the latest 4 frames and a latent ``z = mu(e)`` of the
  episode's parameters ``e`` (an encoder ``mu`` trained end to end with the policy). The student
  keeps the teacher's base policy and replaces ``mu(e)`` by an adaptation module
  ``z_hat = phi(h)`` of the last 16 frames ``h`` (80 ms), fitted by regression of ``z`` on the
  teacher's own rollouts of the training split (RMA's phase 2 regresses on the student's
  rollouts; this is the variant the issue asks for, named ``rma-student``). The student's
  checkpoint is chosen by its regression loss on rollouts of the validation split.

Every shipped row is a NumPy MLP (:class:`haptic_gym.controllers.numpy_policy.NumpyPolicy`) on
the blind observation: the asymmetric actor's layers without the informed columns; the student
as one exact chain (the adaptation module's ReLU layers carry the latest frames through as
``relu(s)`` and ``relu(-s)``, so the base policy's first layer recovers ``s`` beside
``z_hat``). Training, selection and the student's fit see the train and validation splits only.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import haptic_gym  # noqa: F401  (registers the ids)
from haptic_gym.controllers.numpy_policy import NumpyPolicy
from haptic_gym.tasks.contact.task import FEATURES, INFORMED_FEATURES

__all__ = ["ADAPTATION_HISTORY", "ASYMMETRIC_ENV_KWARGS", "BASE_FRAMES", "LATENT_DIM",
           "TEACHER_ENV_KWARGS", "AdaptationModule", "AsymmetricActorCriticPolicy",
           "BlindActorExtractor", "TeacherExtractor", "collect_latents", "export_asymmetric",
           "export_student", "fit_student", "student_env_kwargs"]

#: The randomised id both methods train on (the ``-v1`` task's bounded physical costs).
ENV_ID = "HapticGym/Randomized-v1"
#: Entries of the informed block, appended after the frames.
INFORMED_DIM = len(INFORMED_FEATURES)
#: Entries of one observation frame (the blind features, no ``privileged`` block).
FRAME_DIM = len(FEATURES)
#: Frames the asymmetric actor, the teacher's base policy and the student's base policy read
#: (20 ms at one decision per 5 ms): the shipped PPO's input.
BASE_FRAMES = 4
#: Frames the student's adaptation module reads (80 ms of the contact).
ADAPTATION_HISTORY = 16
#: The teacher's latent of the episode's parameters.
LATENT_DIM = 8
#: The asymmetric actor-critic's training options: the shipped PPO's, and the informed block.
ASYMMETRIC_ENV_KWARGS = {"action_repeat": 10, "history": BASE_FRAMES, "informed": True}
#: The teacher's training options: 16 frames (for the student's data) and the informed block.
TEACHER_ENV_KWARGS = {"action_repeat": 10, "history": ADAPTATION_HISTORY, "informed": True}
#: The hyperparameters both start from: the tuned PPO's (Optuna study 'haptic-ppo').
HYPERPARAMS = Path(__file__).parent / "hyperparams" / "ppo_tuned.yml"


def _torch():
    import torch

    return torch


def _base_extractor():
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    return BaseFeaturesExtractor


def _blind_env_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` without the informed block: what a shipped row is scored with."""
    return {k: v for k, v in env_kwargs.items() if k != "informed"}


def student_env_kwargs() -> dict[str, Any]:
    """The student's scoring options: the teacher's, blind."""
    return _blind_env_kwargs(TEACHER_ENV_KWARGS)


class BlindActorExtractor(_base_extractor()):
    """The observation with its last ``informed_dim`` entries zeroed: the actor's input in the
    asymmetric actor-critic (same width as the critic's, which SB3's ``MlpExtractor`` needs;
    the zeros give the first layer's informed columns no input and no gradient)."""

    def __init__(self, observation_space: Any, informed_dim: int = INFORMED_DIM) -> None:
        super().__init__(observation_space, int(np.prod(observation_space.shape)))
        self.informed_dim = int(informed_dim)

    def forward(self, observations: Any) -> Any:
        torch = _torch()
        flat = torch.flatten(observations, start_dim=1)
        frames = flat[:, :flat.shape[1] - self.informed_dim]
        return torch.cat([frames, torch.zeros_like(flat[:, frames.shape[1]:])], dim=1)


def _asymmetric_policy_class():
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    class AsymmetricActorCriticPolicy(ActorCriticPolicy):
        """PPO's actor-critic with the actor blind and the critic informed: SB3 makes the
        actor's features extractor first and the critic's second (``share_features_extractor``
        off), so the first is :class:`BlindActorExtractor` and the second a plain flatten."""

        def __init__(self, *args: Any, informed_dim: int = INFORMED_DIM, **kwargs: Any) -> None:
            self._informed_dim = int(informed_dim)
            self._made = 0
            kwargs["share_features_extractor"] = False
            super().__init__(*args, **kwargs)

        def make_features_extractor(self) -> Any:
            self._made += 1
            if self._made == 1:
                return BlindActorExtractor(self.observation_space, self._informed_dim)
            return FlattenExtractor(self.observation_space)

        def _get_constructor_parameters(self) -> dict[str, Any]:
            data = super()._get_constructor_parameters()
            data["informed_dim"] = self._informed_dim
            data.pop("share_features_extractor", None)
            return data

    return AsymmetricActorCriticPolicy


AsymmetricActorCriticPolicy = _asymmetric_policy_class()


class TeacherExtractor(_base_extractor()):
    """The teacher's features ``[s, mu(e)]``: ``s`` the latest ``base_frames`` frames, ``e`` the
    informed block, ``mu`` an MLP (ReLU hidden layers, linear latent of ``latent_dim``); the
    frames further back are the student's and the teacher does not read them."""

    def __init__(self, observation_space: Any, frame_dim: int = FRAME_DIM,
                 base_frames: int = BASE_FRAMES, informed_dim: int = INFORMED_DIM,
                 latent_dim: int = LATENT_DIM, encoder: Sequence[int] = (64, 64)) -> None:
        self.base_dim = int(frame_dim) * int(base_frames)
        super().__init__(observation_space, self.base_dim + int(latent_dim))
        torch = _torch()
        self.informed_dim = int(informed_dim)
        layers: list[Any] = []
        width = self.informed_dim
        for hidden in encoder:
            layers += [torch.nn.Linear(width, int(hidden)), torch.nn.ReLU()]
            width = int(hidden)
        layers.append(torch.nn.Linear(width, int(latent_dim)))
        self.encoder = torch.nn.Sequential(*layers)

    def latent(self, observations: Any) -> Any:
        """``z = mu(e)`` of (normalised) observations."""
        torch = _torch()
        flat = torch.flatten(observations, start_dim=1)
        return self.encoder(flat[:, flat.shape[1] - self.informed_dim:])

    def forward(self, observations: Any) -> Any:
        torch = _torch()
        flat = torch.flatten(observations, start_dim=1)
        return torch.cat([flat[:, :self.base_dim], self.latent(flat)], dim=1)


class AdaptationModule(_torch().nn.Module):
    """``z_hat = phi(h)``: an MLP with ReLU hidden layers from the last ``history`` frames
    (normalised, the latest first) to the teacher's latent. It takes the blind observation or
    the informed one and reads the frames alone (the first ``history * frame_dim`` entries)."""

    def __init__(self, history: int = ADAPTATION_HISTORY, frame_dim: int = FRAME_DIM,
                 latent_dim: int = LATENT_DIM, hidden: Sequence[int] = (128, 64)) -> None:
        super().__init__()
        torch = _torch()
        self.input_dim = int(history) * int(frame_dim)
        layers: list[Any] = []
        width = self.input_dim
        for size in hidden:
            layers += [torch.nn.Linear(width, int(size)), torch.nn.ReLU()]
            width = int(size)
        layers.append(torch.nn.Linear(width, int(latent_dim)))
        self.net = torch.nn.Sequential(*layers)

    def forward(self, observations: Any) -> Any:
        return self.net(observations[:, :self.input_dim])


# --------------------------------------------------------------------------------------------
# Training


def train_privileged(kind: str, seed: int, timesteps: int, out: Path,
                     eval_freq: int = 100_000, progress_bar: bool = False) -> Path:
    """One PPO run of ``kind`` (``asymmetric`` or ``teacher``) on :data:`ENV_ID` with the
    informed block, the checkpoint selected on the validation split (``agents.train``)."""
    from agents.train import load_hyperparams, train

    hyper = load_hyperparams("ppo", ENV_ID, HYPERPARAMS)
    net = dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.3633)
    if kind == "asymmetric":
        overrides = {"policy": AsymmetricActorCriticPolicy, "policy_kwargs": net}
        env_kwargs = ASYMMETRIC_ENV_KWARGS
    elif kind == "teacher":
        overrides = {"policy_kwargs": {**net, "features_extractor_class": TeacherExtractor}}
        env_kwargs = TEACHER_ENV_KWARGS
    else:
        raise ValueError(f"kind is 'asymmetric' or 'teacher', got {kind!r}")
    if hyper["policy"] != "MlpPolicy":
        raise ValueError(f"{HYPERPARAMS} names policy {hyper['policy']!r}, not MlpPolicy")
    run = train("ppo", ENV_ID, timesteps, seed, out=out, env_kwargs=dict(env_kwargs),
                eval_freq=eval_freq, progress_bar=progress_bar, conf=HYPERPARAMS,
                overrides=overrides)
    # agents.train records its own command line; this run's is this module's.
    meta = json.loads((run / "agent.json").read_text())
    meta["command"] = (f"python -m agents.privileged {kind} --seeds {seed} --timesteps "
                       f"{timesteps} --eval-freq {eval_freq} --out {out}")
    (run / "agent.json").write_text(json.dumps(meta, indent=1) + "\n")
    return run


# --------------------------------------------------------------------------------------------
# Export


def _policy_layers(policy: Any) -> list[tuple[np.ndarray, np.ndarray, str]]:
    """The actor's MLP and its action head, as NumPy layers (``agents.export``'s reading)."""
    from agents.export import _linear_stack

    return _linear_stack(policy.mlp_extractor.policy_net) + _linear_stack([policy.action_net])


def export_asymmetric(agent: Any) -> NumpyPolicy:
    """The asymmetric actor as a NumPy MLP on the blind observation: its first layer without
    the informed block's columns, the observation statistics without its entries."""
    layers = _policy_layers(agent.model.policy)
    w, b, act = layers[0]
    layers[0] = (w[:, :w.shape[1] - INFORMED_DIM], b, act)
    return NumpyPolicy(layers, "clip", agent.obs_mean[:-INFORMED_DIM],
                       agent.obs_var[:-INFORMED_DIM], agent.clip_obs, agent.epsilon)


def export_student(agent: Any, module: AdaptationModule) -> NumpyPolicy:
    """The student, ``pi(s, phi(h))``, as one NumPy chain on the blind 16-frame observation.

    The adaptation module's hidden layers (ReLU) carry the base frames ``s`` beside them as
    ``relu(s)`` and ``relu(-s)``; the base policy's first layer reads ``W_s (relu(s) -
    relu(-s)) + W_z (A u + c)``, with ``A u + c`` the module's linear output: exact.
    """
    base_dim = FRAME_DIM * BASE_FRAMES
    adapt = [(m.weight.detach().numpy().astype(np.float64),
              m.bias.detach().numpy().astype(np.float64))
             for m in module.net if isinstance(m, _torch().nn.Linear)]
    policy_layers = _policy_layers(agent.model.policy)
    w1, b1, act1 = policy_layers[0]
    w_s, w_z = w1[:, :base_dim], w1[:, base_dim:]
    layers: list[tuple[np.ndarray, np.ndarray, str]] = []
    inputs = module.input_dim
    select = np.zeros((base_dim, inputs))
    select[:, :base_dim] = np.eye(base_dim)
    carry_w, carry_width = np.vstack([select, -select]), inputs
    for w, b in adapt[:-1]:
        hidden = w.shape[0]
        block = np.zeros((hidden + 2 * base_dim, carry_width))
        block[:hidden, :w.shape[1]] = w
        block[hidden:, :] = carry_w
        layers.append((block, np.concatenate([b, np.zeros(2 * base_dim)]), "relu"))
        # From now on the frames sit, as relu(s) then relu(-s), after the hidden units.
        carry_width = hidden + 2 * base_dim
        carry_w = np.zeros((2 * base_dim, carry_width))
        carry_w[:, hidden:] = np.eye(2 * base_dim)
    a_last, c_last = adapt[-1]
    first = np.hstack([w_z @ a_last, w_s, -w_s])
    layers.append((first, b1 + w_z @ c_last, act1))
    layers += policy_layers[1:]
    return NumpyPolicy(layers, "clip", agent.obs_mean[:inputs], agent.obs_var[:inputs],
                       agent.clip_obs, agent.epsilon)


# --------------------------------------------------------------------------------------------
# The student's fit


def _normalise(agent: Any, obs: np.ndarray) -> np.ndarray:
    """VecNormalize's observation transform with the run's statistics, float32 as SB3 feeds
    torch."""
    x = (obs - agent.obs_mean) / np.sqrt(agent.obs_var + agent.epsilon)
    return np.clip(x, -agent.clip_obs, agent.clip_obs).astype(np.float32)


def collect_latents(agent: Any, split: str, episodes: int, seed: int, n_envs: int = 16
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``(frames, z)``: the normalised frames the teacher saw and its latent ``mu(e)``, on
    about ``episodes`` episodes of ``split`` played by the teacher (deterministic actions).

    Raises:
        ValueError: on a split other than ``train`` or ``validation`` (the test split is the
            score's).
    """
    if split not in ("train", "validation"):
        raise ValueError(f"the student fits on the train and validation splits, not {split!r}")
    torch = _torch()
    from haptic_gym.envs.sb3 import make_sb3_vec_env

    kwargs = {**agent.meta["env_kwargs"], "split": split}
    venv = make_sb3_vec_env(agent.meta["env_id"], n_envs, seed=seed, **kwargs)
    policy = agent.model.policy
    extractor = policy.features_extractor
    frames, latents, finished = [], [], 0
    obs = venv.reset()
    with torch.no_grad():
        while finished < episodes:
            x = torch.as_tensor(_normalise(agent, obs))
            frames.append(x[:, :-INFORMED_DIM].numpy())
            latents.append(extractor.latent(x).numpy())
            action = policy._predict(x, deterministic=True).numpy()
            obs, _, dones, _ = venv.step(np.clip(action, -1.0, 1.0))
            finished += int(np.sum(dones))
    venv.close()
    return np.concatenate(frames), np.concatenate(latents)


def fit_student(agent: Any, train_episodes: int = 800, validation_episodes: int = 160,
                epochs: int = 60, seed: int = 0, batch_size: int = 1024,
                learning_rate: float = 1e-3) -> tuple[AdaptationModule, dict[str, Any]]:
    """The adaptation module fitted by mean-square regression of the teacher's latent on its
    training-split rollouts, the epoch kept the one with the lowest validation-split loss."""
    torch = _torch()
    train_x, train_z = collect_latents(agent, "train", train_episodes, seed=30_000 + seed)
    val_x, val_z = collect_latents(agent, "validation", validation_episodes,
                                   seed=40_000 + seed)
    torch.manual_seed(seed)
    module = AdaptationModule()
    optimiser = torch.optim.Adam(module.parameters(), lr=learning_rate)
    tx, tz = torch.as_tensor(train_x), torch.as_tensor(train_z)
    vx, vz = torch.as_tensor(val_x), torch.as_tensor(val_z)
    generator = torch.Generator().manual_seed(seed)
    best, best_state, history = float("inf"), None, []
    # The latent's spread, so the loss reads as the share of its variance left unexplained.
    scale = float(tz.var(dim=0).sum())
    for epoch in range(epochs):
        order = torch.randperm(len(tx), generator=generator)
        module.train()
        for start in range(0, len(tx), batch_size):
            pick = order[start:start + batch_size]
            loss = torch.mean(torch.sum((module(tx[pick]) - tz[pick]) ** 2, dim=1))
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
        module.eval()
        with torch.no_grad():
            train_loss = float(torch.mean(torch.sum((module(tx) - tz) ** 2, dim=1))) / scale
            val_loss = float(torch.mean(torch.sum((module(vx) - vz) ** 2, dim=1))) / scale
        history.append([epoch + 1, train_loss, val_loss])
        if val_loss < best:
            best = val_loss
            best_state = {k: v.clone() for k, v in module.state_dict().items()}
    assert best_state is not None
    module.load_state_dict(best_state)
    report = {"train_samples": len(tx), "validation_samples": len(vx),
              "train_episodes": train_episodes, "validation_episodes": validation_episodes,
              "epochs": epochs, "selected_epoch": int(min(history, key=lambda h: h[2])[0]),
              "validation_unexplained": best, "history": history}
    return module, report


def validation_return(policy: NumpyPolicy, env_kwargs: dict[str, Any], episodes: int = 32
                      ) -> float:
    """The mean return on the validation episodes every checkpoint of ``agents.train`` is
    selected on (the same seeds, so the student reads beside its teacher's selection)."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.train import EVAL_SEED, validation_env_kwargs
    from haptic_gym.envs.sb3 import make_sb3_vec_env

    venv = VecMonitor(make_sb3_vec_env(ENV_ID, episodes, seed=EVAL_SEED,
                                       **validation_env_kwargs(ENV_ID, env_kwargs)))
    venv.seed(EVAL_SEED)
    returns, _ = evaluate_policy(policy, venv, n_eval_episodes=episodes, deterministic=True,
                                 return_episode_rewards=True)
    venv.close()
    return float(np.mean(returns))


class _TeacherPolicy:
    """A teacher's deterministic action on raw informed observations, its latent its own
    (``latent=None``) or one fixed latent for every episode: SB3's ``predict`` protocol."""

    def __init__(self, agent: Any, latent: np.ndarray | None = None) -> None:
        self.agent, self.latent = agent, latent

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        torch = _torch()
        policy = self.agent.model.policy
        x = torch.as_tensor(_normalise(self.agent, np.atleast_2d(observation)))
        base = FRAME_DIM * BASE_FRAMES
        with torch.no_grad():
            z = policy.features_extractor.latent(x) if self.latent is None else \
                torch.as_tensor(np.broadcast_to(self.latent, (len(x), LATENT_DIM)).copy())
            action = policy.action_net(policy.mlp_extractor.policy_net(
                torch.cat([x[:, :base], z], dim=1)))
        return np.clip(action.numpy(), -1.0, 1.0), state


def latent_ablation(teacher_run: Path, episodes: int = 64) -> dict[str, float]:
    """Does the teacher use what it is told? Its mean validation return (the 32 selection
    episodes) with its own latent, and with every episode given the mean latent of
    ``episodes`` training episodes: the same policy told nothing about the hand."""
    from agents.policy import load_agent

    agent = load_agent(teacher_run)
    _, latents = collect_latents(agent, "train", episodes, seed=50_000)
    env_kwargs = dict(agent.meta["env_kwargs"])
    return {"own_latent": validation_return(_TeacherPolicy(agent), env_kwargs),
            "mean_latent": validation_return(_TeacherPolicy(agent, latents.mean(axis=0)),
                                             env_kwargs),
            "latent_spread": float(latents.std(axis=0).mean())}


def make_student(teacher_run: Path, out: Path, **fit: Any) -> Path:
    """Fit a student of ``teacher_run`` and write its shipped folder ``out/rma-student-seedN``
    (``agent.json``, ``policy_numpy.npz``, ``adaptation.pt``); returns the folder."""
    torch = _torch()
    from agents.policy import load_agent

    agent = load_agent(teacher_run)
    if agent.meta.get("env_kwargs") != TEACHER_ENV_KWARGS:
        raise ValueError(f"{teacher_run} is not a teacher run (env options "
                         f"{agent.meta.get('env_kwargs')}, expected {TEACHER_ENV_KWARGS})")
    start = time.perf_counter()
    module, report = fit_student(agent, seed=int(agent.meta["seed"]), **fit)
    wall = time.perf_counter() - start
    policy = export_student(agent, module)
    env_kwargs = student_env_kwargs()
    folder = out / f"rma-student-seed{agent.meta['seed']}"
    folder.mkdir(parents=True, exist_ok=True)
    policy.save(folder / "policy_numpy.npz")
    torch.save(module.state_dict(), folder / "adaptation.pt")
    selected = validation_return(policy, env_kwargs)
    meta = {"algo": "rma-student", "env_id": ENV_ID, "env_kwargs": env_kwargs,
            "seed": agent.meta["seed"], "timesteps": agent.meta["timesteps"],
            "n_envs": agent.meta["n_envs"],
            "servo_ticks_per_step": agent.meta["servo_ticks_per_step"],
            "wall_time_s": float(agent.meta["wall_time_s"]) + wall,
            "teacher": {"env_kwargs": agent.meta["env_kwargs"],
                        "wall_time_s": agent.meta["wall_time_s"],
                        "selected": agent.meta["selected"],
                        "command": agent.meta["command"]},
            "adaptation": {**{k: v for k, v in report.items() if k != "history"},
                           "wall_time_s": wall},
            "selected": {"split": "validation", "episodes": 32,
                         "mean_return": selected,
                         "how": "the adaptation module's epoch of least validation loss"},
            "command": " ".join(["python -m agents.privileged", *sys.argv[1:]])}
    (folder / "agent.json").write_text(json.dumps(meta, indent=1) + "\n")
    np.savez(folder / "adaptation_history.npz", history=np.array(report["history"]))
    # The teacher's validation curve: the student has none of its own.
    shutil.copy2(teacher_run / "evaluations.npz", folder / "teacher_evaluations.npz")
    return folder


#: A kept teacher's files: what ``agents.policy.load_agent`` reads, and its validation log.
TEACHER_FILES = ("model.zip", "obs_normalization.npz", "agent.json", "evaluations.npz")


def keep_teacher(run: Path, to: Path) -> Path:
    """Copy a teacher run's :data:`TEACHER_FILES` to ``to/rma-teacher-seedN``: informed, so
    never a board row, kept so that ``ablate`` runs from the repository."""
    meta = json.loads((run / "agent.json").read_text())
    folder = to / f"rma-teacher-seed{meta['seed']}"
    folder.mkdir(parents=True, exist_ok=True)
    for name in TEACHER_FILES:
        shutil.copy2(run / name, folder / name)
    return folder


def ship_asymmetric(run: Path, to: Path) -> Path:
    """Write an asymmetric run's shipped folder ``to/ppo-asymmetric-seedN``: its blind NumPy
    actor, its validation log, and an ``agent.json`` whose ``env_kwargs`` are the blind
    options it is scored with (the training options kept as ``training_env_kwargs``)."""
    from agents.policy import load_agent

    agent = load_agent(run)
    if agent.meta.get("env_kwargs") != ASYMMETRIC_ENV_KWARGS:
        raise ValueError(f"{run} is not an asymmetric run (env options "
                         f"{agent.meta.get('env_kwargs')})")
    folder = to / f"ppo-asymmetric-seed{agent.meta['seed']}"
    folder.mkdir(parents=True, exist_ok=True)
    export_asymmetric(agent).save(folder / "policy_numpy.npz")
    if (run / "evaluations.npz").is_file():
        shutil.copy2(run / "evaluations.npz", folder / "evaluations.npz")
    meta = {**agent.meta, "algo": "ppo-asymmetric",
            "env_kwargs": _blind_env_kwargs(agent.meta["env_kwargs"]),
            "training_env_kwargs": agent.meta["env_kwargs"]}
    (folder / "agent.json").write_text(json.dumps(meta, indent=1) + "\n")
    return folder


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.privileged", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for kind in ("asymmetric", "teacher"):
        p = sub.add_parser(kind, help=f"train {kind} PPO runs on {ENV_ID}")
        p.add_argument("--seeds", type=int, nargs="+", default=[0])
        p.add_argument("--timesteps", type=int, default=2_000_000)
        p.add_argument("--eval-freq", type=int, default=100_000)
        p.add_argument("--out", type=Path, default=Path("runs"))
        p.add_argument("--threads", type=int, default=1)
    p = sub.add_parser("student", help="fit the student of a teacher run")
    p.add_argument("teacher", type=Path)
    p.add_argument("--episodes", type=int, default=800, help="training-split episodes")
    p.add_argument("--validation-episodes", type=int, default=160)
    p.add_argument("--epochs", type=int, default=60)
    p.add_argument("--out", type=Path, default=Path("agents/runs-v1"))
    p.add_argument("--teachers", type=Path, help="also keep the teacher (its SB3 model, for "
                                                 "`ablate`) in DIR/rma-teacher-seedN")
    p.add_argument("--threads", type=int, default=1)
    p = sub.add_parser("ablate", help="a teacher's validation return with its own latent "
                                      "and with the mean latent")
    p.add_argument("teachers", type=Path, nargs="+")
    p = sub.add_parser("ship", help="ship asymmetric runs (blind NumPy actors)")
    p.add_argument("runs", type=Path, nargs="+")
    p.add_argument("--to", type=Path, default=Path("agents/runs-v1"))
    args = parser.parse_args(argv)
    torch = _torch()
    torch.set_num_threads(int(getattr(args, "threads", 1) or 1))
    try:
        if args.command in ("asymmetric", "teacher"):
            for seed in args.seeds:
                print(train_privileged(args.command, seed, args.timesteps, args.out,
                                       eval_freq=args.eval_freq), flush=True)
        elif args.command == "student":
            print(make_student(args.teacher, args.out, train_episodes=args.episodes,
                               validation_episodes=args.validation_episodes,
                               epochs=args.epochs))
            if args.teachers is not None:
                print(keep_teacher(args.teacher, args.teachers))
        elif args.command == "ablate":
            for run in args.teachers:
                print(run, json.dumps(latent_ablation(run)), flush=True)
        else:
            for run in args.runs:
                print(ship_asymmetric(run, args.to))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
