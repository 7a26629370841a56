"""The communication channel of a bilateral teleoperator, and the energy it carries.

The first part of the two-port (teleoperation) model: a master device and a remote slave joined
by a channel with delay. This module holds the channel and the energy bookkeeping of its two
classical stabilisers; the plants at its two ends are the one-port model's
(:mod:`haptic_gym.sim.plant`).

**Channel, one direction at a time, sampled at the servo period.** Each servo sample ``k`` the
sender puts one packet on the channel. Packet ``k`` arrives at sample
``a_k = k + n_d + j_k`` (``n_d`` the constant delay in samples, ``j_k`` its jitter) unless it is
lost; at sample ``n`` the receiver holds the newest packet that has arrived,
``max{k : a_k <= n, k not lost}``, and before any has arrived the initial value. A late packet
older than the one held is therefore ignored, and a lost one leaves the last value held: the
receiver of a sampled teleoperator holds its last value (zero-order hold), which is what
Ryu, Artigas and Preusche's time-varying-delay scheme assumes of its channel (Mechatronics
20(7), 2010). The jitter model is a documented choice of this benchmark: ``j_k`` is drawn
independently per packet, uniformly among the whole samples ``0 .. jitter_steps``; losses are
independent per packet with probability ``loss_rate`` (:class:`ChannelParams`). The schedule
of an episode is drawn once from a generator (:func:`arrival_schedule`), so the compiled loop
reads, not draws.

**Wave variables** (Anderson & Spong, IEEE TAC 34(5), 1989; Niemeyer & Slotine, IEEE J.
Oceanic Eng. 16(1), 1991): with wave impedance ``b > 0`` a port's force ``F`` and velocity
``v`` become ``u = (b v + F) / sqrt(2 b)`` and ``w = (b v - F) / sqrt(2 b)``, and its power is
``F v = (u^2 - w^2) / 2``. The master sends ``u``, the slave sends ``w``; through a constant
delay the channel then stores the energy of the waves in flight and generates none
(:func:`wave_master`, :func:`wave_slave`).

**Time-domain passivity of the two-port** (Ryu, Kwon & Hannaford, IEEE T-RA 20(2), 2004;
the time-domain passivity network of Artigas, Ryu, Preusche and colleagues): each port's power
``P(k) = F(k) v(k)`` (positive into the network) is split into the energy that entered,
``E_in(k) = E_in(k-1) + dT max(P, 0)``, and the energy that left,
``E_out(k) = E_out(k-1) + dT max(-P, 0)`` (:func:`port_energy_step`). Each side sends its
``E_in`` over the channel (a non-decreasing number, so a held or late value only
under-states it); the observer at the other port is ``W(k) = E_in,remote(k - delay) -
E_out(k)``, and the passivity controller there keeps it at or above zero by dissipating what
would leave beyond it (:func:`tdpa_output_force`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from haptic_gym import checks

__all__ = [
    "ChannelParams",
    "arrival_schedule",
    "port_energy_step",
    "tdpa_output_force",
    "wave_master",
    "wave_power",
    "wave_slave",
]


@dataclass(frozen=True)
class ChannelParams:
    """One direction of the channel, in servo samples.

    Attributes:
        delay_steps: the constant delay ``n_d`` [samples], >= 0.
        jitter_steps: the largest extra delay of a packet [samples], >= 0; each packet's is
            uniform among ``0 .. jitter_steps`` (0: a constant delay).
        loss_rate: the probability that a packet is lost, in ``[0, 1)``.

    Raises:
        ValueError: naming the field that is negative, fractional or, for ``loss_rate``, not
            in ``[0, 1)``.
    """

    delay_steps: int = 0
    jitter_steps: int = 0
    loss_rate: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "delay_steps", checks.whole("delay_steps", self.delay_steps, 0))
        object.__setattr__(self, "jitter_steps",
                           checks.whole("jitter_steps", self.jitter_steps, 0))
        rate = self.loss_rate
        if isinstance(rate, bool) or not isinstance(rate, (int, float, np.floating)) \
                or not (math.isfinite(rate) and 0.0 <= rate < 1.0):
            raise ValueError(f"loss_rate must be a probability in [0, 1), got {rate!r}")

    @property
    def ideal(self) -> bool:
        """Whether the channel passes every packet at once (no delay, jitter or loss)."""
        return self.delay_steps == 0 and self.jitter_steps == 0 and self.loss_rate == 0.0


def arrival_schedule(channel: ChannelParams, num_steps: int,
                     rng: np.random.Generator | None = None) -> np.ndarray:
    """Which packet the receiver holds at each sample: ``(num_steps,)`` int64, the index ``k``
    of the packet held at sample ``n`` (``-1`` while none has arrived: the initial value).

    Packet ``k`` arrives at ``k + delay_steps + j_k`` unless lost (the module docstring); the
    receiver holds the newest one that has arrived. ``rng`` draws the jitter and the losses
    (needed when the channel has either), in this order: one ``rng.integers(0, jitter_steps +
    1)`` per packet (with jitter), then one ``rng.random()`` per packet, lost below
    ``loss_rate`` (with losses).

    Raises:
        ValueError: on a negative or fractional ``num_steps``, or a random channel without a
            generator.
    """
    steps = checks.whole("num_steps", num_steps, 0)
    if (channel.jitter_steps or channel.loss_rate) and rng is None:
        raise ValueError("a channel with jitter or loss needs a generator (rng=)")
    sent = np.arange(steps)
    jitter = (rng.integers(0, channel.jitter_steps + 1, steps) if channel.jitter_steps
              else np.zeros(steps, dtype=np.int64))
    kept = (rng.random(steps) >= channel.loss_rate if channel.loss_rate
            else np.ones(steps, dtype=bool))
    arrival = sent + channel.delay_steps + jitter
    newest = np.full(steps, -1, dtype=np.int64)
    arrives = kept & (arrival < steps)
    # The newest packet arriving at each sample, then the newest arrived by each sample.
    np.maximum.at(newest, arrival[arrives], sent[arrives])
    return np.maximum.accumulate(newest)


@numba.njit(cache=True)
def wave_power(u: float, w: float) -> float:
    """The power a port's waves carry into the channel, ``(u^2 - w^2) / 2`` [W]: ``F v`` of the
    port they encode."""
    return 0.5 * (u * u - w * w)


@numba.njit(cache=True)
def wave_master(velocity: float, received_w: float, impedance: float) -> tuple[float, float]:
    """The master's end of a wave channel (it gives a velocity, it is given a force):
    ``(F_m, u_m)``, the force reflected to the master [N] and the wave it sends.

    From ``u = (b v + F) / sqrt(2 b)`` and ``w = (b v - F) / sqrt(2 b)`` with ``v = v_m`` and
    ``w = w_m`` the received wave: ``F_m = b v_m - sqrt(2 b) w_m`` and
    ``u_m = sqrt(2 b) v_m - w_m``, so ``F_m v_m = (u_m^2 - w_m^2) / 2``.
    """
    root = math.sqrt(2.0 * impedance)
    return impedance * velocity - root * received_w, root * velocity - received_w


@numba.njit(cache=True)
def wave_slave(force: float, received_u: float, impedance: float) -> tuple[float, float]:
    """The slave's end of a wave channel (it gives a force, it is given a velocity):
    ``(v_sd, w_s)``, the velocity commanded to the slave [m/s] and the wave it sends.

    From the same definitions with ``u = u_s`` the received wave and ``F = F_s`` the force
    the slave's side returns: ``v_sd = (sqrt(2 b) u_s - F_s) / b`` and
    ``w_s = u_s - sqrt(2 / b) F_s``, so ``F_s v_sd = (u_s^2 - w_s^2) / 2``.
    """
    root = math.sqrt(2.0 * impedance)
    return (root * received_u - force) / impedance, received_u - 2.0 * force / root


@numba.njit(cache=True)
def port_energy_step(energy_in: float, energy_out: float, force: float, velocity: float,
                     servo_dt: float) -> tuple[float, float]:
    """One sample of a port's energy flows, split by direction (Ryu, Kwon & Hannaford 2004):
    ``E_in += dT max(F v, 0)``, ``E_out += dT max(-F v, 0)`` [J], ``F v`` positive into the
    network."""
    power = force * velocity
    if power > 0.0:
        return energy_in + servo_dt * power, energy_out
    return energy_in, energy_out - servo_dt * power


@numba.njit(cache=True)
def tdpa_output_force(force: float, velocity: float, received_in: float, energy_out: float,
                      servo_dt: float) -> float:
    """The force a two-port's passivity controller lets through at an output port, so that its
    observer ``W = E_in,remote - E_out`` stays at or above zero [N].

    With ``F v < 0`` the port gives energy out; if this sample's output would take
    ``E_out`` above what has come in from the other side, ``received_in``, the force is cut to
    the one that gives out exactly the remainder, ``F' = -max(W, 0) / (dT v)`` (a series PC
    with impedance causality, the force opposing nothing more than what the energy allows).
    A port taking energy in, or with no motion, is left as it is.
    """
    power = force * velocity
    if power >= 0.0 or energy_out - servo_dt * power <= received_in:
        return force  # energy in, no motion, or an output within what came in
    return -max(received_in - energy_out, 0.0) / (servo_dt * velocity)
