"""The teleoperation task's options record (:class:`TeleopOptions`): every option of its single
and vector envs, declared once with its default, unit and meaning, and validated here."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from haptic_gym import checks
from haptic_gym.sim import teleop as sim
from haptic_gym.tasks.contact.splits import check_split
from haptic_gym.tasks.contact.task import DEFAULT_ALPHA_MAX, OBS_BOUND
from haptic_gym.tasks.options import option
from haptic_gym.tasks.teleop.task import (
    TELEOP_FEATURES,
    TELEOP_REWARD_TABLES,
    TELEOP_SCENARIOS,
    TeleopRewardWeights,
)

__all__ = ["DEFAULT_ACTION_REPEAT", "TeleopOptions"]

#: The default decision period: 10 servo samples (5 ms, 200 Hz).
DEFAULT_ACTION_REPEAT = 10


@dataclass(frozen=True)
class TeleopOptions:
    """Every option of the teleoperation envs, validated here once for the single and the
    vector env (which take exactly these fields); each field says its default, unit and
    meaning (:func:`haptic_gym.tasks.options.options_table` prints them).

    Raises:
        ValueError: naming an unknown scenario, split, architecture or stabiliser, or a weight,
            ``alpha_max`` or ``action_repeat`` out of range.
    """

    scenario: str = option("wall-contact", doc="`wall-contact` (the nominal episode) or "
                           "`randomized` (channel, hand and slave drawn each episode)")
    split: str = option("train", doc="the randomised hands' split (`train`, `validation`, "
                        "`test`)")
    architecture: str = option("position-force", doc="`position-force` or `position-position`")
    stabiliser: str = option("none", doc="the two-port stabiliser under the agent "
                             "(`python -m haptic_gym` lists them)")
    weights: TeleopRewardWeights = option(default_factory=TeleopRewardWeights,
                                          doc="the reward's weights (`TeleopRewardWeights` or "
                                              "a dict of its fields)")
    alpha_max: float = option(DEFAULT_ALPHA_MAX, unit="N s/m",
                              doc="the upper end of each port's damping")
    action_repeat: int = option(DEFAULT_ACTION_REPEAT, unit="servo samples",
                                doc="the samples each action is held for (the decision "
                                    "period); the reward sums them")
    task_version: int = option(0, doc="the task's version, the id's suffix: `0`, the original "
                               "unbounded terms; `1`, each term saturated at its full scale "
                               "and an unstable end paying one sample more than it cut short")

    def __post_init__(self) -> None:
        checks.choice("scenario", self.scenario, TELEOP_SCENARIOS)
        check_split(self.split)
        checks.choice("architecture", self.architecture, sim.ARCHITECTURES)
        checks.choice("stabiliser", self.stabiliser, sim.STABILISERS)
        weights: Any = self.weights
        if weights is None:
            weights = TeleopRewardWeights()
        elif isinstance(weights, dict):
            weights = TeleopRewardWeights(**weights)
        elif not isinstance(weights, TeleopRewardWeights):
            raise ValueError(f"weights must be TeleopRewardWeights or a dict, got {weights!r}")
        object.__setattr__(self, "weights", weights)
        checks.positive("alpha_max", self.alpha_max, "N s/m")
        object.__setattr__(self, "alpha_max", float(self.alpha_max))
        object.__setattr__(self, "action_repeat",
                           checks.whole("action_repeat", self.action_repeat, 1))
        version = self.task_version
        if isinstance(version, (bool, np.bool_)) or not isinstance(version, (int, np.integer)) \
                or int(version) not in TELEOP_REWARD_TABLES:
            raise ValueError(f"unknown task_version {version!r}; choose one of "
                             f"{', '.join(map(str, TELEOP_REWARD_TABLES))}")
        object.__setattr__(self, "task_version", int(version))

    @property
    def feature_names(self) -> tuple[str, ...]:
        """The observation's features."""
        return TELEOP_FEATURES

    @property
    def observation_space(self) -> spaces.Box:
        """``Box(-OBS_BOUND, OBS_BOUND, (14,), float32)``."""
        return spaces.Box(-OBS_BOUND, OBS_BOUND, (len(TELEOP_FEATURES),), np.float32)

    @property
    def action_space(self) -> spaces.Box:
        """``Box(-1, 1, (2,), float32)``: the master's and the slave's damping."""
        return spaces.Box(-1.0, 1.0, (2,), np.float32)

    @property
    def clips_actions(self) -> bool:
        """Whether the env clips actions before the core (no: the core clips them)."""
        return False
