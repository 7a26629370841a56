"""Controllers in plain Python: a PC law that is not built in, run through the env.

A built-in law is compiled into the servo tick (:mod:`haptic_gym.sim.laws`). A researcher with a
new stabiliser can instead write it as a Python class that sees what the compiled laws see, in
SI units, and keeps its own state::

    class Threshold:
        def reset(self, context):             # each episode, before its first sample
            self.threshold = 1e-4             # [J]
        def force(self, signals):             # each servo sample k: f_PC(k) [N]
            w = signals.observed_energy + signals.reference_force * signals.displacement
            if w < -self.threshold and abs(signals.displacement) > 0:
                return -(w + self.threshold) / signals.displacement
            return 0.0

:class:`ControllerPolicy` runs it: the env is made with ``action_type="newtons"``, and each
sample the controller's force is the agent's force of the tick
(:func:`haptic_gym.sim.tick.act_env`), added to the VE's force, ``f_1 = f_2 + f_PC`` (paper
Fig. 8, step 7), before the delay and the saturation, exactly where a built-in law's force
goes; the PO counts it as it counts theirs. The force is not clipped (the built-in laws' are
not: the device saturates ``f_1``); a non-finite force raises ``ValueError``.

The two laws below are the proof of the path: the zero-threshold PC (Eqn. 3) and the energy
tank (Franken et al. 2011) written again here in plain Python arithmetic, whose episodes agree
bit for bit with the built-in ``pc="zero"`` and ``pc="energy-tank"``
(``tests/test_controllers.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from haptic_gym.sim.laws import pc_laws
from haptic_gym.sim.passivity import MIN_DISPLACEMENT

__all__ = ["Controller", "ControllerContext", "ControllerPolicy", "EnergyTankController",
           "Signals", "ZeroThresholdController", "is_controller"]


@dataclass(frozen=True)
class ControllerContext:
    """What is fixed over an episode, given to :meth:`Controller.reset`.

    Attributes:
        servo_dt: the servo period ``dT`` [s].
        max_force: the actuator's limit ``F_max`` [N] (the saturation of ``f_1``).
        encoder_resolution: the encoder quantum ``q`` [m] (0: ideal).
        physical_damping: the device's own damping ``b`` [N s/m] a law may credit.
        design_stiffness: the VE's design stiffness ``K`` [N/m].
        design_damping: the VE's design damping ``B`` [N s/m].
        observer: the port the PO watches (``"commanded"`` or ``"delivered"``).
        law_parameters: every registered built-in law's parameters for this episode, by field
            (e.g. ``tank_capacity`` [J]), for a controller that reuses one.
    """

    servo_dt: float
    max_force: float
    encoder_resolution: float
    physical_damping: float
    design_stiffness: float
    design_damping: float
    observer: str
    law_parameters: dict[str, float]


class Signals(NamedTuple):
    """What the loop sensed at sample ``k`` (steps 1-3 of the tick, :mod:`haptic_gym.sim.tick`).

    Attributes:
        sample: ``k`` (0 at the episode's start).
        position: the encoder's ``x(k)`` [m].
        displacement: ``dx(k) = x(k) - x(k-1)`` [m].
        velocity: ``dx(k) / dT`` [m/s].
        ve_force: the VE's force ``f_2(k)`` [N].
        reference_force: ``f_2(k)`` at the port the PO watches (``sat(f_2)`` under the
            delivered port, ``f_2`` otherwise) [N].
        observed_energy: the PO's ``E_obsv(k)`` (Eqn. 3's ``W``) [J].
        model_reference: the model reference ``S(k) + D(k)`` (Eqns. 4) [J].
        model_free_reference: Eqn. 6's ``E_mf(k)`` [J].
        port_force: the network's output ``f_1`` applied over the last interval (after the
            delay, before the saturation; its time mean when a fractional delay switches it
            within the interval) [N].
        applied_force: ``sat(f_1)``, the force the device applied over it (likewise) [N].
        in_contact: whether the VE is in contact.
    """

    sample: int
    position: float
    displacement: float
    velocity: float
    ve_force: float
    reference_force: float
    observed_energy: float
    model_reference: float
    model_free_reference: float
    port_force: float
    applied_force: float
    in_contact: bool


@runtime_checkable
class Controller(Protocol):
    """A PC law in Python: ``reset`` at each episode's start, ``force`` at each sample."""

    def reset(self, context: ControllerContext) -> None:
        """Start an episode: called once before its first sample, with what a controller may
        know of the loop (:class:`ControllerContext`: the servo period, the encoder's
        resolution, the actuator's limit)."""
        ...

    def force(self, signals: Signals) -> float:
        """The PC force ``f_PC(k)`` [N] at sample ``k`` from the loop's signals in SI units
        (:class:`Signals`); added to the VE's force, ``f_1 = f_2 + f_PC`` (paper Fig. 8),
        before the delay and the saturation."""
        ...


def is_controller(obj: Any) -> bool:
    """Whether ``obj`` is a :class:`Controller` (``force`` and ``reset``) rather than a policy
    with ``predict``."""
    return isinstance(obj, Controller) and not hasattr(obj, "predict")


class ControllerPolicy:
    """Controllers behind SB3's ``predict`` protocol, one per row of the env they read.

    Each call reads the env's loop (not the observation: a controller sees the signals in SI
    units and float64, as the compiled laws do) and returns ``[f_PC]`` [N] per row. At a row's
    episode start (``episode_start``, or the first call) it gives that row's controller the
    episode's :class:`ControllerContext`. In a vector env each row has its own controller
    instance, so a batch of episodes runs each exactly as a single env would.

    Args:
        controller: the controller, or one per row of ``env`` (a list).
        env: the env it acts in (a single env, or the native vector env), made with
            ``action_type="newtons"`` and ``action_repeat=1`` (a law acts every sample).

    Raises:
        ValueError: on an env of another action type or action repeat, an object that is
            not a controller, or a number of controllers other than the env's rows; at
            ``predict``, on a force that is not a finite number.
    """

    #: Each row has its own controller: a batch runs each as a single env would.
    batch_invariant = True

    def __init__(self, controller: Controller | list[Controller], env: Any) -> None:
        controllers = list(controller) if isinstance(controller, (list, tuple)) \
            else [controller]
        for each in controllers:
            if not is_controller(each):
                raise ValueError(f"{each!r} is not a controller: it needs reset(context) and "
                                 f"force(signals)")
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        config = base.env_config
        if config.action_type != "newtons":
            raise ValueError(f"a controller acts through an env made with "
                             f"action_type='newtons', got {config.action_type!r}")
        if config.action_repeat != 1:
            raise ValueError(f"a controller acts every servo sample: make the env with "
                             f"action_repeat=1, got {config.action_repeat}")
        if len(controllers) != base.core.num_envs:
            raise ValueError(f"give one controller per env row ({base.core.num_envs}), got "
                             f"{len(controllers)}")
        self.controllers = controllers
        self.controller = controllers[0]
        self.env = base
        self._started = np.zeros(len(controllers), dtype=bool)

    def context(self, row: int = 0) -> ControllerContext:
        """The current episode's :class:`ControllerContext` in row ``row``."""
        core = self.env.core
        params = core.params[row]
        ve = core.scenarios[row].ve
        fields = [p.field for pc_law in pc_laws() for p in pc_law.parameters]
        return ControllerContext(
            servo_dt=float(core.servo_dt), max_force=float(params["max_force"]),
            encoder_resolution=float(core.loop["encoder_resolution"][0]),
            physical_damping=float(params["physical_damping"]),
            design_stiffness=float(np.ravel(ve.design_stiffness())[0]),
            design_damping=float(np.ravel(ve.design_damping())[0]),
            observer=str(self.env.env_config.observer),
            law_parameters={field: float(params[field]) for field in fields})

    def signals(self, row: int = 0) -> Signals:
        """What the loop sensed at the current sample in row ``row``."""
        state = self.env.core.state[row]
        episode = self.env.core.episodes[row]
        port = float(state["port_force"])
        return Signals(
            sample=int(episode["step"]), position=float(state["position"]),
            displacement=float(state["displacement"]), velocity=float(state["velocity"]),
            ve_force=float(state["ve_force"]), reference_force=float(state["reference_force"]),
            observed_energy=float(state["observed_energy"]),
            model_reference=float(state["model_reference"]),
            model_free_reference=float(state["model_free_reference"]),
            port_force=port, applied_force=float(state["applied_force"]),
            in_contact=bool(state["in_contact"]))

    def _force(self, row: int) -> float:
        controller = self.controllers[row]
        signals = self.signals(row)
        force = controller.force(signals)
        try:
            value = float(force)
        except (TypeError, ValueError):
            raise ValueError(f"{type(controller).__name__}.force returned {force!r} at "
                             f"sample {signals.sample}: it must be one number [N]") from None
        if np.ndim(force) not in (0, 1) or np.size(force) != 1:
            raise ValueError(f"{type(controller).__name__}.force returned shape "
                             f"{np.shape(force)} at sample {signals.sample}: one number [N]")
        if not math.isfinite(value):
            raise ValueError(f"{type(controller).__name__}.force returned {value} N at "
                             f"sample {signals.sample}: the force must be finite")
        return value

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """``[f_PC]`` [N] for a single env's observation, ``(rows, 1)`` for a vector env's."""
        rows = len(self.controllers)
        starting = ~self._started
        if episode_start is not None:
            starting |= np.asarray(episode_start, dtype=bool).reshape(rows)
        for row in np.flatnonzero(starting):
            self.controllers[row].reset(self.context(row))
        self._started[:] = True
        forces = np.array([self._force(row) for row in range(rows)])
        return (forces if np.asarray(observation).ndim == 1 else forces[:, None]), None


class ZeroThresholdController:
    """The zero-threshold PC with one-step prediction (Hannaford & Ryu 2002; paper Eqn. 3) in
    plain Python: ``E_pred(k) = W(k) + f_2(k) dx(k)`` with ``W(k) = E_obsv(k)``;
    ``f_PC(k) = -E_pred(k) / dx(k)`` where ``E_pred(k) < 0`` and the device moved, else 0.
    The built-in is ``pc="zero"``."""

    def reset(self, context: ControllerContext) -> None:
        del context  # the law has no parameter and no state

    def force(self, signals: Signals) -> float:
        dx = signals.displacement
        predicted = signals.observed_energy + signals.reference_force * dx
        if predicted < 0.0 and abs(dx) >= MIN_DISPLACEMENT:
            return -predicted / dx
        return 0.0


class EnergyTankController:
    """The energy tank of the two-layer approach (Franken, Stramigioli, Misra, Secchi &
    Macchelli 2011) in plain Python. The tank ``H(k) = min(H(k-1) + sat(f_1(k-1)) dx(k),
    H_max)`` [J] starts empty; the VE's force passes when the tank can pay for the release it
    predicts, ``dH = -f_2(k) dx(k)``, and is scaled to ``f_2 H / dH`` when it cannot, so
    ``f_PC = f_2 H / dH - f_2``. ``H_max`` is the built-in's, ``F_max^2 / (2 K)`` (the context's
    ``tank_capacity``). The built-in is ``pc="energy-tank"``."""

    def reset(self, context: ControllerContext) -> None:
        self.capacity = context.law_parameters["tank_capacity"]
        self.tank = 0.0

    def force(self, signals: Signals) -> float:
        dx = signals.displacement
        self.tank = min(self.tank + signals.applied_force * dx, self.capacity)
        release = -signals.ve_force * dx
        if release > 0.0 and release > self.tank:
            return signals.ve_force * (max(self.tank, 0.0) / release) - signals.ve_force
        return 0.0
