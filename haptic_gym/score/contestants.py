"""What can be scored, and how a spec on the command line becomes one (:func:`resolve`)."""

from __future__ import annotations

import functools
import importlib
import json
import os
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haptic_gym.controllers.classical import ControllerPolicy, is_controller
from haptic_gym.controllers.policies import PLUG_LAWS, BaselinePolicy, ConstantPolicy, RandomPolicy
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import (
    env_kwargs_for,
    tune_constant,
)
from haptic_gym.score.protocol import CONTROLLER_ENV_KWARGS, ScoreProtocol
from haptic_gym.sim.laws import pc_names


class CallablePolicy:
    """A plain callable ``observation -> action`` behind SB3's ``predict`` protocol."""

    def __init__(self, function: Callable[[np.ndarray], Any]) -> None:
        self.function = function

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return np.asarray(self.function(observation), dtype=float), state


@dataclass(frozen=True)
class Contestant:
    """What is scored: a name, how it was given, its env options and how to build its policy
    for an evaluation env (``make_policy(env, env_id, protocol)``)."""

    name: str
    kind: str
    source: str
    env_kwargs: dict[str, Any]
    make_policy: Callable[[HapticEnv, str, ScoreProtocol], Any] = field(compare=False, repr=False)


def _fixed(policy: Any) -> Callable[[HapticEnv, str, ScoreProtocol], Any]:
    """``make_policy`` of a policy that is the same object in every env."""
    return lambda env, env_id, protocol: policy


#: Env options a scored controller may never set: they show it what a blind controller cannot
#: know (``informed``: the episode's hand, device and wall).
REFUSED_ENV_KWARGS = {"informed": "it observes the episode's own hand, device and wall "
                                  "parameters, which a blind controller cannot know"}


def _refuse_informed(env_kwargs: dict[str, Any], where: str) -> None:
    for key, why in REFUSED_ENV_KWARGS.items():
        if env_kwargs.get(key):
            raise ValueError(f"{where} sets {key}=True: the score protocol refuses it ({why}); "
                             f"evaluate such an agent with haptic_gym.evaluation.episodes instead")


def _check_env_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    _refuse_informed(env_kwargs, "--env-kwargs")
    fixed = sorted(set(env_kwargs) - set(CONTROLLER_ENV_KWARGS))
    if fixed:
        raise ValueError(f"--env-kwargs may set only the controller's options "
                         f"({', '.join(CONTROLLER_ENV_KWARGS)}); {', '.join(fixed)} "
                         f"{'is' if len(fixed) == 1 else 'are'} fixed by the protocol")
    return dict(env_kwargs)


def _meta_env_kwargs(folder: Path) -> dict[str, Any]:
    """The controller's env options from an ``agent.json`` in ``folder`` (none without one)."""
    meta = folder / "agent.json"
    if not meta.is_file():
        return {}
    kwargs = json.loads(meta.read_text()).get("env_kwargs", {})
    _refuse_informed(kwargs, f"the agent's {meta}")
    return {k: v for k, v in kwargs.items() if k in CONTROLLER_ENV_KWARGS}


def _sb3_algo(path: Path) -> str:
    """The algorithm of an SB3 archive, from its ``data`` (the policy's module, and PPO's
    ``clip_range``, which A2C lacks)."""
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    module = str(data.get("policy_class", {}).get("__module__", ""))
    # RecurrentPPO's policies live in sb3_contrib.common.recurrent.policies (its algorithm in
    # sb3_contrib.ppo_recurrent), and its whole-sequence policy in
    # haptic_gym.controllers.recurrent_policy: an archive of any of them names a recurrent policy
    if module.startswith(("sb3_contrib.common.recurrent", "sb3_contrib.ppo_recurrent",
                          "haptic_gym.controllers.recurrent_policy")):
        return "ppo_lstm"
    for algo in ("tqc", "sac", "td3", "ddpg", "dqn"):
        if f".{algo}." in module:
            return algo
    return "ppo" if "clip_range" in data else "a2c"


def _load_sb3(path: Path):
    """An SB3 archive as a policy on raw observations (the statistics of an
    ``obs_normalization.npz`` beside it applied first)."""
    from haptic_gym.controllers.saved_agent import AgentLoadError, SavedAgent, load_agent

    if (path.parent / "agent.json").is_file() and path.name == "model.zip":
        return load_agent(path)
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not an SB3 model archive")
    try:
        import stable_baselines3  # noqa: F401 (the archive is loaded through it)
    except ImportError as exc:
        raise ValueError("scoring an SB3 archive needs stable-baselines3: pip install "
                         "'haptic-gym[train]'") from exc
    algo = _sb3_algo(path)
    try:
        from haptic_gym.controllers.saved_agent import algo_class

        model = algo_class(algo).load(path, device="cpu")
    except Exception as exc:  # SB3 raises many types for a damaged archive
        raise AgentLoadError(f"could not load {path} as {algo.upper()}: {exc}") from exc
    agent = SavedAgent(model=model, meta={"algo": algo})
    norm = path.parent / "obs_normalization.npz"
    if norm.is_file():
        with np.load(norm) as data:
            agent.obs_mean, agent.obs_var = data["mean"], data["var"]
            agent.clip_obs, agent.epsilon = float(data["clip"]), float(data["epsilon"])
    return agent


@functools.cache
def _tuned_action(env_id: str, tuning_seed: int, tuning_episodes: int,
                  statistic: str = "mean") -> float:
    """The upper reference's constant action on ``env_id``: the best of the grid on the
    validation episodes by ``statistic`` (:func:`haptic_gym.evaluation.episodes.tune_constant`),
    the one the protocol scores with."""
    seeds = range(tuning_seed, tuning_seed + tuning_episodes)
    return float(tune_constant(env_kwargs_for(env_id, "validation"), seeds,
                               statistic=statistic)["action"])


def _from_factory(spec: str, env_kwargs: dict[str, Any], name: str | None) -> Contestant:
    module_name, _, attribute = spec.partition(":")
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())  # a module beside the caller, as python -m finds it
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"POLICY {spec!r}: cannot import module {module_name!r} ({exc})") \
            from exc
    factory = getattr(module, attribute, None)
    if factory is None or not callable(factory):
        raise ValueError(f"POLICY {spec!r}: module {module_name!r} has no callable "
                         f"{attribute!r}")
    made = factory()
    if is_controller(made):
        if env_kwargs.get("action_type", "newtons") != "newtons":
            raise ValueError(f"POLICY {spec!r} is a controller: it acts in newtons "
                             f"(action_type='newtons'), not {env_kwargs['action_type']!r}")
        first = [made]

        def make_controller(env: Any, env_id: str, protocol: ScoreProtocol
                            ) -> ControllerPolicy:
            # A new instance per env row, the first the one made to check the factory.
            rows = env.unwrapped.core.num_envs if hasattr(env, "unwrapped") \
                else env.core.num_envs
            return ControllerPolicy([first.pop() if first else factory()
                                     for _ in range(rows)], env)

        return Contestant(name or attribute, "controller", spec,
                          {**env_kwargs, "action_type": "newtons"}, make_controller)
    if hasattr(made, "predict"):
        return Contestant(name or attribute, "predict", spec, env_kwargs,
                          _fixed(made))
    if callable(made):
        return Contestant(name or attribute, "callable", spec, env_kwargs,
                          lambda env, env_id, protocol: CallablePolicy(made))
    raise ValueError(f"POLICY {spec!r}: {attribute}() returned {type(made).__name__}, which "
                     f"has no predict(), is not callable and is not a controller")


def resolve(spec: str, env_kwargs: dict[str, Any] | None = None,
            name: str | None = None) -> Contestant:
    """The :class:`Contestant` a POLICY string names (the module docstring lists the kinds);
    ``env_kwargs`` its own env options (on top of those its files record).

    Raises:
        ValueError: on a path that does not exist, a module without the factory, an unknown
            law or kind, or env options the protocol fixes.
    """
    extra = _check_env_kwargs(env_kwargs or {})
    if spec.startswith(("baseline:", "damping-form:")):
        form, law_name = spec.split(":", 1)
        if law_name not in pc_names():
            raise ValueError(f"unknown PC law {law_name!r}; choose one of "
                             f"{', '.join(pc_names())}")
        if form == "baseline":
            # The law itself: the env's compiled plug, no damping added (a = -1, alpha = 0).
            kwargs = {"pc": law_name, **extra}
            return Contestant(name or law_name, "law", spec, kwargs,
                              lambda env, env_id, protocol: ConstantPolicy(-1.0))
        if law_name in PLUG_LAWS:
            raise ValueError(f"{law_name!r} has no damping form (no damping action expresses "
                             f"it); score the law itself, baseline:{law_name}")
        kwargs = {"pc": "none", "privileged": True, **extra}
        return Contestant(name or f"{law_name}-damping-form", "damping-form", spec, kwargs,
                          lambda env, env_id, protocol: BaselinePolicy(law_name, env))
    if spec == "identify-then-damp":
        if int(extra.get("action_repeat", 1)) != 1:
            raise ValueError("identify-then-damp reads every servo tick: it runs with "
                             "action_repeat=1")
        from haptic_gym.adaptive import shipped

        table = shipped()  # read once: the file's errors come before anything is played
        return Contestant(name or spec, "classical", spec, extra,
                          lambda env, env_id, protocol: type(table)(table.table))
    if spec == "random":
        return Contestant(name or "random", "trivial", spec, extra,
                          lambda env, env_id, protocol: RandomPolicy(0))
    if spec == "tuned-constant":
        return Contestant(name or "tuned-constant", "trivial", spec, extra, _tuned_policy)
    if spec.startswith("constant:"):
        try:
            action = float(spec.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"POLICY {spec!r}: constant:A needs a number A") from None
        if not -1.0 <= action <= 1.0:
            raise ValueError(f"POLICY {spec!r}: a constant action must be in [-1, 1]")
        return Contestant(name or spec, "trivial", spec, extra,
                          lambda env, env_id, protocol: ConstantPolicy(action))
    path = Path(spec)
    if path.is_dir():
        kwargs = {**_meta_env_kwargs(path), **extra}
        label = name or path.name
        if (path / "policy_numpy.npz").is_file():
            from haptic_gym.controllers.numpy_policy import NumpyPolicy

            policy = NumpyPolicy.load(path / "policy_numpy.npz")
            return Contestant(label, "numpy", spec, kwargs, _fixed(policy))
        if (path / "model.zip").is_file():
            agent = _load_sb3(path / "model.zip")
            return Contestant(label, "sb3", spec, kwargs, _fixed(agent))
        raise ValueError(f"POLICY {spec!r}: the folder has neither policy_numpy.npz nor "
                         f"model.zip")
    if path.suffix in (".zip", ".npz"):
        if not path.is_file():
            raise ValueError(f"POLICY {spec!r}: no such file")
        kwargs = {**_meta_env_kwargs(path.parent), **extra}
        if path.suffix == ".zip":
            agent = _load_sb3(path)
            return Contestant(name or path.stem, "sb3", spec, kwargs, _fixed(agent))
        from haptic_gym.controllers.numpy_policy import NumpyPolicy

        try:
            policy = NumpyPolicy.load(path)
        except (KeyError, ValueError, OSError) as exc:
            raise ValueError(f"POLICY {spec!r} is not a NumPy export: {exc}") from exc
        return Contestant(name or path.stem, "numpy", spec, kwargs, _fixed(policy))
    if ":" in spec and "/" not in spec and not spec.endswith(":"):
        return _from_factory(spec, extra, name)
    raise ValueError(f"POLICY {spec!r} is not an existing folder or .zip/.npz file, nor "
                     f"package.module:factory, nor baseline:LAW, identify-then-damp, random, "
                     f"tuned-constant or constant:A")


def _tuned_policy(env: HapticEnv, env_id: str, protocol: ScoreProtocol) -> ConstantPolicy:
    return ConstantPolicy(_tuned_action(env_id, protocol.tuning_seed, protocol.tuning_episodes,
                                        protocol.statistic))


# ---------------------------------------------------------------------------- playing
def _make_env(env_id: str, protocol: ScoreProtocol, env_kwargs: dict[str, Any]) -> HapticEnv:
    return HapticEnv(**env_kwargs_for(env_id, protocol.split, **env_kwargs))


def probe_contestant(contestant: Contestant, protocol: ScoreProtocol) -> None:
    """One action on the first episode, so a policy that cannot act fails before anything is
    played or written; under a protocol of dissipators, a contestant whose action type can
    inject energy is refused first.

    Raises:
        ValueError: on a force action type under a ``dissipators_only`` protocol, or an
            action that is not one finite number.
    """
    action_type = contestant.env_kwargs.get("action_type", "damping")
    if protocol.dissipators_only and action_type != "damping":
        raise ValueError(f"{contestant.name}: protocol {protocol.name!r} scores dissipators; "
                         f"action_type={action_type!r} can inject energy (score it on its "
                         f"own track, protocol {protocol.name}-force, or act through a "
                         f"damping)")
    env_id = protocol.env_ids[0]
    env = _make_env(env_id, protocol, contestant.env_kwargs)
    obs, _ = env.reset(seed=protocol.seeds(env_id)[0])
    action, _ = contestant.make_policy(env, env_id, protocol).predict(
        obs, state=None, episode_start=np.ones(1, dtype=bool), deterministic=True)
    values = np.asarray(action, dtype=float)
    if values.size != 1:
        raise ValueError(f"{contestant.name}: the policy returned an action of shape "
                         f"{values.shape}; the env takes shape (1,)")
    if not np.isfinite(values).all():
        raise ValueError(f"{contestant.name}: the policy returned a non-finite action {action!r}")


