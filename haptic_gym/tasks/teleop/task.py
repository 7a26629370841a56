"""The teleoperation task: scenarios, samplers, reward and observation of the two-port model.

The roles are the one-port task's (:mod:`haptic_gym.tasks.contact.task`,
:mod:`haptic_gym.tasks.contact.scenarios`): the
physics is :mod:`haptic_gym.sim.teleop`; this module says which episode runs, what is observed
and what is priced; :mod:`haptic_gym.envs.teleop` makes it a Gymnasium env.

**The episode.** The hand pushes the master from 2 cm above the remote wall's surface, at
0.28 m/s, to 1 cm behind it, holds 1 s, and returns, as in the one-port wall contact (the
paper's Figs. 2-3) with a shorter hold; the slave starts aligned with the master. Free motion
and contact each take part of the episode, so the teleoperator's transparency is priced in both.

**The ids.** ``HapticGym/Teleop-WallContact-v0``: the nominal hand, the :data:`~haptic_gym.sim.
teleop.SLAVE_PHANTOM` slave, a 5000 N/m wall and a constant delay of 20 samples (10 ms) each
way. ``HapticGym/Teleop-Randomized-v0``: each episode draws (:func:`randomized_teleop`) the delay
of each direction, its jitter and its loss rate (:data:`CHANNEL_RANGES`), a hand within the
env's split (:func:`haptic_gym.tasks.contact.splits.split_of`, the one-port task's held-out hands)
and a slave
(:data:`~haptic_gym.sim.teleop.SLAVE_RANGES`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np

from haptic_gym.sim.channel import ChannelParams
from haptic_gym.sim.params import HAND_RANGES, PHANTOM, PHANTOM_TIMING, DeviceParams, HandParams
from haptic_gym.sim.teleop import (
    RECORD_FIELDS,
    SLAVE_PHANTOM,
    SLAVE_RANGES,
    RemoteWall,
    TeleopBatch,
    TeleopGains,
    start,
    teleop_batch,
)
from haptic_gym.tasks.contact.scenarios import log_uniform
from haptic_gym.tasks.contact.splits import check_split, split_of
from haptic_gym.tasks.contact.task import OBS_BOUND, signed_log
from haptic_gym.tasks.reward import RewardTerm, reward_weights_class

__all__ = [
    "CHANNEL_RANGES",
    "METRICS",
    "POSITION_UNIT",
    "SETTLED_OSCILLATION",
    "TELEOP_FEATURES",
    "TELEOP_INFO_KEYS",
    "TELEOP_REWARD_TABLE",
    "TELEOP_REWARD_TABLES",
    "TELEOP_REWARD_TABLE_V1",
    "TELEOP_REWARD_TERMS",
    "TELEOP_SCENARIOS",
    "TeleopRewardWeights",
    "TeleopScenario",
    "actuator_active_energy",
    "deficit",
    "energy_unit",
    "episode_metrics",
    "force_unit",
    "hand_in_split",
    "randomized_teleop",
    "reward_rows",
    "run_episode",
    "start_scenario",
    "teleop_wall_contact",
]

#: The position scale of the reward and the observation [m] (the one-port task's).
POSITION_UNIT = 0.01
#: The velocity scale of the observation [m/s] (the one-port task's).
VELOCITY_UNIT = 0.5
#: Runaway: a device this far from where the episode started ends it as unstable [m] (the
#: PHANToM Premium 1.5's workspace is about 0.2 m across).
RUNAWAY_DISTANCE = 0.1
#: Runaway: a device faster than this ends the episode as unstable [m/s].
RUNAWAY_VELOCITY = 5.0


@dataclass(frozen=True)
class TeleopScenario:
    """One teleoperation episode's parameters (SI units).

    Attributes:
        name: the scenario's name.
        master: the master device (the calibrated PHANToM).
        hand: the operator's hand on the master.
        slave: the 1-DOF slave (one mass, no Coulomb friction).
        wall: the remote wall at the slave.
        forward: the channel from master to slave.
        backward: the channel from slave to master.
        gains: the local controllers.
        times: the hand's intention waypoints [s], increasing from 0.
        positions: the intention at each waypoint [m].
        servo_dt: the servo period of both sites [s].
        description: one line for the docs.
    """

    name: str
    master: DeviceParams = PHANTOM
    hand: HandParams = field(default_factory=HandParams)
    slave: DeviceParams = SLAVE_PHANTOM
    wall: RemoteWall = field(default_factory=RemoteWall)
    forward: ChannelParams = field(default_factory=lambda: ChannelParams(20))
    backward: ChannelParams = field(default_factory=lambda: ChannelParams(20))
    gains: TeleopGains = field(default_factory=TeleopGains)
    times: tuple[float, ...] = ()
    positions: tuple[float, ...] = ()
    servo_dt: float = PHANTOM_TIMING.servo_dt
    description: str = ""

    @property
    def num_steps(self) -> int:
        """Servo samples in the episode."""
        return round(self.times[-1] / self.servo_dt)

    @property
    def start_position(self) -> float:
        """Where master, slave and the hand's intention start [m]."""
        return float(self.positions[0])

    def intent_positions(self) -> np.ndarray:
        """The hand's intention at each sample ``0 .. num_steps`` [m] (piecewise linear)."""
        t = np.arange(self.num_steps + 1) * self.servo_dt
        return np.interp(t, self.times, self.positions)

    def intent_velocity(self) -> np.ndarray:
        """The intention velocity held over each period [m/s]: the intention moves along a
        straight segment between its positions at two samples."""
        return np.diff(self.intent_positions()) / self.servo_dt


def teleop_wall_contact(*, delay_steps: int = 20, wall_stiffness: float = 5000.0,
                        hold: float = 1.0) -> TeleopScenario:
    """The fixed-delay contact: the nominal hand pushes the master into the remote 5000 N/m wall
    at 0.28 m/s, 1 cm deep, holds ``hold`` seconds and returns; ``delay_steps`` each way."""
    start, depth, speed = 0.02, -0.01, 0.28
    t_in = (start - depth) / speed
    times = (0.0, 0.05, 0.05 + t_in, 0.05 + t_in + hold, 0.05 + 2 * t_in + hold,
             0.05 + 2 * t_in + hold + 0.25)
    return TeleopScenario(
        name="teleop-wall-contact", wall=RemoteWall(stiffness=wall_stiffness),
        forward=ChannelParams(delay_steps), backward=ChannelParams(delay_steps), times=times,
        positions=(start, start, depth, depth, start, start),
        description=f"master pushed at 0.28 m/s; the slave meets a K={wall_stiffness:g} N/m "
                    f"wall over a {delay_steps}-sample channel each way")


#: Ranges of the randomised channel, per direction: a benchmark choice spanning a local
#: network to a long-distance link at the 2 kHz servo rate (0 to 40 ms one way), with
#: jitter up to 5 ms and up to 5 % of the packets lost.
CHANNEL_RANGES: dict[str, tuple[float, float]] = {
    "delay_steps": (0, 80),      # uniform whole samples
    "jitter_steps": (0, 10),     # uniform whole samples
    "loss_rate": (0.0, 0.05),    # uniform
}


def hand_in_split(rng: np.random.Generator, split: str) -> HandParams:
    """A hand log-uniform in :data:`~haptic_gym.sim.params.HAND_RANGES`, rejection-sampled into
    ``split`` (:func:`haptic_gym.tasks.contact.splits.split_of`).

    Raises:
        ValueError: on an unknown split.
    """
    check_split(split)
    while True:
        hand = HandParams(**{k: log_uniform(rng, *HAND_RANGES[k])
                             for k in ("mass", "stiffness", "damping")})
        if split_of(hand) == split:
            return hand


def randomized_teleop(rng: np.random.Generator, split: str = "train") -> TeleopScenario:
    """A contact episode with a random channel each way (:data:`CHANNEL_RANGES`), a hand of
    ``split`` (log-uniform in :data:`~haptic_gym.sim.params.HAND_RANGES`, rejection-sampled
    into the split) and a slave (:data:`~haptic_gym.sim.teleop.SLAVE_RANGES`, log-uniform).

    Raises:
        ValueError: on an unknown split.
    """
    check_split(split)
    base = teleop_wall_contact()
    channels = []
    for _ in ("forward", "backward"):
        low, high = CHANNEL_RANGES["delay_steps"]
        delay = int(rng.integers(low, high + 1))
        low, high = CHANNEL_RANGES["jitter_steps"]
        jitter = int(rng.integers(low, high + 1))
        loss = float(rng.uniform(*CHANNEL_RANGES["loss_rate"]))
        channels.append(ChannelParams(delay, jitter, loss))
    hand = hand_in_split(rng, split)
    mass_scale = log_uniform(rng, *SLAVE_RANGES["mass_scale"])
    damping_scale = log_uniform(rng, *SLAVE_RANGES["damping_scale"])
    slave = dataclasses.replace(SLAVE_PHANTOM, masses=(SLAVE_PHANTOM.masses[0] * mass_scale,),
                                ground_dampings=(SLAVE_PHANTOM.ground_dampings[0]
                                                 * damping_scale,))
    return dataclasses.replace(base, name="teleop-randomized", hand=hand, slave=slave,
                               forward=channels[0], backward=channels[1],
                               description="random channel, hand and slave each episode")


#: The scenarios by name: a builder from the episode's generator and the env's split, and the
#: Gymnasium id that runs it.
TELEOP_SCENARIOS: dict[str, tuple[Callable[[np.random.Generator, str], TeleopScenario], str]] = {
    "wall-contact": (lambda rng, split: teleop_wall_contact(), "HapticGym/Teleop-WallContact-v0"),
    "randomized": (randomized_teleop, "HapticGym/Teleop-Randomized-v0"),
}


def force_unit(scenario: TeleopScenario) -> float:
    """The force scale ``F`` [N]: the master's actuator limit (the one-port task's choice)."""
    return float(scenario.master.max_force)


def energy_unit(scenario: TeleopScenario) -> float:
    """The energy scale ``E_unit = F^2 / (2 K)`` [J] (the one-port task's, ``K`` the wall's)."""
    return force_unit(scenario) ** 2 / (2.0 * scenario.wall.stiffness)


#: A contact has settled when its force's peak-to-peak over the hold's last 0.5 s is at most
#: this [N]: a quarter of the nominal hand's 2 N push (its 200 N/m arm pressed 1 cm). The
#: baselines' predictions and the v3 card's ``settled`` both read it.
SETTLED_OSCILLATION = 0.5

#: The per-step cost's terms, in the order they are computed and summed (each per servo tick,
#: summed over the ticks of a step).
TELEOP_REWARD_TABLE: tuple[RewardTerm, ...] = (
    RewardTerm("active_energy", 1.0, 1.0, "max(0, d(k) - d(k-1)) / E_unit",
               "the rise of the network's deficit d = max(0, -E_net), E_net the energy that "
               "entered the network between the devices at both ports (info['cost']): the "
               "active energy the teleoperator generated"),
    RewardTerm("pc_impulse", 1.0, 1.0, "(|c_m| + |c_s|) / F",
               "the force the stabiliser and the agent's damping add at the two ports "
               "(c = f - f_architecture)"),
    RewardTerm("position_tracking", 1.0, 1.0,
               f"((x_m - x_s) / {POSITION_UNIT:g} m)^2 in free motion",
               "the slave's position error while it is out of contact"),
    RewardTerm("force_tracking", 1.0, 1.0, "((f_m - F_e) / F)^2 in contact",
               "the force displayed at the master minus the contact force at the slave, "
               "while in contact"),
)
#: The terms of the ``-v1`` ids (``task_version=1``): each of :data:`TELEOP_REWARD_TABLE`'s
#: saturated at its full scale per servo sample, so a sample costs at most the weights'
#: per-step bound and the termination penalty (that bound per sample cut short, and one more)
#: always outweighs ending early. The ``-v0`` ids keep the unbounded table, frozen.
TELEOP_REWARD_TABLE_V1: tuple[RewardTerm, ...] = tuple(
    RewardTerm(term.name, term.weight, term.full_scale, f"min(1, {term.formula})",
               term.doc + ", saturated at its full scale")
    for term in TELEOP_REWARD_TABLE)
#: The reward tables by task version.
TELEOP_REWARD_TABLES = {0: TELEOP_REWARD_TABLE, 1: TELEOP_REWARD_TABLE_V1}
#: Names of the reward terms, in the order they are summed.
TELEOP_REWARD_TERMS = tuple(term.name for term in TELEOP_REWARD_TABLE)

#: ``info`` of every step: the reward terms (sums over the step's ticks), ``cost`` (the
#: active-energy term), ``unstable``, then the values at the step's last tick.
TELEOP_INFO_KEYS = (*TELEOP_REWARD_TERMS, "cost", "unstable", "master_force", "slave_force",
                    "contact_force", "network_energy", "drift", "master_damping",
                    "slave_damping")
#: The teleoperation reward's weights, a frozen dataclass made from
#: :data:`TELEOP_REWARD_TABLE`.
TeleopRewardWeights = reward_weights_class("TeleopRewardWeights", TELEOP_REWARD_TABLE,
                                           "TELEOP_REWARD_TABLE", __name__)

#: The observation's features, each of the last servo sample of the step, at both sites as each
#: measures them (the agent is centralised: it sees both sites without the channel's delay).
TELEOP_FEATURES = (
    f"master position from start / {POSITION_UNIT:g} m",
    f"master velocity / {VELOCITY_UNIT:g} m/s",
    "master force / F", "slog(master observer W_m)",
    f"slave position from start / {POSITION_UNIT:g} m", f"slave velocity / {VELOCITY_UNIT:g} m/s",
    "slave force / F",
    "contact force / F", "slog(slave observer W_s)", "slog(network energy E_net)",
    "in contact (0 / 1)", "episode phase k / N", "last action a_m", "last action a_s",
)


def reward_rows(weights: TeleopRewardWeights) -> np.ndarray:
    """The weights in :data:`TELEOP_REWARD_TERMS` order."""
    return np.array([getattr(weights, name) for name in TELEOP_REWARD_TERMS])


(_XM, _XS, _FM, _FS, _FE, _WM, _WS, _ENET, _CM, _CS, _CONTACT, _VM, _VS) = (
    RECORD_FIELDS.index(name) for name in (
        "master_position", "slave_position", "master_force", "slave_force", "contact_force",
        "master_observer", "slave_observer", "network_energy", "master_correction",
        "slave_correction", "in_contact", "master_velocity", "slave_velocity"))


@numba.njit(cache=True)
def _runaway(r: np.ndarray, start: float, distance: float, velocity: float) -> bool:
    for value in r:
        if not math.isfinite(value):
            return True
    return (abs(r[_XM] - start) > distance or abs(r[_XS] - start) > distance
            or abs(r[_VM]) > velocity or abs(r[_VS]) > velocity)


@numba.njit(cache=True)
def tick_terms(r: np.ndarray, previous_deficit: float, energy_unit: float,
               force_unit: float) -> tuple[tuple[float, float, float, float], float]:
    """The terms of :data:`TELEOP_REWARD_TABLE` at one servo sample of record ``r``, in the
    table's order, and the network's deficit ``d = max(0, -E_net)`` after it (the next sample's
    ``previous_deficit``)."""
    d = max(-r[_ENET], 0.0)
    rise = max(d - previous_deficit, 0.0) / energy_unit
    impulse = (abs(r[_CM]) + abs(r[_CS])) / force_unit
    position = force = 0.0
    if r[_CONTACT] > 0.0:
        error = (r[_FM] - r[_FE]) / force_unit
        force = error * error
    else:
        gap = (r[_XM] - r[_XS]) / POSITION_UNIT
        position = gap * gap
    return (rise, impulse, position, force), d


# The table and the compiled terms are one list: a row the tick does not compute (or a term
# the table does not price) is refused here, at import, rather than priced as garbage.
_TICK_TERMS = len(getattr(tick_terms, "py_func", tick_terms)(  # plain under NUMBA_DISABLE_JIT
    np.zeros(len(RECORD_FIELDS)), 0.0, 1.0, 1.0)[0])
if _TICK_TERMS != len(TELEOP_REWARD_TABLE):
    raise ImportError(f"TELEOP_REWARD_TABLE has {len(TELEOP_REWARD_TABLE)} rows but "
                      f"tick_terms computes {_TICK_TERMS} terms")


@numba.njit(cache=True)
def finish_step(records: np.ndarray, start: np.ndarray, num_steps: np.ndarray,
                samples: np.ndarray, last_deficit: np.ndarray, force_units: np.ndarray,
                energy_units: np.ndarray, weights: np.ndarray, termination_rate: float,
                runaway_distance: float, runaway_velocity: float, last_record: np.ndarray,
                terms: np.ndarray, rewards: np.ndarray, terminated: np.ndarray,
                truncated: np.ndarray, ticks: np.ndarray, bounded: bool = False) -> None:
    """The task's side of one step of every env, in place, from the samples' records
    ``(num_envs, repeat, fields)``.

    Which samples count: up to and including the one the episode became unstable on (a
    non-finite record, a device further than ``runaway_distance`` from the start or faster
    than ``runaway_velocity``), and none past the episode's end. Into ``terms``: the terms of
    :data:`TELEOP_REWARD_TABLE` (:func:`tick_terms`), summed over the counted samples in
    sample order. Into ``rewards``: minus their weighted sum, in the table's order, and on an
    unstable end ``termination_rate`` per sample cut short. Also the flags, and each env's
    ``samples``, ``last_deficit``, ``last_record`` and ``ticks``. With ``bounded`` (task
    version 1) each sample's term is saturated at its full scale (1) and an unstable end pays
    one sample more than it cut short (:data:`TELEOP_REWARD_TABLE_V1`). Loops in a fixed
    order, so an env's numbers do not depend on the batch it is in."""
    for e in range(records.shape[0]):
        for i in range(terms.shape[1]):
            terms[e, i] = 0.0
        previous = last_deficit[e]
        count = 0
        unstable = False
        for j in range(min(records.shape[1], num_steps[e] - samples[e])):
            r = records[e, j]
            count += 1
            if _runaway(r, start[e], runaway_distance, runaway_velocity):
                unstable = True
                break
            values, previous = tick_terms(r, previous, energy_units[e], force_units[e])
            for i in range(len(values)):
                terms[e, i] += min(values[i], 1.0) if bounded else values[i]
        last_deficit[e] = previous
        samples[e] += count
        ticks[e] = count
        if count > 0:
            for i in range(records.shape[2]):
                last_record[e, i] = records[e, count - 1, i]
        cost = 0.0
        for i in range(terms.shape[1]):
            cost += weights[i] * terms[e, i]
        terminated[e] = unstable
        truncated[e] = not unstable and samples[e] >= num_steps[e]
        cut_short = num_steps[e] - samples[e] + (1 if bounded else 0)
        rewards[e] = -cost - (termination_rate * cut_short if unstable else 0.0)


@numba.njit(cache=True)
def _bounded(value: float) -> float:
    if value != value:
        return 0.0
    return min(max(value, -OBS_BOUND), OBS_BOUND)


@numba.njit(cache=True)
def observe(last_record: np.ndarray, start: np.ndarray, force_units: np.ndarray,
            samples: np.ndarray, num_steps: np.ndarray, last_action: np.ndarray,
            obs: np.ndarray) -> None:
    """Every env's observation (:data:`TELEOP_FEATURES`) into ``obs`` ``(num_envs, 14)``
    float32, each feature clipped to the one-port env's bound."""
    for e in range(last_record.shape[0]):
        r = last_record[e]
        f = force_units[e]
        values = (
            (r[_XM] - start[e]) / POSITION_UNIT, r[_VM] / VELOCITY_UNIT, r[_FM] / f,
            signed_log(r[_WM]), (r[_XS] - start[e]) / POSITION_UNIT, r[_VS] / VELOCITY_UNIT,
            r[_FS] / f, r[_FE] / f, signed_log(r[_WS]), signed_log(r[_ENET]), r[_CONTACT],
            samples[e] / max(num_steps[e], 1), last_action[e, 0], last_action[e, 1])
        for i in range(len(values)):
            obs[e, i] = _bounded(values[i])


def deficit(network_energy: np.ndarray) -> np.ndarray:
    """``d = max(0, -E_net)`` [J]: what the network has generated beyond what it took in."""
    return np.maximum(-network_energy, 0.0)



def start_scenario(batch: TeleopBatch, row: int, scenario: TeleopScenario, architecture: str,
                   stabiliser: str, rng: np.random.Generator | None) -> None:
    """Start ``scenario``'s episode in ``row`` of ``batch``
    (:func:`haptic_gym.sim.teleop.start` with the scenario's parameters), its channel's
    schedules drawn from ``rng``.

    Raises:
        ValueError: as :func:`haptic_gym.sim.teleop.start`.
    """
    start(batch, row, architecture=architecture, stabiliser=stabiliser, gains=scenario.gains,
          master=scenario.master, hand=scenario.hand, slave=scenario.slave, wall=scenario.wall,
          forward_channel=scenario.forward, backward_channel=scenario.backward,
          intent_velocity=scenario.intent_velocity(), start_position=scenario.start_position,
          servo_dt=scenario.servo_dt, rng=rng)


def run_episode(scenario: TeleopScenario, architecture: str = "position-force",
                stabiliser: str = "none", damping: tuple[float, float] = (0.0, 0.0),
                rng: np.random.Generator | None = None) -> np.ndarray:
    """One whole episode of ``scenario`` with a constant damping at each port [N s/m]: its
    records ``(num_steps, fields)`` (:data:`~haptic_gym.sim.teleop.RECORD_FIELDS`), the bits
    the env gives with the action held at the damping's preimage.

    Raises:
        ValueError: on an unknown architecture or stabiliser, or a random channel without
            ``rng``.
    """
    steps = scenario.num_steps
    batch = teleop_batch(1, steps, scenario.master, scenario.hand, scenario.servo_dt)
    start_scenario(batch, 0, scenario, architecture, stabiliser, rng)
    return batch.run(np.array([damping], dtype=float), steps)[0]


#: The physical metrics of an episode (:func:`episode_metrics`), each with its unit.
METRICS = {
    "active_energy": "J",         # the network's largest deficit, max(0, -min E_net)
    "pc_impulse": "N s",          # sum dT (|c_m| + |c_s|)
    "position_rmse": "m",         # RMS of x_m - x_s out of contact
    "force_rmse": "N",            # RMS of f_m - F_e in contact
    "contact_oscillation": "N",   # peak-to-peak contact force over the hold's last 0.5 s
    #                               (over all it ran, for an episode cut short before it)
    "final_drift": "m",           # |x_m - x_s| at the end (after the return)
    "peak_contact_force": "N",    # largest contact force
    "actuator_active_energy": "J",  # the actuators' largest net output, max(0, -min E_act)
    #                                 (beside active_energy: which "passive" a row means)
}


def episode_metrics(records: np.ndarray, scenario: TeleopScenario) -> dict[str, float]:
    """The physical metrics of one episode's records (:data:`METRICS`), independent of the
    reward's weights and scales."""
    f = {name: records[:, i] for i, name in enumerate(RECORD_FIELDS)}
    dt = scenario.servo_dt
    contact = f["in_contact"] > 0.0
    free = ~contact
    gap = f["master_position"] - f["slave_position"]
    error = f["master_force"] - f["contact_force"]
    hold_end = scenario.times[3]
    late = slice(round((hold_end - 0.5) / dt), round(hold_end / dt))
    if records[late].shape[0] == 0:
        late = slice(None)  # an episode cut short before the hold's end: all it ran
    return {
        "active_energy": float(deficit(f["network_energy"]).max()),
        "pc_impulse": float(dt * (np.abs(f["master_correction"])
                                  + np.abs(f["slave_correction"])).sum()),
        "position_rmse": float(np.sqrt(np.mean(gap[free] ** 2))) if free.any() else 0.0,
        "force_rmse": float(np.sqrt(np.mean(error[contact] ** 2))) if contact.any() else 0.0,
        "contact_oscillation": float(np.ptp(f["contact_force"][late])),
        "final_drift": float(abs(gap[-1])),
        "peak_contact_force": float(f["contact_force"].max()),
        "actuator_active_energy": actuator_active_energy(f),
    }


def actuator_active_energy(f: dict[str, np.ndarray]) -> float:
    """The actuators' largest net output of energy to the devices over the episode [J]:
    ``max(0, -min_k E_act(k))`` with ``E_act(k) = -sum_{i<k} (f_m(i-1) (x_m(i+1) - x_m(i)) +
    f_s(i-1) (x_s(i+1) - x_s(i)))``, each actuator's force held over the period after the one it
    was computed in (the one-sample delay) times its device's true displacement. The network
    energy ``E_net`` that TDPN keeps non-negative is sampled at the ports; this is the work the
    actuators actually did, which a passive network need not keep non-negative."""
    work = np.zeros(f["master_position"].shape[0])
    for force, position in ((f["master_force"], f["master_position"]),
                            (f["slave_force"], f["slave_position"])):
        if position.shape[0] < 3:
            continue
        held = np.concatenate([[0.0], force[:-1]])[1:-1]  # f(i-1) for i = 1 .. n-2
        work[2:] += np.cumsum(held * np.diff(position)[1:])
    return float(max(0.0, work.max()))
