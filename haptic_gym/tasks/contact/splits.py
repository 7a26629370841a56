"""The hand splits and the episode samplers: which scenario each episode of an env runs.

The hands are split three ways (:data:`SPLITS`) on a checkerboard of the (log mass, log damping)
plane and bands of log stiffness (:func:`split_of`); :class:`FixedSampler` runs a preset,
optionally with a random hand of one split, and :class:`RandomizedWallSampler` draws the
training distribution's wall-contact episodes (:data:`RANDOMIZED_RANGES`) within one split.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from haptic_gym.sim.params import HAND_RANGES, PHANTOM, DeviceParams, HandParams
from haptic_gym.sim.virtual_env import SpringDamperWall
from haptic_gym.tasks.contact.scenarios import (
    DEVICE_RANGES,
    Scenario,
    log_uniform,
    make_scenario,
    randomize,
)

__all__ = [
    "RANDOMIZED_RANGES",
    "SPLITS",
    "SPLIT_CELLS",
    "STIFFNESS_BANDS",
    "VALIDATION_BANDS",
    "FixedSampler",
    "RandomizedWallSampler",
    "band_index",
    "check_split",
    "split_of",
]


class FixedSampler:
    """Always the same preset; optionally a random hand and device each episode, the hand drawn
    within ``split`` (the same checkerboard as the randomised mix, :func:`split_of`).

    Raises:
        ValueError: on a split not in :data:`SPLITS`.
    """

    def __init__(self, scenario: Scenario, randomize_hand: bool = False,
                 split: str = "train") -> None:
        self.scenario = scenario
        self.randomize_hand = randomize_hand
        self.split = check_split(split)

    def sample(self, rng: np.random.Generator) -> Scenario:
        """The scenario of the next episode (rejection-samples the hand into the split)."""
        if not self.randomize_hand:
            return self.scenario
        while True:
            scenario = randomize(self.scenario, rng)
            if split_of(scenario.hand) == self.split:
                return scenario


#: Ranges of the randomised wall-contact distribution (log-uniform unless stated).
RANDOMIZED_RANGES: dict[str, tuple[float, float]] = {
    "wall_stiffness": (2000.0, 8000.0),      # K [N/m]
    "wall_damping": (0.0, 2.0),              # B [N s/m], uniform
    "approach_speed": (0.1, 0.4),            # [m/s]
    "push_depth": (0.005, 0.015),            # intention behind the wall [m]
    **{f"hand_{k}": v for k, v in HAND_RANGES.items()},
    **DEVICE_RANGES,
}

#: The hand splits: ``train`` to learn on, ``validation`` (carved from the training
#: distribution) to select checkpoints and hyperparameters on, ``test`` (held out) touched only
#: by the final report.
SPLITS = ("train", "validation", "test")

#: Cells per axis of the (log hand mass, log hand damping) checkerboard that holds out ``test``.
SPLIT_CELLS = 4

#: Bands of log hand stiffness over the training cells.
STIFFNESS_BANDS = 8
#: The bands of :data:`STIFFNESS_BANDS` that are ``validation``: interior ones, each with
#: training bands on both sides, so that validation interpolates between training hands and
#: never asks for a grip stiffer or softer than any trained on (a policy's return on such hands
#: falls as training specialises it to the ones it meets; the README's learning section).
VALIDATION_BANDS = (2, 5)


def check_split(split: str) -> str:
    """``split`` if it is one of :data:`SPLITS`.

    Raises:
        ValueError: naming the split and the choices.
    """
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}; got {split!r}")
    return split


def band_index(key: str, value: float, cells: int) -> int:
    """Index of ``value`` among ``cells`` equal bands of ``log HAND_RANGES[key]``; values
    beyond the range belong to the nearest end band."""
    lo, hi = HAND_RANGES[key]
    u = (math.log(value) - math.log(lo)) / (math.log(hi) - math.log(lo))
    return min(cells - 1, max(0, int(u * cells)))


def split_of(hand: HandParams) -> str:
    """Which split a hand belongs to. The (log mass, log damping) plane is cut into a 4 x 4
    checkerboard: odd cells are ``test`` (held out, a region of hands never trained on). The
    even cells are the training distribution; there the log stiffness range is cut into 8
    bands, and two interior ones (:data:`VALIDATION_BANDS`, 2 and 5) are ``validation``,
    interleaved with ``train`` so that it samples the same hands' masses and dampings and lies
    between training stiffnesses. The three are disjoint by construction."""
    if (band_index("mass", hand.mass, SPLIT_CELLS)
            + band_index("damping", hand.damping, SPLIT_CELLS)) % 2:
        return "test"
    band = band_index("stiffness", hand.stiffness, STIFFNESS_BANDS)
    return "validation" if band in VALIDATION_BANDS else "train"


class RandomizedWallSampler:
    """The training distribution: wall-contact episodes over hands, devices, walls and approach
    motions (:data:`RANDOMIZED_RANGES`), restricted to one split of the hand checkerboard.
    ``device`` is the preset the device scale factors multiply (the PHANToM by default).

    Raises:
        ValueError: on a split not in :data:`SPLITS`.
    """

    def __init__(self, split: str = "train", device: DeviceParams = PHANTOM) -> None:
        self.split = check_split(split)
        self.device = device

    def sample(self, rng: np.random.Generator) -> Scenario:
        """The scenario of the next episode (rejection-samples the hand into the split)."""
        r = RANDOMIZED_RANGES

        def drawn(key: str) -> float:
            return log_uniform(rng, *r[key])

        base = make_scenario("wall-contact", approach_speed=drawn("approach_speed"),
                             push_depth=drawn("push_depth"))
        base = dataclasses.replace(base, device=self.device, ve=SpringDamperWall(
            stiffness=drawn("wall_stiffness"),
            damping=float(rng.uniform(*r["wall_damping"]))))
        while True:
            scenario = randomize(base, rng)
            if split_of(scenario.hand) == self.split:
                return scenario
