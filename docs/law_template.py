"""A PC law of your own, registered from outside the package: copy this file, rename the law.

This template is a *threshold PC*: the zero-threshold PC (paper Eqn. 3) that lets a bounded
amount of generated energy through before it acts. With the one-step-ahead prediction
``E_pred(k) = E_obsv(k) + f_2(k) dx(k)`` and a threshold ``E_th >= 0`` [J]:

    f_PC(k) = -(E_pred(k) + E_th) / dx(k)   if E_pred(k) < -E_th,   else 0,

so ``f_PC dx >= 0`` (it only absorbs) and the observed energy is kept at or above ``-E_th``
(``E_th = 0`` is the zero-threshold PC). Run it by naming this module before the package builds
its tick, then use its name wherever a ``pc=`` is taken::

    HAPTIC_GYM_PC_LAWS=my_threshold_law python -m baselines.evaluate --pc zero threshold

The guide is ``docs/adding_a_law.md``.
"""

from __future__ import annotations

import numba
import numpy as np

from haptic_gym.sim.laws import LawParameter, ObservedSignals, PCLaw, register_pc_law
from haptic_gym.sim.passivity import equivalent_damping, pc_zero_threshold

#: The energy the law lets through [J]: 0.1 mJ, about a tenth of what a 5000 N/m wall stores
#: 0.6 mm in.
THRESHOLD_ENERGY = 1e-4


@numba.njit(cache=True)
def threshold_force(loop, params, state) -> float:
    """``f_PC(k)`` [N] from the state sensed at sample ``k`` (the tick calls it at step 4)."""
    # pc_zero_threshold(E, f_2, dx) acts when E + f_2 dx < 0: shifting E_obsv by E_th moves
    # the threshold from 0 to -E_th.
    return pc_zero_threshold(state.observed_energy + params.threshold_energy,
                             state.reference_force, state.displacement)


def threshold_damping(signals: ObservedSignals) -> np.ndarray:
    """The same law from the observation (for the baseline policy, an agent's action space)."""
    dx = signals.displacement
    f_pc = pc_zero_threshold(signals.predicted_energy + signals.parameters["threshold_energy"],
                             0.0 * dx, dx)
    return equivalent_damping(f_pc, dx, signals.servo_dt)


THRESHOLD = register_pc_law(PCLaw(
    name="threshold",
    summary="zero-threshold PC acting below -E_th (a template law)",
    force=threshold_force,
    parameters=(LawParameter("threshold_energy", "J",
                             "the generated energy let through, E_th (THRESHOLD_ENERGY)",
                             lambda config: THRESHOLD_ENERGY),),
    policy_damping=threshold_damping,
))
