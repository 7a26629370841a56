"""Exact Coulomb friction with stick and slip on the actuator mass, one servo period at a time.

The PHANToM's backdrive friction acts where its motors are, on the actuator mass ``m_0``
(:mod:`haptic_gym.sim.plant`). Within a servo period the actuator force ``f_a`` and the intention
velocity ``v_h`` are held, so between two *friction events* the plant is linear:

- **slip** in direction ``s = sign(v_0)``: ``z' = A z + B [f_a - s f_c, v_h]`` (kinetic friction
  ``f_c`` opposing the motion);
- **stick** (``v_0 = 0``): the actuator mass is clamped, ``x_0' = v_0' = 0``, and the rest of the
  chain moves against it (``x_0`` enters its rows as a fixed wall, ``f_a`` not at all: it acts on
  the stuck mass only); static friction supplies the holding force
  ``F_hold = m_0 a_0,free = f_a - k_0 (x_0 - x_1) + b_0 v_1 + ...`` (the acceleration row of
  ``A, B`` times ``m_0``, the mass of the body the actuator force accelerates: on a one-mass
  device it carries the hand's mass) as long as ``|F_hold| <= f_c`` (static and kinetic levels
  equal).

Events: during slip, ``v_0`` reaching zero (then the mass sticks if ``|F_hold| <= f_c``, else it
slips on, in the direction of ``F_hold``); during stick, ``|F_hold|`` leaving ``[-f_c, f_c]``.
Each segment is stepped with exact transition matrices ``expm([[A, B], [0, 0]] h)`` for the
binary subdivisions ``h_j = dT / 2^j`` of the period (tabulated once per plant,
:func:`friction_tables`), and an event is located by bisection on those exact segments to
``dT / 2^(levels - 1)`` (about 60 ps at 2 kHz): the stitched trajectory is the analytic one up
to that resolution. An event is detected from the segment's end state, so a velocity that
reverses *and returns* within one trial segment is missed; the plant's fastest mode (under
300 Hz, over 3 ms) spans more than six servo periods, so this needs a segment of a period or
more whose velocity touches zero tangentially.

Sign convention: ``f_a`` is the force on the actuator mass in the direction of ``+x`` (the servo
loop passes ``-sat(f_1)``); friction always opposes the actuator's motion.

The kernel is compiled with numba (:func:`step_env`, one env; the servo tick calls it per env, so
single and vector envs run the same code); ``NUMBA_DISABLE_JIT=1`` runs it as plain Python for
debugging. Level 0 of the slip table is the plant's own one-period ``[A_d | B_d]``, stepped by the
same :func:`haptic_gym.sim.plant.transition_step`: without friction an env gets its bits exactly.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numba
import numpy as np

from haptic_gym.sim.params import DELAY_SUBDIVISIONS
from haptic_gym.sim.plant import (
    INPUT_INTENT_VELOCITY,
    chain_length,
    continuous_matrices,
    moving_masses,
    transition_step,
    zoh_discretize,
)
from haptic_gym.sim.records import copy_into

__all__ = ["FRICTION_LEVELS", "FrictionTables", "clamped_tables", "friction_step",
           "friction_tables", "step_env", "step_env_switched", "stuck_part"]

#: Binary subdivision levels of the servo period: an event is located to ``dT / 2^(levels-1)``,
#: the grid a fractional delay's switch lies on too
#: (:data:`haptic_gym.sim.params.DELAY_SUBDIVISIONS` ``= 2^23``: 24 levels).
FRICTION_LEVELS = DELAY_SUBDIVISIONS.bit_length()
#: Friction events handled within one period before the rest of it is stepped without event
#: checks (a guard against chatter at a knife edge; never reached in the scenarios).
MAX_EVENTS_PER_PERIOD = 32

_STICK, _SLIP = 0, 1


@dataclass(frozen=True, eq=False)
class FrictionTables:
    """Exact sub-period transitions of a batch of plants in their slip and stick regimes.

    Attributes:
        slip: ``(num_envs, levels, m, m + 2)``: ``[A_d | B_d]`` of the free plant for
            ``h_j = dT / 2^j``; level 0 is the plant's own one-period step.
        stick: ``(num_envs, levels, m - 2, m)``: the same with the actuator mass clamped (its
            acceleration row zeroed), kept where it is not known beforehand: the rows of the
            states other than ``x_0`` and ``v_0`` (which hold, ``v_0 = 0``), without the ``v_0``
            column (it multiplies 0) and the ``f_a`` column (zero), so ``m - 1`` state columns
            in order, then ``v_h``: 15 numbers a level instead of 35 for the PHANToM's five
            states, and the same bits, since every product left out is an exact zero
            (``tests/test_sim_friction.py`` checks it against the full table).
        holding_row: ``(num_envs, m + 2)``: ``m_0 [A | B]`` of the actuator's acceleration row
            (``m_0`` the body the actuator force accelerates,
            :func:`haptic_gym.sim.plant.moving_masses`):
            ``holding_row . [z, f_a, v_h]`` is the force static friction must supply to keep the
            actuator at rest [N].
        velocity_index: state column of the actuator velocity ``v_0``.
        position_index: state column of the actuator position ``x_0``.
        part_slip, part_stick: with a fractional delay (``delay_fraction`` ``phi > 0``), the
            same two tables for the period's two parts, ``[phi dT, (1 - phi) dT]``:
            ``(num_envs, 2, m, m + 2)`` and ``(num_envs, 2, m - 2, m)`` (each part is first
            tried as one segment; ``(num_envs, 0, ...)`` without).
        delay_fraction: the ``phi`` the parts are for (0: none).
    """

    slip: np.ndarray
    stick: np.ndarray
    holding_row: np.ndarray
    velocity_index: int
    position_index: int
    part_slip: np.ndarray | None = None
    part_stick: np.ndarray | None = None
    delay_fraction: float = 0.0

    def select(self, index: np.ndarray | slice) -> FrictionTables:
        """The tables of the envs in ``index``."""
        return dataclasses.replace(
            self, slip=self.slip[index], stick=self.stick[index],
            holding_row=self.holding_row[index],
            part_slip=None if self.part_slip is None else self.part_slip[index],
            part_stick=None if self.part_stick is None else self.part_stick[index])

    def single(self, env: int = 0) -> FrictionTables:
        """Env ``env``'s tables as a batch of one."""
        return self.select(slice(env, env + 1))


def clamped_tables(a: np.ndarray, b: np.ndarray, velocity_index: int,
                   periods: np.ndarray) -> np.ndarray:
    """``[A_d | B_d]`` ``(len(periods), m, m + 2)`` of the plant ``A, B`` with the actuator mass
    clamped (its acceleration row zeroed), in full: :class:`FrictionTables` keeps a part."""
    a_stick, b_stick = a.copy(), b.copy()
    a_stick[velocity_index] = 0.0
    b_stick[velocity_index] = 0.0
    table = np.concatenate(zoh_discretize(a_stick, b_stick, periods), axis=-1)
    # The clamped mass's own rows are exact by construction: its velocity holds (row e_v) and
    # its position moves by that velocity (row e_x + t e_v), whatever rounding the Pade
    # solve's pivoting spreads into their other entries.
    position_index = 0
    table[..., velocity_index, :] = 0.0
    table[..., velocity_index, velocity_index] = 1.0
    moved = table[..., position_index, velocity_index].copy()
    table[..., position_index, :] = 0.0
    table[..., position_index, position_index] = 1.0
    table[..., position_index, velocity_index] = moved
    return table


def stuck_part(clamped: np.ndarray, velocity_index: int, position_index: int) -> np.ndarray:
    """The part of :func:`clamped_tables` that :attr:`FrictionTables.stick` keeps."""
    m = clamped.shape[-2]
    rows = [i for i in range(m) if i not in (position_index, velocity_index)]
    columns = [j for j in range(m) if j != velocity_index] + [m + INPUT_INTENT_VELOCITY]
    return clamped[..., rows, :][..., columns]


def _tables_one(a: np.ndarray, b: np.ndarray, servo_dt: float, velocity_index: int,
                body_mass: float, levels: int, delay_fraction: float) -> tuple[np.ndarray, ...]:
    periods = servo_dt / 2.0 ** np.arange(levels)
    slip = np.concatenate(zoh_discretize(a, b, periods), axis=-1)
    stick = stuck_part(clamped_tables(a, b, velocity_index, periods), velocity_index, 0)
    holding = body_mass * np.concatenate([a[velocity_index], b[velocity_index]])
    head = delay_fraction * servo_dt
    parts = np.array([head, servo_dt - head]) if delay_fraction > 0.0 else np.zeros(0)
    part_slip = (np.concatenate(zoh_discretize(a, b, parts), axis=-1) if parts.size
                 else np.zeros((0, *slip.shape[1:])))
    part_stick = (stuck_part(clamped_tables(a, b, velocity_index, parts), velocity_index, 0)
                  if parts.size else np.zeros((0, *stick.shape[1:])))
    return slip, stick, holding, part_slip, part_stick


def friction_tables(devices: list, hands: list, servo_dt: float,
                    levels: int = FRICTION_LEVELS,
                    delay_fraction: float = 0.0) -> FrictionTables:
    """Tabulate the exact slip and stick transitions of each env's device-hand plant.

    Args:
        devices: one :class:`~haptic_gym.sim.params.DeviceParams` per env.
        hands: one :class:`~haptic_gym.sim.params.HandParams` (or ``None``) per env.
        servo_dt: servo period [s].
        levels: binary subdivision levels (:data:`FRICTION_LEVELS`).
        delay_fraction: ``phi`` of a fractional delay, in ``[0, 1)``, for the two parts' tables
            (:attr:`FrictionTables.part_slip`); 0 for none.

    Raises:
        ValueError: on mismatched lengths, chains of different lengths, ``levels < 2`` or a
            fraction outside ``[0, 1)``.
    """
    if not 0.0 <= delay_fraction < 1.0:
        raise ValueError(f"friction_tables needs 0 <= delay_fraction < 1, got "
                         f"{delay_fraction!r}")
    if len(devices) != len(hands) or not devices:
        raise ValueError(f"friction_tables needs one hand per device, got {len(devices)} "
                         f"devices and {len(hands)} hands")
    if levels < 2:
        raise ValueError(f"friction_tables needs levels >= 2, got {levels!r}")
    n = chain_length(devices)
    # Static friction holds the body the actuator force accelerates: the actuator mass on a
    # chain; on a one-mass device it carries the hand's mass too.
    parts = [_tables_one(*continuous_matrices(d, h), servo_dt, n, moving_masses(d, h)[0], levels,
                         delay_fraction)
             for d, h in zip(devices, hands, strict=True)]
    split = delay_fraction > 0.0
    return FrictionTables(slip=np.stack([p[0] for p in parts]),
                          stick=np.stack([p[1] for p in parts]),
                          holding_row=np.stack([p[2] for p in parts]),
                          velocity_index=n, position_index=0,
                          part_slip=np.stack([p[3] for p in parts]) if split else None,
                          part_stick=np.stack([p[4] for p in parts]) if split else None,
                          delay_fraction=delay_fraction if split else 0.0)


@numba.njit(cache=True)
def _holding_force(row: np.ndarray, z: np.ndarray, force: float, intent_velocity: float) -> float:
    m = z.shape[0]
    acc = 0.0
    for j in range(m):
        acc += row[j] * z[j]
    return acc + row[m] * force + row[m + 1] * intent_velocity


@numba.njit(cache=True)
def _regime(row: np.ndarray, z: np.ndarray, force: float, intent_velocity: float,
            friction: float, vi: int) -> tuple[int, float]:
    """The regime at the start of a segment: (stick, 0) or (slip, direction)."""
    v = z[vi]
    if v > 0.0:
        return _SLIP, 1.0
    if v < 0.0:
        return _SLIP, -1.0
    held = _holding_force(row, z, force, intent_velocity)
    if abs(held) <= friction:
        return _STICK, 0.0
    return _SLIP, 1.0 if held > 0.0 else -1.0


@numba.njit(cache=True)
def _event(regime: int, direction: float, row: np.ndarray, z: np.ndarray, force: float,
           intent_velocity: float, friction: float, vi: int) -> bool:
    """Whether the segment that ended in ``z`` crossed a friction event."""
    if regime == _SLIP:
        return z[vi] * direction <= 0.0
    return abs(_holding_force(row, z, force, intent_velocity)) > friction


@numba.njit(cache=True)
def _stuck_step(stick: np.ndarray, z: np.ndarray, intent_velocity: float, vi: int, pi: int,
                out: np.ndarray) -> None:
    """One exact segment with the actuator stuck: ``x_0`` and ``v_0 = 0`` hold, every other
    state is its row of the stuck table (:attr:`FrictionTables.stick`), summed left to right
    in the full table's order (:func:`~haptic_gym.sim.plant.transition_step`)."""
    m = z.shape[0]
    row = 0
    for i in range(m):
        if i == pi or i == vi:
            out[i] = z[i]
            continue
        acc = 0.0
        column = 0
        for j in range(m):
            if j == vi:
                continue
            term = stick[row, column] * z[j]
            acc = term if column == 0 else acc + term
            column += 1
        out[i] = acc + stick[row, column] * intent_velocity
        row += 1


@numba.njit(cache=True)
def _segment(regime: int, slip: np.ndarray, stick: np.ndarray, level: int, z: np.ndarray,
             force: float, intent_velocity: float, vi: int, pi: int, out: np.ndarray) -> None:
    """One exact segment of ``dT / 2^level`` in ``regime`` (``force`` net of friction)."""
    if regime == _SLIP:
        transition_step(slip[level], z, force, intent_velocity, out)
    else:
        _stuck_step(stick[level], z, intent_velocity, vi, pi, out)


@numba.njit(cache=True)
def step_env(slip: np.ndarray, stick: np.ndarray, row: np.ndarray, z: np.ndarray,
             force: float, intent_velocity: float, friction: float, vi: int, pi: int,
             trial: np.ndarray) -> float:
    """One servo period of one env with exact stick-slip friction: advances ``z`` to ``z(k+1)``
    in place (``trial``, of ``z``'s shape, is work space) and returns the work friction
    absorbed over the period, ``f_c`` times the actuator's path length [J]."""
    # With no switch the parts' tables are never read: the period's own tables stand in.
    return step_env_switched(slip, stick, slip, stick, row, z, force, force, 0,
                             intent_velocity, friction, vi, pi, trial)


@numba.njit(cache=True)
def step_env_switched(slip: np.ndarray, stick: np.ndarray, part_slip: np.ndarray,
                      part_stick: np.ndarray, row: np.ndarray, z: np.ndarray,
                      force_before: float, force: float, switch: int, intent_velocity: float,
                      friction: float, vi: int, pi: int, trial: np.ndarray) -> float:
    """:func:`step_env` with the actuator force switching within the period: ``force_before``
    over the first ``switch`` of its ``2^(levels - 1)`` finest units, ``force`` over the rest
    (a fractional computation delay, :mod:`haptic_gym.sim.tick`). The switch is a boundary of the
    exact segments like any other, so the friction events are still located within each part.
    Each part is first tried whole, with its own exact table (``part_slip``, ``part_stick``:
    :attr:`FrictionTables.part_slip`); only a part with an event in it is bisected on the
    binary subdivisions. ``switch = 0`` is :func:`step_env` itself."""
    if friction == 0.0 and switch == 0:  # frictionless: exactly the plant's own step
        transition_step(slip[0], z, force, intent_velocity, trial)
        copy_into(trial, z)
        return 0.0
    levels = slip.shape[0]
    total = 1 << (levels - 1)  # the period in units of the finest subdivision
    done = 0
    work = 0.0
    events = 0
    while done < total:
        before = done < switch
        held = force_before if before else force
        regime, direction = _regime(row, z, held, intent_velocity, friction, vi)
        f_seg = held - direction * friction
        check = events < MAX_EVENTS_PER_PERIOD
        remaining = (switch - done) if before else (total - done)
        advanced = 0
        hit = False
        x_start = z[pi]
        whole_part = switch > 0 and (done == 0 or done == switch)
        if whole_part:
            part = 0 if before else 1
            _segment(regime, part_slip, part_stick, part, z, f_seg, intent_velocity, vi, pi,
                     trial)
            if check and _event(regime, direction, row, trial, held, intent_velocity,
                                friction, vi):
                hit = True
            else:
                copy_into(trial, z)
                advanced = remaining
        # Greedy over the binary subdivisions: the largest exact segment that fits and ends
        # before the event is taken; after a rejected one, finer ones bisect towards the event.
        for j in range(levels):
            size = 1 << (levels - 1 - j)
            if advanced + size > remaining:
                continue
            _segment(regime, slip, stick, j, z, f_seg, intent_velocity, vi, pi, trial)
            if check and _event(regime, direction, row, trial, held, intent_velocity,
                                friction, vi):
                hit = True
                continue
            copy_into(trial, z)
            advanced += size
        if hit and advanced < remaining:
            # The event lies within the next finest unit: take it, then apply the event.
            _segment(regime, slip, stick, levels - 1, z, f_seg, intent_velocity, vi, pi, trial)
            copy_into(trial, z)
            advanced += 1
            if regime == _SLIP:
                z[vi] = 0.0  # the actuator stops; the next regime decides stick or reversal
            events += 1
        if regime == _SLIP:
            work += friction * abs(z[pi] - x_start)
        done += advanced
    return work


@numba.njit(cache=True)
def _step_batch(slip: np.ndarray, stick: np.ndarray, rows: np.ndarray, z: np.ndarray,
                force: np.ndarray, intent_velocity: np.ndarray, friction: np.ndarray,
                vi: int, pi: int, out: np.ndarray, work: np.ndarray) -> None:
    trial = np.empty(z.shape[1])
    for e in range(z.shape[0]):
        copy_into(z[e], out[e])
        work[e] = step_env(slip[e], stick[e], rows[e], out[e], force[e], intent_velocity[e],
                           friction[e], vi, pi, trial)


def friction_step(tables: FrictionTables, z: np.ndarray,
                  actuator_force: np.ndarray | float, intent_velocity: np.ndarray | float,
                  coulomb_friction: np.ndarray | float, *, return_work: bool = False):
    """One exact servo period of the plant with stick-slip Coulomb friction on the actuator.

    Args:
        tables: :func:`friction_tables` of the batch (or its ``single`` env).
        z: states ``(num_envs, m)``.
        actuator_force: held ``f_a`` on the actuator mass [N], ``(num_envs,)`` or a float.
        intent_velocity: held ``v_h`` [m/s], likewise.
        coulomb_friction: ``f_c`` [N] >= 0, likewise or a scalar for all.
        return_work: also return the work friction absorbed over the period [J].

    Returns:
        ``z(k+1)``, ``(num_envs, m)`` (and the absorbed work, ``(num_envs,)``, if asked). An
        env with ``f_c = 0`` gets exactly :meth:`LinearPlant.step`'s bits.

    Raises:
        ValueError: when the tables are for another number of envs.
    """
    states = np.ascontiguousarray(z, dtype=float)
    count = states.shape[0]
    force = np.broadcast_to(np.asarray(actuator_force, dtype=float), (count,))
    velocity = np.broadcast_to(np.asarray(intent_velocity, dtype=float), (count,))
    friction = np.broadcast_to(np.asarray(coulomb_friction, dtype=float), (count,))
    if tables.slip.shape[0] != count:
        raise ValueError(f"friction tables for {tables.slip.shape[0]} envs, states for {count}")
    out = np.empty_like(states)
    work = np.empty(count)
    _step_batch(tables.slip, tables.stick, tables.holding_row, states,
                np.ascontiguousarray(force), np.ascontiguousarray(velocity),
                np.ascontiguousarray(friction), tables.velocity_index, tables.position_index,
                out, work)
    return (out, work) if return_work else out
