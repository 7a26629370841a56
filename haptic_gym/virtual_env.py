"""Virtual environments (VEs), impedance causality: sampled position in, force out.

Sign convention (the paper's, Sec. II): every force here is the **port force** ``f``, the force
the device exerts on the VE, so that ``f * v`` is the power flowing *into* the VE. The force the
actuator exerts on the device is ``-f``. A wall occupying ``x < 0`` therefore has
``f = K x + B v`` there (both negative when pushing in), and stores ``S = K x^2 / 2 >= 0``.

Every VE is batched over envs: positions and velocities are ``(num_envs,)`` arrays and every
numeric parameter may be a float (shared) or a ``(num_envs,)`` array (one per env); on the float
path of one env (:mod:`haptic_gym.backend`, :meth:`VirtualEnvironment.single`) everything is a
Python float. A VE returns
its force and, for the model-based reference (paper Sec. IV.1, Eqn. 4), its stored energy ``S(k)``
relative to its initial state and the increment of its dissipated energy ``D``. ``D`` counts only
the *passive* part of the model (negative damping is the defect the reference must not copy: the
paper's Fig. 7 reference is the same wall with ``B = 0``); it is accumulated by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from haptic_gym.backend import ops_for

__all__ = [
    "DampedFieldWall",
    "HeldMass",
    "HuntCrossleyWall",
    "SpringDamperWall",
    "VEOutput",
    "VirtualEnvironment",
]

GRAVITY = 9.81  # [m/s^2]


def _validate(obj: Any, positive: tuple[str, ...] = (), finite: tuple[str, ...] = ()) -> None:
    for name in positive + finite:
        value = np.asarray(getattr(obj, name), dtype=float)
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {value!r}")
        if name in positive and np.any(value <= 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be > 0, got {value!r}")


class VEOutput(NamedTuple):
    """What one VE evaluation returns (all ``(num_envs,)``, or floats on the float path).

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
    """Protocol of a batched VE. Subclasses are frozen dataclasses of their parameters."""

    #: Stiffness [N/m] used to design a fixed virtual coupling (Colgate & Schenkel).
    def design_stiffness(self) -> np.ndarray | float:
        raise NotImplementedError

    def design_damping(self) -> np.ndarray | float:
        """Magnitude of the VE's own damping [N s/m] for the coupling condition."""
        return 0.0

    def initial_state(self, position: np.ndarray) -> dict[str, np.ndarray]:
        """Internal state of the VE for envs starting at ``position`` [m]."""
        return {}

    def evaluate(
        self, position: np.ndarray, velocity: np.ndarray, displacement: np.ndarray,
        state: dict[str, np.ndarray], servo_dt: float,
    ) -> tuple[VEOutput, dict[str, np.ndarray]]:
        """Force and energies at sample ``k`` from the encoder position ``x(k)``, the velocity
        estimate ``v(k)`` and the displacement ``dx(k) = x(k) - x(k-1)``."""
        raise NotImplementedError

    def rendered_energy(self, position: Any, velocity: Any, displacement: Any, out: VEOutput,
                        max_force: Any) -> tuple[Any, Any]:
        """``S(k)`` and ``D(k) - D(k-1)`` of the VE *as rendered* through an actuator that
        saturates at ``max_force`` [J]: the reference for an observer that watches the delivered
        force (:mod:`haptic_gym.servo`, ``observer="delivered"``).

        The default keeps the model's energies, exact while the VE's force stays below the
        saturation; the walls override it with the closed form of their saturated spring.
        """
        return out.stored_energy, out.dissipation_increment

    def select(self, index: np.ndarray) -> VirtualEnvironment:
        """The same VE restricted to the envs in ``index`` (array parameters are sliced)."""
        kwargs = {}
        for f in fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            kwargs[f.name] = value[index] if isinstance(value, np.ndarray) else value
        return type(self)(**kwargs)

    def single(self, env: int = 0) -> VirtualEnvironment:
        """The VE of env ``env`` with every parameter a Python float, for the float path."""
        kwargs = {}
        for f in fields(self):  # type: ignore[arg-type]
            value = np.asarray(getattr(self, f.name), dtype=float)
            kwargs[f.name] = float(value if value.ndim == 0 else value[env])
        return type(self)(**kwargs)


def _saturated_spring_energy(stiffness: Any, depth: Any, max_force: Any) -> Any:
    """``integral_0^|d| min(K s, F) ds`` [J]: the energy a spring of stiffness K stores when
    rendered through an actuator saturating at F, at deflection ``d``.

    With ``d_lim = min(|d|, F / K)`` it is ``K d_lim (|d| - d_lim / 2)``: ``K d^2 / 2`` below
    the saturation, ``F |d| - F^2 / (2 K)`` above it (and finite for ``F = inf``).
    """
    xp = ops_for(depth)
    magnitude = abs(depth)
    limited = xp.clip(magnitude, 0.0, max_force / stiffness)
    return stiffness * limited * (magnitude - 0.5 * limited)


@dataclass(frozen=True)
class SpringDamperWall(VirtualEnvironment):
    """Penalty-based spring-damper wall occupying ``x < wall_position``.

    ``f = K (x - x_w) + B v`` inside, 0 outside (paper Sec. IV: K = 710 N/m, B = -50 N s/m for
    Fig. 7; K = 5000 N/m, B = 0 for the PHANToM experiments). Model reference (Sec. IV.1):
    ``S = K (x - x_w)^2 / 2``, ``dD = max(B, 0) v dx`` inside.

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

    def evaluate(self, position, velocity, displacement, state, servo_dt):
        xp = ops_for(position)
        depth = position - self.wall_position
        inside = depth < 0.0
        force = xp.where(inside, self.stiffness * depth + self.damping * velocity, 0.0)
        stored = xp.where(inside, 0.5 * self.stiffness * depth * depth, 0.0)
        dissip = xp.where(inside, xp.maximum(self.damping, 0.0) * velocity * displacement, 0.0)
        return VEOutput(force, stored, dissip, inside), state

    def rendered_energy(self, position, velocity, displacement, out, max_force):
        """The saturated spring's energy (:func:`_saturated_spring_energy`); ``dD`` counted only
        while the force is not saturated (conservative: a clipped force dissipates less)."""
        xp = ops_for(position)
        depth = position - self.wall_position
        stored = xp.where(depth < 0.0, _saturated_spring_energy(self.stiffness, depth,
                                                                max_force), 0.0)
        unsaturated = abs(out.force) <= max_force
        return stored, xp.where(unsaturated, out.dissipation_increment, 0.0)


@dataclass(frozen=True)
class DampedFieldWall(VirtualEnvironment):
    """A stiff wall at ``x < 0`` next to a highly damped viscous field (resetting problem,
    paper Sec. IV.3).

    Inside ``field_start <= x <= field_end`` the VE is a pure damper ``f = B_f v`` (it dissipates,
    so the PO builds up positive energy there); inside ``x < 0`` it is the spring wall
    ``f = K x`` (+ ``B v``).

    Attributes:
        stiffness: wall K [N/m].
        damping: wall B [N s/m].
        field_damping: B_f of the field [N s/m], > 0.
        field_start: lower edge of the field [m], > 0 (the field does not overlap the wall).
        field_end: upper edge of the field [m].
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

    def evaluate(self, position, velocity, displacement, state, servo_dt):
        xp = ops_for(position)
        inside = position < 0.0
        in_field = xp.logical_and(position >= self.field_start, position <= self.field_end)
        wall_force = self.stiffness * position + self.damping * velocity
        force = xp.where(inside, wall_force, xp.where(in_field, self.field_damping * velocity, 0.0))
        stored = xp.where(inside, 0.5 * self.stiffness * position * position, 0.0)
        dissip = xp.where(
            inside, xp.maximum(self.damping, 0.0) * velocity * displacement,
            xp.where(in_field, self.field_damping * velocity * displacement, 0.0),
        )
        return VEOutput(force, stored, dissip, inside), state

    def rendered_energy(self, position, velocity, displacement, out, max_force):
        """The wall's saturated spring energy (:func:`_saturated_spring_energy`); ``dD`` counted
        only while the force is not saturated."""
        xp = ops_for(position)
        stored = xp.where(position < 0.0, _saturated_spring_energy(self.stiffness, position,
                                                                   max_force), 0.0)
        unsaturated = abs(out.force) <= max_force
        return stored, xp.where(unsaturated, out.dissipation_increment, 0.0)


@dataclass(frozen=True)
class HuntCrossleyWall(VirtualEnvironment):
    """Nonlinear Hunt-Crossley contact at ``x < 0``: the case the model-free reference is for.

    With penetration ``p = max(-x, 0)`` the wall pushes out with
    ``F = max(K p^n + lambda p^n p', 0)`` (never pulls), so the port force is ``f = -F``.
    Model reference: ``S = K p^(n+1) / (n+1)``, ``dD = lambda p^n v dx`` while pushing
    (the elastic part has a closed form, the clamped dissipation only approximately).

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

    def evaluate(self, position, velocity, displacement, state, servo_dt):
        xp = ops_for(position)
        penetration = xp.maximum(-position, 0.0)
        pn = xp.power(penetration, self.exponent)
        elastic = self.stiffness * pn
        push = xp.maximum(elastic - self.damping_ratio * elastic * velocity, 0.0)
        inside = penetration > 0.0
        force = xp.where(inside, -push, 0.0)
        stored = (self.stiffness * xp.power(penetration, self.exponent + 1.0)
                  / (self.exponent + 1.0))
        dissip = xp.where(
            push > 0.0, self.damping_ratio * self.stiffness * pn * velocity * displacement, 0.0
        )
        return VEOutput(force, stored, dissip, inside), state

    def rendered_energy(self, position, velocity, displacement, out, max_force):
        """``integral_0^p min(K s^n, F) ds``: ``K p_l^(n+1) / (n+1) + K p_l^n (p - p_l)`` with
        ``p_l = min(p, (F / K)^(1/n))``; ``dD`` counted only while the force is not saturated."""
        xp = ops_for(position)
        penetration = xp.maximum(-position, 0.0)
        limit = xp.power(max_force / self.stiffness, 1.0 / self.exponent)
        limited = xp.clip(penetration, 0.0, limit)
        pn = xp.power(limited, self.exponent)
        stored = self.stiffness * pn * (limited / (self.exponent + 1.0)
                                        + (penetration - limited))
        unsaturated = abs(out.force) <= max_force
        return stored, xp.where(unsaturated, out.dissipation_increment, 0.0)


@dataclass(frozen=True)
class HeldMass(VirtualEnvironment):
    """A virtual mass held through a virtual coupling, under gravity: an intentionally active VE
    (the cup taken down from a shelf, paper Sec. IV.2). The axis ``x`` points up.

    The VE integrates its mass ``m`` at ``y`` (semi-implicit Euler at the servo rate) under
    gravity and the coupling spring-damper ``(k_c, b_c)`` to the device::

        f = k_c (x - y) + b_c (v - y'),    m y'' = f - m g

    Lowering the mass releases its potential energy into the hand: the port energy goes negative,
    and that release is meant to be felt. Model reference: ``S = m y'^2/2 + m g (y - y_0) +
    k_c (x - y)^2 / 2`` relative to its initial value, ``dD = b_c (v - y')^2 dt``.

    Attributes:
        mass: m [kg].
        coupling_stiffness: k_c [N/m].
        coupling_damping: b_c [N s/m].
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

    def _energy(self, x, y, w):
        stretch = x - y
        return (0.5 * self.mass * w * w + self.mass * GRAVITY * y
                + 0.5 * self.coupling_stiffness * (stretch * stretch))

    def initial_state(self, position: np.ndarray) -> dict[str, np.ndarray]:
        y = position - self.static_sag()
        w = np.zeros_like(position)
        return {"mass_position": y, "mass_velocity": w, "energy0": self._energy(position, y, w)}

    def evaluate(self, position, velocity, displacement, state, servo_dt):
        xp = ops_for(position)
        y, w = state["mass_position"], state["mass_velocity"]
        rel_v = velocity - w
        force = self.coupling_stiffness * (position - y) + self.coupling_damping * rel_v
        w_next = w + servo_dt * (force / self.mass - GRAVITY)
        y_next = y + servo_dt * w_next
        stored = self._energy(position, y, w) - state["energy0"]
        dissip = xp.maximum(self.coupling_damping, 0.0) * rel_v * rel_v * servo_dt
        new_state = {"mass_position": y_next, "mass_velocity": w_next, "energy0": state["energy0"]}
        return VEOutput(force, stored, dissip, xp.full_like(position, True)), new_state
