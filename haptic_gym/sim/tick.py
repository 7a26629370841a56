"""The sampled-data servo loop: one compiled tick for every caller.

Per servo tick ``k``, per env:

1. encoder: ``x(k) = quantize(x_actuator(t_k))``; ``dx(k) = x(k) - x(k-1)``;
   backward-difference velocity ``v(k) = dx(k) / dT``;
2. passivity observer: ``E_obsv(k) = E_obsv(k-1) + f_1(k-1) dx(k)`` with ``f_1`` the network's
   output applied over the last interval (the delay line carries it); which port it watches is
   ``ServoConfig.observer`` (below);
3. VE: ``f_2(k)``, ``S(k)``, ``D(k)``; model-free reference ``E_mf(k) = E_mf(k-1) + f_2(k) dx(k)``;
4. dissipator: the baseline PC law named by ``pc`` and a damping ``alpha(k) >= 0`` from an
   agent, ``f_PC(k) = f_PC,baseline(k) + alpha(k) dx(k) / dT`` (or, with a force action, the
   agent's force ``f_agent(k)`` in place of the damper's); the network's output is
   ``f_1(k) = f_2(k) + f_PC(k)`` (paper Fig. 8, step 7); a law with a reservoir
   (``energy-bounding``, ``energy-tank``, ``pspm``) updates it at step 2 from the force applied
   over the last interval; ``virtual-coupling`` moves its proxy at step 4;
5. a computation delay ``tau``, then the actuator saturation ``|f_1| <= max_force``
   (saturation and delay belong to the device, not to the network). A whole-sample delay
   (``delay_steps`` samples) holds one output over the period; a fractional one, ``tau =
   (n + phi) dT`` with ``0 < phi < 1``, holds ``f_1(k - n - 1)`` over ``[t_k, t_k + phi dT)``
   and ``f_1(k - n)`` over the rest (``delay_switch`` counts ``phi`` in units of
   ``dT / 2^23``);
6. the plant is stepped exactly over ``[t_k, t_k+1)`` with the held actuator force ``-sat(f_1)``
   (or the two, each over its part: one product with the modified z-transform's two force
   columns, :func:`haptic_gym.sim.plant.split_transition_step`) and the held intention velocity;
   Coulomb friction on the actuator mass, if any, is exact stick-slip
   (:mod:`haptic_gym.sim.friction`), the switch a segment boundary like its events. The observer
   and the reservoirs then see the interval's force as its time mean,
   ``phi f_prev + (1 - phi) f_new`` (``sat`` of each for the delivered force).

Steps 1-3 are :func:`sense_env`, steps 4-6 :func:`act_env`; both are compiled (numba) and take
one env's records, so the single env, the vector env (a loop over envs), :func:`step` and
:func:`haptic_gym.tasks.contact.rollout.rollout` run the same machine code on the same numbers, and
an env's
trajectory does not depend on the batch it is in. ``NUMBA_DISABLE_JIT=1`` runs the same source as
plain Python, for a debugger.

Observer port (``ServoConfig.observer``):

- ``"commanded"`` (default, the paper's): the PO integrates ``f_1 = f_2 + f_PC`` as the network
  computed it (Fig. 8, steps 4 and 7), aligned with the interval it is applied over. The
  references (S + D, Eqn. 6) are the VE's own energies: the observer and the reference watch the
  same port, the network's.
- ``"delivered"``: the PO integrates the force after saturation, ``sat(f_1)``, and every
  reference is the energy of the VE *as rendered*
  (:func:`haptic_gym.sim.virtual_env.ve_rendered_energy`; for the spring ``integral of sat(K x)
  dx``; Eqn. 6 integrates ``sat(f_2)``), so again both watch
  one port, the device's. Mixing the two (a delivered PO against an unsaturated reference) makes
  ``W = E_obsv - S`` go negative for a reason the VE never caused.

Data: a batch is structured arrays, one record per env (:mod:`haptic_gym.sim.records` defines
them: the loop, the parameters, the state after sensing sample ``k``, a tick's record); the
batch-level loops over this tick and the Python stepping are :mod:`haptic_gym.sim.loop`'s.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass

import numba
import numpy as np

from haptic_gym import checks
from haptic_gym.sim.friction import FrictionTables, step_env, step_env_switched
from haptic_gym.sim.laws import law, law_options, pc_code, pc_laws
from haptic_gym.sim.params import DELAY_SUBDIVISIONS
from haptic_gym.sim.passivity import (
    damping_force,
    model_free_reference_step,
    observed_energy_step,
    predicted_energy,
)
from haptic_gym.sim.plant import (
    LinearPlant,
    clip_symmetric,
    quantize,
    split_transition_step,
    transition_step,
)
from haptic_gym.sim.records import LOOP_DTYPE, PackedLoop, copy_into, fill, params_dtype, records
from haptic_gym.sim.switch import compiled_switch
from haptic_gym.sim.virtual_env import (
    VirtualEnvironment,
    ve_evaluate,
    ve_initial_state,
    ve_rendered_energy,
)

__all__ = [
    "OBSERVER_PORTS",
    "ServoConfig",
    "act_env",
    "baseline_pc_force",
    "delivered_pc_force",
    "saturate",
    "sense_env",
    "start_env",
    "tick_env",
    "write_record",
]

#: The ports the passivity observer can watch (see the module docstring).
OBSERVER_PORTS = ("commanded", "delivered")
_DELIVERED = 1



@numba.njit(cache=True)
def _no_store(loop, params, state, displacement: float) -> None:
    return None


#: The registry as the compiled tick dispatches on it: per law, its code (its position in
#: :func:`haptic_gym.sim.laws.pc_laws`), its force and the update of its store (a no-op without
#: one). Built once, when this module is imported; the registry is frozen from then on.
_LAW_TABLE = tuple((code, pc_law.force, pc_law.observe if pc_law.observe is not None
                    else _no_store) for code, pc_law in enumerate(pc_laws()))
# The dispatch on the loop's law code, written out as one branch per law
# (haptic_gym.sim.switch): each law's force and store update is a direct call.
_law_force = compiled_switch("law_force", ("loop", "params", "state"), "loop.pc_law",
                             [(code, force) for code, force, _ in _LAW_TABLE], "0.0")
_law_observe = compiled_switch("law_observe", ("loop", "params", "state", "displacement"),
                               "loop.pc_law",
                               [(code, observe) for code, _, observe in _LAW_TABLE], "None")


@numba.vectorize(cache=True)
def saturate(force: float, max_force: float) -> float:
    """Symmetric actuator saturation ``clip(f, -max_force, max_force)`` [N]."""
    return clip_symmetric(force, max_force)


@numba.vectorize(cache=True)
def delivered_pc_force(ve_force: float, pc_force: float, max_force: float) -> float:
    """The PC's share of the commanded force after saturation: ``sat(f_2 + f_PC) - sat(f_2)`` [N].

    This is what the actuator could actually deliver of the PC's command; the commanded
    ``f_PC = -W / dx`` itself can be far larger when ``dx`` is one encoder count.
    """
    return saturate(ve_force + pc_force, max_force) - saturate(ve_force, max_force)


@dataclass(frozen=True, eq=False)
class ServoConfig:
    """Everything fixed during an episode of a batch of envs.

    Attributes:
        plant: the sampled plant (shared or per-env matrices).
        ve: the virtual environment (shared or per-env parameters).
        servo_dt: servo period [s].
        delay_steps: computation delay, its whole samples.
        delay_switch: its fraction of a sample ``phi``, in units of ``dT / 2^23``
            (:data:`haptic_gym.sim.params.DELAY_SUBDIVISIONS`), ``0 <= delay_switch < 2^23``;
            the plant must then be discretised with ``delay_fraction = phi``
            (:func:`haptic_gym.sim.plant.flexible_plant`).
        max_force: actuator saturation [N], scalar or ``(num_envs,)``.
        encoder_resolution: encoder quantum [m], scalar (0: ideal).
        coulomb_friction: actuator Coulomb friction [N], scalar or ``(num_envs,)``.
        pc: the baseline PC law run inside the loop, one of
            :func:`haptic_gym.sim.laws.pc_names`.
        law_options: the registered laws' own settings by name
            (:func:`haptic_gym.sim.laws.law_options`; e.g. ``colgate_schenkel_margin``, the
            margin of ``pc="coupling"``'s damper over Colgate & Schenkel's bound); each one not
            given takes its default.
        observer: the port the PO and the references watch, one of :data:`OBSERVER_PORTS`
            (``"commanded"``, the paper's, by default).
        friction_plant: the stick-slip tables of the plant
            (:func:`haptic_gym.sim.friction.friction_tables`), needed when any env has Coulomb
            friction; built from ``plant``'s continuous model by the caller.
        physical_damping: the device's own damping the energy-bounding PC credits, ``b``
            [N s/m], scalar or ``(num_envs,)``: the nominal device's actuator damping to ground.

    Raises:
        ValueError: on an unknown ``pc`` or ``observer``, a non-positive ``servo_dt``, a
            negative or fractional ``delay_steps``, a negative or non-finite friction or
            physical damping, an unknown law option or one out of its range, or friction
            without its tables (the
            rules of :mod:`haptic_gym.checks`, the same the env's configuration applies).
    """

    plant: LinearPlant
    ve: VirtualEnvironment
    servo_dt: float
    delay_steps: int = 0
    max_force: np.ndarray | float = 8.5
    encoder_resolution: float = 0.0
    coulomb_friction: np.ndarray | float = 0.0
    pc: str = "none"
    observer: str = "commanded"
    friction_plant: FrictionTables | None = None
    physical_damping: np.ndarray | float = 0.0
    delay_switch: int = 0
    law_options: Mapping[str, float] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        law(self.pc)  # raises on an unknown name
        known = law_options()
        if not isinstance(self.law_options, Mapping):
            raise ValueError(f"law_options must be a mapping of option names to values, got "
                             f"{self.law_options!r}")
        for name in self.law_options:
            if name not in known:
                raise ValueError(f"unknown law option {name!r}; the registered laws' options "
                                 f"are {', '.join(known) or 'none'}")
        # Every option's value, checked, the defaults filled in (a copy of its own).
        object.__setattr__(self, "law_options", dict({
            name: option.check(self.law_options.get(name, option.default))
            for name, option in known.items()}))
        checks.choice("observer", self.observer, OBSERVER_PORTS)
        checks.positive("servo_dt", self.servo_dt, "s")
        checks.whole("delay_steps", self.delay_steps, 0)
        checks.whole("delay_switch", self.delay_switch, 0)
        if self.delay_switch >= DELAY_SUBDIVISIONS:
            raise ValueError(f"delay_switch must be below {DELAY_SUBDIVISIONS} (a whole sample "
                             f"is delay_steps), got {self.delay_switch}")
        if self.delay_switch and self.plant.num_masses and (
                self.plant.split_force is None
                or self.plant.delay_fraction != self.delay_fraction):
            raise ValueError(f"a fractional delay (phi = {self.delay_fraction}) needs the plant "
                             f"discretised for it: flexible_plant(..., delay_fraction=phi)")
        checks.nonnegative("coulomb_friction", self.coulomb_friction, "N")
        checks.nonnegative("physical_damping", self.physical_damping, "N s/m")
        if self.has_friction and self.friction_plant is None:
            raise ValueError("Coulomb friction needs the plant's stick-slip tables: pass "
                             "friction_plant=haptic_gym.sim.friction.friction_tables(...)")
        if (self.has_friction and self.delay_switch
                and self.friction_plant.delay_fraction != self.delay_fraction):
            raise ValueError(f"a fractional delay (phi = {self.delay_fraction}) needs the "
                             f"stick-slip tables of its two parts: friction_tables(..., "
                             f"delay_fraction=phi)")
        _ = self.law_parameters  # each law's own rules (e.g. its margin's range) raise here

    @functools.cached_property
    def law_parameters(self) -> dict[str, np.ndarray | float]:
        """Every registered law's parameters for this loop, by field (each its
        :class:`haptic_gym.sim.laws.LawParameter`'s value: a float or ``(num_envs,)``), computed
        once: the parameter record holds them all, whichever law runs (the baseline policies
        read a damper's parameters from an env without its plug)."""
        return {parameter.field: parameter.value(self) for pc_law in pc_laws()
                for parameter in pc_law.parameters}

    def law_option(self, name: str) -> float:
        """The value of the registered law option ``name`` for this loop (its default when
        none was given).

        Raises:
            ValueError: on a name no registered law declares.
        """
        if name not in self.law_options:
            raise ValueError(f"no registered PC law has an option {name!r}")
        return self.law_options[name]

    def law_parameter(self, field: str) -> np.ndarray | float:
        """The value of a registered law's parameter ``field`` for this loop.

        Raises:
            ValueError: on a field no registered law declares.
        """
        if field not in self.law_parameters:
            raise ValueError(f"no registered PC law has a parameter {field!r}")
        return self.law_parameters[field]

    @property
    def delay_fraction(self) -> float:
        """``phi``, the fraction of a period by which the delay exceeds its whole samples."""
        return self.delay_switch / DELAY_SUBDIVISIONS

    @property
    def delay_queue_length(self) -> int:
        """Outputs held in the delay line: the whole samples, one more with a fraction."""
        return self.delay_steps + (1 if self.delay_switch else 0)

    @functools.cached_property
    def has_friction(self) -> bool:
        """Whether any env has Coulomb friction."""
        return bool(np.any(self.coulomb_friction))

    def pack(self, num_envs: int) -> PackedLoop:
        """This configuration for ``num_envs`` envs as the compiled tick reads it.

        Raises:
            ValueError: when the friction tables are for another number of envs.
        """
        m = self.plant.state_dim
        loop = records(1, LOOP_DTYPE)
        loop["servo_dt"] = self.servo_dt
        loop["encoder_resolution"] = self.encoder_resolution
        loop["ve_kind"] = self.ve.KIND
        loop["pc_law"] = pc_code(self.pc)
        loop["observer"] = OBSERVER_PORTS.index(self.observer)
        loop["delay_switch"] = self.delay_switch
        loop["delay_fraction"] = self.delay_fraction
        tables = self.friction_plant if self.has_friction else None
        levels = 0 if tables is None else tables.slip.shape[1]
        parts = 0 if tables is None or tables.part_slip is None else tables.part_slip.shape[1]
        params = records(num_envs, params_dtype(m, levels, parts))
        params["transition"] = self.plant.transitions(num_envs)
        if self.delay_switch and self.plant.split_force is not None:
            split = np.broadcast_to(self.plant.split_force, (num_envs, m, 2))
            params["transition"][:, :, m] = split[:, :, 1]
            params["previous_force"] = split[:, :, 0]
        params["max_force"] = self.max_force
        params["coulomb_friction"] = self.coulomb_friction
        params["ve"] = self.ve.packed(num_envs)
        params["physical_damping"] = self.physical_damping
        for name, value in self.law_parameters.items():
            params[name] = value
        if tables is not None:
            if tables.slip.shape[0] != num_envs:
                raise ValueError(f"friction tables for {tables.slip.shape[0]} envs, the batch "
                                 f"has {num_envs}")
            loop["velocity_index"] = tables.velocity_index
            params["slip"], params["stick"] = tables.slip, tables.stick
            params["holding"] = tables.holding_row
            if parts:
                params["part_slip"], params["part_stick"] = tables.part_slip, tables.part_stick
        return PackedLoop(loop, params)


@numba.njit(cache=True)
def sense_env(loop, params, state) -> None:
    """Steps 1-3 of the tick for one env: encoder, passivity observer, VE and references at
    sample ``k``, written into its state record (which held sample ``k - 1`` and the plant at
    ``t_k``)."""
    dt = loop.servo_dt
    max_force = params.max_force
    x = quantize(state.plant[0], loop.encoder_resolution)
    dx = x - state.position
    v = dx / dt
    delivered_port = loop.observer == _DELIVERED
    observed_force = state.applied_force if delivered_port else state.port_force
    state.observed_energy = observed_energy_step(state.observed_energy, observed_force, dx)
    # A law with a store updates it (the reservoirs watch the force the device applied).
    _law_observe(loop, params, state, dx)
    force, stored, dissipation, in_contact = ve_evaluate(loop.ve_kind, params.ve, x, v, dx,
                                                         state.ve_state, dt)
    reference_force = force
    # The VE as rendered through the saturation, kept whatever the observer watches: the
    # physical port's reference (the task's cost reads it, never a law's bookkeeping).
    rendered_stored, rendered_dissipation = ve_rendered_energy(
        loop.ve_kind, params.ve, x, force, stored, dissipation, max_force)
    state.rendered_dissipated = state.rendered_dissipated + rendered_dissipation
    state.rendered_reference = rendered_stored + state.rendered_dissipated
    if delivered_port:
        reference_force = saturate(force, max_force)
        stored, dissipation = rendered_stored, rendered_dissipation
    state.dissipated_energy = state.dissipated_energy + dissipation
    state.model_free_reference = model_free_reference_step(state.model_free_reference,
                                                           reference_force, dx)
    state.position = x
    state.displacement = dx
    state.velocity = v
    state.ve_force = force
    state.reference_force = reference_force
    state.model_reference = stored + state.dissipated_energy
    state.in_contact = in_contact


@numba.njit(cache=True)
def baseline_pc_force(loop, params, state) -> float:
    """The force ``f_PC(k)`` of the loop's baseline PC law at sample ``k`` [N], the registered
    law's compiled force (a law with a proxy, ``virtual-coupling``, moves it in ``state``)."""
    return _law_force(loop, params, state)


@numba.njit(cache=True)
def act_env(loop, params, state, intent_velocity: float, agent_damping: float,
            agent_force: float = 0.0) -> tuple[float, float, float]:
    """Steps 4-6 of the tick for one env: dissipator, delay, saturation and the exact plant
    step over ``[t_k, t_k+1)``; the state record then holds the plant at ``t_k+1``.

    Args:
        loop, params, state: the env's records (the state sensed at sample ``k``).
        intent_velocity: held intention velocity over the period [m/s].
        agent_damping: series-PC damping ``alpha(k) >= 0`` of a learned dissipator [N s/m],
            added to the baseline PC's force.
        agent_force: a PC force ``f_agent(k)`` [N] of a force action or a Python controller,
            added to the baseline PC's force at the same place, before the delay and the
            saturation, so the observer counts it like a built-in law's.

    Returns:
        ``f_PC(k)`` (commanded), the network output ``f_1`` applied over the period (before
        saturation) and the applied force ``sat(f_1)`` [N].
    """
    dx = state.displacement
    pc_force = (baseline_pc_force(loop, params, state)
                + damping_force(agent_damping, dx, loop.servo_dt))
    if agent_force != 0.0:
        # Branched rather than always added: + 0.0 would turn a -0.0 force into +0.0, and the
        # damping action's ticks stay the bits they were.
        pc_force = pc_force + agent_force
    # The network's output (Fig. 8, step 7); the device delays it, then saturates it.
    port = state.ve_force + pc_force
    if loop.delay_switch != 0:
        return _act_split(loop, params, state, intent_velocity, pc_force, port)
    queue = state.delay_queue
    applied_port = port
    if queue.shape[0] > 0:
        applied_port = queue[0]
        for j in range(queue.shape[0] - 1):
            queue[j] = queue[j + 1]
        queue[queue.shape[0] - 1] = port
    applied = saturate(applied_port, params.max_force)
    start_position = state.plant[0]
    if params.coulomb_friction > 0.0:
        step_env(params.slip, params.stick, params.holding, state.plant, -applied,
                 intent_velocity, params.coulomb_friction, loop.velocity_index, 0, state.work)
    else:
        transition_step(params.transition, state.plant, -applied, intent_velocity, state.work)
        copy_into(state.work, state.plant)
    # The force is held over the period, so its work is exact: sat(f_1) times the actuator's
    # true displacement.
    state.port_work = state.port_work + applied * (state.plant[0] - start_position)
    state.port_force = applied_port
    state.applied_force = applied
    return pc_force, applied_port, applied


@numba.njit(cache=True)
def _act_split(loop, params, state, intent_velocity: float, pc_force: float,
               port: float) -> tuple[float, float, float]:
    """Steps 5-6 with a fractional delay: ``f_1(k - n - 1)`` held over the period's first
    ``phi dT``, ``f_1(k - n)`` over the rest; the delay line holds ``n + 1`` outputs."""
    queue = state.delay_queue
    last = queue.shape[0] - 1
    previous = queue[0]
    current = queue[1] if last > 0 else port
    for j in range(last):
        queue[j] = queue[j + 1]
    queue[last] = port
    applied_previous = saturate(previous, params.max_force)
    applied_current = saturate(current, params.max_force)
    start_position = state.plant[0]
    if params.coulomb_friction > 0.0:
        step_env_switched(params.slip, params.stick, params.part_slip, params.part_stick,
                          params.holding, state.plant,
                          -applied_previous, -applied_current, loop.delay_switch,
                          intent_velocity, params.coulomb_friction, loop.velocity_index, 0,
                          state.work)
    else:
        split_transition_step(params.transition, params.previous_force, state.plant,
                              -applied_previous, -applied_current, intent_velocity, state.work)
        copy_into(state.work, state.plant)
    phi = loop.delay_fraction
    # The interval's force as the observer and the reservoirs see it: its time mean.
    state.port_force = phi * previous + (1.0 - phi) * current
    state.applied_force = phi * applied_previous + (1.0 - phi) * applied_current
    # Two forces over the period: their time mean times the displacement, exact when the two
    # are equal (the position at the switch is not computed).
    state.port_work = state.port_work + state.applied_force * (state.plant[0] - start_position)
    return pc_force, state.port_force, state.applied_force


@numba.njit(cache=True)
def write_record(state, pc_force: float, port_force: float, applied_force: float,
                 record) -> None:
    """The record of sample ``k`` (:data:`RECORD_KEYS`) from the state sensed at ``k`` and what
    :func:`act_env` returned; call it before :func:`act_env` steps the plant, or pass the plant
    at ``t_k`` in the record already."""
    record.position = state.position
    record.displacement = state.displacement
    record.velocity = state.velocity
    record.ve_force = state.ve_force
    record.pc_force = pc_force
    record.port_force = port_force
    record.applied_force = applied_force
    record.observed_energy = state.observed_energy
    record.model_reference = state.model_reference
    record.model_free_reference = state.model_free_reference
    record.predicted_energy = predicted_energy(state.observed_energy, state.reference_force,
                                               state.displacement)
    record.in_contact = state.in_contact


@numba.njit(cache=True)
def tick_env(loop, params, state, intent_velocity: float, agent_damping: float,
             record, agent_force: float = 0.0) -> tuple[float, float, float]:
    """One servo tick of one env: act on sample ``k`` (:func:`act_env`), record it
    (:func:`write_record`), sense ``k + 1`` (:func:`sense_env`); returns what
    :func:`act_env` returns."""
    copy_into(state.plant, record.plant)
    pc_force, port_force, applied = act_env(loop, params, state, intent_velocity,
                                            agent_damping, agent_force)
    write_record(state, pc_force, port_force, applied, record)
    sense_env(loop, params, state)
    return pc_force, port_force, applied


@numba.njit(cache=True)
def start_env(loop, params, state, plant_state: np.ndarray, initial_energy: float) -> None:
    """Write the loop at rest before sample 0 into ``state``, then sense sample 0."""
    copy_into(plant_state, state.plant)
    x0 = quantize(plant_state[0], loop.encoder_resolution)
    state.position = x0
    state.port_force = 0.0
    state.applied_force = 0.0
    fill(state.delay_queue, 0.0)
    state.observed_energy = initial_energy
    state.pc_energy = 0.0  # a reservoir or tank starts empty (the conservative choice)
    state.pc_proxy = x0  # the coupling's proxy starts at the device
    state.model_free_reference = 0.0
    state.dissipated_energy = 0.0
    state.port_work = 0.0
    state.rendered_dissipated = 0.0
    ve_initial_state(loop.ve_kind, params.ve, x0, state.ve_state)
    sense_env(loop, params, state)


#: Names that moved: the records and their layouts to :mod:`haptic_gym.sim.records`, the batch-level
#: loops and the Python stepping to :mod:`haptic_gym.sim.loop`. Importing them from here still
#: works, with a DeprecationWarning.
