"""The sampled-data servo loop: one batched transition function for every caller.

Per servo tick ``k`` (all arrays ``(num_envs,)``):

1. encoder: ``x(k) = quantize(x_actuator(t_k))``; ``dx(k) = x(k) - x(k-1)``;
   backward-difference velocity ``v(k) = dx(k) / dT``;
2. passivity observer: ``E_obsv(k) = E_obsv(k-1) + f_1(k-1) dx(k)`` with ``f_1`` the network's
   output applied over the last interval (the delay line carries it); which port it watches is
   ``ServoConfig.observer`` (below);
3. VE: ``f_2(k)``, ``S(k)``, ``D(k)``; model-free reference ``E_mf(k) = E_mf(k-1) + f_2(k) dx(k)``;
4. dissipator: the baseline PC law named by ``pc`` and/or a damping ``alpha(k) >= 0`` from an
   agent, ``f_PC(k) = f_PC,baseline(k) + alpha(k) dx(k) / dT``; the network's output is
   ``f_1(k) = f_2(k) + f_PC(k)`` (paper Fig. 8, step 7);
5. a computation delay of ``delay_steps`` samples, then the actuator saturation
   ``|f_1| <= max_force`` (saturation and delay belong to the device, not to the network);
6. the plant is stepped exactly over ``[t_k, t_k+1)`` with the held actuator force ``-sat(f_1)``
   and the held intention velocity; Coulomb friction on the actuator mass, if any, is exact
   stick-slip (:mod:`haptic_gym.friction`).

Observer port (``ServoConfig.observer``):

- ``"commanded"`` (default, the paper's): the PO integrates ``f_1 = f_2 + f_PC`` as the network
  computed it (Fig. 8, steps 4 and 7), aligned with the interval it is applied over. The
  references (S + D, Eqn. 6) are the VE's own energies: the observer and the reference watch the
  same port, the network's.
- ``"delivered"``: the PO integrates the force after saturation, ``sat(f_1)``, and every
  reference is the energy of the VE *as rendered* (:meth:`VirtualEnvironment.rendered_energy`;
  for the spring ``integral of sat(K x) dx``; Eqn. 6 integrates ``sat(f_2)``), so again both watch
  one port, the device's. Mixing the two (a delivered PO against an unsaturated reference) makes
  ``W = E_obsv - S`` go negative for a reason the VE never caused.

The baseline evaluation and the figures call :func:`step`; the env core calls its two halves,
:func:`sense` and :func:`act`, so that the observation can be built between them.
Everything is element-wise or a fixed-order sum, so each env's trajectory does not depend on
the batch it is in. The same functions also run one env on Python floats (the single env's float
path, :mod:`haptic_gym.backend`; ``ServoConfig.single``, ``ServoState.single``, ``Sensed.single``
make its inputs), bit-identical to the batch.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np

from haptic_gym.backend import ops_for
from haptic_gym.friction import FrictionTables, friction_step
from haptic_gym.passivity import (
    PC_NAMES,
    coupling_damping,
    damping_force,
    model_free_reference_step,
    observed_energy_step,
    pc_damping_limited,
    pc_reference_following,
    pc_zero_threshold,
)
from haptic_gym.physics import LinearPlant, quantize
from haptic_gym.virtual_env import VirtualEnvironment

__all__ = [
    "Sensed",
    "ServoConfig",
    "ServoState",
    "act",
    "baseline_pc_force",
    "delivered_pc_force",
    "initial_state",
    "saturate",
    "sense",
    "step",
]

#: "No cap" for the damping-limited PC, finite so that ``cap * 0`` is 0.
_NO_CAP = float(np.finfo(float).max)

#: The ports the passivity observer can watch (see the module docstring).
OBSERVER_PORTS = ("commanded", "delivered")

def saturate(force: np.ndarray, max_force: np.ndarray | float) -> np.ndarray:
    """Symmetric actuator saturation ``clip(f, -max_force, max_force)`` [N]."""
    return ops_for(force).clip(force, -max_force, max_force)


def delivered_pc_force(ve_force: np.ndarray, pc_force: np.ndarray,
                       max_force: np.ndarray | float) -> np.ndarray:
    """The PC's share of the commanded force after saturation: ``sat(f_2 + f_PC) - sat(f_2)`` [N].

    This is what the actuator could actually deliver of the PC's command; the commanded
    ``f_PC = -W / dx`` itself can be far larger when ``dx`` is one encoder count.
    """
    return saturate(ve_force + pc_force, max_force) - saturate(ve_force, max_force)


@dataclass(frozen=True, eq=False)
class ServoConfig:
    """Everything fixed during an episode of a batch of envs.

    Derived values (``coupling``, ``has_friction``) are computed once per instance: a caller that
    writes new episodes into the arrays in place makes a fresh copy with ``dataclasses.replace``.

    Attributes:
        plant: the sampled plant (shared or per-env matrices).
        ve: the virtual environment (shared or per-env parameters).
        servo_dt: servo period [s].
        delay_steps: computation delay [samples].
        max_force: actuator saturation [N], scalar or ``(num_envs,)``.
        encoder_resolution: encoder quantum [m], scalar (0: ideal).
        coulomb_friction: actuator Coulomb friction [N], scalar or ``(num_envs,)``.
        pc: the baseline PC law run inside the loop, one of :data:`PC_NAMES`.
        coupling_margin: margin over Colgate & Schenkel's bound for ``pc="coupling"``.
        observer: the port the PO and the references watch, one of :data:`OBSERVER_PORTS`
            (``"commanded"``, the paper's, by default).
        friction_plant: the stick-slip tables of the plant
            (:func:`haptic_gym.friction.friction_tables`), needed when any env has Coulomb
            friction; built from ``plant``'s continuous model by the caller.
    """

    plant: LinearPlant
    ve: VirtualEnvironment
    servo_dt: float
    delay_steps: int = 0
    max_force: np.ndarray | float = 8.5
    encoder_resolution: float = 0.0
    coulomb_friction: np.ndarray | float = 0.0
    pc: str = "none"
    coupling_margin: float = 1.5
    observer: str = "commanded"
    friction_plant: FrictionTables | None = None

    def __post_init__(self) -> None:
        if self.pc not in PC_NAMES:
            raise ValueError(f"unknown pc {self.pc!r}; choose one of {', '.join(PC_NAMES)}")
        if self.observer not in OBSERVER_PORTS:
            raise ValueError(f"unknown observer {self.observer!r}; choose one of "
                             f"{', '.join(OBSERVER_PORTS)}")
        if not (np.isfinite(self.servo_dt) and self.servo_dt > 0):
            raise ValueError(f"servo_dt must be a positive period [s], got {self.servo_dt!r}")
        if int(self.delay_steps) != self.delay_steps or self.delay_steps < 0:
            raise ValueError(f"delay_steps must be a whole number >= 0, got {self.delay_steps!r}")
        if np.any(np.asarray(self.coulomb_friction) < 0) or not np.all(
                np.isfinite(self.coulomb_friction)):
            raise ValueError(f"coulomb_friction must be finite and >= 0 N, got "
                             f"{self.coulomb_friction!r}")
        if self.has_friction and self.friction_plant is None:
            raise ValueError("Coulomb friction needs the plant's stick-slip tables: pass "
                             "friction_plant=haptic_gym.friction.friction_tables(...)")

    @functools.cached_property
    def coupling(self) -> np.ndarray | float:
        """The fixed virtual damping of ``pc="coupling"`` [N s/m]."""
        value = coupling_damping(self.ve.design_stiffness(), self.ve.design_damping(),
                                 self.servo_dt, self.coupling_margin)
        return float(value) if np.ndim(value) == 0 else value

    @functools.cached_property
    def pc_damping_limit(self) -> np.ndarray | float:
        """The damping cap ``alpha_max`` of ``pc="pc-limited"`` [N s/m]: ``F_max dT / q``, the
        damping at which a one-count move already asks the actuator's whole force (any PC force
        beyond it on the smallest measurable motion is saturated away). Without an encoder or
        an actuator limit (the kinematic probe) there is no such bound: the largest float."""
        if self.encoder_resolution <= 0:
            return _NO_CAP
        value = np.minimum(np.asarray(self.max_force, dtype=float) * self.servo_dt
                           / self.encoder_resolution, _NO_CAP)
        return float(value) if np.ndim(value) == 0 else value

    @functools.cached_property
    def has_friction(self) -> bool:
        """Whether any env has Coulomb friction (the loop skips the friction model if not)."""
        return bool(np.any(self.coulomb_friction))

    def single(self, env: int = 0) -> ServoConfig:
        """Env ``env`` of this batch for the float path: every per-env value a Python float."""
        def scalar(value: np.ndarray | float) -> float:
            value = np.asarray(value, dtype=float)
            return float(value if value.ndim == 0 else value[env])

        return dataclasses.replace(
            self, plant=self.plant.single(env), ve=self.ve.single(env),
            max_force=scalar(self.max_force), encoder_resolution=float(self.encoder_resolution),
            coulomb_friction=scalar(self.coulomb_friction),
            friction_plant=(None if self.friction_plant is None
                            else self.friction_plant.single(env)))


@dataclass(eq=False, slots=True)
class ServoState:
    """The loop's state for a batch of envs (all leading dimensions ``num_envs``).

    Attributes:
        plant: plant state ``z`` ``(num_envs, m)``.
        position: last encoder reading ``x(k-1)`` [m].
        port_force: the network's output ``f_1`` applied over the current interval, before
            saturation [N].
        delay_queue: outputs ``f_1`` computed but not yet applied, oldest first
            ``(num_envs, d)``.
        observed_energy: ``E_obsv`` [J].
        model_free_reference: ``E_mf`` (Eqn. 6) [J].
        dissipated_energy: ``D`` of the VE model [J].
        ve_state: internal state of the VE.
        step_count: samples taken.
    """

    plant: np.ndarray
    position: np.ndarray
    port_force: np.ndarray
    delay_queue: np.ndarray
    observed_energy: np.ndarray
    model_free_reference: np.ndarray
    dissipated_energy: np.ndarray
    ve_state: dict[str, np.ndarray] = field(default_factory=dict)
    step_count: np.ndarray | None = None

    def assign(self, index: np.ndarray, other: ServoState) -> None:
        """Overwrite the envs in ``index`` with ``other`` (a state for exactly those envs)."""
        for name in ("plant", "position", "port_force", "delay_queue", "observed_energy",
                     "model_free_reference", "dissipated_energy", "step_count"):
            getattr(self, name)[index] = getattr(other, name)
        for key, value in other.ve_state.items():
            self.ve_state[key][index] = value

    def single(self, env: int = 0) -> ServoState:
        """Env ``env`` of this batch for the float path: floats, the plant state a list, the
        delay line a tuple."""
        return ServoState(
            plant=self.plant[env].tolist(), position=float(self.position[env]),
            port_force=float(self.port_force[env]),
            delay_queue=tuple(self.delay_queue[env].tolist()),
            observed_energy=float(self.observed_energy[env]),
            model_free_reference=float(self.model_free_reference[env]),
            dissipated_energy=float(self.dissipated_energy[env]),
            ve_state={key: float(value[env]) for key, value in self.ve_state.items()},
            step_count=int(self.step_count[env]) if self.step_count is not None else None,
        )


def initial_state(config: ServoConfig, plant_state: np.ndarray,
                  initial_energy: np.ndarray | float = 0.0) -> ServoState:
    """The loop's state at rest before sample 0.

    Args:
        config: the loop.
        plant_state: initial plant states ``(num_envs, m)``.
        initial_energy: initial PO energy [J] (0: a fresh observer).
    """
    z = np.array(plant_state, dtype=float, copy=True)
    if z.ndim != 2 or z.shape[1] != config.plant.state_dim:
        raise ValueError(f"plant_state must be shaped (num_envs, {config.plant.state_dim}), "
                         f"got {z.shape}")
    if not np.all(np.isfinite(z)):
        raise ValueError("plant_state holds non-finite positions or velocities (NaN or inf)")
    if not np.all(np.isfinite(initial_energy)):
        raise ValueError(f"initial_energy must be finite, got {initial_energy!r}")
    n = z.shape[0]
    x0 = quantize(z[:, config.plant.actuator_index], config.encoder_resolution)
    zeros = np.zeros(n)
    return ServoState(
        plant=z,
        position=x0,
        port_force=zeros.copy(),
        delay_queue=np.zeros((n, int(config.delay_steps))),
        observed_energy=zeros + initial_energy,
        model_free_reference=zeros.copy(),
        dissipated_energy=zeros.copy(),
        ve_state=config.ve.initial_state(x0),
        step_count=np.zeros(n, dtype=np.int64),
    )


@dataclass(eq=False, slots=True)
class Sensed:
    """What the loop knows at sample ``k`` before the dissipator acts (all ``(num_envs,)``, or
    floats on the float path). Treated as immutable; not frozen only because a frozen
    dataclass costs microseconds to build, once per tick.

    Attributes:
        position: encoder reading ``x(k)`` [m].
        displacement: ``dx(k)`` [m].
        velocity: backward-difference ``v(k)`` [m/s].
        observed_energy: ``E_obsv(k)`` [J] (up to ``f_1(k-1) dx(k)``).
        ve_force: ``f_2(k)`` [N].
        reference_force: the VE force at the observed port: ``f_2(k)`` when the observer
            watches the network's output, ``sat(f_2(k))`` when it watches the delivered force
            [N]; what Eqn. 6 and the Eqn. 3 prediction integrate.
        model_reference: ``S(k) + D(k)`` [J] (as rendered, for the delivered port).
        model_free_reference: ``E_mf(k)`` (Eqn. 6) [J].
        in_contact: the VE's contact flag.
        dissipated_energy: ``D(k)`` [J].
        ve_state: the VE's state after sample ``k``.
    """

    position: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    observed_energy: np.ndarray
    ve_force: np.ndarray
    reference_force: np.ndarray
    model_reference: np.ndarray
    model_free_reference: np.ndarray
    in_contact: np.ndarray
    dissipated_energy: np.ndarray
    ve_state: dict[str, np.ndarray]

    @property
    def predicted_energy(self) -> np.ndarray:
        """One-step-ahead ``E_obsv(k) + f_2(k) dx(k)`` (Eqn. 3) [J], ``f_2`` at the observed
        port."""
        return self.observed_energy + self.reference_force * self.displacement

    def single(self, env: int = 0) -> Sensed:
        """Env ``env`` of this batch for the float path (Python floats and bools)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out = {name: (value[env].item() if name != "ve_state"
                      else {key: float(v[env]) for key, v in value.items()})
               for name, value in values.items()}
        return Sensed(**out)


def sense(config: ServoConfig, state: ServoState) -> Sensed:
    """Steps 1-3 of the tick: encoder, passivity observer, VE and references at sample ``k``."""
    dt = config.servo_dt
    xp = ops_for(state.position)
    x = quantize(xp.column(state.plant, config.plant.actuator_index), config.encoder_resolution)
    dx = x - state.position
    v = dx / dt
    delivered_port = config.observer == "delivered"
    observed_force = (saturate(state.port_force, config.max_force) if delivered_port
                      else state.port_force)
    e_obsv = observed_energy_step(state.observed_energy, observed_force, dx)
    ve_out, ve_state = config.ve.evaluate(x, v, dx, state.ve_state, dt)
    if delivered_port:
        reference_force = saturate(ve_out.force, config.max_force)
        stored, dissipation_increment = config.ve.rendered_energy(x, v, dx, ve_out,
                                                                  config.max_force)
    else:
        reference_force = ve_out.force
        stored, dissipation_increment = ve_out.stored_energy, ve_out.dissipation_increment
    dissipated = state.dissipated_energy + dissipation_increment
    model_free = model_free_reference_step(state.model_free_reference, reference_force, dx)
    # Positional, in Sensed's field order (keywords cost three times as much, once per tick):
    # position, displacement, velocity, observed_energy, ve_force, reference_force,
    # model_reference, model_free_reference, in_contact, dissipated_energy, ve_state.
    return Sensed(x, dx, v, e_obsv, ve_out.force, reference_force, stored + dissipated,
                  model_free, ve_out.in_contact, dissipated, ve_state)


def baseline_pc_force(config: ServoConfig, sensed: Sensed) -> np.ndarray:
    """The force ``f_PC(k)`` of the baseline law ``config.pc`` at sample ``k`` [N]."""
    return _BASELINE_LAWS[config.pc](config, sensed)


def _no_pc(config: ServoConfig, sensed: Sensed) -> np.ndarray | float:
    return ops_for(sensed.displacement).full_like(sensed.displacement, 0.0)


#: Each ``pc=`` name and the law it runs, with the inputs the law reads.
_BASELINE_LAWS = {
    "none": _no_pc,
    "zero": lambda config, s: pc_zero_threshold(s.observed_energy, s.reference_force,
                                                s.displacement),
    "model": lambda config, s: pc_reference_following(s.observed_energy, s.model_reference,
                                                      s.displacement),
    "model-free": lambda config, s: pc_reference_following(
        s.observed_energy, s.model_free_reference, s.displacement),
    "coupling": lambda config, s: damping_force(config.coupling, s.displacement,
                                                config.servo_dt),
    "pc-limited": lambda config, s: pc_damping_limited(
        pc_zero_threshold(s.observed_energy, s.reference_force, s.displacement),
        s.displacement, config.servo_dt, config.pc_damping_limit),
}


def act(config: ServoConfig, state: ServoState, sensed: Sensed, intent_velocity: np.ndarray,
        agent_damping: np.ndarray | None = None, *,
        check_inputs: bool = True) -> tuple[ServoState, dict[str, np.ndarray]]:
    """Steps 4-6 of the tick: dissipator, saturation, delay and the exact plant step.

    Args:
        config: the loop.
        state: its state before sample ``k``; not modified.
        sensed: :func:`sense` of ``state``.
        intent_velocity: held intention velocity over ``[t_k, t_k+1)`` [m/s].
        agent_damping: extra series-PC damping ``alpha(k) >= 0`` [N s/m] from a learned
            dissipator, added to the baseline PC's force; ``None`` for none.
        check_inputs: raise ValueError on a non-finite intention velocity or a negative or
            non-finite damping. The env core, whose inputs are validated where they enter
            (the action, the scenario's waypoints), skips the check.

    Returns:
        The new state and the record of sample ``k`` (see :func:`step`).
    """
    dt = config.servo_dt
    dx, f_ve = sensed.displacement, sensed.ve_force
    xp = ops_for(dx)
    if check_inputs:
        if not xp.all_finite(intent_velocity):
            raise ValueError("intent_velocity holds NaN or inf")
        if agent_damping is not None and not (xp.all_finite(agent_damping)
                                              and xp.all(agent_damping >= 0.0)):
            raise ValueError("agent_damping must be finite and >= 0 N s/m (a PC only "
                             "dissipates)")
    f_pc = baseline_pc_force(config, sensed)
    if agent_damping is not None:
        f_pc = f_pc + damping_force(agent_damping, dx, dt)

    # The network's output (Fig. 8, step 7); the device delays it, then saturates it.
    port = f_ve + f_pc
    if config.delay_steps:
        applied_port, queue = xp.shift_in(state.delay_queue, port)
    else:
        applied_port, queue = port, state.delay_queue
    applied = saturate(applied_port, config.max_force)

    z = state.plant
    if config.has_friction:
        z_next = friction_step(config.friction_plant, z, -applied, intent_velocity,
                               config.coulomb_friction)
    else:
        z_next = config.plant.step(z, -applied, intent_velocity)

    record = {
        "position": sensed.position,
        "displacement": dx,
        "velocity": sensed.velocity,
        "ve_force": f_ve,
        "pc_force": f_pc,
        "port_force": applied_port,
        "applied_force": applied,
        "observed_energy": sensed.observed_energy,
        "model_reference": sensed.model_reference,
        "model_free_reference": sensed.model_free_reference,
        "predicted_energy": sensed.predicted_energy,
        "in_contact": sensed.in_contact,
        "plant": z,
    }
    # Positional, in ServoState's field order: plant, position, port_force, delay_queue,
    # observed_energy, model_free_reference, dissipated_energy, ve_state, step_count.
    new_state = ServoState(z_next, sensed.position, applied_port, queue, sensed.observed_energy,
                           sensed.model_free_reference, sensed.dissipated_energy, sensed.ve_state,
                           state.step_count + 1)
    return new_state, record


def step(config: ServoConfig, state: ServoState, intent_velocity: np.ndarray,
         agent_damping: np.ndarray | None = None) -> tuple[ServoState, dict[str, np.ndarray]]:
    """Advance every env by one servo period: :func:`act` after :func:`sense`.

    Args:
        config: the loop.
        state: its state before sample ``k``; not modified.
        intent_velocity: held intention velocity over ``[t_k, t_k+1)`` [m/s].
        agent_damping: extra series-PC damping ``alpha(k) >= 0`` [N s/m]; ``None`` for none.

    Returns:
        The new state and a record of sample ``k`` (arrays ``(num_envs,)``): ``position``,
        ``displacement``, ``velocity``, ``ve_force``, ``pc_force`` (commanded), ``port_force``
        (the network's output ``f_1`` applied over ``[t_k, t_k+1)``, before saturation),
        ``applied_force`` (``sat(f_1)``, what the actuator delivered over it),
        ``observed_energy``, ``model_reference`` (``S + D``), ``model_free_reference``,
        ``predicted_energy`` (Eqn. 3), ``in_contact``, ``plant`` (the plant state at ``t_k``).
    """
    return act(config, state, sense(config, state), intent_velocity, agent_damping)
