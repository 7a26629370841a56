"""Passivity observers, reference energies and passivity controllers: one implementation each.

Sign convention (paper Sec. II): power *into* the VE port is positive. Forces are port forces
(:mod:`haptic_gym.sim.virtual_env`): ``f_1`` is the force the device actually exerted on the VE port
over an interval (the VE force plus the PC force, after saturation and delay), ``dx(k) = x(k) -
x(k-1)`` the encoder displacement over it. Each law is compiled once (numba) as a NumPy ufunc:
element-wise over ``(num_envs,)`` arrays from Python, and called per env, on floats, inside the
compiled servo tick (:mod:`haptic_gym.sim.tick`). Every PC law here is a **series PC with
impedance causality** (paper Fig. 8): it adds a force ``f_PC`` to the VE force,
``f_1 = f_2 + f_PC``, with ``f_PC * dx >= 0`` (it only absorbs).

The env's built-in ``pc=`` plug, the baseline policies and the metrics all call these functions.
Each law is declared once for the registry in :mod:`haptic_gym.sim.laws.builtin`: its name, its
parameters and options with their units, the compiled force the tick runs and its store.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from haptic_gym.sim.plant import clip_symmetric
from haptic_gym.sim.virtual_env import ve_evaluate

__all__ = [
    "MIN_DISPLACEMENT",
    "NO_CAP",
    "colgate_schenkel_damping",
    "damping_force",
    "energy_bounding_force_limit",
    "energy_bounding_reservoir_step",
    "energy_tank_step",
    "equivalent_damping",
    "model_free_reference_step",
    "observed_energy_eqn2_step",
    "observed_energy_step",
    "pc_damping_limited",
    "pc_energy_bounding",
    "pc_energy_tank",
    "pc_pspm",
    "pc_reference_following",
    "pc_zero_threshold",
    "predicted_energy",
    "virtual_coupling_force",
    "virtual_coupling_stiffness",
]

#: "No cap" for a bounded parameter, finite so that ``cap * 0`` is 0 [any unit].
NO_CAP = float(np.finfo(float).max)

#: Displacements smaller than this count as no motion [m] (a picometre, far below any encoder
#: count): the laws divide by dx, and a subnormal dx would overflow the force to infinity.
MIN_DISPLACEMENT = 1e-12


@numba.vectorize(cache=True)
def observed_energy_step(energy: np.ndarray, applied_force: np.ndarray,
                         displacement: np.ndarray) -> np.ndarray:
    """Passivity observer on position increments (Eqn. 3's ``W``; Sec. IV step 4).

    ``E_obsv(k) = E_obsv(k-1) + f_1(k-1) dx(k)``: the force actually applied over
    ``[t_k-1, t_k]`` times the encoder displacement over it. No constant-velocity error is
    integrated (Ryu, Kim & Hannaford 2004).
    """
    return energy + applied_force * displacement


@numba.vectorize(cache=True)
def observed_energy_eqn2_step(energy: np.ndarray, force: np.ndarray, velocity: np.ndarray,
                              servo_dt: float) -> np.ndarray:
    """The original passivity observer, Eqn. 2: ``E(k) = E(k-1) + dT f(t_k) v(t_k)``.

    Kept for comparison; it assumes force and velocity constant over a sample, and that error
    accumulates (why the benchmark's PCs use :func:`observed_energy_step`).
    """
    return energy + servo_dt * force * velocity


@numba.vectorize(cache=True)
def model_free_reference_step(reference: np.ndarray, ve_force: np.ndarray,
                              displacement: np.ndarray) -> np.ndarray:
    """Model-free reference energy, Eqn. 6: ``E_ref(k) = E_ref(k-1) + f_2(k) dx(k)``.

    The VE's own computed force at sample k (for the input displacement that produced it) times
    that displacement. For a spring this exceeds the ideal ``K x^2 / 2`` by ``K sum(dx^2) / 2`` (as
    if damping were added, as the paper notes), and it stays positive for passive VEs.
    """
    return reference + ve_force * displacement


@numba.vectorize(cache=True)
def predicted_energy(observed_energy: float, ve_force: float, displacement: float) -> float:
    """One-step-ahead observed energy, Eqn. 3: ``E_pred(k) = W(k) + f_2(k) dx(k)`` [J], with
    ``W(k) = E_obsv(k)`` and ``f_2`` the VE's force at the observed port."""
    return observed_energy + ve_force * displacement


@numba.njit(cache=True)
def _force_for_deficit(deficit: float, displacement: float) -> float:
    """``-deficit / dx`` where the deficit is negative and the device moved
    (``|dx| >= MIN_DISPLACEMENT``); 0 elsewhere (no NaN, no overflow)."""
    act = deficit < 0.0 and abs(displacement) >= MIN_DISPLACEMENT
    # Written without a branch around the division: the compiler evaluates it speculatively,
    # and -deficit / 0 on a branch not taken would raise NumPy's divide-by-zero warning. The
    # divisor is dx itself wherever the law acts (|dx| >= MIN_DISPLACEMENT there).
    numerator = -deficit if act else 0.0
    return numerator / math.copysign(max(abs(displacement), MIN_DISPLACEMENT), displacement)


@numba.vectorize(cache=True)
def pc_zero_threshold(observed_energy: np.ndarray, ve_force: np.ndarray,
                      displacement: np.ndarray) -> np.ndarray:
    """Zero-threshold series PC with one-step-ahead prediction (Hannaford & Ryu 2002; Eqn. 3).

    Predicted energy ``E_pred(k) = W(k) + f_2(k) dx(k)`` with ``W(k) = E_obsv(k)``;
    ``f_PC(k) = -E_pred(k) / dx(k)`` if ``E_pred(k) < 0``, else 0. Its work over the current
    displacement, ``f_PC dx = -E_pred``, brings the predicted energy back to exactly zero.
    """
    return _force_for_deficit(predicted_energy(observed_energy, ve_force, displacement),
                              displacement)


@numba.vectorize(cache=True)
def pc_reference_following(observed_energy: np.ndarray, reference: np.ndarray,
                           displacement: np.ndarray) -> np.ndarray:
    """Reference-energy-following series PC, Eqn. 5.

    ``W(k) = E_obsv(k) - E_ref(k)`` (``E_ref = S + D`` from the model, Sec. IV.1, or Eqn. 6
    without it); ``f_PC(k) = -W(k) / dx(k)`` if ``W(k) < 0``, else 0. No one-step prediction
    (as the paper specifies). ``f_PC dx = -W``.
    """
    return _force_for_deficit(observed_energy - reference, displacement)


@numba.vectorize(cache=True)
def pc_damping_limited(pc_force: np.ndarray, displacement: np.ndarray, servo_dt: float,
                       max_damping: np.ndarray | float) -> np.ndarray:
    """A series PC whose damping is capped, as the PO/PC is run on real devices (Ryu,
    Preusche, Hannaford & Hirzinger 2005, Sec. III; Ryu, Kim & Hannaford 2004).

    The law's force ``f_PC`` (here the zero-threshold PC's, Eqn. 3) is limited to the damping
    ``alpha_lim`` [N s/m] (``max_damping``; not the agent's action range ``alpha_max``):
    ``|f_PC(k)| <= alpha_lim |dx(k)| / dT``, keeping its sign, so
    ``f_PC dx >= 0`` still (it only absorbs). What the cap leaves undissipated is not dropped:
    the observer integrates only the force that was commanded, so the unmet deficit stays in
    ``E_obsv`` and is carried into the next samples' predictions.

    ``max_damping`` must be finite (``inf * 0`` would make the limit NaN at rest); "no cap"
    is the largest float.
    """
    return clip_symmetric(pc_force, max_damping * abs(displacement) / servo_dt)


@numba.vectorize(cache=True)
def energy_bounding_reservoir_step(reservoir: float, applied_force: float, displacement: float,
                                   physical_damping: float, encoder_resolution: float,
                                   servo_dt: float) -> float:
    """The Energy Bounding Algorithm's reservoir (Kim & Ryu, IEEE HAPTICS 2004; IJRR 29(6)
    2010), one sample: ``E(k) = E(k-1) + b max(|dx(k)| - q, 0)^2 / dT + sat(f_1(k-1)) dx(k)``.

    It is filled by what the device's physical damping ``b`` [N s/m] dissipated over the sample
    (``b v^2 dT`` at the sample's mean velocity ``dx / dT``), credited conservatively: the true
    motion may be up to one encoder count ``q`` [m] shorter than the encoder's ``dx``, so only
    ``max(|dx| - q, 0)`` is credited; and it is drained (or filled) by the energy the force
    actually applied, ``sat(f_1)``, exchanged with the hand, ``f dx`` (power into the VE port
    positive: energy the hand put in refills it, energy the port gave back drains it).
    """
    moved = max(abs(displacement) - encoder_resolution, 0.0)
    return (reservoir + physical_damping * moved * moved / servo_dt
            + applied_force * displacement)


@numba.vectorize(cache=True)
def energy_bounding_force_limit(reservoir: float, physical_damping: float,
                                servo_dt: float) -> float:
    """The largest force the Energy Bounding Algorithm lets the device hold over the next
    sample, ``sqrt(4 b E / dT)`` [N] (0 for an empty reservoir): the most energy a force ``f``
    held over ``dT`` can deliver to a hand against the device's damping ``b`` is
    ``max_v (-f v - b v^2) dT = f^2 dT / (4 b)``, which this bound keeps within ``E``."""
    if not reservoir > 0.0:
        return 0.0
    return np.sqrt(4.0 * physical_damping * reservoir / servo_dt)


@numba.vectorize(cache=True)
def pc_energy_bounding(ve_force: float, reservoir: float, physical_damping: float,
                       servo_dt: float) -> float:
    """The Energy Bounding Algorithm as a force on the VE's port (Kim & Ryu 2004, 2010): the
    VE's force is clipped to ``|f_1| <= sqrt(4 b E / dT)``
    (:func:`energy_bounding_force_limit`), ``f_PC = clip(f_2) - f_2``.

    Unlike the series PCs above, ``f_PC`` opposes the VE's force, not the motion: it can reduce
    what the hand pushes into the VE as well as what the VE gives back, so it is not a damper
    and an agent's damping action cannot express it (it runs as the env's ``pc=`` plug).
    """
    limit = energy_bounding_force_limit(reservoir, physical_damping, servo_dt)
    return clip_symmetric(ve_force, limit) - ve_force


@numba.vectorize(cache=True)
def energy_tank_step(tank: float, applied_force: float, displacement: float,
                     capacity: float) -> float:
    """The energy tank of the two-layer approach (Franken, Stramigioli, Misra, Secchi &
    Macchelli, IEEE T-RO 27(4) 2011), one sample: ``H(k) = min(H(k-1) + sat(f_1(k-1)) dx(k),
    H_max)`` [J].

    Energy the hand puts into the port fills it, energy the port gives back drains it; what
    would fill it beyond its capacity ``H_max`` is dissipated, so that energy stored long ago
    (strokes in a damped field) cannot be released later as one burst.
    """
    return min(tank + applied_force * displacement, capacity)


@numba.vectorize(cache=True)
def pc_energy_tank(ve_force: float, tank: float, displacement: float) -> float:
    """The two-layer approach's passivity layer (Franken et al. 2011) as a series PC: the
    transparency layer's force, the VE's ``f_2``, passes when the tank can pay for the energy it
    would give the hand over the next sample, predicted at the current motion,
    ``dH = -f_2(k) dx(k)``; when it cannot, the force is scaled down so that the predicted
    release equals what the tank holds, ``f_1 = f_2 H / dH`` (0 for an empty tank), so
    ``f_PC = f_1 - f_2``.

    Where it acts ``f_2 dx < 0`` and ``f_PC = -(1 - H / dH) f_2``, so ``f_PC dx >= 0``: it only
    absorbs. The guarantee holds for the predicted motion; a hand that speeds up within the
    sample can draw the tank below zero by the difference, which the next sample then withholds.
    """
    release = -ve_force * displacement
    acts = release > 0.0 and release > tank
    # The share of the force the tank can pay for; the divisor is written so that the branch
    # not taken divides by 1 (the compiler may evaluate both: no spurious NumPy warning).
    share = max(tank, 0.0) / (release if acts else release * 0.0 + 1.0)
    return ve_force * share - ve_force if acts else 0.0


@numba.vectorize(cache=True)
def pc_pspm(ve_force: float, reservoir: float, stiffness: float) -> float:
    """Passive Set-Position Modulation (Lee & Huang, IEEE T-RO 26(2) 2010) as a force on the VE's
    port. The device is rendered through a spring ``K`` [N/m] (the VE's design stiffness) to a
    set position ``y``; the VE requests ``y_d = x - f_2 / K`` (the set position at which the
    spring gives the VE's own force), and ``y`` moves toward it only as far as passivity allows:
    the spring may hold no more energy than the port has taken in, ``K (x - y)^2 / 2 <= E`` with
    ``E`` the reservoir of :func:`energy_bounding_reservoir_step` (the work the applied force
    did on the hand's motion plus what the device's damping dissipated). In one dimension the
    feasible set positions are ``|x - y| <= sqrt(2 E / K)`` and the nearest to ``y_d`` gives
    ``f_1 = clip(f_2, +-sqrt(2 K E))``, so ``f_PC = f_1 - f_2``.

    Two choices, both conservative: Lee & Huang's reservoir counts the coupling spring as a
    continuous, passive element (it is filled by the damping and drained by set-position
    moves), while this one is kept at the port, where the sampled, delayed spring's own
    generated energy also drains it; and they keep the set position where it was when the
    hand's motion has carried it out of the feasible set, while here it is pulled back into it.
    Like the EBA it clips the VE's force, so it is not a damper (it runs as the env's ``pc=``
    plug).
    """
    return clip_symmetric(ve_force, np.sqrt(2.0 * stiffness * max(reservoir, 0.0))) - ve_force


@numba.vectorize(cache=True)
def damping_force(damping: np.ndarray | float, displacement: np.ndarray,
                  servo_dt: float) -> np.ndarray:
    """A series PC as a time-varying damper: ``f_PC = alpha * dx / dT`` (alpha >= 0 [N s/m]).

    This is how a learned dissipator acts; ``f_PC dx = alpha dx^2 / dT >= 0``.
    """
    return damping * displacement / servo_dt


def equivalent_damping(pc_force: np.ndarray, displacement: np.ndarray,
                       servo_dt: float) -> np.ndarray:
    """The damping ``alpha = f_PC dT / dx`` [N s/m] that gives ``pc_force``; 0 where the device
    did not move (``|dx| < MIN_DISPLACEMENT``)."""
    moving = np.abs(displacement) >= MIN_DISPLACEMENT
    return np.where(moving, pc_force * servo_dt / np.where(moving, displacement, 1.0), 0.0)


def colgate_schenkel_damping(stiffness: np.ndarray | float, damping: np.ndarray | float,
                     servo_dt: float, margin: float = 1.5) -> np.ndarray | float:
    """Fixed damping from Colgate & Schenkel's passivity condition ``b > K T / 2 + |B|``.

    The condition bounds the device's *physical* damping; used here as a fixed virtual damper in
    the same sampled loop (the classical fixed-parameter alternative of the paper's introduction),
    ``margin`` times the bound. It is conservative by design: it damps free motion too.

    Raises:
        ValueError: on a margin that is not positive.
    """
    if not margin > 0:
        raise ValueError(f"coupling margin must be > 0, got {margin!r}")
    return margin * (stiffness * servo_dt / 2.0 + abs(damping))


def virtual_coupling_stiffness(physical_damping: np.ndarray | float, servo_dt: float,
                               margin: float = 1.5) -> np.ndarray | float:
    """The virtual coupling's spring ``K_c`` [N/m] from Colgate, Stanley & Brown's design rule
    ``b > K_c T / 2 + |B_c|`` (IROS 1995; Adams & Hannaford, IEEE T-RA 15(3) 1999), with the
    coupling's damper ``B_c = 0`` and ``margin`` over the bound: ``K_c = 2 b / (margin T)``,
    ``b`` the device's physical damping [N s/m].

    Raises:
        ValueError: on a margin below 1 (the rule would not hold).
    """
    if not margin >= 1.0:
        raise ValueError(f"virtual coupling margin must be >= 1, got {margin!r}")
    return 2.0 * np.asarray(physical_damping, dtype=float) / (margin * servo_dt)


#: Bisection steps of the coupling's proxy: the bracket's 2 m shrinks below 1e-17 m.
_PROXY_BISECTIONS = 64


@numba.njit(cache=True)
def _proxy_balance(kind: int, params: np.ndarray, ve_state: np.ndarray, position: float,
                   proxy: float, previous_proxy: float, stiffness: float,
                   servo_dt: float) -> float:
    step = proxy - previous_proxy
    force = ve_evaluate(kind, params, proxy, step / servo_dt, step, ve_state, servo_dt)[0]
    return stiffness * (position - proxy) - force


@numba.njit(cache=True)
def virtual_coupling_force(kind: int, params: np.ndarray, ve_state: np.ndarray, position: float,
                           previous_proxy: float, stiffness: float,
                           servo_dt: float) -> tuple[float, float]:
    """A virtual coupling between the device and the VE (Colgate, Stanley & Brown 1995; Adams &
    Hannaford 1999): the port force is the coupling spring's, ``f_1 = K_c (x - y)``, with the
    VE acting on a massless proxy ``y`` that sits where the spring balances the VE's force at
    the proxy, ``K_c (x - y) = f_VE(y, (y - y_prev) / dT)`` (the proxy's velocity by backward
    difference, as the encoder's). Solved by bisection on a bracket of 1 m either side; for a
    VE whose force does not decrease as the proxy moves out (every wall here) the root is
    unique.

    For VEs without state of their own (the walls): the held mass, itself a mass behind a
    virtual coupling, is rendered as it is by the servo loop.

    Returns:
        ``(f_1, y)``: the coupling's force [N] and the proxy's new position [m]; ``(0, x)`` when
        ``K_c = 0`` (no physical damping to design the coupling with: the ideal probe).
    """
    if not stiffness > 0.0:
        return 0.0, position
    low = min(position, previous_proxy, 0.0) - 1.0
    high = max(position, previous_proxy, 0.0) + 1.0
    for _ in range(_PROXY_BISECTIONS):
        middle = 0.5 * (low + high)
        if _proxy_balance(kind, params, ve_state, position, middle, previous_proxy, stiffness,
                          servo_dt) > 0.0:
            low = middle
        else:
            high = middle
    proxy = 0.5 * (low + high)
    return stiffness * (position - proxy), proxy
