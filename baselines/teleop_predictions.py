"""What the teleoperation literature leads one to expect of the two-port model, written down
before the sweep that checks it (:mod:`baselines.teleop`) was run.

Each prediction is qualitative, a direction taken from its source, not a number read off our
model: a check of direction, not a quantitative validation (the sources ran other hardware, other
gains and other channels). The thresholds are fixed here, with the reason for each, and are not
tuned to the outcome.
"""

from __future__ import annotations

from dataclasses import dataclass

# The settled threshold is the teleoperation task's (the v3 card reads it too).
from haptic_gym.tasks.teleop.task import SETTLED_OSCILLATION

__all__ = ["JITTER_CHANNELS", "JITTER_SEEDS", "PASSIVE_DEFICIT", "SETTLED_OSCILLATION",
           "SWEEP_DELAYS", "TELEOP_PREDICTIONS", "Prediction"]

#: The one-way constant delays of the sweep [servo samples at 2 kHz]: no delay to 40 ms.
SWEEP_DELAYS = (0, 5, 10, 20, 40, 80)
#: The channels with jitter and loss of the sweep, per direction:
#: ``(delay_steps, jitter_steps, loss_rate)``, each run on :data:`JITTER_SEEDS` schedules.
JITTER_CHANNELS = ((20, 20, 0.05), (40, 40, 0.1))
#: The schedules each jittery channel is drawn with (generator seeds).
JITTER_SEEDS = (0, 1, 2, 3, 4)
#: The network is passive on an episode when its largest deficit ``max(0, -E_net)`` is at most
#: this [J]: rounding, ten orders below the 7 mJ energy unit of the task.
PASSIVE_DEFICIT = 1e-9


@dataclass(frozen=True)
class Prediction:
    """One expectation of the sweep.

    Attributes:
        key: its label (T1, ...).
        statement: what is expected, in terms of the sweep's metrics.
        source: where the direction comes from.
    """

    key: str
    statement: str
    source: str


TELEOP_PREDICTIONS = (
    Prediction(
        "T1",
        "Without a stabiliser, the position-force teleoperator on the stiff wall does not "
        "settle the contact at the sweep's largest delay, and its network's largest deficit "
        "there is above the one without delay: direct force reflection over a delayed channel "
        "goes unstable above some delay.",
        "Anderson & Spong, IEEE TAC 34(5), 1989: a delayed force-reflecting teleoperator is not "
        "passive and goes unstable in contact"),
    Prediction(
        "T2",
        "The wave-variable channel keeps the network passive at every constant delay of the "
        "sweep, and its position drift after the return grows from the smallest delay to the "
        "largest.",
        "Niemeyer & Slotine, IEEE J. Oceanic Eng. 16(1), 1991: the wave transformation makes a "
        "constant delay passive; velocity is sent, so position drifts"),
    Prediction(
        "T3",
        "The time-domain passivity network keeps the network passive on every channel of the "
        "sweep, jitter and loss included, in both architectures, with no run-away; its "
        "corrections are impulsive: at the fixed id's channel their crest factor (largest over "
        "RMS, over the samples where it acts) is above that of a constant damping's.",
        "Ryu, Artigas & Preusche, Mechatronics 20(7), 2010, and Artigas, Ryu, Preusche & "
        "Hirzinger, IROS 2011: passivity under time-varying delay and loss, by dissipating at "
        "each port what leaves beyond what came in; the seed paper: a zero-threshold PC acts "
        "in impulses"),
    Prediction(
        "T4",
        "The two-port TDPA exchanging net port energies loses the guarantee over a delayed "
        "channel: its network's deficit is above zero somewhere in the sweep, where the "
        "time-domain passivity network's is zero everywhere.",
        "Ryu, Artigas & Preusche 2010: a delayed or held net energy is not monotone, so an "
        "observer built on it can over-state what the other side took in; splitting the flows "
        "and sending the input energy, non-decreasing, restores the bound"),
)
