"""The contact task's options record (:class:`EnvConfig`): every option of its single and
vector envs, declared once with its default, unit and meaning, and validated here; the
episode samplers the options choose."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces

from haptic_gym import checks
from haptic_gym.sim.laws import law
from haptic_gym.sim.params import DEVICES
from haptic_gym.sim.tick import OBSERVER_PORTS
from haptic_gym.tasks.contact.scenarios import SUITE, Scenario, make_scenario
from haptic_gym.tasks.contact.splits import FixedSampler, RandomizedWallSampler, check_split
from haptic_gym.tasks.contact.task import (
    ACTION_TYPES,
    DEFAULT_ALPHA_MAX,
    FEATURES,
    INFORMED_FEATURES,
    OBS_BOUND,
    PRIVILEGED_FEATURES,
    RewardWeights,
    check_version,
)
from haptic_gym.tasks.options import option

__all__ = ["SCENARIO_CHOICES", "DelayedSampler", "EnvConfig", "Sampler", "make_sampler"]

#: The ``scenario=`` names of the envs: the presets and the randomised training mix.
SCENARIO_CHOICES = tuple(SUITE)


class Sampler(Protocol):
    """Draws the scenario of each new episode."""

    def sample(self, rng: np.random.Generator) -> Scenario: ...


class DelayedSampler:
    """Another sampler's episodes with their computation delay set to ``computation_delay``
    [s] (:class:`haptic_gym.sim.params.TimingParams`); the same scenario drawn again is the same
    object again, so a preset is packed once."""

    def __init__(self, inner: Sampler, computation_delay: float) -> None:
        self.inner = inner
        self.computation_delay = float(computation_delay)
        self._last: tuple[Scenario, Scenario] | None = None

    def sample(self, rng: np.random.Generator) -> Scenario:
        drawn = self.inner.sample(rng)
        if self._last is not None and self._last[0] is drawn:
            return self._last[1]
        timing = dataclasses.replace(drawn.timing, delay_steps=0,
                                     computation_delay=self.computation_delay)
        delayed = dataclasses.replace(drawn, timing=timing)
        self._last = (drawn, delayed)
        return delayed


def make_sampler(scenario: str, split: str = "train", randomize_hand: bool = False,
                 device: str = "phantom", computation_delay: float | None = None) -> Sampler:
    """The episode sampler for a scenario name, or ``"randomized"`` for the training mix, on the
    device preset named ``device`` (:data:`haptic_gym.sim.params.DEVICES`), with the scenario's
    own computation delay or ``computation_delay`` [s].

    Raises:
        ValueError: on an unknown scenario or device name, or a negative or non-finite delay.
    """
    checks.choice("device", device, DEVICES)
    checks.choice("scenario", scenario, SCENARIO_CHOICES)
    if scenario == "randomized":
        sampler: Sampler = RandomizedWallSampler(split, device=DEVICES[device])
    else:
        preset = dataclasses.replace(make_scenario(scenario), device=DEVICES[device])
        sampler = FixedSampler(preset, randomize_hand=randomize_hand, split=split)
    if computation_delay is not None:
        checks.nonnegative("computation_delay", computation_delay, "s")
        sampler = DelayedSampler(sampler, computation_delay)
    return sampler


@dataclass(frozen=True)
class EnvConfig:
    """Every option of the contact task's envs, validated here once for both (the arguments
    of :class:`~haptic_gym.envs.haptic_env.HapticEnv` and of the vector env, which take
    exactly these fields), with the rules of :mod:`haptic_gym.checks` the loop below applies
    to the same values. Each field says its default, unit and meaning
    (:func:`haptic_gym.tasks.options.options_table` prints them; the environments page
    shows the table).

    Raises:
        ValueError: naming the first argument that is out of its range or unknown.
    """

    scenario: str = option("wall-contact", doc="the preset (`wall-contact`, `active-wall`, "
                           "`resetting`, `active-display`) or `randomized`, the training mix")
    split: str = option("train", doc="the hand split (`train`, `validation`, `test`) of the "
                        "randomised mix, and of the presets' hands with `randomize_hand`")
    randomize_hand: bool = option(False, doc="a preset draws a hand and device each episode")
    pc: str = option("none", doc="the baseline PC run inside the loop, the agent's damping "
                     "added to it: `none`, `zero`, `model`, `model-free`, `coupling`, "
                     "`pc-limited` (the zero PC with its damping capped at F_max dT / q), the "
                     "successors `energy-bounding`, `energy-tank`, `virtual-coupling`, `pspm` "
                     "(`python -m haptic_gym` lists them, `haptic_gym.sim.passivity`)")
    weights: RewardWeights = option(default_factory=RewardWeights, doc="the reward's weights "
                                    "(`RewardWeights` or a dict of its fields)")
    privileged: bool = option(False, doc="append the model-based reference and its deficit to "
                              "each frame")
    informed: bool = option(False, doc="append the episode's physical parameters after the "
                            "frames (not a blind controller's observation: the score protocol "
                            "refuses it)")
    history: int = option(1, doc="observation frames stacked, the latest first")
    alpha_max: float = option(DEFAULT_ALPHA_MAX, unit="N s/m",
                              doc="the upper end of the action's damping")
    device: str = option("phantom", doc="the device preset: `phantom`, the flexible PHANToM; "
                         "`rigid`, the same 70 g, encoder and saturation without the internal "
                         "mode (the control case)")
    observer: str = option("commanded", doc="the port the PO watches: `commanded`, the "
                           "paper's, integrates the network's output f_1 = f_2 + f_PC before "
                           "saturation; `delivered`, the saturated force, against references "
                           "of the VE as rendered")
    action_repeat: int = option(1, unit="servo ticks", doc="the ticks each action is held for "
                                "(the decision period); the reward sums them")
    action_type: str = option("damping", doc="what an action is: `damping` (a series PC's "
                              "damping), `force` (a PC force in units of F_max), `newtons`")
    task_version: int = option(0, doc="the task's version, the id's suffix: `0`, the "
                               "original reward (the law's own observer, unbounded terms) and "
                               "the 5 cm / 5 m/s runaway rule; `1`, every term read at the "
                               "physical port and saturated at its full scale, and failure "
                               "when the port has generated more energy than the hand and the "
                               "VE can store")
    computation_delay: float | None = option(None, unit="s", doc="the loop's computation delay "
                                             "tau, any value >= 0, fractions of a sample exact "
                                             "under the zero-order hold (`None`: the "
                                             "scenario's own, one sample on the PHANToM)")

    def __post_init__(self) -> None:
        checks.choice("observer", self.observer, OBSERVER_PORTS)
        checks.choice("action_type", self.action_type, ACTION_TYPES)
        object.__setattr__(self, "task_version", check_version(self.task_version))
        law(self.pc)  # raises ValueError naming the registered laws
        checks.choice("scenario", self.scenario, SCENARIO_CHOICES)
        check_split(self.split)
        checks.choice("device", self.device, DEVICES)
        checks.whole("history", self.history, 1)
        for flag in ("privileged", "informed", "randomize_hand"):
            if not isinstance(getattr(self, flag), (bool, np.bool_)):
                raise ValueError(f"{flag} must be True or False, got {getattr(self, flag)!r}")
        checks.whole("action_repeat", self.action_repeat, 1)
        checks.positive("alpha_max", self.alpha_max, "N s/m")
        if self.computation_delay is not None:
            checks.nonnegative("computation_delay", self.computation_delay, "s")
            object.__setattr__(self, "computation_delay", float(self.computation_delay))
        weights: Any = self.weights
        if isinstance(weights, dict):
            weights = RewardWeights(**weights)
        elif weights is None:
            weights = RewardWeights()
        if not isinstance(weights, RewardWeights):
            raise ValueError(f"weights must be RewardWeights or a dict, got {weights!r}")
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "alpha_max", float(self.alpha_max))
        object.__setattr__(self, "action_repeat", int(self.action_repeat))

    @property
    def features(self) -> tuple[tuple[str, str, str], ...]:
        """The features of one observation frame: (name, unit, transform)."""
        return FEATURES + (PRIVILEGED_FEATURES if self.privileged else ())

    @property
    def feature_names(self) -> tuple[str, ...]:
        """The names of one frame's features."""
        return tuple(name for name, _, _ in self.features)

    @property
    def frame_dim(self) -> int:
        """Features per frame."""
        return len(self.features)

    @property
    def informed_dim(self) -> int:
        """Informed features after the frames (0 unless ``informed``)."""
        return len(INFORMED_FEATURES) if self.informed else 0

    @property
    def observation_names(self) -> tuple[str, ...]:
        """The name of every observation entry: each frame's features (``name[t]``, ``t``
        frames back), then the informed features."""
        return (tuple(f"{name}[{t}]" for t in range(self.history) for name in self.feature_names)
                + tuple(name for name, _, _ in INFORMED_FEATURES[:self.informed_dim]))

    @property
    def observation_space(self) -> spaces.Box:
        """``Box(-OBS_BOUND, OBS_BOUND, (history * frame_dim + informed_dim,), float32)``."""
        return spaces.Box(-OBS_BOUND, OBS_BOUND,
                          (self.history * self.frame_dim + self.informed_dim,), np.float32)

    @property
    def action_space(self) -> spaces.Box:
        """``Box(-1, 1, (1,), float32)``; ``Box(-inf, inf, (1,), float64)`` for
        ``action_type="newtons"`` (a force in newtons, passed to the loop unclipped)."""
        if self.action_type == "newtons":
            return spaces.Box(-np.inf, np.inf, (1,), np.float64)
        return spaces.Box(-1.0, 1.0, (1,), np.float32)

    @property
    def clips_actions(self) -> bool:
        """Whether actions are clipped to [-1, 1] (every action type but ``"newtons"``)."""
        return self.action_type != "newtons"

    def sampler(self) -> Sampler:
        """The episode sampler of this configuration (:func:`make_sampler`)."""
        return make_sampler(self.scenario, self.split, self.randomize_hand, self.device,
                            self.computation_delay)
