"""Virtual environments (VEs), impedance causality: sampled position in, force out.

Sign convention (the paper's, Sec. II): every force here is the **port force** ``f``, the force
the device exerts on the VE, so that ``f * v`` is the power flowing *into* the VE. The force the
actuator exerts on the device is ``-f``. A wall occupying ``x < 0`` therefore has
``f = K x + B v`` there (both negative when pushing in), and stores ``S = K x^2 / 2 >= 0``.

Each VE is a frozen dataclass of its parameters (a float shared by every env, or a
``(num_envs,)`` array, one per env) and one compiled law (numba), evaluated per env inside the
servo tick (:func:`ve_evaluate`, dispatched on the VE's :attr:`~VirtualEnvironment.KIND`). Each
class is declared once, beside its compiled law (:func:`register_ve`: its force, its stored and
dissipated energies, as rendered through a saturating actuator, and its state at rest, the
parameters read by name through :func:`parameter_index`); its ``KIND`` is its position in that
registry. :meth:`VirtualEnvironment.evaluate` runs that same law over a batch from Python. A VE
returns its force and, for the model-based reference (paper Sec. IV.1, Eqn. 4), its stored
energy ``S(k)`` relative to its initial state and the increment of its dissipated energy ``D``.
``D`` counts only the *passive* part of the model (negative damping is the defect the reference
must not copy: the paper's Fig. 7 reference is the same wall with ``B = 0``); it is accumulated
by the caller.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple

import numba
import numpy as np

from haptic_gym.sim.switch import compiled_switch

__all__ = [
    "VE_PARAM_DIM",
    "VE_STATE_FIELDS",
    "DampedFieldWall",
    "HeldMass",
    "HuntCrossleyWall",
    "SpringDamperWall",
    "VEOutput",
    "VirtualEnvironment",
    "parameter_index",
    "register_ve",
    "ve_evaluate",
    "ve_evaluate_batch",
    "ve_initial_state",
    "ve_initial_state_batch",
    "ve_rendered_batch",
    "ve_rendered_energy",
]

#: Length of the packed parameter vector every VE kind fits in (its fields, in order, then 0).
VE_PARAM_DIM = 5
#: The VE's internal state, per env (only the held mass has one; the walls leave it at 0).
VE_STATE_FIELDS = ("mass_position", "mass_velocity", "energy0")

GRAVITY = 9.81  # [m/s^2]


def _validate(obj: Any, positive: tuple[str, ...] = (), finite: tuple[str, ...] = ()) -> None:
    for name in positive + finite:
        value = np.asarray(getattr(obj, name), dtype=float)
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {value!r}")
        if name in positive and np.any(value <= 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be > 0, got {value!r}")


class VEOutput(NamedTuple):
    """What one VE evaluation returns (all ``(num_envs,)``).

    Attributes:
        force: port force ``f_2(k)`` [N] (power into the VE is ``f * v``).
        stored_energy: ``S(k)`` relative to the VE's initial state [J].
        dissipation_increment: ``D(k) - D(k-1)``, passive part of the model only [J].
        in_contact: whether the VE is touching (for metrics and the observation).
    """

    force: Any
    stored_energy: Any
    dissipation_increment: Any
    in_contact: Any


class VirtualEnvironment:
    """Protocol of a batched VE. Subclasses are frozen dataclasses of their parameters, whose
    fields (in order) are the packed parameters of its compiled law; each is declared once,
    beside its class, with :func:`register_ve` (which gives it its ``KIND``)."""

    #: Dispatch code of the compiled law (:func:`ve_evaluate`): the class's position in the
    #: registry (:func:`register_ve`).
    KIND: ClassVar[int] = -1

    def design_stiffness(self) -> np.ndarray | float:
        """Stiffness [N/m] used to design a fixed virtual coupling (Colgate & Schenkel)."""
        raise NotImplementedError

    def design_damping(self) -> np.ndarray | float:
        """Magnitude of the VE's own damping [N s/m] for the coupling condition."""
        return 0.0

    def packed(self, num_envs: int) -> np.ndarray:
        """The parameters of every env as the compiled law reads them, ``(num_envs,
        VE_PARAM_DIM)``: the dataclass fields in order, zero-padded."""
        out = np.zeros((num_envs, VE_PARAM_DIM))
        for column, f in enumerate(fields(self)):  # type: ignore[arg-type]
            out[:, column] = getattr(self, f.name)
        return out

    def initial_state(self, position: np.ndarray) -> dict[str, np.ndarray]:
        """Internal state of the VE for envs starting at ``position`` [m]
        (:func:`ve_initial_state`), by :data:`VE_STATE_FIELDS` name; empty for a VE without
        one."""
        x = np.atleast_1d(np.asarray(position, dtype=float))
        state = np.zeros((x.size, len(VE_STATE_FIELDS)))
        ve_initial_state_batch(self.KIND, self.packed(x.size), x, state)
        return self._state_dict(state)

    def _state_dict(self, state: np.ndarray) -> dict[str, np.ndarray]:
        if self.KIND != HELD_MASS:
            return {}
        return {name: state[:, j].copy() for j, name in enumerate(VE_STATE_FIELDS)}

    def evaluate(
        self, position: np.ndarray, velocity: np.ndarray, displacement: np.ndarray,
        state: dict[str, np.ndarray], servo_dt: float,
    ) -> tuple[VEOutput, dict[str, np.ndarray]]:
        """Force and energies at sample ``k`` from the encoder position ``x(k)``, the velocity
        estimate ``v(k)`` and the displacement ``dx(k) = x(k) - x(k-1)`` (the compiled law,
        :func:`ve_evaluate`, over a batch).

        Args:
            position, velocity, displacement: ``(num_envs,)`` [m], [m/s], [m].
            state: the VE's state (:meth:`initial_state`); not modified.
            servo_dt: servo period [s].

        Returns:
            The output at sample ``k`` and the VE's state after it.
        """
        x = np.atleast_1d(np.asarray(position, dtype=float))
        n = x.size
        v = np.ascontiguousarray(np.broadcast_to(velocity, (n,)), dtype=float)
        dx = np.ascontiguousarray(np.broadcast_to(displacement, (n,)), dtype=float)
        ve_state = np.zeros((n, len(VE_STATE_FIELDS)))
        for j, name in enumerate(VE_STATE_FIELDS):
            if name in state:
                ve_state[:, j] = state[name]
        out = np.empty((3, n))
        contact = np.empty(n, dtype=np.bool_)
        ve_evaluate_batch(self.KIND, self.packed(n), x, v, dx, ve_state, float(servo_dt), out,
                          contact)
        return VEOutput(out[0], out[1], out[2], contact), self._state_dict(ve_state)

    def rendered_energy(self, position: Any, velocity: Any, displacement: Any, out: VEOutput,
                        max_force: Any) -> tuple[Any, Any]:
        """``S(k)`` and ``D(k) - D(k-1)`` of the VE *as rendered* through an actuator that
        saturates at ``max_force`` [J] (:func:`ve_rendered_energy` over a batch): the reference
        for an observer that watches the delivered force (:mod:`haptic_gym.sim.tick`,
        ``observer="delivered"``)."""
        x = np.atleast_1d(np.asarray(position, dtype=float))
        n = x.size

        def row(value: Any) -> np.ndarray:
            return np.ascontiguousarray(np.broadcast_to(value, (n,)), dtype=float)

        result = np.empty((2, n))
        ve_rendered_batch(self.KIND, self.packed(n), x, row(out.force),
                          row(out.stored_energy), row(out.dissipation_increment),
                          row(max_force), result)
        return result[0], result[1]


#: The registered VE classes, in code order, and their compiled functions (:func:`register_ve`).
_VE_CLASSES: list[type] = []
_VE_FUNCTIONS: list[tuple] = []


def parameter_index(cls: type) -> tuple:
    """The packed position of each of a VE class's parameters, by name (a named tuple of ints
    the compiled law reads its parameters with: ``params[_P.stiffness]``)."""
    names = [f.name for f in fields(cls)]
    if len(names) > VE_PARAM_DIM:
        raise ValueError(f"{cls.__name__} has {len(names)} parameters; the packed vector holds "
                         f"{VE_PARAM_DIM} (VE_PARAM_DIM)")
    return namedtuple(f"{cls.__name__}Parameters", names)(*range(len(names)))


def register_ve(cls: type, evaluate: Any, rendered_energy: Any, initial_state: Any) -> type:
    """Declare a VE class and its compiled law, once; sets ``cls.KIND`` (its code). Called
    beside each class in this module: the dispatch table is built at the module's end.

    Args:
        cls: the frozen dataclass of its parameters.
        evaluate: compiled ``(params, x, v, dx, state, dT) -> (f_2, S, dD, in_contact)``.
        rendered_energy: compiled ``(params, x, f_2, S, dD, F_max) -> (S, dD)`` as rendered
            through an actuator saturating at ``F_max``.
        initial_state: compiled ``(params, x_0, state) -> None`` writing its state at rest
            (``state`` zeroed before).
    """
    if cls in _VE_CLASSES:
        raise ValueError(f"{cls.__name__} is registered already")
    cls.KIND = len(_VE_CLASSES)
    _VE_CLASSES.append(cls)
    _VE_FUNCTIONS.append((cls.KIND, evaluate, rendered_energy, initial_state))
    return cls


@numba.njit(cache=True)
def _no_state(params: np.ndarray, position: float, state: np.ndarray) -> None:
    return None


@numba.njit(cache=True)
def _model_energies(params: np.ndarray, position: float, force: float, stored: float,
                    dissipation: float, max_force: float) -> tuple[float, float]:
    return stored, dissipation


@numba.njit(cache=True)
def _saturated_spring_energy(stiffness: float, depth: float, max_force: float) -> float:
    """``integral_0^|d| min(K s, F) ds`` [J]: the energy a spring of stiffness K stores when
    rendered through an actuator saturating at F, at deflection ``d``.

    With ``d_lim = min(|d|, F / K)`` it is ``K d_lim (|d| - d_lim / 2)``: ``K d^2 / 2`` below
    the saturation, ``F |d| - F^2 / (2 K)`` above it (and finite for ``F = inf``).
    """
    magnitude = abs(depth)
    limited = min(max(magnitude, 0.0), max_force / stiffness)
    return stiffness * limited * (magnitude - 0.5 * limited)


@dataclass(frozen=True)
class SpringDamperWall(VirtualEnvironment):
    """Penalty-based spring-damper wall occupying ``x < wall_position``.

    ``f = K (x - x_w) + B v`` inside, 0 outside (paper Sec. IV: K = 710 N/m, B = -50 N s/m for
    Fig. 7; K = 5000 N/m, B = 0 for the PHANToM experiments). Model reference (Sec. IV.1):
    ``S = K (x - x_w)^2 / 2``, ``dD = max(B, 0) v dx`` inside. As rendered through a saturating
    actuator: the saturated spring's energy (:func:`_saturated_spring_energy`), ``dD`` counted
    only while the force is not saturated (conservative: a clipped force dissipates less).

    Attributes:
        stiffness: K [N/m].
        damping: B [N s/m], any sign (negative damping makes the wall active).
        wall_position: x_w [m].
    """

    stiffness: float | np.ndarray = 5000.0
    damping: float | np.ndarray = 0.0
    wall_position: float | np.ndarray = 0.0

    def __post_init__(self) -> None:
        _validate(self, positive=("stiffness",), finite=("damping", "wall_position"))

    def design_stiffness(self) -> np.ndarray | float:
        return self.stiffness

    def design_damping(self) -> np.ndarray | float:
        return np.abs(self.damping)


_SD = parameter_index(SpringDamperWall)


@numba.njit(cache=True)
def _spring_damper_wall(params: np.ndarray, position: float, velocity: float,
                        displacement: float, state: np.ndarray,
                        servo_dt: float) -> tuple[float, float, float, bool]:
    stiffness, damping = params[_SD.stiffness], params[_SD.damping]
    depth = position - params[_SD.wall_position]
    if depth < 0.0:
        return (stiffness * depth + damping * velocity, 0.5 * stiffness * depth * depth,
                max(damping, 0.0) * velocity * displacement, True)
    return 0.0, 0.0, 0.0, False


@numba.njit(cache=True)
def _spring_damper_wall_rendered(params: np.ndarray, position: float, force: float,
                                 stored: float, dissipation: float,
                                 max_force: float) -> tuple[float, float]:
    depth = position - params[_SD.wall_position]
    rendered = (_saturated_spring_energy(params[_SD.stiffness], depth, max_force)
                if depth < 0.0 else 0.0)
    return rendered, dissipation if abs(force) <= max_force else 0.0


register_ve(SpringDamperWall, _spring_damper_wall, _spring_damper_wall_rendered, _no_state)


@dataclass(frozen=True)
class DampedFieldWall(VirtualEnvironment):
    """A stiff wall at ``x < 0`` next to a highly damped viscous field (resetting problem,
    paper Sec. IV.3).

    Inside ``field_start <= x <= field_end`` the VE is a pure damper ``f = B_f v`` (it dissipates,
    so the PO builds up positive energy there); inside ``x < 0`` it is the spring wall
    ``f = K x`` (+ ``B v``). As rendered: the wall's saturated spring energy, ``dD`` counted only
    while the force is not saturated.

    Attributes:
        stiffness: wall K [N/m].
        damping: wall B [N s/m].
        field_damping: B_f of the field [N s/m], > 0.
        field_start: lower edge of the field [m], > 0 (the field does not overlap the wall).
        field_end: upper edge of the field [m].

    Raises:
        ValueError: naming the parameter that is not finite or not positive, or when
            the field ends below its start.
    """

    stiffness: float | np.ndarray = 5000.0
    damping: float | np.ndarray = 0.0
    field_damping: float | np.ndarray = 15.0
    field_start: float | np.ndarray = 0.02
    field_end: float | np.ndarray = 0.08

    def __post_init__(self) -> None:
        _validate(self, positive=("stiffness", "field_damping", "field_start", "field_end"),
                  finite=("damping",))
        if np.any(np.asarray(self.field_end) <= np.asarray(self.field_start)):
            raise ValueError("DampedFieldWall.field_end must be above field_start")

    def design_stiffness(self) -> np.ndarray | float:
        return self.stiffness

    def design_damping(self) -> np.ndarray | float:
        return np.maximum(np.abs(self.damping), self.field_damping)


_DF = parameter_index(DampedFieldWall)


@numba.njit(cache=True)
def _damped_field_wall(params: np.ndarray, position: float, velocity: float,
                       displacement: float, state: np.ndarray,
                       servo_dt: float) -> tuple[float, float, float, bool]:
    stiffness, damping = params[_DF.stiffness], params[_DF.damping]
    field_damping = params[_DF.field_damping]
    if position < 0.0:
        return (stiffness * position + damping * velocity, 0.5 * stiffness * position * position,
                max(damping, 0.0) * velocity * displacement, True)
    if params[_DF.field_start] <= position <= params[_DF.field_end]:
        return field_damping * velocity, 0.0, field_damping * velocity * displacement, False
    return 0.0, 0.0, 0.0, False


@numba.njit(cache=True)
def _damped_field_wall_rendered(params: np.ndarray, position: float, force: float,
                                stored: float, dissipation: float,
                                max_force: float) -> tuple[float, float]:
    rendered = (_saturated_spring_energy(params[_DF.stiffness], position, max_force)
                if position < 0.0 else 0.0)
    return rendered, dissipation if abs(force) <= max_force else 0.0


register_ve(DampedFieldWall, _damped_field_wall, _damped_field_wall_rendered, _no_state)


@dataclass(frozen=True)
class HuntCrossleyWall(VirtualEnvironment):
    """Nonlinear Hunt-Crossley contact at ``x < 0``: the case the model-free reference is for.

    With penetration ``p = max(-x, 0)`` the wall pushes out with
    ``F = max(K p^n + lambda p^n p', 0)`` (never pulls), so the port force is ``f = -F``.
    Model reference: ``S = K p^(n+1) / (n+1)``, ``dD = lambda p^n v dx`` while pushing
    (the elastic part has a closed form, the clamped dissipation only approximately). As
    rendered: ``integral_0^p min(K s^n, F) ds = K p_l^(n+1) / (n+1) + K p_l^n (p - p_l)`` with
    ``p_l = min(p, (F / K)^(1/n))``; ``dD`` counted only while the force is not saturated.

    Attributes:
        stiffness: K [N/m^n].
        exponent: n [-], typically 1.5 (Hertzian).
        damping_ratio: lambda / K [s/m].
    """

    stiffness: float | np.ndarray = 1.58e5
    exponent: float | np.ndarray = 1.5
    damping_ratio: float | np.ndarray = 0.2

    def __post_init__(self) -> None:
        _validate(self, positive=("stiffness", "exponent"), finite=("damping_ratio",))

    def design_stiffness(self) -> np.ndarray | float:
        # Tangent stiffness at 1 mm penetration, the scale of haptic contact.
        return self.exponent * self.stiffness * 1e-3 ** (self.exponent - 1.0)


_HC = parameter_index(HuntCrossleyWall)


@numba.njit(cache=True)
def _hunt_crossley_wall(params: np.ndarray, position: float, velocity: float,
                        displacement: float, state: np.ndarray,
                        servo_dt: float) -> tuple[float, float, float, bool]:
    stiffness, exponent = params[_HC.stiffness], params[_HC.exponent]
    damping_ratio = params[_HC.damping_ratio]
    penetration = max(-position, 0.0)
    pn = penetration ** exponent
    elastic = stiffness * pn
    push = max(elastic - damping_ratio * elastic * velocity, 0.0)
    inside = penetration > 0.0
    force = -push if inside else 0.0
    stored = stiffness * penetration ** (exponent + 1.0) / (exponent + 1.0)
    dissipation = (damping_ratio * stiffness * pn * velocity * displacement if push > 0.0
                   else 0.0)
    return force, stored, dissipation, inside


@numba.njit(cache=True)
def _hunt_crossley_wall_rendered(params: np.ndarray, position: float, force: float,
                                 stored: float, dissipation: float,
                                 max_force: float) -> tuple[float, float]:
    stiffness, exponent = params[_HC.stiffness], params[_HC.exponent]
    penetration = max(-position, 0.0)
    limit = (max_force / stiffness) ** (1.0 / exponent)
    limited = min(max(penetration, 0.0), limit)
    pn = limited ** exponent
    rendered = stiffness * pn * (limited / (exponent + 1.0) + (penetration - limited))
    return rendered, dissipation if abs(force) <= max_force else 0.0


register_ve(HuntCrossleyWall, _hunt_crossley_wall, _hunt_crossley_wall_rendered, _no_state)


@dataclass(frozen=True)
class HeldMass(VirtualEnvironment):
    """A virtual mass held through a virtual coupling, under gravity: an intentionally active VE
    (the cup taken down from a shelf, paper Sec. IV.2). The axis ``x`` points up.

    The VE integrates its mass ``m`` at ``y`` (semi-implicit Euler at the servo rate) under
    gravity and the coupling spring-damper ``(k_c, b_c)`` to the device::

        f = k_c (x - y) + b_c (v - y'),    m y'' = f - m g

    Lowering the mass releases its potential energy into the hand: the port energy goes negative,
    and that release is meant to be felt. Model reference: ``S = m y'^2/2 + m g (y - y_0) +
    k_c (x - y)^2 / 2`` relative to its initial value, ``dD = b_c (v - y')^2 dt``. It starts at
    rest at its static sag below the device.

    Attributes:
        mass: m [kg].
        coupling_stiffness: k_c [N/m].
        coupling_damping: b_c [N s/m] (the VE's own damper, not a passivity controller's).
    """

    mass: float | np.ndarray = 0.4
    coupling_stiffness: float | np.ndarray = 800.0
    coupling_damping: float | np.ndarray = 2.0

    def __post_init__(self) -> None:
        _validate(self, positive=("mass", "coupling_stiffness"), finite=("coupling_damping",))

    def design_stiffness(self) -> np.ndarray | float:
        return self.coupling_stiffness

    def design_damping(self) -> np.ndarray | float:
        return np.abs(self.coupling_damping)

    def static_sag(self) -> np.ndarray | float:
        """Coupling deflection ``x - y`` that holds the mass still [m]."""
        return self.mass * GRAVITY / self.coupling_stiffness


@numba.njit(cache=True)
def _held_mass_energy(mass: float, coupling_stiffness: float, position: float,
                      mass_position: float, mass_velocity: float) -> float:
    """``m y'^2 / 2 + m g y + k_c (x - y)^2 / 2`` [J]."""
    stretch = position - mass_position
    return (0.5 * mass * mass_velocity * mass_velocity + mass * GRAVITY * mass_position
            + 0.5 * coupling_stiffness * (stretch * stretch))


_HM = parameter_index(HeldMass)


@numba.njit(cache=True)
def _held_mass(params: np.ndarray, position: float, velocity: float, displacement: float,
               state: np.ndarray, servo_dt: float) -> tuple[float, float, float, bool]:
    mass, coupling_stiffness = params[_HM.mass], params[_HM.coupling_stiffness]
    coupling_damping = params[_HM.coupling_damping]
    y, w = state[0], state[1]
    relative_velocity = velocity - w
    force = coupling_stiffness * (position - y) + coupling_damping * relative_velocity
    w_next = w + servo_dt * (force / mass - GRAVITY)
    state[0] = y + servo_dt * w_next
    state[1] = w_next
    stored = _held_mass_energy(mass, coupling_stiffness, position, y, w) - state[2]
    dissipation = max(coupling_damping, 0.0) * relative_velocity * relative_velocity * servo_dt
    return force, stored, dissipation, True


@numba.njit(cache=True)
def _held_mass_initial_state(params: np.ndarray, position: float, state: np.ndarray) -> None:
    mass, stiffness = params[_HM.mass], params[_HM.coupling_stiffness]
    state[0] = position - mass * GRAVITY / stiffness
    state[2] = _held_mass_energy(mass, stiffness, position, state[0], 0.0)


# The held mass keeps its model energies as rendered, exact while its force stays below the
# saturation.
register_ve(HeldMass, _held_mass, _model_energies, _held_mass_initial_state)

#: The dispatch codes of the VE classes (their ``KIND``), as the tick and the laws name them.
SPRING_DAMPER_WALL, DAMPED_FIELD_WALL = SpringDamperWall.KIND, DampedFieldWall.KIND
HUNT_CROSSLEY_WALL, HELD_MASS = HuntCrossleyWall.KIND, HeldMass.KIND
#: The registry as the compiled dispatch reads it: per class, its code and its functions.
_VE_TABLE = tuple(_VE_FUNCTIONS)


_initial_state_of_kind = compiled_switch(
    "initial_state_of_kind", ("kind", "params", "position", "state"), "kind",
    [(entry[0], entry[3]) for entry in _VE_TABLE], "None",
    passed=("params", "position", "state"))
_evaluate_kind = compiled_switch(
    "evaluate_kind", ("kind", "params", "position", "velocity", "displacement", "state",
                      "servo_dt"), "kind",
    [(entry[0], entry[1]) for entry in _VE_TABLE], "(0.0, 0.0, 0.0, False)",
    passed=("params", "position", "velocity", "displacement", "state", "servo_dt"))
_rendered_energy_of_kind = compiled_switch(
    "rendered_energy_of_kind", ("kind", "params", "position", "force", "stored", "dissipation",
                                "max_force"), "kind",
    [(entry[0], entry[2]) for entry in _VE_TABLE], "(stored, dissipation)",
    passed=("params", "position", "force", "stored", "dissipation", "max_force"))


@numba.njit(cache=True)
def ve_initial_state(kind: int, params: np.ndarray, position: float, state: np.ndarray) -> None:
    """Write the VE's state for an env starting at ``position`` [m] into ``state``
    (:data:`VE_STATE_FIELDS`; zeros for a VE without one)."""
    for j in range(state.shape[0]):
        state[j] = 0.0
    _initial_state_of_kind(kind, params, position, state)


@numba.njit(cache=True)
def ve_evaluate(kind: int, params: np.ndarray, position: float, velocity: float,
                displacement: float, state: np.ndarray,
                servo_dt: float) -> tuple[float, float, float, bool]:
    """The VE of kind ``kind`` at sample ``k``: port force ``f_2(k)`` [N], stored energy
    ``S(k)`` [J], dissipation increment ``D(k) - D(k-1)`` [J] and the contact flag.

    Args:
        kind: the VE class's ``KIND``.
        params: its packed parameters (:meth:`VirtualEnvironment.packed`).
        position, velocity, displacement: ``x(k)`` [m], ``v(k)`` [m/s], ``dx(k)`` [m].
        state: the VE's state, advanced in place to after sample ``k``.
        servo_dt: servo period [s].
    """
    return _evaluate_kind(kind, params, position, velocity, displacement, state, servo_dt)


@numba.njit(cache=True)
def ve_rendered_energy(kind: int, params: np.ndarray, position: float, force: float,
                       stored: float, dissipation: float,
                       max_force: float) -> tuple[float, float]:
    """``S(k)`` and ``D(k) - D(k-1)`` of the VE *as rendered* through an actuator saturating
    at ``max_force`` [J] (each class's docstring gives its closed form)."""
    return _rendered_energy_of_kind(kind, params, position, force, stored, dissipation,
                                    max_force)


# The batch forms the VE classes' methods call (one env per row).


@numba.njit(cache=True)
def ve_initial_state_batch(kind: int, params: np.ndarray, position: np.ndarray,
                           state: np.ndarray) -> None:
    """:func:`ve_initial_state` for every row."""
    for env in range(position.shape[0]):
        ve_initial_state(kind, params[env], position[env], state[env])


@numba.njit(cache=True)
def ve_evaluate_batch(kind: int, params: np.ndarray, position: np.ndarray, velocity: np.ndarray,
                      displacement: np.ndarray, state: np.ndarray, servo_dt: float,
                      out: np.ndarray, contact: np.ndarray) -> None:
    """:func:`ve_evaluate` for every row: ``out`` ``(3, n)`` receives the force and the two
    energies, ``contact`` ``(n,)`` the flags."""
    for env in range(position.shape[0]):
        out[0, env], out[1, env], out[2, env], contact[env] = ve_evaluate(
            kind, params[env], position[env], velocity[env], displacement[env], state[env],
            servo_dt)


@numba.njit(cache=True)
def ve_rendered_batch(kind: int, params: np.ndarray, position: np.ndarray, force: np.ndarray,
                      stored: np.ndarray, dissipation: np.ndarray, max_force: np.ndarray,
                      out: np.ndarray) -> None:
    """:func:`ve_rendered_energy` for every row: ``out`` ``(2, n)``."""
    for env in range(position.shape[0]):
        out[0, env], out[1, env] = ve_rendered_energy(
            kind, params[env], position[env], force[env], stored[env], dissipation[env],
            max_force[env])
