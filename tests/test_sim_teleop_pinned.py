"""The two-port model's laws pinned by closed forms and exact identities, each written from
the equations it names (not from the code): a model that passes these cannot have its
packets a sample off, a coupling reading the wrong velocity, the wave impedance inverted, an
actuator unsaturated or the output PC's clamp turned round."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from haptic_gym.sim import teleop
from haptic_gym.sim.channel import ChannelParams, tdpa_output_force
from haptic_gym.sim.params import PHANTOM, HandParams
from haptic_gym.sim.teleop import RECORD_FIELDS, SLAVE_PHANTOM, RemoteWall, TeleopGains

DT = 5e-4
FIELD = {name: i for i, name in enumerate(RECORD_FIELDS)}
#: Ideal encoders on both sides: the controllers then read the positions the records hold.
IDEAL_MASTER = dataclasses.replace(PHANTOM, encoder_resolution=0.0)
IDEAL_SLAVE = dataclasses.replace(SLAVE_PHANTOM, encoder_resolution=0.0)


def _episode(*, architecture="position-force", stabiliser="none", delay=0, master=PHANTOM,
             slave=SLAVE_PHANTOM, wall=None, steps=1500, speed=-0.28, start=0.004,
             gains=None, damping=(0.0, 0.0)):
    """One episode at a constant delay each way; the records ``(steps, fields)``."""
    hand = HandParams()
    batch = teleop.teleop_batch(1, steps, master, hand, DT)
    channel = ChannelParams(delay, 0, 0.0)
    teleop.start(batch, 0, architecture=architecture, stabiliser=stabiliser,
                 gains=gains or TeleopGains(), master=master, hand=hand, slave=slave,
                 wall=wall or RemoteWall(), forward_channel=channel, backward_channel=channel,
                 intent_velocity=np.full(steps, speed), start_position=start, servo_dt=DT,
                 rng=np.random.default_rng(0))
    return batch.run(np.array([damping], dtype=float), steps)[0]


@pytest.mark.parametrize("delay", [0, 7, 40])
def test_position_force_reflects_the_contact_force_of_one_plus_d_samples_before(delay):
    """``f_m(k) = sat(F_e(k - 1 - d))``: the slave's sensed contact force, sent at its sample,
    read by the master ``1 + d`` samples later (the exchange between the loops and the
    channel's delay), saturated at the master's actuator limit; nothing before it arrives."""
    master = dataclasses.replace(PHANTOM, max_force=3.0)  # below the contact force reached
    records = _episode(delay=delay, master=master)
    contact, force = records[:, FIELD["contact_force"]], records[:, FIELD["master_force"]]
    lag = 1 + delay
    assert np.abs(contact).max() > 2 * master.max_force  # the wall pushes past the limit
    np.testing.assert_array_equal(force[lag:], np.clip(contact[:-lag], -3.0, 3.0))
    assert not force[:lag].any()
    assert np.abs(force).max() == master.max_force  # saturated, and never beyond


def test_the_master_s_force_never_exceeds_its_actuator_limit_against_a_stiff_wall():
    for architecture in teleop.ARCHITECTURES:
        for stabiliser in ("none", "wave", "tdpa", "tdpn"):
            records = _episode(architecture=architecture, stabiliser=stabiliser, delay=20,
                               wall=RemoteWall(stiffness=20_000.0), steps=2000)
            assert np.abs(records[:, FIELD["master_force"]]).max() <= PHANTOM.max_force
            assert np.abs(records[:, FIELD["slave_force"]]).max() <= SLAVE_PHANTOM.max_force


@pytest.mark.parametrize("delay", [0, 12])
def test_position_position_couples_each_side_to_the_other_s_delayed_state(delay):
    """On ideal encoders, with v the backward difference of the readings:
    ``f_m(k) = K_p,m (x_s(k-1-d) - x_m(k)) + K_d,m (v_s(k-1-d) - v_m(k))`` and
    ``f_s(k) = K_p (x_m(k-1-d) - x_s(k)) + K_d (v_m(k-1-d) - v_s(k))``, each saturated at
    its actuator's limit."""
    gains = TeleopGains(slave_stiffness=600.0, slave_damping=3.0, master_stiffness=500.0,
                        master_damping=2.0)
    records = _episode(architecture="position-position", delay=delay, master=IDEAL_MASTER,
                       slave=IDEAL_SLAVE, wall=RemoteWall(stiffness=300.0), gains=gains)
    xm, xs = records[:, FIELD["master_position"]], records[:, FIELD["slave_position"]]
    vm, vs = np.diff(xm, prepend=xm[0]) / DT, np.diff(xs, prepend=xs[0]) / DT
    np.testing.assert_allclose(vm[1:], records[1:, FIELD["master_velocity"]], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(vs[1:], records[1:, FIELD["slave_velocity"]], rtol=1e-9,
                               atol=1e-12)
    vm, vs = records[:, FIELD["master_velocity"]], records[:, FIELD["slave_velocity"]]
    lag = 1 + delay
    expected_m = (gains.master_stiffness * (xs[:-lag] - xm[lag:])
                  + gains.master_damping * (vs[:-lag] - vm[lag:]))
    expected_s = (gains.slave_stiffness * (xm[:-lag] - xs[lag:])
                  + gains.slave_damping * (vm[:-lag] - vs[lag:]))
    unsaturated = np.abs(expected_m) < PHANTOM.max_force
    assert unsaturated.sum() > 200 and (~unsaturated).any()  # both regimes are met
    assert np.abs(vs).max() > 0.01 and np.abs(vm).max() > 0.01  # both sides move
    np.testing.assert_allclose(records[lag:, FIELD["master_force"]],
                               np.clip(expected_m, -PHANTOM.max_force, PHANTOM.max_force),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(records[lag:, FIELD["slave_force"]],
                               np.clip(expected_s, -SLAVE_PHANTOM.max_force,
                                       SLAVE_PHANTOM.max_force), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("delay", [5, 30])
def test_the_wave_channel_s_master_force_is_minus_b_v_until_the_first_wave_returns(delay):
    """Until a wave the master sent has come back (``2 + 2 d`` samples: out, and back), the
    received wave is zero and ``F_m = b v_m - sqrt(2 b) w = b v_m``: the master feels the
    channel's impedance alone, ``f_m = -b v_m``. Then the returning waves change it."""
    gains = TeleopGains(wave_impedance=7.0)
    records = _episode(stabiliser="wave", delay=delay, master=IDEAL_MASTER, start=0.03,
                       gains=gains)
    vm, force = records[:, FIELD["master_velocity"]], records[:, FIELD["master_force"]]
    window = 2 + 2 * delay
    assert np.count_nonzero(vm[:window]) > window // 2  # the master moves in the window
    np.testing.assert_allclose(force[:window], -gains.wave_impedance * vm[:window],
                               rtol=1e-12, atol=1e-15)
    after = force[window:window + 50] + gains.wave_impedance * vm[window:window + 50]
    assert np.abs(after).max() > 1e-6  # the slave's waves arrive


def test_the_output_pc_gives_out_exactly_what_came_in_on_hand_worked_numbers():
    """``tdpa_output_force`` (Ryu, Artigas & Preusche 2010): at an output port (``F v < 0``)
    whose sample would take ``E_out`` past ``E_in,remote``, the force becomes
    ``-max(W, 0) / (dT v)``, ``W = E_in,remote - E_out``."""
    dt, velocity = 5e-4, 0.1
    # 2 N against 0.1 m/s would give out 1e-4 J; 5e-5 J remain of what came in.
    allowed = tdpa_output_force(-2.0, velocity, 1.05e-3, 1.0e-3, dt)
    assert allowed == pytest.approx(-1.0, rel=1e-12)
    assert 1.0e-3 - dt * allowed * velocity == pytest.approx(1.05e-3, rel=1e-12)  # lands on it
    # More given out than came in (W < 0): the port gives nothing more, and never takes
    # energy from the channel's side to make up for it.
    assert tdpa_output_force(-2.0, velocity, 0.9e-3, 1.0e-3, dt) == 0.0
    # Within what came in, an input port, and no motion: the force passes as it is.
    assert tdpa_output_force(-2.0, velocity, 2.0e-3, 1.0e-3, dt) == -2.0
    assert tdpa_output_force(2.0, velocity, 0.0, 1.0e-3, dt) == 2.0
    assert tdpa_output_force(-2.0, 0.0, 0.0, 1.0e-3, dt) == -2.0


def test_tdpn_leaves_its_observer_at_zero_wherever_it_cut_an_unsaturated_force():
    """In a whole episode (delay 40 each way, the stiff wall): wherever TDPN changed a port's
    force (its correction is not the agent's, none here) and the result was not saturated,
    the port's observer sits on its threshold, ``W = 0`` to rounding."""
    records = _episode(stabiliser="tdpn", delay=40, steps=3000, start=0.02)
    cut = 0
    for port, correction, force, limit in (
            ("master_observer", "master_correction", "master_force", PHANTOM.max_force),
            ("slave_observer", "slave_correction", "slave_force", SLAVE_PHANTOM.max_force)):
        acted = (records[:, FIELD[correction]] != 0.0) & (np.abs(records[:, FIELD[force]])
                                                           < limit)
        cut += int(acted.sum())
        np.testing.assert_allclose(records[acted, FIELD[port]], 0.0, atol=1e-15)
    assert cut > 20


def test_the_slave_senses_the_kelvin_voigt_contact_force_of_its_true_state():
    """``F_e = K (x_w - x_s) - B x_s'`` inside the wall (``x_s < x_w``), 0 outside, read at each
    sample from the slave's true position and velocity (a damped wall, so the damper's sign
    shows)."""
    wall = RemoteWall(stiffness=4000.0, damping=3.0)
    hand = HandParams()
    steps = 800
    batch = teleop.teleop_batch(1, steps, PHANTOM, hand, DT)
    channel = ChannelParams(10, 0, 0.0)
    teleop.start(batch, 0, architecture="position-force", stabiliser="none",
                 gains=TeleopGains(), master=PHANTOM, hand=hand, slave=SLAVE_PHANTOM,
                 wall=wall, forward_channel=channel, backward_channel=channel,
                 intent_velocity=np.full(steps, -0.28), start_position=0.004, servo_dt=DT,
                 rng=np.random.default_rng(0))
    inside = 0
    for _ in range(steps):
        x, v = batch.slave[0, 0], batch.slave[0, 1]
        record = batch.run(np.zeros((1, 2)), 1)[0, 0]
        expected = wall.stiffness * (wall.wall_position - x) - wall.damping * v \
            if x < wall.wall_position else 0.0
        inside += x < wall.wall_position and abs(v) > 1e-3
        assert record[FIELD["contact_force"]] == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert inside > 20  # in the wall and moving: the damper's term is tested


@pytest.mark.parametrize("rate", [False, True, "0.1", None, float("nan"), 1.0, -0.1])
def test_a_loss_rate_that_is_not_a_probability_is_refused_by_name(rate):
    with pytest.raises(ValueError, match="loss_rate"):
        ChannelParams(0, 0, rate)


def test_a_stabilisers_code_is_its_place_in_the_registry() -> None:
    from haptic_gym.sim.teleop import STABILISERS, stabiliser_code

    assert [stabiliser_code(name) for name in STABILISERS] == list(range(len(STABILISERS)))
    with pytest.raises(ValueError, match="unknown stabiliser 'tdpz'"):
        stabiliser_code("tdpz")


def test_the_teleoperation_reward_table_and_the_compiled_terms_are_one_list() -> None:
    from haptic_gym.tasks.teleop.task import TELEOP_REWARD_TABLE, tick_terms

    record = np.zeros(len(RECORD_FIELDS))
    record[RECORD_FIELDS.index("network_energy")] = -2.0  # a deficit of 2 J
    record[RECORD_FIELDS.index("master_correction")] = 3.0
    terms, deficit = tick_terms(record, 0.5, 0.5, 2.0)
    assert len(terms) == len(TELEOP_REWARD_TABLE)
    assert deficit == 2.0
    assert terms[0] == (2.0 - 0.5) / 0.5 and terms[1] == 3.0 / 2.0
