"""The built-in PC laws, one declaration each, in code order (a law's code is its position).

Each declaration gives the law's name, its compiled force ``f_PC(k)`` as the tick runs it (from
the state sensed at sample ``k``, :func:`haptic_gym.sim.records.state_dtype`), its parameters
with their units and how they follow from the loop's configuration, its own options, the store
it keeps, and its policy form. The equations themselves are :mod:`haptic_gym.sim.passivity`'s,
each with the paper's equation number.
"""

from __future__ import annotations

import numba
import numpy as np

from haptic_gym.sim.laws.registry import (
    LawOption,
    LawParameter,
    LoopConfiguration,
    ObservedSignals,
    PCLaw,
    register_pc_law,
)
from haptic_gym.sim.passivity import (
    NO_CAP,
    colgate_schenkel_damping,
    damping_force,
    energy_bounding_reservoir_step,
    energy_tank_step,
    equivalent_damping,
    pc_damping_limited,
    pc_energy_bounding,
    pc_energy_tank,
    pc_pspm,
    pc_reference_following,
    pc_zero_threshold,
    virtual_coupling_force,
    virtual_coupling_stiffness,
)
from haptic_gym.sim.virtual_env import HELD_MASS

__all__: list[str] = []


def _scalar_or_array(value: np.ndarray | float) -> np.ndarray | float:
    return float(value) if np.ndim(value) == 0 else value


@numba.njit(cache=True)
def _no_force(loop, params, state) -> float:
    return 0.0


register_pc_law(PCLaw(
    name="none", summary="no passivity controller", force=_no_force,
    policy_damping=lambda signals: np.zeros_like(signals.displacement)))


@numba.njit(cache=True)
def _zero_threshold_force(loop, params, state) -> float:
    return pc_zero_threshold(state.observed_energy, state.reference_force, state.displacement)


def _zero_threshold_damping(signals: ObservedSignals) -> np.ndarray:
    # pc_zero_threshold takes E_obsv and f_2 separately; with f_2 = 0 and E_obsv equal to the
    # predicted energy it computes exactly -E_pred / dx.
    dx = signals.displacement
    f_pc = pc_zero_threshold(signals.predicted_energy, np.zeros_like(dx), dx)
    return equivalent_damping(f_pc, dx, signals.servo_dt)


register_pc_law(PCLaw(
    name="zero", summary="zero-threshold PC with one-step prediction (Eqn. 3)",
    force=_zero_threshold_force, policy_damping=_zero_threshold_damping))


@numba.njit(cache=True)
def _model_reference_force(loop, params, state) -> float:
    return pc_reference_following(state.observed_energy, state.model_reference,
                                  state.displacement)


def _deficit_damping(deficit: np.ndarray, signals: ObservedSignals) -> np.ndarray:
    """The damping of Eqn. 5's force on ``W = deficit`` (``E_obsv`` minus a reference)."""
    dx = signals.displacement
    f_pc = pc_reference_following(deficit, np.zeros_like(dx), dx)
    return equivalent_damping(f_pc, dx, signals.servo_dt)


register_pc_law(PCLaw(
    name="model", summary="reference-following PC, model reference S + D (Eqns. 4-5)",
    force=_model_reference_force, privileged=True,
    policy_damping=lambda signals: _deficit_damping(signals.model_deficit, signals)))


@numba.njit(cache=True)
def _model_free_reference_force(loop, params, state) -> float:
    return pc_reference_following(state.observed_energy, state.model_free_reference,
                                  state.displacement)


register_pc_law(PCLaw(
    name="model-free", summary="reference-following PC, model-free reference (Eqns. 5-6)",
    force=_model_free_reference_force,
    policy_damping=lambda signals: _deficit_damping(signals.deficit, signals)))


@numba.njit(cache=True)
def _colgate_schenkel_force(loop, params, state) -> float:
    return damping_force(params.colgate_schenkel_damping, state.displacement, loop.servo_dt)


def _colgate_schenkel_value(config: LoopConfiguration) -> np.ndarray | float:
    return _scalar_or_array(colgate_schenkel_damping(
        config.ve.design_stiffness(), config.ve.design_damping(), config.servo_dt,
        config.law_option("colgate_schenkel_margin")))


register_pc_law(PCLaw(
    name="coupling", summary="fixed damper from Colgate & Schenkel's b > K T / 2 + |B|",
    force=_colgate_schenkel_force,
    parameters=(LawParameter(
        "colgate_schenkel_damping", "N s/m",
        "the fixed damper, colgate_schenkel_margin times K T / 2 + |B|",
        _colgate_schenkel_value),),
    options=(LawOption(
        "colgate_schenkel_margin", 1.5, "1",
        "margin over Colgate & Schenkel's bound K T / 2 + |B| of the fixed damper",
        minimum=0.0, inclusive=False),),
    policy_damping=lambda signals: np.full(
        len(signals.displacement), signals.parameters["colgate_schenkel_damping"])))


@numba.njit(cache=True)
def _damping_limited_force(loop, params, state) -> float:
    dx = state.displacement
    return pc_damping_limited(pc_zero_threshold(state.observed_energy, state.reference_force, dx),
                              dx, loop.servo_dt, params.pc_damping_limit)


def _damping_limit_value(config: LoopConfiguration) -> np.ndarray | float:
    # F_max dT / q: the damping at which a one-count move already asks the actuator's whole
    # force (any PC force beyond it on the smallest measurable motion is saturated away).
    # Without an encoder (the kinematic probe) there is no such bound.
    if config.encoder_resolution <= 0:
        return NO_CAP
    return _scalar_or_array(np.minimum(np.asarray(config.max_force, dtype=float)
                                       * config.servo_dt / config.encoder_resolution, NO_CAP))


def _damping_limited_damping(signals: ObservedSignals) -> np.ndarray:
    dx = signals.displacement
    f_pc = pc_zero_threshold(signals.predicted_energy, np.zeros_like(dx), dx)
    f_pc = pc_damping_limited(f_pc, dx, signals.servo_dt, signals.parameters["pc_damping_limit"])
    return equivalent_damping(f_pc, dx, signals.servo_dt)


register_pc_law(PCLaw(
    name="pc-limited", summary="zero-threshold PC with its damping capped (Ryu et al. 2005)",
    force=_damping_limited_force,
    parameters=(LawParameter(
        "pc_damping_limit", "N s/m",
        "the cap alpha_lim = F_max dT / q (the largest float without an encoder)",
        _damping_limit_value),),
    policy_damping=_damping_limited_damping))


@numba.njit(cache=True)
def _bounding_reservoir_observe(loop, params, state, displacement: float) -> None:
    state.pc_energy = energy_bounding_reservoir_step(
        state.pc_energy, state.applied_force, displacement,
        params.physical_damping, loop.encoder_resolution, loop.servo_dt)


@numba.njit(cache=True)
def _energy_bounding_force(loop, params, state) -> float:
    return pc_energy_bounding(state.ve_force, state.pc_energy, params.physical_damping,
                              loop.servo_dt)


register_pc_law(PCLaw(
    name="energy-bounding", summary="Energy Bounding Algorithm (Kim & Ryu 2004, 2010)",
    force=_energy_bounding_force, observe=_bounding_reservoir_observe, store="pc_energy",
    damper=False))


@numba.njit(cache=True)
def _tank_observe(loop, params, state, displacement: float) -> None:
    state.pc_energy = energy_tank_step(state.pc_energy,
                                       state.applied_force,
                                       displacement, params.tank_capacity)


@numba.njit(cache=True)
def _energy_tank_force(loop, params, state) -> float:
    return pc_energy_tank(state.ve_force, state.pc_energy, state.displacement)


def _tank_capacity_value(config: LoopConfiguration) -> np.ndarray | float:
    # F_max^2 / (2 K): the energy the VE stores at the actuator's full force (7.2 mJ for the
    # PHANToM at a 5000 N/m wall), enough to give back a fully loaded wall and no more.
    value = (np.asarray(config.max_force, dtype=float) ** 2
             / (2.0 * np.asarray(config.ve.design_stiffness(), dtype=float)))
    return _scalar_or_array(np.minimum(value, NO_CAP))


register_pc_law(PCLaw(
    name="energy-tank", summary="two-layer energy tank (Franken et al. 2011)",
    force=_energy_tank_force, observe=_tank_observe, store="pc_energy",
    parameters=(LawParameter(
        "tank_capacity", "J", "the tank's capacity H_max = F_max^2 / (2 K)",
        _tank_capacity_value),)))


@numba.njit(cache=True)
def _virtual_coupling_port_force(loop, params, state) -> float:
    if loop.ve_kind == HELD_MASS:
        return 0.0  # the held mass is itself a mass behind a virtual coupling: rendered as is
    force, state.pc_proxy = virtual_coupling_force(
        loop.ve_kind, params.ve, state.ve_state, state.position, state.pc_proxy,
        params.virtual_coupling_stiffness, loop.servo_dt)
    return force - state.ve_force


def _virtual_coupling_value(config: LoopConfiguration) -> np.ndarray | float:
    return _scalar_or_array(virtual_coupling_stiffness(
        config.physical_damping, config.servo_dt, config.law_option("virtual_coupling_margin")))


register_pc_law(PCLaw(
    name="virtual-coupling", summary="virtual coupling (Colgate, Stanley & Brown 1995)",
    force=_virtual_coupling_port_force, store="pc_proxy", damper=False,
    parameters=(LawParameter(
        "virtual_coupling_stiffness", "N/m",
        "the coupling's spring K_c = 2 b / (margin T) (virtual_coupling_stiffness)",
        _virtual_coupling_value),),
    options=(LawOption(
        "virtual_coupling_margin", 1.5, "1",
        "margin over Colgate, Stanley & Brown's b > K_c T / 2 of the coupling's spring (below "
        "1 the rule would not hold)", minimum=1.0),)))


@numba.njit(cache=True)
def _pspm_force(loop, params, state) -> float:
    return pc_pspm(state.ve_force, state.pc_energy, params.pspm_stiffness)


register_pc_law(PCLaw(
    name="pspm", summary="Passive Set-Position Modulation (Lee & Huang 2010)",
    force=_pspm_force, observe=_bounding_reservoir_observe, store="pc_energy", damper=False,
    parameters=(LawParameter(
        "pspm_stiffness", "N/m", "the set-position spring K, the VE's design stiffness",
        lambda config: config.ve.design_stiffness()),)))
