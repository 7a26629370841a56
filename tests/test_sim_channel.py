"""The teleoperator's channel: its schedule of held packets against its definition, the wave
variables' power identity, the ideal wave channel's energy balance at constant delay, and the
two-port TDPA observer held at or above zero by its controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_gym.sim.channel import (
    ChannelParams,
    arrival_schedule,
    port_energy_step,
    tdpa_output_force,
    wave_master,
    wave_power,
    wave_slave,
)

DT = 5e-4


def _held_by_definition(channel: ChannelParams, steps: int, seed: int) -> list[int]:
    """The held packet per sample written from the definition, one packet at a time, with the
    draws in the documented order."""
    rng = np.random.default_rng(seed)
    jitter = (rng.integers(0, channel.jitter_steps + 1, steps) if channel.jitter_steps
              else [0] * steps)
    lost = (rng.random(steps) < channel.loss_rate if channel.loss_rate else [False] * steps)
    held = []
    for n in range(steps):
        arrived = [k for k in range(steps)
                   if not lost[k] and k + channel.delay_steps + jitter[k] <= n]
        held.append(max(arrived) if arrived else -1)
    return held


def test_an_ideal_channel_holds_each_packet_at_once_and_a_delay_shifts_it() -> None:
    assert ChannelParams().ideal
    assert list(arrival_schedule(ChannelParams(), 6)) == [0, 1, 2, 3, 4, 5]
    assert list(arrival_schedule(ChannelParams(delay_steps=2), 6)) == [-1, -1, 0, 1, 2, 3]


@pytest.mark.parametrize("channel", [ChannelParams(3, 4, 0.0), ChannelParams(1, 0, 0.3),
                                     ChannelParams(2, 5, 0.25)])
def test_the_schedule_is_its_definition_and_never_goes_back(channel: ChannelParams) -> None:
    steps = 120
    held = arrival_schedule(channel, steps, np.random.default_rng(7))
    assert list(held) == _held_by_definition(channel, steps, 7)
    assert np.all(np.diff(held) >= 0)  # a late packet older than the held one is ignored
    n = np.arange(steps)
    arrived = held >= 0
    assert np.all(held[arrived] <= (n - channel.delay_steps)[arrived])
    assert np.all(held[n < channel.delay_steps] == -1)
    if channel.loss_rate == 0.0:  # every packet arrives within the jitter's bound
        late = n >= channel.delay_steps + channel.jitter_steps
        assert np.all(held[late] >= (n - channel.delay_steps - channel.jitter_steps)[late])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"delay_steps": -1}, "delay_steps must be a whole number >= 0"),
    ({"delay_steps": 1.5}, "delay_steps must be a whole number >= 0"),
    ({"jitter_steps": -2}, "jitter_steps must be a whole number >= 0"),
    ({"loss_rate": 1.0}, "loss_rate must be a probability in [0, 1)"),
    ({"loss_rate": -0.1}, "loss_rate must be a probability in [0, 1)"),
    ({"loss_rate": float("nan")}, "loss_rate must be a probability in [0, 1)"),
    ({"loss_rate": True}, "loss_rate must be a probability in [0, 1)"),
])
def test_a_bad_channel_is_refused_by_name(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace(")", r"\)")):
        ChannelParams(**kwargs)


def test_a_random_channel_needs_a_generator_and_a_whole_length() -> None:
    with pytest.raises(ValueError, match="needs a generator"):
        arrival_schedule(ChannelParams(jitter_steps=1), 10)
    with pytest.raises(ValueError, match="num_steps must be a whole number"):
        arrival_schedule(ChannelParams(), -1)


finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(velocity=finite, force=finite, received=finite,
       impedance=st.floats(1e-2, 1e3, allow_nan=False))
def test_the_waves_carry_the_ports_power(velocity, force, received, impedance) -> None:
    reflected, sent = wave_master(velocity, received, impedance)
    assert reflected * velocity == pytest.approx(wave_power(sent, received), rel=1e-9,
                                                 abs=1e-9)
    commanded, back = wave_slave(force, received, impedance)
    assert force * commanded == pytest.approx(wave_power(received, back), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("delay_steps", [1, 7, 40])
def test_the_ideal_wave_channel_stores_what_it_is_given_and_generates_nothing(
        delay_steps: int) -> None:
    """A master moved at random against a passive slave side (a spring-damper wall on the
    slave's commanded velocity), through a constant delay: the energy that went into the
    channel at the master minus what came out at the slave is, to rounding, the energy of
    the waves in flight, ``dT / 2 sum(u_m^2 + w_s^2)`` over the last ``delay`` samples."""
    rng = np.random.default_rng(delay_steps)
    steps, impedance, stiffness, damping = 2000, 20.0, 3000.0, 5.0
    velocities = rng.normal(0.0, 0.05, steps)
    u_sent, w_sent = np.zeros(steps), np.zeros(steps)
    slave_position, into_channel, out_of_channel = 0.0, 0.0, 0.0
    for k in range(steps):
        w_received = w_sent[k - delay_steps] if k >= delay_steps else 0.0
        master_force, u_sent[k] = wave_master(velocities[k], w_received, impedance)
        into_channel += DT * master_force * velocities[k]
        u_received = u_sent[k - delay_steps] if k >= delay_steps else 0.0
        # The slave's wall on the velocity the channel commands, implicit (backward Euler,
        # passive): F = K (x + dT v) + B v with v = (sqrt(2 b) u - F) / b, solved for F.
        root = math.sqrt(2.0 * impedance)
        gain = stiffness * DT + damping
        force = ((stiffness * slave_position * impedance + gain * root * u_received)
                 / (impedance + gain))
        commanded, w_sent[k] = wave_slave(force, u_received, impedance)
        assert force == pytest.approx(stiffness * (slave_position + DT * commanded)
                                      + damping * commanded, rel=1e-9, abs=1e-12)
        slave_position += DT * commanded
        out_of_channel += DT * force * commanded
    in_flight = 0.5 * DT * float(np.sum(u_sent[-delay_steps:] ** 2 + w_sent[-delay_steps:] ** 2))
    assert into_channel - out_of_channel == pytest.approx(in_flight, rel=1e-9, abs=1e-15)
    assert in_flight > 0.0


def test_a_port_s_energy_splits_into_what_came_in_and_what_went_out() -> None:
    rng = np.random.default_rng(3)
    forces, velocities = rng.normal(size=500), rng.normal(size=500)
    energy_in = energy_out = 0.0
    for f, v in zip(forces, velocities, strict=True):
        energy_in, energy_out = port_energy_step(energy_in, energy_out, f, v, DT)
    power = forces * velocities
    assert energy_in == pytest.approx(DT * power[power > 0].sum(), rel=1e-12)
    assert energy_out == pytest.approx(-DT * power[power < 0].sum(), rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(samples=st.lists(st.tuples(finite, finite, st.floats(0.0, 1e-2, allow_nan=False)),
                        min_size=1, max_size=60))
def test_the_tdpa_controller_keeps_the_two_port_observer_at_or_above_zero(samples) -> None:
    """Any forces and velocities at an output port, and any non-decreasing energy received
    from the other side: after the controller, ``W = E_in,remote - E_out >= 0`` at every
    sample, and a sample that takes energy in passes untouched."""
    received, energy_in, energy_out = 0.0, 0.0, 0.0
    for force, velocity, arrived in samples:
        received += arrived
        allowed = tdpa_output_force(force, velocity, received, energy_out, DT)
        if force * velocity >= 0.0:
            assert allowed == force
        energy_in, energy_out = port_energy_step(energy_in, energy_out, allowed, velocity, DT)
        assert received - energy_out >= -1e-12 * max(1.0, received)
