"""The score protocol: its versions, each a literal of env ids, the held-out split and seeds,
the statistics and the references; and the fingerprint of its episodes."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import Any

import haptic_gym
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import (
    env_kwargs_for,
    episode_fingerprint,
    episode_seeds,
)
from haptic_gym.evaluation.statistics import METRICS
from haptic_gym.score.aggregate import aggregated, check_protocol_options

#: The current protocol's name.
PROTOCOL = "v4"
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
            :func:`haptic_gym.evaluation.episodes.episode_seeds`).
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
        statistic: ``"mean"`` (v1, v2: the normalised score of the mean return, the tuned
            constant the best mean on validation) or ``"iqm"`` (v4: the scores of
            :mod:`haptic_gym.score.aggregate`, the constant tuned by the IQM).
        beside: ids scored and reported beside the aggregate, not in it (v4: the one
            deterministic episode of the kinematic probe).
        dissipators_only: refuse the action types that can inject energy (``force``,
            ``newtons``): a controller that injects energy does not share a board with
            dissipators.
    """

    name: str
    env_ids: tuple[str, ...]
    episodes: int
    tuning_seed: int = 20_000
    tuning_episodes: int = 32
    bootstrap_reps: int = 2000
    random_seed: int = 0
    headroom: bool = False
    statistic: str = "mean"
    beside: tuple[str, ...] = ()
    dissipators_only: bool = False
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
        check_protocol_options(self.name, self.env_ids, self.statistic, self.beside)

    @property
    def aggregate_ids(self) -> tuple[str, ...]:
        """The ids the aggregate is over (all but :attr:`beside`)."""
        return aggregated(self.env_ids, self.beside)

    def seeds(self, env_id: str) -> list[int]:
        """The held-out seeds ``env_id`` is scored on."""
        return episode_seeds(env_id, range(self.episodes))

    def as_dict(self) -> dict[str, Any]:
        """The protocol as the card records it."""
        out = asdict(self)
        if not self.headroom:
            del out["headroom"]  # v1's record as it was before the option existed
        if self.statistic == "iqm":
            out["beside"] = list(self.beside)
            out["statistics"] = {
                "per_scenario": "per run, 100 (IQM(R) - IQM(R_random)) / (IQM(R_tuned) - "
                                "IQM(R_random)), R the held-out episodes' returns; the "
                                "constant tuned on validation by the IQM",
                "aggregate": "over the (runs x scenarios) scores of the ids not beside: IQM, "
                             "optimality gap (mean of max(0, 100 - s)) and probability of "
                             "improvement over the tuned constant (episodes paired by seed), "
                             "each with a 95% interval of a stratified two-level bootstrap "
                             "(seeds, then runs, within each scenario; haptic_gym.score."
                             "aggregate)",
                "metrics": [key for key, _, _ in METRICS]}
            out["env_ids"] = list(self.env_ids)
            return out
        for key in ("statistic", "beside", "dissipators_only"):
            del out[key]  # v1 and v2's records as they were before the options existed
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

#: The corrected tasks' ids (task version 1: bounded physical costs, the energy failure).
PROTOCOL_V1_ENV_IDS = ("HapticGym/WallContact-v1", "HapticGym/ActiveWall-v1",
                       "HapticGym/Resetting-v1", "HapticGym/ActiveDisplay-v1",
                       "HapticGym/Randomized-v1")

#: The protocols, by name (``v3`` is the teleoperation task's). ``v1``: the five ids, 20
#: held-out episodes each (the kinematic probe its one), the references tuned on the 32
#: checkpoint-selection episodes. ``v2``: the same ids and references on 100 held-out episodes
#: each (seeds 0-99 of the test split, v1's 20 among them), with the headroom references (the
#: hindsight constant and the planner's "ceiling", which is not a bound: learned rows beat it
#: on some episodes) and the fraction of the headroom closed; v1's 20 left intervals as wide as
#: the effects. ``v4``: the ``-v1`` ids (bounded physical costs, the energy failure) on the
#: same 100 seeds, scored by the IQM (:mod:`haptic_gym.score.aggregate`), the kinematic probe
#: reported beside the aggregate, force actions refused, no ceiling claimed. ``v4-force``: v4's
#: episodes and statistics for the controllers that act through a force (``action_type``
#: ``force`` or ``newtons``: a Python controller in SI units), which can inject energy: their
#: own track, their cards comparable with one another only (the references played per card).
PROTOCOLS: dict[str, ScoreProtocol] = {
    "v1": ScoreProtocol("v1", PROTOCOL_ENV_IDS, 20),
    "v2": ScoreProtocol("v2", PROTOCOL_ENV_IDS, 100, headroom=True),
    "v4": ScoreProtocol("v4", PROTOCOL_V1_ENV_IDS, 100, statistic="iqm",
                        beside=("HapticGym/ActiveWall-v1",), dissipators_only=True),
    "v4-force": ScoreProtocol("v4-force", PROTOCOL_V1_ENV_IDS, 100, statistic="iqm",
                              beside=("HapticGym/ActiveWall-v1",)),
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
def episodes_fingerprint(protocol: ScoreProtocol) -> str:
    """SHA-256 of every episode the protocol plays: per env id, its seeds and what each
    draws (the scenario, :func:`haptic_gym.evaluation.episodes.episode_fingerprint`)."""
    content = {}
    for env_id in protocol.env_ids:
        env = HapticEnv(**env_kwargs_for(env_id, protocol.split, privileged=True))
        content[env_id] = [[seed, episode_fingerprint(env, seed)]
                           for seed in protocol.seeds(env_id)]
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


