"""Score any controller under a fixed, versioned protocol: one command, one card.

    python -m haptic_gym.score POLICY [--env-kwargs JSON] [--name NAME] [--out DIR]
                               [--protocol v2] [--workers 2] [--no-progress]
    python -m haptic_gym.score --compare CARD.json CARD.json [...]

POLICY is one of:

- a run folder of ``agents.train`` (its ``policy_numpy.npz`` if it has one, the NumPy export a
  servo loop runs; else its ``model.zip`` through stable-baselines3), with the env options of
  its ``agent.json``;
- an SB3 ``.zip`` (the algorithm read from the archive; the observation statistics and env
  options of an ``obs_normalization.npz`` and ``agent.json`` beside it, if any);
- a NumPy export ``.npz`` (:class:`haptic_gym.numpy_policy.NumpyPolicy`);
- ``package.module:factory``: ``factory()`` returns an object with SB3's ``predict()``, a plain
  callable ``observation -> action``, or a :class:`haptic_gym.controllers.Controller` (a PC law
  in Python that sees the loop's signals in SI units; it runs through the env's
  ``action_type="newtons"``, a new one from ``factory()`` per evaluation env);
- ``baseline:LAW``: a registered PC law (:func:`haptic_gym.laws.pc_names`) itself, the env's
  compiled ``pc=LAW`` plug with no damping added, its episodes those of ``gym.make(id,
  pc=LAW)`` stepped with ``action_space.low``;
- ``damping-form:LAW``: the law's damping form, an approximation with its own name (kind
  ``damping-form``): the damping action that reproduces the law's force, computed from the
  float32 privileged observation and capped at ``alpha_max``
  (:class:`haptic_gym.policies.BaselinePolicy`); not defined for the plug laws no damping
  expresses;
- ``identify-then-damp``: the adaptive classical controller (:mod:`haptic_gym.adaptive`),
  its table the shipped one, fit on the training split;
- ``random``, ``tuned-constant`` or ``constant:A`` (one action ``A`` held throughout).

Every contestant's episodes on an id are played together, each seed a row of the native
vector env (:func:`haptic_gym.evaluation.evaluate_policy`); each row's episode is the one a
single env plays for its seed, to the bit.

``--env-kwargs`` sets the controller's own env options (``pc``, ``privileged``, ``history``,
``alpha_max``, ``action_repeat``, ``action_type``); the options that define the task
(scenario, split, hands, reward weights, device, observer) are the protocol's and are refused.

The protocol (:data:`PROTOCOLS`: ``v2`` the current one, ``v1`` kept scoreable) fixes the env
ids (a literal, :data:`PROTOCOL_ENV_IDS`: a new registration changes no protocol), the held-out
``test`` split and its seeds (v1: 20 per id; v2: 100, v1's among them), the statistics and the
references; a card
(``card.json``, ``card.md``) records the protocol, the package version and a fingerprint of
every episode, and two cards compare (:func:`compare`) only when all three agree.

**The normalised score**, in the manner of D4RL's (Fu et al. 2020), per scenario
``100 (R - R_random) / (R_tuned - R_random)`` with ``R`` the mean return over the scenario's
held-out episodes: 0 is the uniformly random policy, 100 the constant damper tuned on the
validation split (one damping held for the whole episode, chosen on validation episodes only).
Why these two: both are defined on every scenario and far apart on every one, while "no PC" is
not (on the active scenarios holding no damping *is* the tuned constant, which would make the
scale 0/0); and the tuned constant is the first bar a learned dissipator has to clear (a score
above 100 beats it). The overall score is the mean of the scenarios' scores. The references'
raw mean returns are in the card, so anyone can recompute every number.

**The headroom closed** (v2), per scenario ``(R - R_tuned) / (R_ceiling - R_tuned)``: 0 is the
tuned constant, 1 the hindsight planner's ceiling (:mod:`haptic_gym.headroom`: per episode the
best damping schedule a CMA-ES search found with the simulator after the fact, warm-started at
the episode's hindsight constant; a lower bound of the true ceiling, read from the shipped file
of the protocol, whose episodes fingerprint it must match). The card also carries the
hindsight constant (each episode's best constant of the grid, chosen after seeing it) and every
reference's IQM. Both hindsight references are read after the fact and choose nothing. A
scenario where the ceiling is not above the tuned constant has no headroom to close and no
fraction. Options that show a controller what it could not know (``informed``) are refused.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import importlib
import json
import multiprocessing
import os
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import haptic_gym
from haptic_gym._progress import progress
from haptic_gym.controllers import ControllerPolicy, is_controller
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation import (
    _episode_fingerprint,
    env_kwargs_for,
    episode_seeds,
    evaluate_policy,
    tune_constant,
)
from haptic_gym.laws import pc_names
from haptic_gym.metrics import STABILITY_CLASSES
from haptic_gym.policies import PLUG_LAWS, BaselinePolicy, ConstantPolicy, RandomPolicy
from haptic_gym.statistics import BOOTSTRAP_SEED, METRICS, aggregate

__all__ = ["CARD_SCHEMA", "CONTROLLER_ENV_KWARGS", "PROTOCOL", "PROTOCOLS", "Contestant",
           "ScoreProtocol", "compare", "get_protocol", "leaderboard", "load_card", "markdown_card",
           "resolve", "score", "score_many", "validate_card", "write_card"]

#: The current protocol's name.
PROTOCOL = "v2"
#: The card format (bumped when a field changes meaning).
CARD_FORMAT = "haptic-gym-card/1"
#: The env options a controller may set: how it acts and what it observes.
CONTROLLER_ENV_KWARGS = ("pc", "privileged", "history", "alpha_max", "action_repeat",
                         "action_type")


@dataclass(frozen=True)
class ScoreProtocol:
    """A scoring protocol: what is played and how it is summarised.

    Attributes:
        name: its version name (``v1``).
        env_ids: the registered ids scored, each a scenario.
        episodes: held-out episodes per scenario: seeds ``0 .. episodes - 1`` of the ``test``
            split (a scenario with one episode only, the kinematic probe, plays its one:
            :func:`haptic_gym.evaluation.episode_seeds`).
        tuning_seed, tuning_episodes: the validation episodes the upper reference's constant
            is tuned on (seeds ``tuning_seed ..``, the checkpoint-selection episodes of
            ``agents.train``).
        bootstrap_reps: replications of every 95% interval.
        random_seed: the seed of the lower reference's generator.
        headroom: whether the card carries the headroom references, per episode the
            hindsight constant and the hindsight planner's ceiling (read from the shipped
            :func:`haptic_gym.headroom.ceiling_path` file of the protocol, checked against
            its episodes fingerprint), and the fraction of the headroom closed,
            ``(R - R_tuned) / (R_ceiling - R_tuned)``.
    """

    name: str
    env_ids: tuple[str, ...]
    episodes: int
    tuning_seed: int = 20_000
    tuning_episodes: int = 32
    bootstrap_reps: int = 2000
    random_seed: int = 0
    headroom: bool = False
    split: str = field(default="test", init=False)
    lower_reference: str = field(default="random", init=False)
    upper_reference: str = field(default="tuned-constant", init=False)

    def __post_init__(self) -> None:
        for env_id in self.env_ids:
            if env_id not in haptic_gym.ENV_IDS:
                raise ValueError(f"protocol {self.name!r}: unknown env id {env_id!r}")
        if not self.env_ids or self.episodes < 1 or self.tuning_episodes < 1:
            raise ValueError(f"protocol {self.name!r} needs env ids, episodes and tuning "
                             f"episodes")

    def seeds(self, env_id: str) -> list[int]:
        """The held-out seeds ``env_id`` is scored on."""
        return episode_seeds(env_id, range(self.episodes))

    def as_dict(self) -> dict[str, Any]:
        """The protocol as the card records it."""
        out = asdict(self)
        if not self.headroom:
            del out["headroom"]  # v1's record as it was before the option existed
        out["env_ids"] = list(self.env_ids)
        out["statistics"] = {
            "per_scenario": "IQM and mean of the return and of the physical metrics, with 95% "
                            "stratified-bootstrap intervals resampling episodes (rliable, "
                            "task_bootstrap); stability-class fractions with intervals",
            "normalised": "100 (R - R_random) / (R_tuned - R_random), R the mean return; "
                          "overall the mean over scenarios, its interval a bootstrap "
                          "resampling episodes within each scenario",
            "metrics": [key for key, _, _ in METRICS]}
        if self.headroom:
            out["statistics"]["headroom_closed"] = (
                "(R - R_tuned) / (R_ceiling - R_tuned), R the mean return, R_ceiling the mean "
                "of the hindsight planner's per-episode best (a lower bound of the true "
                "ceiling); overall the mean over scenarios")
        return out


#: The ids the protocols score, a literal: registering a new id changes no protocol.
PROTOCOL_ENV_IDS = ("HapticGym/WallContact-v0", "HapticGym/ActiveWall-v0",
                    "HapticGym/Resetting-v0", "HapticGym/ActiveDisplay-v0",
                    "HapticGym/Randomized-v0")

#: The protocols, by name. ``v1``: the five ids, 20 held-out episodes each (the kinematic probe
#: its one), the references tuned on the 32 checkpoint-selection episodes. ``v2``: the same ids
#: and references on 100 held-out episodes each (seeds 0-99 of the test split, v1's 20 among
#: them), with the headroom references (the hindsight constant and the planner's ceiling) and
#: the fraction of the headroom closed; v1's 20 left intervals as wide as the effects.
PROTOCOLS: dict[str, ScoreProtocol] = {
    "v1": ScoreProtocol("v1", PROTOCOL_ENV_IDS, 20),
    "v2": ScoreProtocol("v2", PROTOCOL_ENV_IDS, 100, headroom=True),
}


def get_protocol(name: str) -> ScoreProtocol:
    """The protocol named ``name``.

    Raises:
        ValueError: on an unknown protocol.
    """
    if name not in PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}; choose one of {', '.join(PROTOCOLS)}")
    return PROTOCOLS[name]


# ---------------------------------------------------------------------------- contestants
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
                             f"evaluate such an agent with haptic_gym.evaluation instead")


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
    if "sb3_contrib.ppo_recurrent" in module:
        return "ppo_lstm"
    for algo in ("tqc", "sac", "td3", "ddpg", "dqn"):
        if f".{algo}." in module:
            return algo
    return "ppo" if "clip_range" in data else "a2c"


def _load_sb3(path: Path):
    """An SB3 archive as a policy on raw observations (the statistics of an
    ``obs_normalization.npz`` beside it applied first)."""
    from haptic_gym.saved_agent import AgentLoadError, SavedAgent, load_agent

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
        from haptic_gym.saved_agent import _algo_class

        model = _algo_class(algo).load(path, device="cpu")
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
def _tuned_action(env_id: str, tuning_seed: int, tuning_episodes: int) -> float:
    """The upper reference's constant action on ``env_id``: the best of the grid on the
    validation episodes (:func:`haptic_gym.evaluation.tune_constant`)."""
    seeds = range(tuning_seed, tuning_seed + tuning_episodes)
    return float(tune_constant(env_kwargs_for(env_id, "validation"), seeds)["action"])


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
            from haptic_gym.numpy_policy import NumpyPolicy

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
        from haptic_gym.numpy_policy import NumpyPolicy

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
    return ConstantPolicy(_tuned_action(env_id, protocol.tuning_seed, protocol.tuning_episodes))


# ---------------------------------------------------------------------------- playing
def _make_env(env_id: str, protocol: ScoreProtocol, env_kwargs: dict[str, Any]) -> HapticEnv:
    return HapticEnv(**env_kwargs_for(env_id, protocol.split, **env_kwargs))


def _probe(contestant: Contestant, protocol: ScoreProtocol) -> None:
    """One action on the first episode, so a policy that cannot act fails before anything is
    played or written."""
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


#: What a card keeps of each episode's record.
_EPISODE_KEYS = ("seed", "return", "steps", "stability",
                 *(key for key, _, _ in METRICS if key != "return"))


def _play(contestant: Contestant, env_id: str, protocol: ScoreProtocol) -> list[dict[str, Any]]:
    """The contestant's episodes on ``env_id``, every seed a row of one native vector env
    (:func:`haptic_gym.evaluation.evaluate_policy`)."""
    records = evaluate_policy(contestant.name,
                              env_kwargs_for(env_id, protocol.split, **contestant.env_kwargs),
                              lambda env: contestant.make_policy(env, env_id, protocol),
                              protocol.seeds(env_id), env_id)
    return [{key: record[key] for key in ("scenario", "controller", *_EPISODE_KEYS)}
            for record in records]


def _play_job(job: tuple[str, dict[str, Any], str | None, str, ScoreProtocol]
              ) -> list[dict[str, Any]]:
    spec, env_kwargs, name, env_id, protocol = job
    return _play(resolve(spec, env_kwargs, name), env_id, protocol)


def _run(jobs: list[tuple[Contestant, str]], protocol: ScoreProtocol, workers: int,
         show_progress: bool) -> list[list[dict[str, Any]]]:
    """Every (contestant, env id) job's records, in order; on ``workers`` fresh interpreters
    when more than one (each resolves its contestant from its POLICY string again)."""
    if workers <= 1:
        return [_play(c, env_id, protocol)
                for c, env_id in progress(jobs, "scoring", total=len(jobs),
                                          enabled=show_progress)]
    specs = [(c.source, {k: v for k, v in c.env_kwargs.items()}, c.name, env_id, protocol)
             for c, env_id in jobs]
    # Spawned, not forked: a forked child of a process whose numba threads ran would be killed.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        return list(progress(pool.map(_play_job, specs), "scoring", total=len(jobs),
                             enabled=show_progress))


@functools.cache
def episodes_fingerprint(protocol: ScoreProtocol) -> str:
    """SHA-256 of every episode the protocol plays: per env id, its seeds and what each
    draws (the scenario, :func:`haptic_gym.evaluation._episode_fingerprint`)."""
    content = {}
    for env_id in protocol.env_ids:
        env = HapticEnv(**env_kwargs_for(env_id, protocol.split, privileged=True))
        content[env_id] = [[seed, _episode_fingerprint(env, seed)]
                           for seed in protocol.seeds(env_id)]
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def _triple(value: Sequence[float]) -> list[float]:
    return [float(v) for v in value]


def _normalise(value: float, lower: float, upper: float) -> float:
    return 100.0 * (value - lower) / (upper - lower)


def _overall_interval(samples: list[np.ndarray], reps: int) -> tuple[float, float]:
    """95% percentile interval of the mean over scenarios of each scenario's mean, resampling
    episodes within each scenario (a stratified bootstrap). Written out because a scenario
    with one episode (the kinematic probe) is a fixed stratum, which ``scipy.stats.bootstrap``
    refuses (it needs two observations per sample)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means = np.zeros(reps)
    for sample in samples:
        picks = rng.integers(0, sample.size, (reps, sample.size))
        means += sample[picks].mean(axis=1)
    means /= len(samples)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


#: The headroom references of a protocol with ``headroom``, per env id and seed: the hindsight
#: constant's return and the planner's ceiling, from the shipped file (read once per process).
_HEADROOM: dict[ScoreProtocol, dict[str, dict[str, dict[int, float]]]] = {}


def headroom_references(protocol: ScoreProtocol) -> dict[str, dict[str, dict[int, float]]]:
    """``{"hindsight-constant": {env_id: {seed: R}}, "ceiling": {...}}`` of a protocol with
    ``headroom``, from its shipped ceiling file (:func:`haptic_gym.headroom.load_ceilings`).

    Raises:
        ValueError: when the protocol has no headroom references, or the file is missing or
            was computed for other episodes.
    """
    if not protocol.headroom:
        raise ValueError(f"protocol {protocol.name!r} has no headroom references")
    if protocol not in _HEADROOM:
        from haptic_gym.headroom import load_ceilings

        _HEADROOM[protocol] = load_ceilings(protocol)
    return _HEADROOM[protocol]


def _iqm(values: Sequence[float]) -> float:
    """The interquartile mean (rliable's: the mean of the middle 50%, scipy's trim_mean)."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(values, dtype=float), 0.25))


def _closed(value: Any, tuned: float, ceiling: float) -> Any:
    return (value - tuned) / (ceiling - tuned)


def _summarise(played: dict[str, list[dict]],
               references: dict[str, dict[str, list[dict]]],
               protocol: ScoreProtocol) -> dict[str, Any]:
    scenarios, normalised_samples, points = {}, [], []
    closed_samples, closed_points = [], []
    headroom = headroom_references(protocol) if protocol.headroom else None
    for env_id in protocol.env_ids:
        lower = references[protocol.lower_reference][env_id]
        upper = references[protocol.upper_reference][env_id]
        mine = [{**r, "controller": "_contestant", "run": "_contestant"}
                for r in played[env_id]]
        summary = aggregate(mine, protocol.bootstrap_reps)[env_id]
        lower_mean = float(np.mean([r["return"] for r in lower]))
        upper_mean = float(np.mean([r["return"] for r in upper]))
        if not upper_mean > lower_mean:
            raise ValueError(f"{env_id}: the upper reference ({protocol.upper_reference}, "
                             f"{upper_mean:.6g}) does not score above the lower "
                             f"({protocol.lower_reference}, {lower_mean:.6g}); no scale")
        mean = summary["mean_return"]["_contestant"]
        normalised = [_normalise(v, lower_mean, upper_mean) for v in mean]
        returns = np.array([r["return"] for r in played[env_id]])
        normalised_samples.append(_normalise(returns, lower_mean, upper_mean))
        points.append(normalised[0])
        scenarios[env_id] = {
            "episodes": len(returns),
            "seeds": [int(r["seed"]) for r in played[env_id]],
            "normalized_score": normalised,
            "mean_return": _triple(mean),
            "iqm": {key: _triple(summary["iqm"][key]["_contestant"]) for key, _, _ in METRICS},
            "classes": {cls: _triple(summary["classes"][cls]["_contestant"])
                        for cls in STABILITY_CLASSES},
            "references": {protocol.lower_reference: lower_mean,
                           protocol.upper_reference: upper_mean},
        }
        if headroom is not None:
            seeds = [int(r["seed"]) for r in played[env_id]]
            per_seed = {name: [values[env_id][seed] for seed in seeds]
                        for name, values in headroom.items()}
            ceiling = float(np.mean(per_seed["ceiling"]))
            entry = scenarios[env_id]
            entry["references"].update({name: float(np.mean(v)) for name, v in per_seed.items()})
            entry["references_iqm"] = {
                protocol.lower_reference: _iqm([r["return"] for r in lower]),
                protocol.upper_reference: _iqm([r["return"] for r in upper]),
                **{name: _iqm(v) for name, v in per_seed.items()}}
            if ceiling > upper_mean:  # a scenario with no headroom has no fraction to close
                entry["headroom_closed"] = [_closed(v, upper_mean, ceiling) for v in mean]
                closed_samples.append(_closed(returns, upper_mean, ceiling))
                closed_points.append(entry["headroom_closed"][0])
    low, high = _overall_interval(normalised_samples, protocol.bootstrap_reps)
    out = {"scenarios": scenarios, "normalized_score": [float(np.mean(points)), low, high]}
    if closed_samples:
        low, high = _overall_interval(closed_samples, protocol.bootstrap_reps)
        out["headroom_closed"] = [float(np.mean(closed_points)), low, high]
    return out


#: The references' records per protocol, computed once per process.
_REFERENCES: dict[ScoreProtocol, dict[str, dict[str, list[dict]]]] = {}


def score_many(contestants: Sequence[Contestant | str], protocol: ScoreProtocol | str = PROTOCOL,
               workers: int = 1, show_progress: bool = False) -> list[dict[str, Any]]:
    """The cards of several contestants (each a :class:`Contestant` or a POLICY string),
    their episodes and the references' (once per process and protocol) played as one set of
    jobs on ``workers`` processes.

    Raises:
        ValueError: on an unknown protocol, a POLICY that does not resolve, a policy whose
            first action is not one finite number, or (while playing) a non-finite action.
    """
    protocol = get_protocol(protocol) if isinstance(protocol, str) else protocol
    resolved = [resolve(c) if isinstance(c, str) else c for c in contestants]
    for contestant in resolved:
        _probe(contestant, protocol)
    jobs = [(c, env_id) for c in resolved for env_id in protocol.env_ids]
    references = [] if protocol in _REFERENCES else [
        resolve(protocol.lower_reference), resolve(protocol.upper_reference)]
    reference_jobs = [(c, env_id) for c in references for env_id in protocol.env_ids]
    results = _run(jobs + reference_jobs, protocol, workers, show_progress)
    if references:
        played_references: dict[str, dict[str, list[dict]]] = {c.name: {} for c in references}
        for (c, env_id), records in zip(reference_jobs, results[len(jobs):], strict=True):
            played_references[c.name][env_id] = records
        _REFERENCES[protocol] = played_references
    cards = []
    for i, contestant in enumerate(resolved):
        mine = results[i * len(protocol.env_ids):(i + 1) * len(protocol.env_ids)]
        played = dict(zip(protocol.env_ids, mine, strict=True))
        card = {
            "format": CARD_FORMAT,
            "protocol": protocol.as_dict(),
            "package_version": haptic_gym.__version__,
            "episodes_fingerprint": episodes_fingerprint(protocol),
            "controller": {"name": contestant.name, "kind": contestant.kind,
                           "source": contestant.source, "env_kwargs": contestant.env_kwargs},
            **_summarise(played, _REFERENCES[protocol], protocol),
            "episodes": [{"env_id": env_id, **{k: _plain(r[k]) for k in _EPISODE_KEYS}}
                         for env_id in protocol.env_ids for r in played[env_id]],
        }
        card = _portable(card)  # the record as written: what another machine writes too
        validate_card(card)
        cards.append(card)
    return cards


def score(contestant: Contestant | str, protocol: ScoreProtocol | str = PROTOCOL,
          env_kwargs: dict[str, Any] | None = None, workers: int = 1,
          show_progress: bool = False) -> dict[str, Any]:
    """The card of ``contestant`` (a :class:`Contestant` or a POLICY string with its own
    ``env_kwargs``) under ``protocol`` (:func:`score_many` of one).

    Raises:
        ValueError: as :func:`score_many`, and on ``env_kwargs`` given with a Contestant.
    """
    if isinstance(contestant, str):
        contestant = resolve(contestant, env_kwargs)
    elif env_kwargs:
        raise ValueError("env_kwargs go with a POLICY string; a Contestant carries its own")
    return score_many([contestant], protocol, workers, show_progress)[0]


def _plain(value: Any) -> Any:
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    return float(value)


# ---------------------------------------------------------------------------- cards
_TRIPLE = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
#: The JSON Schema of a card (``validate_card``).
CARD_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "required": ["format", "protocol", "package_version", "episodes_fingerprint", "controller",
                 "scenarios", "normalized_score", "episodes"],
    "properties": {
        "format": {"const": CARD_FORMAT},
        "protocol": {"type": "object", "required": ["name", "env_ids", "episodes", "split"]},
        "package_version": {"type": "string"},
        "episodes_fingerprint": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "controller": {"type": "object", "required": ["name", "kind", "source", "env_kwargs"],
                       "properties": {"name": {"type": "string"}, "kind": {"type": "string"},
                                      "source": {"type": "string"},
                                      "env_kwargs": {"type": "object"}}},
        "normalized_score": _TRIPLE,
        "scenarios": {"type": "object", "additionalProperties": {
            "type": "object",
            "required": ["episodes", "seeds", "normalized_score", "mean_return", "iqm",
                         "classes", "references"],
            "properties": {
                "episodes": {"type": "integer", "minimum": 1},
                "seeds": {"type": "array", "items": {"type": "integer"}},
                "normalized_score": _TRIPLE, "mean_return": _TRIPLE,
                "iqm": {"type": "object", "required": [k for k, _, _ in METRICS],
                        "additionalProperties": _TRIPLE},
                "classes": {"type": "object", "required": list(STABILITY_CLASSES),
                            "additionalProperties": _TRIPLE},
                "references": {"type": "object", "additionalProperties": {"type": "number"}},
                "references_iqm": {"type": "object",
                                   "additionalProperties": {"type": "number"}},
                "headroom_closed": _TRIPLE,
            }}},
        "headroom_closed": _TRIPLE,
        "episodes": {"type": "array", "items": {
            "type": "object", "required": ["env_id", *_EPISODE_KEYS],
            "properties": {"stability": {"enum": list(STABILITY_CLASSES)}}}},
    },
}


def validate_card(card: dict[str, Any]) -> None:
    """Check ``card`` against :data:`CARD_SCHEMA`.

    Raises:
        ValueError: naming the first field that does not conform.
    """
    try:
        import jsonschema
    except ImportError as exc:
        raise ImportError("validating a card needs jsonschema: pip install "
                          "'haptic-gym[report]'") from exc
    try:
        jsonschema.validate(card, CARD_SCHEMA)
    except jsonschema.ValidationError as exc:
        where = "/".join(str(p) for p in exc.absolute_path) or "(the card)"
        raise ValueError(f"not a valid score card at {where}: {exc.message}") from None


def _fmt(value: Sequence[float], digits: str = ".1f") -> str:
    point, low, high = value
    return f"{point:{digits}} [{low:{digits}}, {high:{digits}}]"


def markdown_card(card: dict[str, Any]) -> str:
    """The card as Markdown: the overall score, then a row per scenario."""
    controller, protocol = card["controller"], card["protocol"]
    kwargs = ", ".join(f"{k}={v!r}" for k, v in sorted(controller["env_kwargs"].items()))
    lines = [f"# Score card: `{controller['name']}` (protocol {protocol['name']})", "",
             f"- controller: {controller['kind']} `{controller['source']}`"
             + (f", env options {kwargs}" if kwargs else ""),
             f"- haptic-gym {card['package_version']}; episodes fingerprint "
             f"`{card['episodes_fingerprint'][:16]}`",
             f"- **normalised score {_fmt(card['normalized_score'])}** (0: "
             f"`{protocol['lower_reference']}`, 100: `{protocol['upper_reference']}`; mean over "
             f"scenarios, 95% CI)"]
    headroom = "headroom_closed" in card
    if headroom:
        lines.append(f"- **headroom closed {_fmt([100 * v for v in card['headroom_closed']])}%** "
                     f"(0: `{protocol['upper_reference']}`, 100: the hindsight planner's "
                     f"ceiling; mean over the scenarios with headroom, 95% CI)")
    lines += ["", "| scenario | episodes | normalised [95% CI] | mean return [95% CI] | "
              "IQM return [95% CI] | " + " / ".join(STABILITY_CLASSES) + " | active E [mJ] "
              "(IQM) | PC impulse [N s] (IQM) | "
              + ("headroom closed [%] | " if headroom else "")
              + "references (mean return" + ("; IQM" if headroom else "") + ") |",
              "|---|---|---|---|---|---|---|---|---|" + ("---|" if headroom else "")]
    for env_id, entry in card["scenarios"].items():
        classes = " / ".join(f"{entry['classes'][c][0]:.2f}" for c in STABILITY_CLASSES)
        iqm = entry.get("references_iqm", {})
        refs = "; ".join(f"{k} {v:.4g}" + (f" ({iqm[k]:.4g})" if k in iqm else "")
                         for k, v in entry["references"].items())
        closed = ""
        if headroom:
            closed = (f"{_fmt([100 * v for v in entry['headroom_closed']])} | "
                      if "headroom_closed" in entry else "none to close | ")
        lines.append(f"| {env_id} | {entry['episodes']} | {_fmt(entry['normalized_score'])} | "
                     f"{_fmt(entry['mean_return'], '.4g')} | "
                     f"{_fmt(entry['iqm']['return'], '.4g')} | {classes} | "
                     f"{entry['iqm']['active_energy'][0] * 1e3:.3g} | "
                     f"{entry['iqm']['pc_impulse'][0]:.3g} | {closed}{refs} |")
    return "\n".join(lines) + "\n"


def _atomic_write(path: Path, text: str) -> None:
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(handle, "w") as stream:
        stream.write(text)
    os.replace(temporary, path)


#: Significant digits of a written card's floats: what the computation holds from one machine
#: to another (another CPU changes the last one or two of a float's 17), so that the same card
#: scored on another machine is the same file.
CARD_DIGITS = 12


def _portable(value: Any) -> Any:
    """``value`` with every float rounded to :data:`CARD_DIGITS` significant digits."""
    if isinstance(value, float):
        return float(f"{value:.{CARD_DIGITS}g}") if np.isfinite(value) else value
    if isinstance(value, dict):
        return {k: _portable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_portable(v) for v in value]
    return value


def write_card(card: dict[str, Any], folder: Path) -> None:
    """Write ``card.json`` (floats to :data:`CARD_DIGITS` significant digits) and ``card.md``
    into ``folder`` (each replaced whole: a reader sees the old file or the new one, never half
    of one)."""
    validate_card(card)
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write(folder / "card.json",
                  json.dumps(_portable(card), indent=1, sort_keys=True) + "\n")
    _atomic_write(folder / "card.md", markdown_card(card))


def load_card(path: Path) -> dict[str, Any]:
    """A card from ``card.json`` (or the folder holding it), validated.

    Raises:
        ValueError: on a missing file, invalid JSON or a card that does not conform.
    """
    path = Path(path)
    path = path / "card.json" if path.is_dir() else path
    if not path.is_file():
        raise ValueError(f"no score card at {path}")
    try:
        card = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not JSON: {exc}") from exc
    validate_card(card)
    return card


def compare(cards: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The cards ranked by normalised score (highest first), after checking they are
    comparable: one protocol, one package version, one episodes fingerprint.

    Raises:
        ValueError: when two cards differ in any of the three (saying which), or on an
            invalid card.
    """
    if not cards:
        raise ValueError("nothing to compare")
    for card in cards:
        validate_card(card)
    first = cards[0]
    for card in cards[1:]:
        for key, what in (("protocol", "protocols"), ("package_version", "package versions"),
                          ("episodes_fingerprint", "episodes")):
            if card[key] != first[key]:
                raise ValueError(f"cards `{first['controller']['name']}` and "
                                 f"`{card['controller']['name']}` are not comparable: their "
                                 f"{what} differ")
    return sorted(cards, key=lambda c: (-c["normalized_score"][0], c["controller"]["name"]))


def leaderboard(cards: Sequence[dict[str, Any]], top: int | None = None) -> str:
    """The ranked list of comparable cards as Markdown (:func:`compare`); with ``top``, its
    first ``top`` lines and a count of the rest."""
    if top is not None and (isinstance(top, bool) or not isinstance(top, int) or top < 1):
        raise ValueError(f"top must be a positive integer, got {top!r}")
    ranked = compare(cards)
    protocol = ranked[0]["protocol"]
    env_ids = protocol["env_ids"]
    short = [env_id.split("/")[-1].removesuffix("-v0") for env_id in env_ids]
    lines = [f"Protocol {protocol['name']}, haptic-gym {ranked[0]['package_version']}; "
             f"normalised score, 0 = `{protocol['lower_reference']}`, 100 = "
             f"`{protocol['upper_reference']}` (mean return per scenario; overall the mean over "
             f"scenarios, 95% CI); episodes fingerprint "
             f"`{ranked[0]['episodes_fingerprint'][:16]}`.", "",
             "| rank | controller | kind | score [95% CI] | "
             + ("headroom closed [%] [95% CI] | " if "headroom_closed" in ranked[0] else "")
             + " | ".join(short) + " |",
             "|---|---|---|---|" + ("---|" if "headroom_closed" in ranked[0] else "")
             + "---|" * len(short)]
    for rank, card in enumerate(ranked[:top], 1):
        cells = [f"{card['scenarios'][e]['normalized_score'][0]:.1f}" for e in env_ids]
        closed = (f"{_fmt([100 * v for v in card['headroom_closed']])} | "
                  if "headroom_closed" in card else "")
        lines.append(f"| {rank} | `{card['controller']['name']}` | {card['controller']['kind']} "
                     f"| {_fmt(card['normalized_score'])} | {closed}" + " | ".join(cells) + " |")
    if top is not None and len(ranked) > top:
        lines += ["", f"({len(ranked) - top} more below rank {top}.)"]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- command
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m haptic_gym.score", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", nargs="?", help="what to score (the kinds above)")
    parser.add_argument("--env-kwargs", default="{}",
                        help="the controller's env options as JSON, e.g. '{\"history\": 4}'")
    parser.add_argument("--name", help="the controller's name on the card")
    parser.add_argument("--protocol", default=PROTOCOL, help=f"default {PROTOCOL}")
    parser.add_argument("--out", type=Path, help="write card.json and card.md here")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--compare", nargs="+", type=Path, metavar="CARD",
                        help="rank these cards (refused unless comparable)")
    args = parser.parse_args(argv)
    try:
        if args.compare:
            print(leaderboard([load_card(p) for p in args.compare]))
            return 0
        if args.policy is None:
            parser.error("give a POLICY to score, or --compare CARD ...")
        if args.workers < 1:
            raise ValueError(f"--workers must be at least 1, got {args.workers}")
        try:
            env_kwargs = json.loads(args.env_kwargs)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--env-kwargs is not JSON: {exc}") from exc
        if not isinstance(env_kwargs, dict):
            raise ValueError("--env-kwargs must be a JSON object")
        protocol = get_protocol(args.protocol)
        started = time.perf_counter()
        card = score(resolve(args.policy, env_kwargs, args.name), protocol,
                     workers=args.workers, show_progress=not args.no_progress)
        if args.out is not None:
            write_card(card, args.out)
        print(markdown_card(card))
        print(f"scored in {time.perf_counter() - started:.0f} s", file=sys.stderr)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
