"""The teleoperation protocol (``v3``): score cards of dissipators on the two-port ids.

A teleoperation controller acts at two ports and observes both sites, so it cannot play the
one-port ids, nor a one-port controller these: ``v3`` is the protocol of the teleoperation
ids, beside ``v1`` and ``v2`` of the one-port ids, which it leaves unchanged. Its ids are a
literal (:data:`TELEOP_PROTOCOL_ENV_IDS`), its episodes the ``test`` split's seeds
``0 .. 99`` (the fixed contact draws nothing, so it plays its one episode), its references
random actions (lower), one constant damping at both ports tuned on 32 validation episodes
(upper; seeds 20000 on) and each episode's best constant in hindsight, all with no stabiliser
and the position-force architecture (the ids' defaults).

POLICY is ``random``, ``tuned-constant`` (tuned under the env options it is given, e.g. the
position-position architecture on top of a stabiliser), ``constant:A``, ``stabiliser:NAME`` (a
stabiliser of :data:`haptic_gym.sim.teleop.STABILISERS` with no agent), or a run folder of a
teleoperation agent (``policy_numpy.npz`` or ``model.zip`` with ``agent.json``);
``python -m haptic_gym.score POLICY --protocol v3``.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode

import haptic_gym
from haptic_gym.controllers.policies import CONSTANT_GRID, ConstantPolicy, RandomPolicy
from haptic_gym.envs.teleop import TeleopVectorEnv
from haptic_gym.evaluation.statistics import bootstrap_interval, iqm, stratified_mean_interval
from haptic_gym.score.aggregate import aggregated, check_protocol_options
from haptic_gym.score.scoring import Scoring
from haptic_gym.sim.teleop import STABILISERS
from haptic_gym.tasks.teleop.core import TeleopCore
from haptic_gym.tasks.teleop.options import TeleopOptions
from haptic_gym.tasks.teleop.task import METRICS, SETTLED_OSCILLATION, episode_metrics

__all__ = ["TELEOP_CARD_FORMAT", "TELEOP_CONTROLLER_ENV_KWARGS", "TELEOP_PROTOCOLS",
           "TELEOP_PROTOCOL_ENV_IDS", "TeleopContestant", "TeleopProtocol",
           "episodes_fingerprint", "hindsight_constant", "markdown_teleop_card", "play_teleop",
           "references",
           "score_teleop", "teleop_contestant", "teleop_leaderboard", "tuned_action",
           "worst_teleop_returns", "write_teleop_card"]

#: The ids the teleoperation protocols score, a literal: registering an id changes none.
TELEOP_PROTOCOL_ENV_IDS = ("HapticGym/Teleop-WallContact-v0", "HapticGym/Teleop-Randomized-v0")
#: The card format of the teleoperation protocols.
TELEOP_CARD_FORMAT = "haptic-gym-teleop-card/1"
#: The env options a teleoperation controller may set.
TELEOP_CONTROLLER_ENV_KWARGS = ("stabiliser", "architecture", "alpha_max", "action_repeat")


@dataclass(frozen=True)
class TeleopProtocol:
    """A teleoperation scoring protocol.

    Attributes:
        name: its version name.
        env_ids: the teleoperation ids scored.
        episodes: held-out episodes per id (seeds ``0 .. episodes - 1`` of the ``test``
            split; an id that draws nothing plays one).
        tuning_seed, tuning_episodes: the validation episodes the tuned constant is chosen
            on (seeds ``tuning_seed ..``; the training pipeline's selection episodes).
        bootstrap_reps: replications of every 95% interval.
        random_seed: the seed of the lower reference's generator.
    """

    name: str
    env_ids: tuple[str, ...]
    episodes: int
    tuning_seed: int = 20_000
    tuning_episodes: int = 32
    bootstrap_reps: int = 2000
    random_seed: int = 0
    statistic: str = "mean"
    beside: tuple[str, ...] = ()
    split: str = field(default="test", init=False)

    def __post_init__(self) -> None:
        for env_id in self.env_ids:
            if env_id not in haptic_gym.TELEOP_ENV_IDS:
                raise ValueError(f"protocol {self.name!r}: unknown teleoperation id {env_id!r}")
        check_protocol_options(self.name, self.env_ids, self.statistic, self.beside)

    @property
    def aggregate_ids(self) -> tuple[str, ...]:
        """The ids the aggregate is over (all but :attr:`beside`)."""
        return aggregated(self.env_ids, self.beside)

    def seeds(self, env_id: str) -> list[int]:
        """The held-out seeds ``env_id`` is scored on (one for an id that draws nothing)."""
        fixed = haptic_gym.TELEOP_ENV_IDS[env_id]["scenario"] != "randomized"
        return [0] if fixed else list(range(self.episodes))

    def as_dict(self) -> dict[str, Any]:
        """The protocol as the card records it."""
        out = asdict(self)
        out["env_ids"] = list(self.env_ids)
        out["references"] = {"lower": "random", "upper": "tuned-constant",
                             "also": "hindsight-constant",
                             "all": "no stabiliser, position-force"}
        if self.statistic == "iqm":
            out["statistics"] = ("per run and id 100 (IQM(R) - IQM(R_random)) / (IQM(R_tuned) - "
                                 "IQM(R_random)), the constant tuned on validation by the IQM; "
                                 "the aggregate over runs x ids: IQM, optimality gap, "
                                 "probability of improvement over the tuned constant (episodes "
                                 "paired by seed), 95% stratified two-level bootstrap intervals "
                                 "(haptic_gym.score.aggregate, the contact task's too)")
            out["beside"] = list(self.beside)
            return out
        del out["statistic"], out["beside"]  # v3's record as it was before the options
        out["statistics"] = ("mean and IQM of the return and IQM of each physical metric, with "
                             "95% percentile-bootstrap intervals resampling episodes; normalised "
                             "100 (R - R_random) / (R_tuned - R_random) of the mean return, "
                             "overall the mean over ids")
        return out


#: The teleoperation protocols, by name.
TELEOP_PROTOCOLS: dict[str, TeleopProtocol] = {
    "v3": TeleopProtocol("v3", TELEOP_PROTOCOL_ENV_IDS, 100),
    # The bounded-cost ids under the contact task's aggregate (no single episode decides it).
    # The fixed contact is one deterministic episode: reported beside the aggregate, which
    # one episode would otherwise decide half of.
    "v5": TeleopProtocol("v5", tuple(i.replace("-v0", "-v1") for i in TELEOP_PROTOCOL_ENV_IDS),
                         100, statistic="iqm", beside=("HapticGym/Teleop-WallContact-v1",)),
}


def _env_kwargs(env_id: str, split: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    return {**haptic_gym.TELEOP_ENV_IDS[env_id], "split": split, **env_kwargs}


def play_teleop(make_policy: Callable[[int, str], Any], env_id: str, seeds: Sequence[int],
                split: str, env_kwargs: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """One episode per seed of a teleoperation id, all in one native vector env (row ``i``
    seeded ``seeds[i]``, as a single env seeded so), ``make_policy(num_envs, env_id)`` acting
    through SB3's ``predict``: per episode its seed, return, steps, whether it ran away, and its
    physical metrics (:func:`haptic_gym.tasks.teleop.task.episode_metrics`).

    Raises:
        ValueError: on an argument the env refuses, or a non-finite action.
    """
    # Same-step autoreset: a row that ends is restarted inside the step, its log read first.
    envs = TeleopVectorEnv(num_envs=len(seeds), autoreset_mode=AutoresetMode.SAME_STEP,
                           **_env_kwargs(env_id, split, env_kwargs or {}))
    envs.log_ticks()
    policy = make_policy(len(seeds), env_id)
    obs, _ = envs.reset(seed=list(seeds))
    out: list[dict[str, Any] | None] = [None] * len(seeds)
    returns = np.zeros(len(seeds))
    steps = np.zeros(len(seeds), dtype=int)
    starts = np.ones(len(seeds), dtype=bool)
    while any(o is None for o in out):
        actions, _ = policy.predict(obs, episode_start=starts, deterministic=True)
        starts[:] = False
        playing = list(envs.core.scenarios)  # a finished row is reset within the step
        obs, rewards, terminated, truncated, _ = envs.step(actions)
        for row in np.flatnonzero([o is None for o in out]):
            returns[row] += rewards[row]
            steps[row] += 1
            if terminated[row] or truncated[row]:
                # The row's log holds this episode's samples; its next episode's follow.
                out[row] = {"seed": int(seeds[row]), "return": float(returns[row]),
                            "steps": int(steps[row]), "unstable": bool(terminated[row]),
                            **episode_metrics(envs.core.logged_records(row), playing[row])}
    envs.close()
    return out  # type: ignore[return-value]


@dataclass(frozen=True)
class TeleopContestant:
    """What is scored: a name, its kind, how it was given, its env options and its policy
    factory (``make_policy(num_envs, env_id)``)."""

    name: str
    kind: str
    source: str
    env_kwargs: dict[str, Any]
    make_policy: Callable[[int, str], Any] = field(compare=False, repr=False)


@functools.cache
def tuned_action(env_id: str, protocol: TeleopProtocol,
                 env_kwargs: tuple[tuple[str, Any], ...] = ()) -> float:
    """The constant action of :data:`~haptic_gym.controllers.policies.CONSTANT_GRID` with the best
    return (the protocol's statistic) on its validation episodes (an id that draws nothing: its
    one), played under the env options ``env_kwargs`` (``(key, value)`` pairs: the architecture
    and stabiliser the constant acts in; none, position-force with no stabiliser, for the
    references); chosen once per process and options, for the references and the
    ``tuned-constant`` contestant alike."""
    randomized = haptic_gym.TELEOP_ENV_IDS[env_id]["scenario"] == "randomized"
    seeds = (list(range(protocol.tuning_seed, protocol.tuning_seed + protocol.tuning_episodes))
             if randomized else [0])
    summary = np.mean if protocol.statistic == "mean" else _iqm
    means = {a: summary(np.array([e["return"] for e in play_teleop(
        lambda n, i, a=a: ConstantPolicy(a, width=2), env_id, seeds, "validation",
        dict(env_kwargs))])) for a in CONSTANT_GRID}
    return max(means, key=means.get)


def teleop_contestant(spec: str, env_kwargs: dict[str, Any] | None = None,
                      name: str | None = None,
                      protocol: TeleopProtocol | None = None) -> TeleopContestant:
    """The contestant a POLICY string names (the module docstring's kinds).

    Raises:
        ValueError: on an unknown kind, a stabiliser not in the registry, an action outside
            [-1, 1], an env option the protocol fixes, or a folder without a policy.
    """
    extra = dict(env_kwargs or {})
    fixed = sorted(set(extra) - set(TELEOP_CONTROLLER_ENV_KWARGS))
    if fixed:
        raise ValueError(f"--env-kwargs may set only {', '.join(TELEOP_CONTROLLER_ENV_KWARGS)}; "
                         f"{', '.join(fixed)} fixed by the protocol")
    if spec == "random":
        seed = (protocol or TELEOP_PROTOCOLS["v3"]).random_seed
        return TeleopContestant(name or spec, "trivial", spec, extra,
                                lambda n, i: RandomPolicy(seed, width=2))
    if spec == "tuned-constant":
        # Tuned in the options it plays under: a constant tuned in position-force and played
        # in position-position would be neither architecture's tuned constant.
        chosen = protocol or TELEOP_PROTOCOLS["v3"]
        options = tuple(sorted(extra.items()))
        return TeleopContestant(name or spec, "trivial", spec, extra, lambda n, env_id:
                                ConstantPolicy(tuned_action(env_id, chosen, options), width=2))
    if spec.startswith("constant:"):
        try:
            action = float(spec.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"POLICY {spec!r}: constant:A needs a number A") from None
        policy = ConstantPolicy(action, width=2)
        return TeleopContestant(name or spec, "trivial", spec, extra, lambda n, i: policy)
    if spec.startswith("stabiliser:"):
        stabiliser = spec.split(":", 1)[1]
        if stabiliser not in STABILISERS:
            raise ValueError(f"POLICY {spec!r}: unknown stabiliser; choose one of "
                             f"{', '.join(STABILISERS)}")
        return TeleopContestant(name or stabiliser, "baseline", spec,
                                {**extra, "stabiliser": stabiliser},
                                lambda n, i: ConstantPolicy(-1.0, width=2))
    path = Path(spec)
    if path.is_dir():
        meta = json.loads((path / "agent.json").read_text()) if (path / "agent.json").is_file() \
            else {}
        kwargs = {k: v for k, v in meta.get("env_kwargs", {}).items()
                  if k in TELEOP_CONTROLLER_ENV_KWARGS}
        kwargs.update(extra)
        if (path / "policy_numpy.npz").is_file():
            from haptic_gym.controllers.numpy_policy import NumpyPolicy

            policy = NumpyPolicy.load(path / "policy_numpy.npz")
            return TeleopContestant(name or path.name, "numpy", spec, kwargs, lambda n, i: policy)
        if (path / "model.zip").is_file():
            from haptic_gym.controllers.saved_agent import load_agent

            agent = load_agent(path)
            return TeleopContestant(name or path.name, "sb3", spec, kwargs, lambda n, i: agent)
        raise ValueError(f"POLICY {spec!r}: the folder has neither policy_numpy.npz nor "
                         f"model.zip")
    raise ValueError(f"POLICY {spec!r} is not random, tuned-constant, constant:A, "
                     f"stabiliser:NAME nor an agent's folder")


def episodes_fingerprint(protocol: TeleopProtocol) -> str:
    """SHA-256 of every episode the protocol plays: per id and seed, the scenario drawn and
    the channel's two arrival schedules."""
    content = {}
    for env_id in protocol.env_ids:
        core = TeleopCore(1, TeleopOptions(**{
            k: v for k, v in _env_kwargs(env_id, protocol.split, {}).items()
            if k in ("scenario", "split")}))
        rows = []
        for seed in protocol.seeds(env_id):
            core.reset_envs(np.array([0]), [seeding.np_random(seed)[0]])
            digest = hashlib.sha256(repr(core.scenarios[0]).encode())
            digest.update(core.batch.schedule_forward[0].tobytes())
            digest.update(core.batch.schedule_backward[0].tobytes())
            rows.append([seed, digest.hexdigest()])
        content[env_id] = rows
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def _iqm(values: np.ndarray) -> float:
    return float(iqm(values)[0])


#: The references' episodes per protocol, played once per process.
_REFERENCES: dict[str, dict[str, dict[str, list[dict]]]] = {}


def hindsight_constant(env_id: str, seeds: Sequence[int], split: str,
                       env_kwargs: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Each episode's best constant in hindsight: per seed, the episode of the
    :data:`~haptic_gym.controllers.policies.CONSTANT_GRID` constant with the highest return
    (its ``action`` added), played under ``env_kwargs`` (none: the references' position-force
    with no stabiliser); a bound over constants, not a causal controller."""
    per = {a: play_teleop(lambda n, i, a=a: ConstantPolicy(a, width=2), env_id, seeds, split,
                          env_kwargs) for a in CONSTANT_GRID}
    best = [max(CONSTANT_GRID, key=lambda a: per[a][i]["return"]) for i in range(len(seeds))]
    return [{**per[a][i], "action": a} for i, a in enumerate(best)]


def references(protocol: TeleopProtocol) -> dict[str, dict[str, list[dict]]]:
    """``{reference: {env_id: episodes}}``: random, the tuned constant and each episode's best
    constant in hindsight (of :data:`~haptic_gym.controllers.policies.CONSTANT_GRID`)."""
    if protocol.name not in _REFERENCES:
        table: dict[str, dict[str, list[dict]]] = {"random": {}, "tuned-constant": {},
                                                   "hindsight-constant": {}}
        for env_id in protocol.env_ids:
            seeds = protocol.seeds(env_id)
            table["random"][env_id] = play_teleop(
                lambda n, i: RandomPolicy(protocol.random_seed, width=2), env_id, seeds,
                protocol.split)
            best = tuned_action(env_id, protocol)
            table["tuned-constant"][env_id] = [
                {**e, "action": best} for e in play_teleop(
                    lambda n, i, a=best: ConstantPolicy(a, width=2), env_id, seeds,
                    protocol.split)]
            table["hindsight-constant"][env_id] = hindsight_constant(env_id, seeds,
                                                                     protocol.split)
        _REFERENCES[protocol.name] = table
    return _REFERENCES[protocol.name]


def _id_entry(mine: list[dict], refs: dict[str, dict[str, list[dict]]], env_id: str,
              reps: int, scores: dict[str, Any]) -> dict[str, Any]:
    """One id's entry of a card: its episodes and seeds, the protocol's ``scores`` (the
    normalised score and what goes with it), then the returns, the metrics' IQMs, the settled
    and ran-away fractions and the references, in the order v3's cards hold them."""
    returns = np.array([e["return"] for e in mine])
    return {
        "episodes": len(mine), "seeds": [e["seed"] for e in mine], **scores,
        "mean_return": bootstrap_interval(returns, np.mean, reps),
        "iqm_return": bootstrap_interval(returns, _iqm, reps),
        "iqm": {m: bootstrap_interval(np.array([e[m] for e in mine]), _iqm, reps)
                for m in METRICS},
        "settled": float(np.mean([e["contact_oscillation"] <= SETTLED_OSCILLATION
                                  for e in mine])),
        "ran_away": float(np.mean([e["unstable"] for e in mine])),
        "references": {name: float(np.mean([e["return"] for e in table[env_id]]))
                       for name, table in refs.items()},
        "references_iqm": {name: _iqm(np.array([e["return"] for e in table[env_id]]))
                           for name, table in refs.items()},
        "tuned_action": refs["tuned-constant"][env_id][0]["action"],
    }


def score_teleop(contestant: TeleopContestant | str,
                 protocol: TeleopProtocol | str = "v3") -> dict[str, Any]:
    """The card of ``contestant`` under a teleoperation protocol.

    Raises:
        ValueError: on an unknown protocol or POLICY, or a non-finite action.
    """
    if isinstance(protocol, str):
        if protocol not in TELEOP_PROTOCOLS:
            raise ValueError(f"unknown teleoperation protocol {protocol!r}; choose one of "
                             f"{', '.join(TELEOP_PROTOCOLS)}")
        protocol = TELEOP_PROTOCOLS[protocol]
    if isinstance(contestant, str):
        contestant = teleop_contestant(contestant, protocol=protocol)
    refs = references(protocol)
    if protocol.statistic == "iqm":
        return _score_iqm(contestant, protocol, refs)
    reps = protocol.bootstrap_reps
    ids, points, samples = {}, [], []
    episodes = []
    for env_id in protocol.env_ids:
        mine = play_teleop(contestant.make_policy, env_id, protocol.seeds(env_id),
                           protocol.split, contestant.env_kwargs)
        returns = np.array([e["return"] for e in mine])
        lower = float(np.mean([e["return"] for e in refs["random"][env_id]]))
        upper = float(np.mean([e["return"] for e in refs["tuned-constant"][env_id]]))
        if not upper > lower:
            raise ValueError(f"{env_id}: the tuned constant ({upper:.6g}) does not score above "
                             f"random ({lower:.6g}); no scale")
        normalised = 100.0 * (returns - lower) / (upper - lower)
        samples.append(normalised)
        entry = _id_entry(mine, refs, env_id, reps, {
            "normalized_score": bootstrap_interval(normalised, np.mean, reps)})
        points.append(entry["normalized_score"][0])
        ids[env_id] = entry
        episodes += [{"env_id": env_id, **e} for e in mine]
    low, high = stratified_mean_interval(samples, reps)
    return {
        "format": TELEOP_CARD_FORMAT, "protocol": protocol.as_dict(),
        "package_version": haptic_gym.__version__,
        "episodes_fingerprint": episodes_fingerprint(protocol),
        "controller": {"name": contestant.name, "kind": contestant.kind,
                       "source": contestant.source, "env_kwargs": contestant.env_kwargs},
        "scenarios": ids, "normalized_score": [float(np.mean(points)), low, high],
        "episodes": episodes,
    }


def worst_teleop_returns(env_id: str, seeds: Sequence[int], protocol: TeleopProtocol
                         ) -> list[float]:
    """Per seed, the lowest return a version-1 teleoperation episode allows,
    ``-bound max(1, w_T) (samples + 1)``."""
    weights = TeleopOptions().weights
    bound = weights.per_step_bound * max(1.0, weights.termination)
    core = TeleopCore(1, TeleopOptions(**{k: v for k, v in _env_kwargs(
        env_id, protocol.split, {}).items() if k in ("scenario", "split", "task_version")}))
    out = []
    for seed in seeds:
        core.reset_envs(np.array([0]), [seeding.np_random(int(seed))[0]])
        out.append(-bound * (int(core.num_steps[0]) + 1))
    return out


def _score_iqm(contestant: TeleopContestant, protocol: TeleopProtocol,
               refs: dict[str, dict[str, list[dict]]]) -> dict[str, Any]:
    """A card of an IQM protocol (``v5``): the contact task's statistics
    (:mod:`haptic_gym.score.aggregate`) over the teleoperation ids, one run."""
    from haptic_gym.score.aggregate import (
        ScenarioReturns,
        aggregate_estimates,
        single_episode_influence,
    )

    reps = protocol.bootstrap_reps
    ids, inputs, episodes = {}, {}, []
    for env_id in protocol.env_ids:
        mine = play_teleop(contestant.make_policy, env_id, protocol.seeds(env_id),
                           protocol.split, contestant.env_kwargs)
        returns = np.array([e["return"] for e in mine])
        entry = ScenarioReturns(returns[None, :],
                                [e["return"] for e in refs["random"][env_id]],
                                [e["return"] for e in refs["tuned-constant"][env_id]])
        one = aggregate_estimates({env_id: entry}, reps)
        if env_id not in protocol.beside:
            inputs[env_id] = entry
        ids[env_id] = _id_entry(mine, refs, env_id, reps, {
            "in_aggregate": env_id not in protocol.beside,
            "normalized_score": one["iqm"],
            "probability_of_improvement": one["probability_of_improvement"]})
        episodes += [{"env_id": env_id, **e} for e in mine]
    estimates = aggregate_estimates(inputs, reps)
    worst = {env_id: worst_teleop_returns(env_id, ids[env_id]["seeds"], protocol)
             for env_id in inputs}
    return {
        "format": TELEOP_CARD_FORMAT, "protocol": protocol.as_dict(),
        "package_version": haptic_gym.__version__,
        "episodes_fingerprint": episodes_fingerprint(protocol),
        "controller": {"name": contestant.name, "kind": contestant.kind,
                       "source": contestant.source, "env_kwargs": contestant.env_kwargs},
        "scenarios": ids, "normalized_score": estimates["iqm"],
        "optimality_gap": estimates["optimality_gap"],
        "probability_of_improvement": estimates["probability_of_improvement"],
        "single_episode_influence": single_episode_influence(inputs, worst),
        "episodes": episodes,
    }


def _g(value: float) -> str:
    """Four significant digits; a rounding residue (``|v| < 1e-9``, e.g. random's normalised
    score, zero by construction) as 0."""
    return f"{0.0 if abs(value) < 1e-9 else value:.4g}"


def _fmt(triple: Sequence[float], scale: float = 1.0) -> str:
    return f"{_g(triple[0] * scale)} [{_g(triple[1] * scale)}, {_g(triple[2] * scale)}]"


def markdown_teleop_card(card: dict[str, Any]) -> str:
    """The card as Markdown: the overall score, then per id the return, the references and
    the metrics' IQMs."""
    c = card["controller"]
    lines = [f"# {c['name']} under teleoperation protocol {card['protocol']['name']}", "",
             f"Kind `{c['kind']}`, from `{c['source']}`, env options `{c['env_kwargs']}`.",
             "Normalised score (100 = the tuned constant, 0 = random"
             + ("; the IQM over the ids' IQM scores" if "optimality_gap" in card else "")
             + f"): **{_fmt(card['normalized_score'])}**.", ""]
    if "optimality_gap" in card:
        lines[-1:-1] = [f"Optimality gap {_fmt(card['optimality_gap'])}; probability of "
                        f"improvement over the tuned constant "
                        f"{_fmt(card['probability_of_improvement'])}; one episode set to the "
                        f"worst return the bound allows moves the score by at most "
                        f"{_g(card['single_episode_influence'])} points."]
    for env_id, s in card["scenarios"].items():
        refs = ", ".join(f"{k} {v:.1f}" for k, v in s["references"].items())
        lines += [f"## {env_id}", "",
                  f"{s['episodes']} episode(s); normalised {_fmt(s['normalized_score'])}; "
                  f"mean return {_fmt(s['mean_return'])}; IQM return {_fmt(s['iqm_return'])}; "
                  f"settled {s['settled']:.0%}, ran away {s['ran_away']:.0%}. References "
                  f"(mean return): {refs} (tuned a = {s['tuned_action']:g}).", "",
                  "| metric (IQM) | value [95% CI] |", "|---|---|"]
        lines += [f"| {m} [{unit}] | {_fmt(s['iqm'][m])} |" for m, unit in METRICS.items()]
        lines.append("")
    return "\n".join(lines)


def write_teleop_card(card: dict[str, Any], folder: Path) -> None:
    """``card.json`` (12 significant digits) and ``card.md`` into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)

    def rounded(value: Any) -> Any:
        if isinstance(value, float):
            return float(f"{value:.12g}")
        if isinstance(value, dict):
            return {k: rounded(v) for k, v in value.items()}
        if isinstance(value, list):
            return [rounded(v) for v in value]
        return value

    (folder / "card.json").write_text(json.dumps(rounded(card), indent=1) + "\n")
    (folder / "card.md").write_text(markdown_teleop_card(card) + "\n")


def teleop_leaderboard(cards: Sequence[dict[str, Any]]) -> str:
    """The cards of one teleoperation protocol ranked by normalised score.

    Raises:
        ValueError: on cards of different protocols or episodes.
    """
    if len({(c["protocol"]["name"], c["episodes_fingerprint"]) for c in cards}) > 1:
        raise ValueError("cards of different protocols or episodes are not comparable")
    if cards[0]["protocol"].get("statistic") == "iqm":
        return _method_board(cards, TELEOP_PROTOCOLS[cards[0]["protocol"]["name"]])
    ids = list(cards[0]["scenarios"])
    lines = ["| rank | controller | kind | normalised score | " + " | ".join(
        f"{i} IQM return" for i in ids) + " |", "|---|---|---|---|" + "---|" * len(ids)]
    ranked = sorted(cards, key=lambda c: -c["normalized_score"][0])
    for rank, card in enumerate(ranked, 1):
        cells = " | ".join(_fmt(card["scenarios"][i]["iqm_return"]) for i in ids)
        lines.append(f"| {rank} | {card['controller']['name']} | {card['controller']['kind']} "
                     f"| {_fmt(card['normalized_score'])} | {cells} |")
    return "\n".join(lines)


def _method_board(cards: Sequence[dict[str, Any]], protocol: TeleopProtocol) -> str:
    """An IQM protocol's board: one row per method over its runs (a name's ``-seedN`` cut),
    ranked by the aggregate IQM with its interval and the rank's, as the contact task's
    board (:func:`haptic_gym.score.card.method_leaderboard`)."""
    import re

    from haptic_gym.score.aggregate import ScenarioReturns, aggregate_estimates, rank_intervals

    refs = references(protocol)
    ids = list(protocol.aggregate_ids)
    runs: dict[str, list[dict[str, list[float]]]] = {}
    kinds: dict[str, str] = {}
    for card in sorted(cards, key=lambda c: c["controller"]["name"]):
        method = re.sub(r"-seed\d+$", "", card["controller"]["name"])
        returns: dict[str, list[float]] = {}
        for episode in card["episodes"]:
            returns.setdefault(episode["env_id"], []).append(float(episode["return"]))
        runs.setdefault(method, []).append(returns)
        kinds.setdefault(method, card["controller"]["kind"])

    def written(value: float) -> float:
        # A card's returns are written to 12 digits: the references at the same precision, so
        # that a controller equal to a reference ties with it episode by episode.
        return float(f"{float(value):.12g}")

    def entries(method: str) -> dict[str, ScenarioReturns]:
        return {e: ScenarioReturns(np.array([[written(v) for v in r[e]] for r in runs[method]]),
                                   [written(x["return"]) for x in refs["random"][e]],
                                   [written(x["return"]) for x in refs["tuned-constant"][e]])
                for e in ids}

    reps = protocol.bootstrap_reps
    estimates = {m: aggregate_estimates(entries(m), reps) for m in runs}
    ranks = rank_intervals({m: entries(m) for m in runs}, reps)
    beside = list(protocol.beside)
    by_card = {c["controller"]["name"]: c for c in cards}
    lines = ["| rank [95% CI] | method | kind | runs | IQM score [95% CI] | optimality gap | "
             "P(better than tuned-constant) [95% CI] | "
             + " | ".join(f"{b} (beside) score" for b in beside) + " |",
             "|---|---|---|---|---|---|---|" + "---|" * len(beside)]
    for method in sorted(runs, key=lambda m: (-estimates[m]["iqm"][0], m)):
        e, r = estimates[method], ranks[method]
        names = [n for n in sorted(by_card) if re.sub(r"-seed\d+$", "", n) == method]
        cells = [_g(float(np.mean([by_card[n]["scenarios"][b]["normalized_score"][0]
                                   for n in names]))) for b in beside]
        lines.append(f"| {r[0]:.0f} [{r[1]:.0f}, {r[2]:.0f}] | {method} | {kinds[method]} | "
                     f"{len(runs[method])} | {_fmt(e['iqm'])} | {_g(e['optimality_gap'][0])} | "
                     f"{_fmt(e['probability_of_improvement'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _score_policy(policy: str, env_kwargs: dict[str, Any], name: str | None,
                  protocol: TeleopProtocol, workers: int = 1,
                  show_progress: bool = False) -> dict[str, Any]:
    # One process plays every episode of an id in one vector env; nothing to spread.
    return score_teleop(teleop_contestant(policy, env_kwargs, name, protocol), protocol)


def _leaderboard(paths: Sequence[Path]) -> str:
    return teleop_leaderboard([json.loads((p / "card.json" if p.is_dir() else p).read_text())
                               for p in paths])


#: The teleoperation task's scoring (:class:`~haptic_gym.score.scoring.Scoring`): protocols v3
#: and v5;
#: each card plays its references (no shipped file).
SCORING = Scoring(protocols=TELEOP_PROTOCOLS, card_format=TELEOP_CARD_FORMAT,
                  score=_score_policy, write_card=write_teleop_card,
                  markdown=markdown_teleop_card, leaderboard=_leaderboard)
