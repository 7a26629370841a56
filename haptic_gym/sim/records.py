"""The records the compiled code reads, their layouts, plain-loop array helpers, and the entry
point from Python into machine code.

Everything the compiled tick (:mod:`haptic_gym.sim.tick`) and the env core
(:mod:`haptic_gym.tasks.contact.core`) exchange is a structured array, one record per env: the
**loop**
record holds what every env of a batch shares (:data:`LOOP_DTYPE`), the **parameter** records
what is fixed during an episode (:func:`params_dtype`: the plant's transition, the limits, the
VE's parameters, every registered PC law's parameters by name and, when a device has friction,
its stick-slip tables), the **state** records the loop after sensing sample ``k``
(:func:`state_dtype`), and a tick's **record** what it did (:func:`record_dtype`). numba's
on-disk cache for all of it is the package's own (:mod:`haptic_gym._compile_cache`).

The modules of :mod:`haptic_gym.sim` hold the laws (the PC laws, the VEs, the plant, the
stick-slip friction, the tick); the batch-level loops over the tick are
:mod:`haptic_gym.sim.loop`'s.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numba
import numpy as np

from haptic_gym.sim.laws import pc_laws
from haptic_gym.sim.virtual_env import VE_PARAM_DIM, VE_STATE_FIELDS

__all__ = [
    "LOOP_DTYPE",
    "RECORD_KEYS",
    "PackedLoop",
    "compiled_entry_point",
    "copy_into",
    "fill",
    "params_dtype",
    "record_dtype",
    "records",
    "row_records",
    "state_dtype",
]


def records(shape: int | tuple[int, ...], dtype: np.dtype) -> np.recarray:
    """Zeroed records of ``dtype``: a structured array whose elements read their fields as
    attributes, both in compiled code and, with ``NUMBA_DISABLE_JIT=1``, in plain Python."""
    return np.zeros(shape, dtype=dtype).view(np.recarray)


#: What every env of a batch shares.
LOOP_DTYPE = np.dtype([
    ("servo_dt", "f8"),            # dT [s]
    ("encoder_resolution", "f8"),  # q [m], 0: ideal
    ("ve_kind", "i8"),             # VirtualEnvironment.KIND
    ("pc_law", "i8"),              # the law's code (haptic_gym.sim.laws.pc_code)
    ("observer", "i8"),            # position in OBSERVER_PORTS
    ("velocity_index", "i8"),      # state column of the actuator velocity (stick-slip)
    ("delay_switch", "i8"),        # where the held force switches in a period [dT / 2^23]
    ("delay_fraction", "f8"),      # the same as a fraction phi of the period (0: whole samples)
], align=True)


@functools.cache
def params_dtype(state_dim: int, friction_levels: int = 0, friction_parts: int = 0) -> np.dtype:
    """One env's parameters, fixed during an episode, for a plant of ``state_dim`` states, with
    stick-slip tables of ``friction_levels`` levels (0 for a batch without friction) and of
    ``friction_parts`` parts of a period (2 with a fractional delay, else 0;
    :class:`haptic_gym.sim.friction.FrictionTables` explains them)."""
    transition = (state_dim, state_dim + 2)
    return np.dtype([
        ("transition", "f8", transition),  # [A_d | B_d] ([A_d | Gamma_new | B_v]: split)
        ("previous_force", "f8", (state_dim,)),  # Gamma_prev of a split period (else 0)
        ("max_force", "f8"),          # actuator saturation [N]
        ("coulomb_friction", "f8"),   # f_c [N]
        ("ve", "f8", (VE_PARAM_DIM,)),  # the VE's packed parameters
        ("physical_damping", "f8"),   # the device's own damping b [N s/m]
        # Every registered law's parameters, by their fields (haptic_gym.sim.laws).
        *[(parameter.field, "f8") for pc_law in pc_laws() for parameter in pc_law.parameters],
        ("slip", "f8", (friction_levels, *transition)),   # [A_d | B_d] over dT / 2^j, slipping
        # The stuck actuator's part of the same (FrictionTables.stick).
        ("stick", "f8", (friction_levels, max(state_dim - 2, 0), state_dim)),
        ("holding", "f8", (state_dim + 2,)),  # m_0 [A | B] of the actuator's acceleration row
        # The same two tables for a fractional delay's two parts of the period.
        ("part_slip", "f8", (friction_parts, *transition)),
        ("part_stick", "f8", (friction_parts, max(state_dim - 2, 0), state_dim)),
    ], align=True)


@functools.cache
def state_dtype(state_dim: int, delay_steps: int) -> np.dtype:
    """One env's loop state after sensing sample ``k``; ``delay_steps`` is the delay line's
    length (the whole samples of the delay, one more with a fraction)."""
    return np.dtype([
        ("plant", "f8", (state_dim,)),   # z(t_k)
        ("position", "f8"),              # x(k) [m]
        ("displacement", "f8"),          # dx(k) [m]
        ("velocity", "f8"),              # v(k) = dx / dT [m/s]
        ("observed_energy", "f8"),       # E_obsv(k) [J]
        ("ve_force", "f8"),              # f_2(k) [N]
        ("reference_force", "f8"),       # f_2 at the observed port [N]
        ("model_reference", "f8"),       # S(k) + D(k) [J]
        ("model_free_reference", "f8"),  # E_mf(k), Eqn. 6 [J]
        ("dissipated_energy", "f8"),     # D(k) [J]
        # The physical port, whatever the observer watches: the work the device's delivered
        # force did on the VE side, sum of sat(f_1) (x_0(t_i+1) - x_0(t_i)) over [t_0, t_k),
        # the actuator's true displacement (not the encoder's) [J]; and the VE's energy as
        # rendered through the saturation, S_r(k) + D_r(k) [J], with D_r(k) accumulated.
        ("port_work", "f8"),
        ("rendered_reference", "f8"),
        ("rendered_dissipated", "f8"),
        ("in_contact", "?"),
        ("ve_state", "f8", (len(VE_STATE_FIELDS),)),
        ("pc_energy", "f8"),             # a reservoir PC law's energy (EBA, tank, PSPM) [J]
        ("pc_proxy", "f8"),              # the virtual coupling's proxy y [m]
        ("port_force", "f8"),            # f_1 applied over [t_k-1, t_k) [N] (its time mean)
        ("applied_force", "f8"),         # sat(f_1) over [t_k-1, t_k) [N] (its time mean)
        ("delay_queue", "f8", (delay_steps,)),  # f_1 computed, not yet applied, oldest first
        # Work space of the plant step; carries nothing from one tick to the next (a field of
        # the record, not an array argument, which would cost a reference count a tick).
        ("work", "f8", (state_dim,)),
    ], align=True)


#: The record of one tick (:func:`step`, :func:`haptic_gym.tasks.contact.rollout.rollout`).
RECORD_KEYS = ("position", "displacement", "velocity", "ve_force", "pc_force", "port_force",
               "applied_force", "observed_energy", "model_reference", "model_free_reference",
               "predicted_energy", "in_contact", "plant")


@functools.cache
def record_dtype(state_dim: int) -> np.dtype:
    """One env's record of sample ``k`` (:data:`RECORD_KEYS`)."""
    return np.dtype([(key, "?") if key == "in_contact" else
                     (key, "f8", (state_dim,)) if key == "plant" else (key, "f8")
                     for key in RECORD_KEYS], align=True)


class PackedLoop(NamedTuple):
    """A configuration as the compiled tick reads it.

    Attributes:
        loop: ``(1,)`` :data:`LOOP_DTYPE`.
        params: ``(num_envs,)`` :func:`params_dtype`.
    """

    loop: np.ndarray
    params: np.ndarray


def row_records(num_envs: int, width: int, dtype: type) -> np.ndarray:
    """``num_envs`` records of one field, ``values``: ``width`` numbers of ``dtype`` per env.
    ``rows["values"]`` is the same memory as a C-contiguous ``(num_envs, width)`` array."""
    return records(num_envs, np.dtype([("values", dtype, (width,))]))


def compiled_entry_point(dispatcher, *arg_sets: tuple):
    """The machine code ``dispatcher`` compiled for the types of the argument tuples (all of
    one signature), callable without numba's per-call type dispatch (which costs a tenth of the
    single env's step: ``python -m tools.bench``). The dispatcher itself when JIT is
    disabled (``NUMBA_DISABLE_JIT=1``) or the tuples' types differ."""
    overloads = getattr(dispatcher, "overloads", None)
    if not overloads:
        return dispatcher
    signatures = {tuple(numba.typeof(arg) for arg in args) for args in arg_sets}
    compiled = overloads.get(signatures.pop()) if len(signatures) == 1 else None
    return dispatcher if compiled is None else compiled.entry_point


@numba.njit(cache=True)
def copy_into(source: np.ndarray, target: np.ndarray) -> None:
    """``target[:] = source`` for 1-D arrays, as a plain loop (numba's slice assignment costs
    about as much as a plant step)."""
    for i in range(source.shape[0]):
        target[i] = source[i]


@numba.njit(cache=True)
def fill(target: np.ndarray, value: float) -> None:
    """``target[:] = value`` for a 1-D array, as a plain loop (see :func:`copy_into`)."""
    for i in range(target.shape[0]):
        target[i] = value
