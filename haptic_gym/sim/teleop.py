"""The two-port model: a master device and a remote slave joined by a delayed channel.

The bilateral teleoperator of the benchmark's teleoperation task, exact in the sampled-data sense
of the one-port model (:mod:`haptic_gym.sim.plant`):

- **Master**: the calibrated flexible PHANToM held by the hand, stepped exactly with its
  stick-slip friction (:func:`haptic_gym.sim.friction.step_env`), the encoder on the actuator.
- **Slave**: a 1-DOF robot (a :class:`~haptic_gym.sim.params.DeviceParams` of one mass, no
  Coulomb friction) with its own mass, damping to ground, actuator limit and encoder; its preset
  is :data:`SLAVE_PHANTOM`.
- **Remote environment**: the stiff wall of the one-port task (a
  :class:`~haptic_gym.sim.virtual_env.SpringDamperWall`: ``x < x_w`` is inside) as a *physical*
  contact at the slave, integrated exactly within the period with its contact events located on
  a ``dT / 2^(CONTACT_LEVELS - 1)`` = ``dT / 2^23`` grid (:func:`slave_period`). A sampled
  wall at the slave would itself be an
  active one-port (the seed paper's subject), and the teleoperation stabilisers, which watch
  the ports of the network between the devices, would be judged on energy they do not see.
  The slave's force sensor reads the true contact force at each sample.
- **Actuators**: both forces reach their actuators one sample late (the calibrated delay of the
  one-port model) and saturate at their device's ``max_force``.
- **Channel**: one packet per sample in each direction (:mod:`haptic_gym.sim.channel`), each
  direction with its own :class:`~haptic_gym.sim.channel.ChannelParams`. A packet sent at
  sample ``k`` (after the sender has computed) is first readable at sample ``k + 1 + n_d +
  j_k``: the one sample of latency is the exchange between two servo loops, the channel's
  delay adds to it.

**Architectures** (``f_m``, ``f_s`` the forces on master and slave, ``_d`` a received value):

- ``position-force``: ``f_s = K_p (x_m,d - x_s) + K_d (v_m,d - v_s)``;
  ``f_m = F_e,d`` (the measured contact force reflected).
- ``position-position``: the slave as above, ``f_m = K_p,m (x_s,d - x_m) + K_d,m (v_s,d - v_m)``.

Velocities are backward differences of the encoder readings, ``v = (x(k) - x(k-1)) / dT``.

**Stabilisers** (:data:`STABILISERS`; equations and sources there): none, the wave-variable
channel, and the two forms of two-port TDPA. **Energy** is observed at the network's two ports
as the two-port TDPA papers define it (Ryu, Kwon & Hannaford 2004; Artigas, Ryu, Preusche et
al.): the power into the network at a port is ``P = -f v`` (``f`` the force the network puts on
its device, ``v`` the device's velocity), split into the energy that entered and left
(:func:`haptic_gym.sim.channel.port_energy_step`). The whole network between the two devices
(controllers, channel, stabilisers) is passive while ``E_net = sum dT (P_m + P_s) >= 0``.

An agent may add a damping at each port (``alpha_m``, ``alpha_s`` >= 0 [N s/m],
``f <- f - alpha v``), before the stabiliser; dissipative by construction.

Not modelled: gravity, the slave's Coulomb friction, the wall's friction and its release
adhesion beyond the Kelvin-Voigt damper, force-sensor noise and bandwidth, clock drift between
the two sites, and the operator's reaction to what is felt (the hand's intention is prescribed).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba
import numpy as np

from haptic_gym import checks
from haptic_gym.sim.channel import (
    ChannelParams,
    arrival_schedule,
    port_energy_step,
    tdpa_output_force,
    wave_master,
    wave_slave,
)
from haptic_gym.sim.friction import FRICTION_LEVELS, friction_tables, step_env
from haptic_gym.sim.params import RIGID_PHANTOM, DeviceParams, HandParams
from haptic_gym.sim.passivity import pc_zero_threshold
from haptic_gym.sim.plant import clip_symmetric, quantize, zoh_discretize

__all__ = [
    "ARCHITECTURES",
    "BACKWARD_DTYPE",
    "CONTACT_LEVELS",
    "FORWARD_DTYPE",
    "PACKET_BACKWARD",
    "PACKET_FORWARD",
    "PARAMS_DTYPE",
    "RECORD_FIELDS",
    "SLAVE_PHANTOM",
    "SLAVE_RANGES",
    "STABILISERS",
    "STATE_DTYPE",
    "RemoteWall",
    "Stabiliser",
    "TeleopBatch",
    "TeleopGains",
    "contact_tables",
    "slave_period",
    "stabiliser_code",
    "start",
    "teleop_batch",
    "teleop_ticks",
]

#: The slave preset: a second device of the master's kind taken rigid (its calibrated masses as
#: one, their dampings to ground summed, the PHANToM Premium 1.5 datasheet's 8.5 N and 0.03 mm
#: encoder), as in the two-PHANToM teleoperation testbeds of the literature (e.g. Hashemzadeh,
#: Hassanzadeh, Tavakoli & Alizadeh 2012, two PHANToMs over a delayed channel). No Coulomb
#: friction: the slave's contact integrator has none (say so when comparing with hardware).
SLAVE_PHANTOM = dataclasses.replace(RIGID_PHANTOM, coulomb_friction=0.0)

#: Ranges of the randomised slave, as factors on :data:`SLAVE_PHANTOM` (log-uniform): a benchmark
#: choice spanning a lighter and a heavier 1-DOF robot of the same class, not a measured spread.
SLAVE_RANGES: dict[str, tuple[float, float]] = {
    "mass_scale": (0.5, 2.0),
    "damping_scale": (0.5, 4.0),
}

#: Binary subdivision levels of the slave's contact events: the event is located within
#: ``dT / 2^(levels - 1)`` (the friction module's grid).
CONTACT_LEVELS = FRICTION_LEVELS
#: Contact events handled within one period before its rest is stepped without event checks
#: (a guard; a wall of 5000 N/m on the slave has a contact period of tens of milliseconds).
MAX_EVENTS_PER_PERIOD = 32

ARCHITECTURES = ("position-force", "position-position")


@dataclass(frozen=True)
class Stabiliser:
    """One two-port stabiliser: its name, its source and its equations; its code in the
    compiled tick is its place in :data:`STABILISERS` (:func:`stabiliser_code`), never typed.

    Attributes:
        name: the registry key.
        source: the publication it follows.
        equations: its equations, as the baselines page prints them.
        summary: one line for listings.
    """

    name: str
    source: str
    equations: str
    summary: str = ""


#: The two-port stabilisers, by name. Each row runs exactly the equations it prints.
STABILISERS: dict[str, Stabiliser] = {s.name: s for s in (
    Stabiliser("none", "-", "the architecture's forces as they are",
               "no stabiliser: the architecture's forces"),
    Stabiliser(
        "wave", "Anderson & Spong, IEEE TAC 34(5), 1989; Niemeyer & Slotine, IEEE J. "
        "Oceanic Eng. 16(1), 1991",
        "master: F_m = b v_m - sqrt(2b) w_d, sends u = sqrt(2b) v_m - w_d, f_m = -F_m; slave: "
        "v_sd = (sqrt(2b) u_d - F_s) / b, x_sd += dT v_sd, F_s = f_s = K_p (x_sd - x_s) + K_d "
        "(v_sd - v_s) (solved with v_sd in closed form), sends w = u_d - sqrt(2/b) F_s. The wave "
        "channel is its own velocity-force architecture: it runs the same under either "
        "architecture name",
        "wave-variable channel (Anderson & Spong 1989; Niemeyer & Slotine 1991)"),
    Stabiliser(
        "tdpa", "a two-port TDPA built of the seed paper's series PC at each port, on the "
        "two-port observer of the network's net energy W = E_m + E_s (after Ryu, Kwon & "
        "Hannaford, IEEE T-RA 20(2), 2004), its remote term received over the channel",
        "E_net,i += dT (-f_i v_i); each side sends E_net; at each port the seed paper's "
        "zero-threshold PC (Eqn. 3, pc_zero_threshold) on W_i = E_net,i + E_net,j,d with the "
        "port force -f_i and dx_i = v_i dT: if W_i - f_i dx_i < 0 and the port moved, "
        "f_i <- f_i + (W_i - f_i dx_i) / dx_i",
        "two-port TDPA on the net port energies (after Ryu, Kwon & Hannaford 2004)"),
    Stabiliser(
        "tdpn", "the time-domain passivity network for time-varying delay (Ryu, Artigas & "
        "Preusche, Mechatronics 20(7), 2010; Artigas, Ryu, Preusche & Hirzinger, IROS 2011)",
        "E_in,i += dT max(P_i, 0), E_out,i += dT max(-P_i, 0), P_i = -f_i v_i; each side sends "
        "E_in (non-decreasing, so a late or lost packet under-states it); W_i = E_in,j,d - "
        "E_out,i; an output that would take W_i below 0 is cut to f_i = max(W_i, 0) / (dT v_i) "
        "(haptic_gym.sim.channel.tdpa_output_force)",
        "time-domain passivity network, in/out energies (Ryu, Artigas & Preusche 2010)"),
)}


def stabiliser_code(name: str) -> int:
    """The code of the stabiliser ``name`` in the compiled tick: its place in
    :data:`STABILISERS`.

    Raises:
        ValueError: on an unknown name, naming the registered ones.
    """
    checks.choice("stabiliser", name, STABILISERS)
    return list(STABILISERS).index(name)


# The compiled tick's branches, each compared with its row's code (constants at compile time).
_WAVE, _TDPA, _TDPN = (stabiliser_code(name) for name in ("wave", "tdpa", "tdpn"))


@dataclass(frozen=True)
class TeleopGains:
    """The teleoperator's local controllers, in SI units.

    Defaults are a benchmark choice for the 68.46 g slave: ``K_p = 800 N/m``, ``K_d = 4 N s/m``
    (about 17 Hz, damping ratio 0.27 on the rigid slave), the master's coupling in
    position-position the same, and a wave impedance ``b = 5 N s/m`` near ``K_d``.

    Attributes:
        slave_stiffness: ``K_p`` [N/m] > 0.
        slave_damping: ``K_d`` [N s/m] >= 0.
        master_stiffness: ``K_p,m`` [N/m] > 0 (position-position).
        master_damping: ``K_d,m`` [N s/m] >= 0 (position-position).
        wave_impedance: ``b`` [N s/m] > 0.

    Raises:
        ValueError: naming a gain that is not finite, or not positive (non-negative for a
            damping).
    """

    slave_stiffness: float = 800.0
    slave_damping: float = 4.0
    master_stiffness: float = 800.0
    master_damping: float = 4.0
    wave_impedance: float = 5.0

    def __post_init__(self) -> None:
        for name, unit in (("slave_stiffness", "N/m"), ("master_stiffness", "N/m"),
                           ("wave_impedance", "N s/m")):
            checks.positive(name, getattr(self, name), unit)
        for name in ("slave_damping", "master_damping"):
            checks.nonnegative(name, getattr(self, name), "N s/m")


@dataclass(frozen=True)
class RemoteWall:
    """The remote environment at the slave: a spring-damper wall occupying ``x < x_w``
    (:class:`~haptic_gym.sim.virtual_env.SpringDamperWall`'s model, as a physical contact).

    Attributes:
        stiffness: ``K`` [N/m] > 0.
        damping: ``B`` [N s/m] >= 0 (a Kelvin-Voigt contact: it may pull briefly at release).
        wall_position: ``x_w`` [m].

    Raises:
        ValueError: naming the field that is out of range.
    """

    stiffness: float = 5000.0
    damping: float = 0.0
    wall_position: float = 0.0

    def __post_init__(self) -> None:
        checks.positive("stiffness", self.stiffness, "N/m")
        checks.nonnegative("damping", self.damping, "N s/m")
        if isinstance(self.wall_position, bool) or not isinstance(
                self.wall_position, (int, float, np.floating)) \
                or not math.isfinite(self.wall_position):
            raise ValueError(f"wall_position must be a finite number [m], got "
                             f"{self.wall_position!r}")

    def force(self, position: float, velocity: float) -> float:
        """The wall's force on the slave [N]: ``K (x_w - x) - B v`` inside, 0 outside."""
        if position < self.wall_position:
            return self.stiffness * (self.wall_position - position) - self.damping * velocity
        return 0.0


def _slave_matrices(slave: DeviceParams, wall: RemoteWall,
                    contact: bool) -> tuple[np.ndarray, np.ndarray]:
    """``s' = A s + B [f, 1]`` of the slave ``s = [x, v]``, free or in contact with the wall:
    ``m v' = f - c v`` outside, ``m v' = f - (c + B) v + K (x_w - x)`` inside."""
    mass, ground = slave.masses[0], slave.ground_dampings[0]
    stiffness = wall.stiffness if contact else 0.0
    damping = ground + (wall.damping if contact else 0.0)
    a = np.array([[0.0, 1.0], [-stiffness / mass, -damping / mass]])
    b = np.array([[0.0, 0.0], [1.0 / mass, stiffness * wall.wall_position / mass]])
    return a, b


def contact_tables(slave: DeviceParams, wall: RemoteWall, servo_dt: float,
                   levels: int = CONTACT_LEVELS) -> np.ndarray:
    """The slave's exact transitions ``[A_d | B_d]`` over ``h_j = dT / 2^j``, free (``[0]``) and
    in contact (``[1]``): ``(2, levels, 2, 4)``, each from :func:`~haptic_gym.sim.plant.
    zoh_discretize` of its own regime.

    Raises:
        ValueError: on a slave of more than one mass, or with Coulomb friction.
    """
    if slave.num_masses != 1:
        raise ValueError(f"the slave is a 1-DOF robot: got {slave.num_masses} masses")
    if slave.coulomb_friction != 0.0:
        raise ValueError("the slave's contact integrator has no Coulomb friction: give "
                         f"coulomb_friction=0, got {slave.coulomb_friction!r}")
    periods = servo_dt / 2.0 ** np.arange(levels)
    tables = np.empty((2, levels, 2, 4))
    for regime in (0, 1):
        ad, bd = zoh_discretize(*_slave_matrices(slave, wall, bool(regime)), periods)
        tables[regime] = np.concatenate([ad, bd], axis=-1)
    return tables


@numba.njit(cache=True)
def _slave_piece(table: np.ndarray, s0: float, s1: float, force: float) -> tuple[float, float]:
    return (table[0, 0] * s0 + table[0, 1] * s1 + table[0, 2] * force + table[0, 3],
            table[1, 0] * s0 + table[1, 1] * s1 + table[1, 2] * force + table[1, 3])


@numba.njit(cache=True)
def slave_period(tables: np.ndarray, state: np.ndarray, force: float,
                 wall_position: float) -> int:
    """One servo period of the slave against the wall, exact between contact events; advances
    ``state = [x, v]`` in place and returns the number of events located.

    The period is stepped in the regime it starts in (inside: ``x < x_w``). A piece whose end
    lies on the other side is halved, down to ``dT / 2^(levels - 1)``, where the event is
    located; the regime switches there and the rest of the period, a sum of powers of two of
    that unit, is stepped the same way. A touch and release within one piece is not seen
    (the contact lasts tens of milliseconds; a period is 0.5 ms).
    """
    levels = tables.shape[1]
    finest = levels - 1
    remaining = 1 << finest  # the period, in units of dT / 2^finest
    x, v = state[0], state[1]
    regime = 1 if x < wall_position else 0
    events = 0
    level = 0
    while remaining > 0:
        size = 1 << (finest - level)
        if size > remaining:
            level += 1
            continue
        nx, nv = _slave_piece(tables[regime, level], x, v, force)
        crossed = (nx < wall_position) != (regime == 1)
        if crossed and level < finest and events < MAX_EVENTS_PER_PERIOD:
            level += 1  # halve the piece to find the event
            continue
        x, v = nx, nv
        remaining -= size
        if crossed:
            regime = 1 - regime
            events += 1
        level = 0
    state[0], state[1] = x, v
    return events


#: A forward packet (master to slave), the quantities of sample k: encoder position, velocity,
#: the wave ``u``, and the master's ``E_in`` and ``E_net`` as of the end of sample k.
PACKET_FORWARD = ("position", "velocity", "wave", "energy_in", "energy_net")
#: A backward packet (slave to master): contact force, encoder position, velocity, the wave
#: ``w``, the slave's ``E_in`` and ``E_net``.
PACKET_BACKWARD = ("contact_force", "position", "velocity", "wave", "energy_in", "energy_net")
#: The packets as records, a field each.
FORWARD_DTYPE = np.dtype([(name, "f8") for name in PACKET_FORWARD])
BACKWARD_DTYPE = np.dtype([(name, "f8") for name in PACKET_BACKWARD])

#: One tick's record: the true positions of the master's actuator and of the slave [m], the
#: forces on master and slave [N] (as delivered), the contact force [N], the stabilisers'
#: observers at the two ports [J] (the running stabiliser's own; ``tdpn``'s in/out form
#: otherwise), the network's total energy ``E_net`` [J], the stabiliser's and the agent's change
#: of each port force [N], whether the slave is in contact, the master's gripper position [m],
#: and the two encoder velocities [m/s]. A plain float row (the task reads it by these names,
#: :data:`RECORD_FIELDS`'s index of each), so a step's records are one array.
RECORD_FIELDS = ("master_position", "slave_position", "master_force", "slave_force",
                 "contact_force", "master_observer", "slave_observer", "network_energy",
                 "master_correction", "slave_correction", "in_contact", "gripper_position",
                 "master_velocity", "slave_velocity")
_R = {name: i for i, name in enumerate(RECORD_FIELDS)}
_RXM, _RXS, _RXG = _R["master_position"], _R["slave_position"], _R["gripper_position"]
_RFM, _RFS, _RFE = _R["master_force"], _R["slave_force"], _R["contact_force"]
_RWM, _RWS, _RENET = _R["master_observer"], _R["slave_observer"], _R["network_energy"]
_RCM, _RCS = _R["master_correction"], _R["slave_correction"]
_RCONTACT, _RVM, _RVS = _R["in_contact"], _R["master_velocity"], _R["slave_velocity"]

#: Each env's running state in the compiled tick: the last encoder readings [m], the forces
#: computed one sample before and applied now [N], the ports' input and output energies and
#: the network energy each side has booked [J], the wave channel's slave set point [m], the
#: sample index and the sample the episode ends at.
STATE_DTYPE = np.dtype([
    ("master_encoder", "f8"), ("slave_encoder", "f8"),
    ("master_pending_force", "f8"), ("slave_pending_force", "f8"),
    ("master_energy_in", "f8"), ("master_energy_out", "f8"),
    ("slave_energy_in", "f8"), ("slave_energy_out", "f8"),
    ("master_network_energy", "f8"), ("slave_network_energy", "f8"),
    ("slave_set_point", "f8"), ("step", "i8"), ("end", "i8"),
])

#: Each env's parameters: the architecture and stabiliser (their places in
#: :data:`ARCHITECTURES` and :data:`STABILISERS`), the slave's and the master's coupling
#: gains [N/m, N s/m], the wave impedance [N s/m], the actuators' limits [N], the encoders'
#: resolutions [m], the master's Coulomb friction [N], the wall [N/m, N s/m, m] and the period
#: [s].
PARAMS_DTYPE = np.dtype([
    ("architecture", "i8"), ("stabiliser", "i8"),
    ("slave_stiffness", "f8"), ("slave_damping", "f8"),
    ("master_stiffness", "f8"), ("master_damping", "f8"), ("wave_impedance", "f8"),
    ("master_max_force", "f8"), ("slave_max_force", "f8"),
    ("master_encoder_resolution", "f8"), ("slave_encoder_resolution", "f8"),
    ("master_coulomb_friction", "f8"),
    ("wall_stiffness", "f8"), ("wall_damping", "f8"), ("wall_position", "f8"),
    ("servo_dt", "f8"),
])


@numba.njit(cache=True)
def _tdpa_net_force(force: float, displacement: float, local_net: float,
                    remote_net: float) -> float:
    """The ``tdpa`` row at one port: the seed paper's zero-threshold series PC (Eqn. 3,
    :func:`haptic_gym.sim.passivity.pc_zero_threshold`) on the two-port observer
    ``W = E_net,local + E_net,remote``, the port force into the network being ``-f``: its
    ``f_PC`` is added to that port force, so the force on the device becomes ``f - f_PC``."""
    return force - pc_zero_threshold(local_net + remote_net, -force, displacement)


@numba.njit(cache=True)
def _tick(params, master_slip: np.ndarray, master_stick: np.ndarray,
          master_row: np.ndarray, vi: int, pi: int, slave_tables: np.ndarray,
          master: np.ndarray, slave: np.ndarray, state, forward: np.ndarray,
          backward: np.ndarray, forward_initial: np.ndarray, backward_initial: np.ndarray,
          schedule_forward: np.ndarray, schedule_backward: np.ndarray,
          intent_velocity: float, damping_master: float, damping_slave: float,
          record: np.ndarray, trial: np.ndarray) -> None:
    """One servo sample of one env (the module docstring's order): measure, read the packets
    that have arrived, compute both sides' forces, stabilise, saturate, book the energies, send,
    then step both plants over the period with the forces computed one sample before."""
    dt = params.servo_dt
    k = state.step
    xm = quantize(master[0], params.master_encoder_resolution)
    xs = quantize(slave[0], params.slave_encoder_resolution)
    vm = (xm - state.master_encoder) / dt
    vs = (xs - state.slave_encoder) / dt
    wall_x = params.wall_position
    inside = slave[0] < wall_x
    contact = (params.wall_stiffness * (wall_x - slave[0]) - params.wall_damping * slave[1]
               if inside else 0.0)
    fi = schedule_forward[k - 1] if k > 0 else -1
    bi = schedule_backward[k - 1] if k > 0 else -1
    fwd = forward[fi] if fi >= 0 else forward_initial
    bwd = backward[bi] if bi >= 0 else backward_initial
    arch, stab = params.architecture, params.stabiliser
    kp, kd = params.slave_stiffness, params.slave_damping
    wave_u, wave_w = 0.0, 0.0
    if stab == _WAVE:
        b = params.wave_impedance
        root = math.sqrt(2.0 * b)
        channel_force, wave_u = wave_master(vm, bwd.wave, b)
        fm = -channel_force  # the channel's force on the master
        u_d = fwd.wave
        # The slave controller's force closes the wave transform: F_s = K_d (v_sd - v_s) +
        # K_p (x_sd,prev + dT v_sd - x_s) with v_sd = (sqrt(2b) u_d - F_s) / b, solved for v_sd.
        v_sd = ((root * u_d + kd * vs + kp * (xs - state.slave_set_point)) / (b + kd + kp * dt))
        x_sd = state.slave_set_point + dt * v_sd
        fs = kp * (x_sd - xs) + kd * (v_sd - vs)
        state.slave_set_point = x_sd
        _, wave_w = wave_slave(fs, u_d, b)
    else:
        fs = kp * (fwd.position - xs) + kd * (fwd.velocity - vs)
        if arch == 0:
            fm = bwd.contact_force
        else:
            fm = (params.master_stiffness * (bwd.position - xm)
                  + params.master_damping * (bwd.velocity - vm))
    architecture_m, architecture_s = fm, fs
    fm -= damping_master * vm
    fs -= damping_slave * vs
    if stab == _TDPA:
        fm = _tdpa_net_force(fm, vm * dt, state.master_network_energy, bwd.energy_net)
        fs = _tdpa_net_force(fs, vs * dt, state.slave_network_energy, fwd.energy_net)
    elif stab == _TDPN:
        fm = -tdpa_output_force(-fm, vm, bwd.energy_in, state.master_energy_out, dt)
        fs = -tdpa_output_force(-fs, vs, fwd.energy_in, state.slave_energy_out, dt)
    fm = clip_symmetric(fm, params.master_max_force)
    fs = clip_symmetric(fs, params.slave_max_force)
    state.master_energy_in, state.master_energy_out = port_energy_step(
        state.master_energy_in, state.master_energy_out, -fm, vm, dt)
    state.slave_energy_in, state.slave_energy_out = port_energy_step(
        state.slave_energy_in, state.slave_energy_out, -fs, vs, dt)
    state.master_network_energy -= dt * fm * vm
    state.slave_network_energy -= dt * fs * vs
    out_f = forward[k]
    out_f.position, out_f.velocity, out_f.wave = xm, vm, wave_u
    out_f.energy_in, out_f.energy_net = state.master_energy_in, state.master_network_energy
    out_b = backward[k]
    out_b.contact_force, out_b.position, out_b.velocity, out_b.wave = contact, xs, vs, wave_w
    out_b.energy_in, out_b.energy_net = state.slave_energy_in, state.slave_network_energy
    record[_RXM], record[_RXS], record[_RXG] = master[0], slave[0], master[vi - 1]
    record[_RFM], record[_RFS], record[_RFE] = fm, fs, contact
    if stab == _TDPA:
        record[_RWM] = state.master_network_energy + bwd.energy_net
        record[_RWS] = state.slave_network_energy + fwd.energy_net
    else:
        record[_RWM] = bwd.energy_in - state.master_energy_out
        record[_RWS] = fwd.energy_in - state.slave_energy_out
    record[_RENET] = state.master_network_energy + state.slave_network_energy
    record[_RCM], record[_RCS] = fm - architecture_m, fs - architecture_s
    record[_RCONTACT] = 1.0 if inside else 0.0
    record[_RVM], record[_RVS] = vm, vs
    state.master_encoder, state.slave_encoder = xm, xs
    # The plants, each with the force computed one sample before (the actuators' delay).
    step_env(master_slip, master_stick, master_row, master, state.master_pending_force,
             intent_velocity, params.master_coulomb_friction, vi, pi, trial)
    slave_period(slave_tables, slave, state.slave_pending_force, wall_x)
    state.master_pending_force, state.slave_pending_force = fm, fs
    state.step = k + 1


@numba.njit(cache=True)
def teleop_ticks(params: np.ndarray, master_slip: np.ndarray, master_stick: np.ndarray,
                 master_rows: np.ndarray, vi: int, pi: int, slave_tables: np.ndarray,
                 master: np.ndarray, slave: np.ndarray, state: np.ndarray,
                 forward: np.ndarray, backward: np.ndarray, forward_initial: np.ndarray,
                 backward_initial: np.ndarray, schedule_forward: np.ndarray,
                 schedule_backward: np.ndarray, intent_velocity: np.ndarray,
                 damping: np.ndarray, rows: np.ndarray, count: int,
                 records: np.ndarray) -> None:
    """``count`` servo samples of the envs ``rows``, each holding its agent's damping
    ``damping[e] = [alpha_m, alpha_s]``; ``records[e, j]`` receives sample ``j``'s record.

    The batch is a loop over envs, each stepped by the same :func:`_tick`: a batch of N and N
    batches of one give the same bits. An env whose episode has ended (its step at the end of
    intention) is left as it is.
    """
    trial = np.empty(master.shape[1])
    for r in range(rows.shape[0]):
        e = rows[r]
        for j in range(count):
            k = state[e].step
            if k >= state[e].end:
                break
            _tick(params[e], master_slip[e, :], master_stick[e, :], master_rows[e], vi, pi,
                  slave_tables[e], master[e], slave[e], state[e], forward[e], backward[e],
                  forward_initial[e], backward_initial[e], schedule_forward[e],
                  schedule_backward[e], intent_velocity[e, k], damping[e, 0], damping[e, 1],
                  records[e, j], trial)


@dataclass(eq=False)
class TeleopBatch:
    """The arrays of a batch of teleoperators that the compiled tick reads and writes (one row
    per env); made by :func:`teleop_batch`, reset row by row by :meth:`start`.

    ``master_tables`` are the master's friction tables; ``slave_tables`` the slave's contact
    tables; ``forward``/``backward`` the packets sent, ``(num_envs, horizon, ...)``;
    ``schedule_*`` which packet each side holds at each sample.
    """

    params: np.ndarray
    master_slip: np.ndarray
    master_stick: np.ndarray
    master_rows: np.ndarray
    velocity_index: int
    position_index: int
    slave_tables: np.ndarray
    master: np.ndarray
    slave: np.ndarray
    state: np.ndarray
    forward: np.ndarray
    backward: np.ndarray
    forward_initial: np.ndarray
    backward_initial: np.ndarray
    schedule_forward: np.ndarray
    schedule_backward: np.ndarray
    intent_velocity: np.ndarray

    def __post_init__(self) -> None:
        self._all = np.arange(self.params.shape[0])

    @property
    def num_envs(self) -> int:
        """Rows of the batch."""
        return int(self.params.shape[0])

    @property
    def horizon(self) -> int:
        """Samples an episode may last."""
        return int(self.schedule_forward.shape[1])

    def run(self, damping: np.ndarray, count: int, rows: np.ndarray | None = None,
            out: np.ndarray | None = None) -> np.ndarray:
        """Step the envs ``rows`` (default all) ``count`` samples holding ``damping``
        ``(num_envs, 2)`` [N s/m]; returns their records ``(num_envs, count, fields)``
        (rows not stepped, or past their episode's end, hold NaN), in ``out`` if given."""
        index = self._all if rows is None else np.asarray(rows, dtype=np.int64)
        shape = (self.num_envs, count, len(RECORD_FIELDS))
        records = np.empty(shape) if out is None else out
        if records.shape != shape:
            raise ValueError(f"out must have shape {shape}, got {records.shape}")
        records.fill(np.nan)
        teleop_ticks(self.params, self.master_slip, self.master_stick, self.master_rows,
                     self.velocity_index, self.position_index, self.slave_tables, self.master,
                     self.slave, self.state, self.forward, self.backward,
                     self.forward_initial, self.backward_initial, self.schedule_forward,
                     self.schedule_backward, self.intent_velocity,
                     np.ascontiguousarray(damping, dtype=float), index, count, records)
        return records


def _row_params(architecture: str, stabiliser: str, gains: TeleopGains, master: DeviceParams,
                slave: DeviceParams, wall: RemoteWall, servo_dt: float) -> np.ndarray:
    checks.choice("architecture", architecture, ARCHITECTURES)
    checks.choice("stabiliser", stabiliser, STABILISERS)
    row = np.zeros((), PARAMS_DTYPE)
    row["architecture"] = ARCHITECTURES.index(architecture)
    row["stabiliser"] = stabiliser_code(stabiliser)
    row["slave_stiffness"], row["slave_damping"] = gains.slave_stiffness, gains.slave_damping
    row["master_stiffness"], row["master_damping"] = gains.master_stiffness, gains.master_damping
    row["wave_impedance"] = gains.wave_impedance
    row["master_max_force"], row["slave_max_force"] = master.max_force, slave.max_force
    row["master_encoder_resolution"] = master.encoder_resolution
    row["slave_encoder_resolution"] = slave.encoder_resolution
    row["master_coulomb_friction"] = master.coulomb_friction
    row["wall_stiffness"], row["wall_damping"] = wall.stiffness, wall.damping
    row["wall_position"] = wall.wall_position
    row["servo_dt"] = servo_dt
    return row


def teleop_batch(num_envs: int, horizon: int, master: DeviceParams, hand: HandParams,
                 servo_dt: float) -> TeleopBatch:
    """An empty batch of ``num_envs`` teleoperators, for episodes up to ``horizon`` samples,
    whose master chains have ``master``'s length; fill each row with :func:`start`.

    Raises:
        ValueError: on a ``num_envs`` below 1, a ``horizon`` below 1 or a non-positive period.
    """
    checks.whole("num_envs", num_envs, 1)
    checks.whole("horizon", horizon, 1)
    checks.positive("servo_dt", servo_dt, "s")
    # One env's tables, repeated: every row gets its own episode's tables at start().
    tables = friction_tables([master], [hand], servo_dt)
    m = tables.slip.shape[-2]
    return TeleopBatch(
        params=np.zeros(num_envs, PARAMS_DTYPE).view(np.recarray),
        master_slip=np.repeat(tables.slip, num_envs, axis=0),
        master_stick=np.repeat(tables.stick, num_envs, axis=0),
        master_rows=np.repeat(tables.holding_row, num_envs, axis=0),
        velocity_index=tables.velocity_index, position_index=tables.position_index,
        slave_tables=np.zeros((num_envs, 2, CONTACT_LEVELS, 2, 4)),
        master=np.zeros((num_envs, m)), slave=np.zeros((num_envs, 2)),
        state=np.zeros(num_envs, STATE_DTYPE).view(np.recarray),
        forward=np.zeros((num_envs, horizon), FORWARD_DTYPE).view(np.recarray),
        backward=np.zeros((num_envs, horizon), BACKWARD_DTYPE).view(np.recarray),
        forward_initial=np.zeros(num_envs, FORWARD_DTYPE).view(np.recarray),
        backward_initial=np.zeros(num_envs, BACKWARD_DTYPE).view(np.recarray),
        schedule_forward=np.full((num_envs, horizon), -1, dtype=np.int64),
        schedule_backward=np.full((num_envs, horizon), -1, dtype=np.int64),
        intent_velocity=np.zeros((num_envs, horizon)),
    )


def start(batch: TeleopBatch, row: int, *, architecture: str, stabiliser: str,
          gains: TeleopGains, master: DeviceParams, hand: HandParams, slave: DeviceParams,
          wall: RemoteWall, forward_channel: ChannelParams, backward_channel: ChannelParams,
          intent_velocity: np.ndarray, start_position: float, servo_dt: float,
          rng: np.random.Generator | None = None) -> None:
    """Start an episode in row ``row``: both devices at rest at ``start_position`` [m] (the
    hand's intention there too), the energies zero, the channel's schedules drawn from ``rng``
    (:func:`~haptic_gym.sim.channel.arrival_schedule`, forward first), the hand's intention
    velocity per sample ``intent_velocity`` [m/s] (at most the batch's horizon).

    Raises:
        ValueError: on an unknown architecture or stabiliser (naming it), a slave that is not
            1-DOF and frictionless, a master of another chain length than the batch's, a
            random channel without ``rng``, or an intention longer than the horizon.
    """
    horizon = batch.horizon
    steps = len(intent_velocity)
    if not 1 <= steps <= horizon:
        raise ValueError(f"the intention has {steps} samples; the batch holds 1 to {horizon}")
    batch.params[row] = _row_params(architecture, stabiliser, gains, master, slave, wall,
                                    servo_dt)
    batch.slave_tables[row] = contact_tables(slave, wall, servo_dt)
    tables = friction_tables([master], [hand], servo_dt)
    if tables.slip.shape[-2] != batch.master.shape[1]:
        raise ValueError("every master of a batch needs the same number of masses")
    batch.master_slip[row] = tables.slip[0]
    batch.master_stick[row] = tables.stick[0]
    batch.master_rows[row] = tables.holding_row[0]
    n = master.num_masses
    z = np.zeros(batch.master.shape[1])
    z[:n] = start_position
    z[2 * n] = start_position
    batch.master[row] = z
    batch.slave[row] = (start_position, 0.0)
    batch.state[row] = np.zeros((), STATE_DTYPE)
    encoder_m = float(quantize(start_position, master.encoder_resolution))
    encoder_s = float(quantize(start_position, slave.encoder_resolution))
    batch.state["master_encoder"][row] = encoder_m
    batch.state["slave_encoder"][row] = encoder_s
    batch.state["slave_set_point"][row] = start_position
    batch.forward[row] = 0.0
    batch.backward[row] = 0.0
    batch.forward_initial[row] = 0.0
    batch.forward_initial["position"][row] = encoder_m
    batch.backward_initial[row] = 0.0
    batch.backward_initial["position"][row] = encoder_s
    batch.schedule_forward[row] = arrival_schedule(forward_channel, horizon, rng)
    batch.schedule_backward[row] = arrival_schedule(backward_channel, horizon, rng)
    batch.intent_velocity[row] = 0.0
    batch.intent_velocity[row, :steps] = intent_velocity
    batch.state["end"][row] = steps  # the episode ends where its intention does
