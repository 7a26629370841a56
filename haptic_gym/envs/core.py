"""The batched core behind the single and the vector env: one code path for both.

:class:`HapticCore` holds ``num_envs`` episodes side by side: a
:class:`~haptic_gym.servo.ServoConfig` whose plant matrices, VE parameters and limits are per-env
arrays, the loop state, and each env's scenario, intention trajectory and step counter.
``reset_envs`` redraws the rows it is given; ``step`` advances every row by one servo tick with
:func:`haptic_gym.servo.act` and :func:`haptic_gym.servo.sense`, the functions every other caller
uses. A single env is the core with ``num_envs=1`` stepped on Python floats (``scalar=True``, the
float path of :mod:`haptic_gym.backend`): the same functions on another number type, so single
and vector envs give bit-identical trajectories.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np

from haptic_gym.backend import NUMPY, SCALAR
from haptic_gym.friction import friction_tables
from haptic_gym.physics import LinearPlant, continuous_matrices, kinematic_probe, zoh_discretize
from haptic_gym.scenarios import Scenario
from haptic_gym.servo import (
    Sensed,
    ServoConfig,
    ServoState,
    act,
    delivered_pc_force,
    initial_state,
    sense,
)
from haptic_gym.task import (
    FEATURES,
    OBS_BOUND,
    OBS_POSITION_SCALE,
    OBS_VELOCITY_SCALE,
    PRIVILEGED_FEATURES,
    RewardWeights,
    energy_scale,
    force_scale,
    signed_log,
)
from haptic_gym.virtual_env import VirtualEnvironment

__all__ = ["REWARD_TERMS", "RUNAWAY_DISTANCE", "RUNAWAY_VELOCITY", "HapticCore", "Sampler"]

#: Device further than this from where the hand's intention would hold it (its offset at the
#: start of the episode, e.g. a held mass's static sag) ends the episode as unstable [m].
RUNAWAY_DISTANCE = 0.05
#: Actuator speed above this ends the episode as unstable [m/s].
RUNAWAY_VELOCITY = 5.0
#: Names of the reward terms (each reported in ``info``).
REWARD_TERMS = ("active_energy", "pc_impulse", "pc_magnitude", "pc_rate", "mode_vibration",
                "transparency")


class Sampler(Protocol):
    """Draws the scenario of each new episode."""

    def sample(self, rng: np.random.Generator) -> Scenario: ...


def _discrete(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    dt = scenario.timing.servo_dt
    if scenario.kinematic:
        probe = kinematic_probe(dt)
        return probe.ad, probe.bd
    return zoh_discretize(*continuous_matrices(scenario.device, scenario.hand), dt)


def _column_major(shape: tuple[int, int, int], fill: np.ndarray) -> np.ndarray:
    """A ``(num_envs, rows, cols)`` array stored as ``(cols, rows, num_envs)``.

    :meth:`LinearPlant.step` multiplies column ``j`` of every env's matrix, as a ``(rows,
    num_envs)`` block, by state column ``j``; laid out this way each block is contiguous in
    memory (row writes such as ``ad[env] = new`` still work).
    """
    n, rows, cols = shape
    buffer = np.empty((cols, rows, n))
    view = buffer.transpose(2, 1, 0)
    view[...] = fill
    return view


def _ve_rows(template: VirtualEnvironment, num_envs: int) -> VirtualEnvironment:
    """A copy of ``template`` whose every numeric field is a ``(num_envs,)`` array."""
    kwargs = {f.name: np.full(num_envs, np.asarray(getattr(template, f.name), dtype=float))
              for f in dataclasses.fields(template)}  # type: ignore[arg-type]
    return type(template)(**kwargs)


class HapticCore:
    """``num_envs`` haptic episodes stepped together.

    Args:
        num_envs: batch size.
        sampler: draws each new episode's scenario; every scenario it draws must share the
            servo period, delay, encoder resolution, VE type and plant layout.
        pc: baseline PC law run inside the loop (its force adds to the agent's).
        weights: reward weights.
        privileged: append the model-based reference to the observation.
        history: number of observation frames stacked, most recent first.
        alpha_max: upper end of the agent's damping [N s/m].
        probe_rng: generator for the one scenario drawn at construction, which fixes the
            batch's layout (plant size, VE type); every episode is drawn anew at reset.
        scalar: step the one env (``num_envs=1``) on Python floats instead of arrays
            (:mod:`haptic_gym.backend`): the same functions, bit-identical, several times faster
            for one env. Episodes are still drawn and reset on arrays, then converted.
        observer: the port the passivity observer watches (:mod:`haptic_gym.servo`).
    """

    def __init__(self, num_envs: int, sampler: Sampler, pc: str, weights: RewardWeights,
                 privileged: bool, history: int, alpha_max: float,
                 probe_rng: np.random.Generator, scalar: bool = False,
                 observer: str = "commanded") -> None:
        if scalar and num_envs != 1:
            raise ValueError(f"the float path steps one env, got num_envs={num_envs}")
        self.num_envs = num_envs
        self.scalar = scalar
        self.ops = SCALAR if scalar else NUMPY
        self.sampler = sampler
        self.weights = weights
        self._term_weights = tuple(float(getattr(weights, name)) for name in REWARD_TERMS)
        # Paid per step an unstable episode was cut short by (RewardWeights.termination).
        self._termination_rate = weights.termination * weights.per_step_bound
        self.privileged = privileged
        self.history = history
        self.alpha_max = alpha_max
        template = sampler.sample(probe_rng)
        self.template = template
        self.frame_dim = len(FEATURES) + (len(PRIVILEGED_FEATURES) if privileged else 0)
        ad, bd = _discrete(template)
        m = ad.shape[0]
        n_mass = 0 if template.kinematic else template.device.num_masses
        plant = LinearPlant(ad=_column_major((num_envs, m, m), ad),
                            bd=_column_major((num_envs, m, 2), bd),
                            actuator_index=0, gripper_index=max(n_mass - 1, 0), num_masses=n_mass)
        # Stick-slip tables, per env, when the device has Coulomb friction (every scenario a
        # sampler draws then has it: the preset's friction is a property of the device).
        friction_plant = None
        if not template.kinematic and template.device.coulomb_friction > 0:
            one = friction_tables([template.device], [template.hand], template.timing.servo_dt)
            friction_plant = dataclasses.replace(
                one, **{name: np.repeat(getattr(one, name), num_envs, axis=0)
                        for name in ("slip", "stick", "holding_row")})
        #: The batch's configuration as arrays (episodes are drawn into it).
        self.batch_config = ServoConfig(
            plant=plant, ve=_ve_rows(template.ve, num_envs), servo_dt=template.timing.servo_dt,
            delay_steps=template.timing.delay_steps,
            max_force=np.full(num_envs, np.inf if template.kinematic
                              else template.device.max_force),
            encoder_resolution=0.0 if template.kinematic else template.device.encoder_resolution,
            coulomb_friction=np.full(num_envs, 0.0 if friction_plant is None
                                     else template.device.coulomb_friction),
            pc=pc, observer=observer, friction_plant=friction_plant,
        )
        #: The configuration the step runs on: ``batch_config``, or its float-path copy.
        self.config = self.batch_config
        self.scenarios: list[Scenario] = [template] * num_envs
        self.state: ServoState = initial_state(
            self.config, np.broadcast_to(template.initial_plant_state(), (num_envs, m)).copy())
        self.sensed: Sensed = sense(self.config, self.state)
        #: Intention position at every sample of each env's episode [m], ``(num_envs, T + 1)``.
        self.intent = np.zeros((num_envs, 2))
        self.episode_steps = np.zeros(num_envs, dtype=np.int64)
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.rest_offset = np.zeros(num_envs)
        self.force_unit = np.ones(num_envs)
        self.energy_unit = np.ones(num_envs)
        self.reduced_mass = np.zeros(num_envs)
        self.last_pc_force = np.zeros(num_envs)
        self.frames = np.zeros((num_envs, history, self.frame_dim))
        self._rows = np.arange(num_envs)
        self._intent_by_step = np.zeros((0, num_envs))  # filled by reset_envs
        self._velocity_by_step = np.zeros((0, num_envs))
        #: When a list, every step's servo record is appended to it (see ``HapticEnv.record``).
        self.recorder: list[dict[str, np.ndarray]] | None = None

    # ------------------------------------------------------------------ episodes
    def _check_compatible(self, scenario: Scenario) -> None:
        t = self.template
        same = (scenario.timing == t.timing and scenario.kinematic == t.kinematic
                and type(scenario.ve) is type(t.ve)
                and (t.kinematic or (scenario.device.num_masses == t.device.num_masses
                                     and scenario.device.encoder_resolution
                                     == t.device.encoder_resolution)))
        if not same:
            raise ValueError("a sampler must draw scenarios sharing servo period, delay, encoder, "
                             "VE type and device chain length")

    def reset_envs(self, index: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Start new episodes in the rows ``index``, each drawn with its own generator."""
        index = np.asarray(index, dtype=np.int64)
        if index.size == 0:
            return
        if self.scalar:
            self._to_batch()
        cfg = self.batch_config
        plant_rows = []
        for row, rng in zip(index, rngs, strict=True):
            scenario = self.sampler.sample(rng)
            self._check_compatible(scenario)
            self.scenarios[row] = scenario
            ad, bd = _discrete(scenario)
            cfg.plant.ad[row] = ad
            cfg.plant.bd[row] = bd
            for f in dataclasses.fields(scenario.ve):  # type: ignore[arg-type]
                getattr(cfg.ve, f.name)[row] = getattr(scenario.ve, f.name)
            if not scenario.kinematic:
                cfg.max_force[row] = scenario.device.max_force  # type: ignore[index]
                cfg.coulomb_friction[row] = scenario.device.coulomb_friction  # type: ignore[index]
                if cfg.friction_plant is not None:
                    one = friction_tables([scenario.device], [scenario.hand],
                                          scenario.timing.servo_dt)
                    for name in ("slip", "stick", "holding_row"):
                        getattr(cfg.friction_plant, name)[row] = getattr(one, name)[0]
                elif scenario.device.coulomb_friction > 0:
                    raise ValueError("a sampler drew a device with Coulomb friction into a "
                                     "batch built without it: give the template friction too")
                masses = scenario.device.masses
                self.reduced_mass[row] = (masses[0] * masses[1] / (masses[0] + masses[1])
                                          if len(masses) > 1 else 0.0)
            self.force_unit[row] = force_scale(scenario)
            self.energy_unit[row] = energy_scale(scenario)
            z0 = scenario.initial_plant_state()
            plant_rows.append(z0)
            self.rest_offset[row] = z0[0] - z0[-1]
            steps = scenario.num_steps
            if steps + 1 > self.intent.shape[1]:
                self.intent = np.pad(self.intent, ((0, 0), (0, steps + 1 - self.intent.shape[1])),
                                     mode="edge")
            positions = scenario.intent_positions()
            self.intent[row, : steps + 1] = positions
            self.intent[row, steps + 1 :] = positions[-1]
            self.episode_steps[row] = steps
        # The intention step-major, (T + 1, num_envs), and the held intention velocity over each
        # sample [m/s]: the step's lookups are one np.take each, over neighbouring entries while
        # the envs' clocks agree. Rewritten for the new rows, or whole if the table grew.
        columns = slice(None) if self._intent_by_step.shape != self.intent.shape[::-1] else index
        if columns is not index:
            self._intent_by_step = np.empty(self.intent.shape[::-1])
            self._velocity_by_step = np.empty((self.intent.shape[1] - 1, self.num_envs))
        self._intent_by_step[:, columns] = self.intent[columns].T
        by_step = self._intent_by_step[:, columns]
        self._velocity_by_step[:, columns] = (by_step[1:] - by_step[:-1]) / cfg.servo_dt
        # The arrays were written in place: a fresh config recomputes what it derives from them
        # (the coupling damping, whether any env has friction).
        self.batch_config = cfg = dataclasses.replace(cfg)
        self.config = cfg
        self.steps[index] = 0
        rows_cfg = self._select(index)
        fresh = initial_state(rows_cfg, np.stack(plant_rows))
        # The last step handed the loop state's arrays and the PC force out in its info and
        # record: write the new episodes into copies, not under the caller's feet.
        self.state = _copied(self.state)
        self.last_pc_force = self.last_pc_force.copy()
        self.state.assign(index, fresh)
        fresh_sensed = sense(rows_cfg, fresh)
        self.sensed = _merge_sensed(self.sensed, fresh_sensed, index)
        self.last_pc_force[index] = 0.0
        self.frames[index] = 0.0
        if self.scalar:
            self._to_scalar()
        self._push_frames(index)

    def _to_scalar(self) -> None:
        """Switch the live state of the one env to Python floats (after a reset on arrays)."""
        self.config = self.batch_config.single(0)
        self.state = self.state.single(0)
        self.sensed = self.sensed.single(0)
        for name in ("episode_steps", "steps"):
            setattr(self, name, int(getattr(self, name)[0]))
        for name in ("rest_offset", "force_unit", "energy_unit", "reduced_mass", "last_pc_force"):
            setattr(self, name, float(getattr(self, name)[0]))
        self._intent_list = self._intent_by_step[:, 0].tolist()
        self._intent_velocity_list = self._velocity_by_step[:, 0].tolist()
        self._frame_lists = self.frames[0].tolist()

    def _to_batch(self) -> None:
        """Back to arrays of one env (before a reset); no-op before the first reset."""
        if not isinstance(self.steps, int):
            return
        self.config = self.batch_config
        self.frames[0] = self._frame_lists
        self.state = _batch_of_one(self.state)
        self.sensed = _batch_of_one(self.sensed)
        for name in ("episode_steps", "steps"):
            setattr(self, name, np.array([getattr(self, name)], dtype=np.int64))
        for name in ("rest_offset", "force_unit", "energy_unit", "reduced_mass", "last_pc_force"):
            setattr(self, name, np.array([getattr(self, name)]))

    def _select(self, index: np.ndarray) -> ServoConfig:
        cfg = self.batch_config
        plant = dataclasses.replace(cfg.plant, ad=cfg.plant.ad[index], bd=cfg.plant.bd[index])
        return dataclasses.replace(
            cfg, plant=plant, ve=cfg.ve.select(index),
            max_force=cfg.max_force[index],  # type: ignore[index]
            coulomb_friction=cfg.coulomb_friction[index],  # type: ignore[index]
            friction_plant=(None if cfg.friction_plant is None
                            else cfg.friction_plant.select(index)),
        )

    # ------------------------------------------------------------------ observation
    def _frame(self, index: np.ndarray | slice) -> np.ndarray | list[float]:
        """Observation frames ``(len(index), frame_dim)`` (float64, clipped); on the float path
        one frame as a list."""
        s = self.sensed
        if self.scalar:
            e, mf, f_unit = s.observed_energy, s.model_free_reference, self.force_unit
            slog = signed_log
            values = [s.position / OBS_POSITION_SCALE, s.velocity / OBS_VELOCITY_SCALE,
                      s.ve_force / f_unit, slog(e), slog(mf), slog(e - mf),
                      slog(s.predicted_energy), self.last_pc_force / f_unit,
                      1.0 if s.in_contact else 0.0]
            if self.privileged:
                values += [slog(s.model_reference), slog(e - s.model_reference)]
            bound = OBS_BOUND
            return [bound if v > bound else (-bound if v < -bound else v) for v in values]
        # Built feature by feature into a (frame_dim, envs) buffer, whose rows are contiguous.
        position = s.position[index]
        frame = np.empty((self.frame_dim, position.shape[0]))
        e, mf = s.observed_energy[index], s.model_free_reference[index]
        f_unit = self.force_unit[index]
        np.divide(position, OBS_POSITION_SCALE, out=frame[0])
        np.divide(s.velocity[index], OBS_VELOCITY_SCALE, out=frame[1])
        np.divide(s.ve_force[index], f_unit, out=frame[2])
        frame[3] = e
        frame[4] = mf
        np.subtract(e, mf, out=frame[5])
        np.multiply(s.reference_force[index], s.displacement[index], out=frame[6])
        np.add(e, frame[6], out=frame[6])  # Sensed.predicted_energy
        np.divide(self.last_pc_force[index], f_unit, out=frame[7])
        frame[8] = s.in_contact[index]
        signed_log(frame[3:7], out=frame[3:7])
        if self.privileged:
            frame[9] = s.model_reference[index]
            np.subtract(e, frame[9], out=frame[10])
            signed_log(frame[9:11], out=frame[9:11])
        np.clip(frame, -OBS_BOUND, OBS_BOUND, out=frame)
        return frame.T

    def _push_frames(self, index: np.ndarray | slice) -> None:
        if self.scalar:  # the float path keeps its frames as lists, most recent first
            self._frame_lists = [self._frame(index), *self._frame_lists[:-1]]
            return
        if self.history > 1:
            self.frames[index, 1:] = self.frames[index, :-1].copy()
        self.frames[index, 0] = self._frame(index)

    def observation(self) -> np.ndarray:
        """Observations of every env, float32 ``(num_envs, history * frame_dim)``."""
        if self.scalar:
            return self.single_observation()[None]
        return self.frames.reshape(self.num_envs, -1).astype(np.float32)

    def single_observation(self) -> np.ndarray:
        """The one env's observation, float32 ``(history * frame_dim,)`` (float path)."""
        frames = self._frame_lists
        flat = frames[0] if len(frames) == 1 else [v for frame in frames for v in frame]
        return np.array(flat, dtype=np.float32)

    # ------------------------------------------------------------------ step
    def step(self, damping: np.ndarray | float | None) -> tuple[Any, Any, Any, dict[str, Any]]:
        """One servo tick for every env with the agent's damping ``alpha`` [N s/m].

        Returns:
            rewards, terminated, truncated ``(num_envs,)`` (Python scalars on the float path)
            and per-env info values (the reward terms, ``cost``, ``unstable``, ``pc_force``,
            ``applied_force``, ``observed_energy``, ``model_reference``, ``position``).
        """
        cfg, xp = self.config, self.ops
        k = self.steps
        if self.scalar:
            intent_velocity = self._intent_velocity_list[k]
            intent_next = self._intent_list[k + 1]
        else:
            at = k * self.num_envs + self._rows
            intent_velocity = np.take(self._velocity_by_step, at)
            intent_next = np.take(self._intent_by_step, at + self.num_envs)
        sensed = self.sensed
        # The action was validated by the env and the intention comes from checked waypoints.
        state, record = act(cfg, self.state, sensed, intent_velocity, damping, check_inputs=False)
        next_sensed = sense(cfg, state)
        if self.recorder is not None:
            # Arrays (num_envs, ...) on both paths (a float-path value becomes a batch of one).
            self.recorder.append({key: (np.array([value]) if self.scalar
                                        else np.array(value, copy=True))
                                  for key, value in record.items()})

        f_unit, e_unit = self.force_unit, self.energy_unit
        delivered = delivered_pc_force(sensed.ve_force, record["pc_force"], cfg.max_force)
        applied = record["applied_force"]
        pc_share = delivered / f_unit
        pc_change = (delivered - self.last_pc_force) / f_unit
        transparency = (applied - sensed.ve_force) / f_unit
        # Active energy generated over this step: the rise of the deficit below the model
        # reference, d = max(0, S + D - E_obsv). Its episode sum is the energy the port
        # generated beyond its reference (metrics' active_energy); a deficit that merely
        # persists costs nothing more.
        deficit_before = xp.maximum(0.0, sensed.model_reference - sensed.observed_energy)
        deficit_after = xp.maximum(0.0, next_sensed.model_reference
                                   - next_sensed.observed_energy)
        active_energy = xp.maximum(0.0, deficit_after - deficit_before) / e_unit
        info = {  # the reward terms (REWARD_TERMS) first, then the diagnostics
            "active_energy": active_energy,
            "pc_impulse": abs(delivered) / f_unit,
            "pc_magnitude": pc_share * pc_share,
            "pc_rate": pc_change * pc_change,
            "mode_vibration": self._mode_energy(state.plant, xp) / e_unit,
            "transparency": transparency * transparency,
            "cost": active_energy,
            "unstable": None,
            "pc_force": delivered,
            "applied_force": applied,
            "observed_energy": record["observed_energy"],
            "model_reference": record["model_reference"],
            "position": record["position"],
        }
        # Summed in REWARD_TERMS order, left to right (not sum(): compensated for floats in 3.12).
        w_active, w_impulse, w_magnitude, w_rate, w_mode, w_transparency = self._term_weights
        cost = (w_active * active_energy + w_impulse * info["pc_impulse"]
                + w_magnitude * info["pc_magnitude"] + w_rate * info["pc_rate"]
                + w_mode * info["mode_vibration"] + w_transparency * info["transparency"])

        self.state, self.sensed = state, next_sensed
        self.last_pc_force = delivered
        self.steps = steps = k + 1
        plant_state = state.plant
        x_true = xp.column(plant_state, cfg.plant.actuator_index)
        velocity = next_sensed.velocity
        all_finite = (xp.state_finite(plant_state) and xp.all_finite(next_sensed.observed_energy)
                      and xp.all_finite(cost))
        if not all_finite:  # judge a non-finite env by finite stand-ins, pay no non-finite cost
            finite = xp.logical_and(xp.rows_finite(plant_state),
                                    xp.isfinite(next_sensed.observed_energy))
            x_true = xp.where(finite, x_true, 0.0)
            velocity = xp.where(finite, velocity, 0.0)
            cost = xp.where(xp.isfinite(cost), cost, 0.0)
        runaway = xp.logical_or(abs(x_true - intent_next - self.rest_offset) > RUNAWAY_DISTANCE,
                                abs(velocity) > RUNAWAY_VELOCITY)
        terminated = runaway if all_finite else xp.logical_or(xp.logical_not(finite), runaway)
        if xp.any(terminated):
            truncated = xp.logical_and(steps >= self.episode_steps, xp.logical_not(terminated))
            remaining = xp.maximum(self.episode_steps - steps, 0)
            penalty = xp.where(terminated, self._termination_rate * (remaining + 1), 0.0)
            rewards = -cost - penalty
        else:  # the same values, without the per-env selections
            truncated = steps >= self.episode_steps
            rewards = -cost - 0.0
        if not all_finite:
            # Keep the state finite so the observation stays in its box; the episode ends here.
            self._sanitize(xp.logical_not(finite))
        self._push_frames(slice(None))
        info["unstable"] = terminated
        return rewards, terminated, truncated, info

    def _mode_energy(self, plant: Any, xp: Any) -> Any:
        """Kinetic energy of the internal mode, ``mu (v_0 - v_1)^2 / 2`` [J]."""
        n = self.config.plant.num_masses
        if n < 2:
            return xp.full_like(self.sensed.position, 0.0)
        rel_v = xp.column(plant, n) - xp.column(plant, n + 1)
        return 0.5 * self.reduced_mass * rel_v * rel_v

    def _sanitize(self, bad: Any) -> None:
        s = self.sensed
        names = ("position", "velocity", "ve_force", "reference_force", "observed_energy",
                 "model_free_reference",
                 "model_reference", "displacement")
        if self.scalar:
            for name in names:
                setattr(s, name, 0.0)
            self.state.plant = [0.0] * len(self.state.plant)
            return
        for name in names:
            getattr(s, name)[bad] = 0.0
        self.state.plant[bad] = 0.0


def _copied(state: ServoState) -> ServoState:
    """``state`` with every array copied."""
    return dataclasses.replace(
        state, **{f.name: getattr(state, f.name).copy() for f in dataclasses.fields(state)
                  if isinstance(getattr(state, f.name), np.ndarray)},
        ve_state={key: value.copy() for key, value in state.ve_state.items()})


def _batch_of_one(value: Any) -> Any:
    """A float-path :class:`ServoState` or :class:`Sensed` as arrays of one env."""
    def lift(name: str, item: Any) -> Any:
        if isinstance(item, dict):
            return {key: np.array([v]) for key, v in item.items()}
        if name == "plant":
            return np.array([item], dtype=float)
        if name == "delay_queue":
            return np.array([item], dtype=float).reshape(1, -1)
        if item is None:
            return None
        return np.array([item])

    return type(value)(**{f.name: lift(f.name, getattr(value, f.name))
                          for f in dataclasses.fields(value)})


def _merge_sensed(base: Sensed, rows: Sensed, index: np.ndarray) -> Sensed:
    """``base`` with the envs in ``index`` replaced by ``rows``."""
    values = {}
    for f in dataclasses.fields(base):
        old, new = getattr(base, f.name), getattr(rows, f.name)
        if isinstance(old, dict):
            merged = {key: value.copy() for key, value in old.items()}
            for key, value in new.items():
                merged[key][index] = value
        else:
            merged = old.copy()
            merged[index] = new
        values[f.name] = merged
    return Sensed(**values)
