"""The batched core behind the single and the vector env: one code path for both.

:class:`HapticCore` holds ``num_envs`` episodes side by side: a
:class:`~haptic_gym.servo.ServoConfig` whose plant matrices, VE parameters and limits are per-env
arrays, the loop state, and each env's scenario, intention trajectory and step counter.
``reset_envs`` redraws the rows it is given; ``step`` advances every row by one servo tick with
:func:`haptic_gym.servo.act` and :func:`haptic_gym.servo.sense`, the functions every other caller
uses. A single env is the core with ``num_envs=1``, so single and vector envs give bit-identical
trajectories.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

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
    """A ``(num_envs, rows, cols)`` array whose ``[..., j]`` slices are contiguous in memory.

    :meth:`LinearPlant.step` multiplies ``ad[..., j]`` by state column ``j``; laid out this way
    each slice is one contiguous block (row writes such as ``ad[env] = new`` still work).
    """
    n, rows, cols = shape
    buffer = np.empty((cols, n, rows))
    view = buffer.transpose(1, 2, 0)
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
    """

    def __init__(self, num_envs: int, sampler: Sampler, pc: str, weights: RewardWeights,
                 privileged: bool, history: int, alpha_max: float,
                 probe_rng: np.random.Generator) -> None:
        self.num_envs = num_envs
        self.sampler = sampler
        self.weights = weights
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
        self.config = ServoConfig(
            plant=plant, ve=_ve_rows(template.ve, num_envs), servo_dt=template.timing.servo_dt,
            delay_steps=template.timing.delay_steps,
            max_force=np.full(num_envs, np.inf if template.kinematic
                              else template.device.max_force),
            encoder_resolution=0.0 if template.kinematic else template.device.encoder_resolution,
            coulomb_friction=np.zeros(num_envs), pc=pc,
        )
        self.scenarios: list[Scenario] = [template] * num_envs
        self.state: ServoState = initial_state(
            self.config, np.broadcast_to(template.initial_plant_state(), (num_envs, m)).copy())
        self.sensed: Sensed = sense(self.config, self.state)
        self.intent = np.zeros((num_envs, 2))
        self.episode_steps = np.zeros(num_envs, dtype=np.int64)
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.rest_offset = np.zeros(num_envs)
        self.force_unit = np.ones(num_envs)
        self.energy_unit = np.ones(num_envs)
        self.reduced_mass = np.zeros(num_envs)
        self.last_pc_force = np.zeros(num_envs)
        self.frames = np.zeros((num_envs, history, self.frame_dim))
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
        cfg = self.config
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
        self.steps[index] = 0
        rows_cfg = self._select(index)
        fresh = initial_state(rows_cfg, np.stack(plant_rows))
        self.state.assign(index, fresh)
        fresh_sensed = sense(rows_cfg, fresh)
        self.sensed = _merge_sensed(self.sensed, fresh_sensed, index)
        self.last_pc_force[index] = 0.0
        self.frames[index] = 0.0
        self._push_frames(index)

    def _select(self, index: np.ndarray) -> ServoConfig:
        cfg = self.config
        plant = dataclasses.replace(cfg.plant, ad=cfg.plant.ad[index], bd=cfg.plant.bd[index])
        return dataclasses.replace(
            cfg, plant=plant, ve=cfg.ve.select(index),
            max_force=cfg.max_force[index],  # type: ignore[index]
            coulomb_friction=cfg.coulomb_friction[index],  # type: ignore[index]
        )

    # ------------------------------------------------------------------ observation
    def _frame(self, index: np.ndarray) -> np.ndarray:
        s = self.sensed
        e = s.observed_energy[index]
        f_unit = self.force_unit[index]
        cols = [
            s.position[index] / OBS_POSITION_SCALE,
            s.velocity[index] / OBS_VELOCITY_SCALE,
            s.ve_force[index] / f_unit,
            signed_log(e),
            signed_log(s.model_free_reference[index]),
            signed_log(e - s.model_free_reference[index]),
            signed_log(s.predicted_energy[index]),
            self.last_pc_force[index] / f_unit,
            s.in_contact[index].astype(float),
        ]
        if self.privileged:
            cols += [signed_log(s.model_reference[index]),
                     signed_log(e - s.model_reference[index])]
        return np.clip(np.stack(cols, axis=1), -OBS_BOUND, OBS_BOUND)

    def _push_frames(self, index: np.ndarray) -> None:
        if self.history > 1:
            self.frames[index, 1:] = self.frames[index, :-1].copy()
        self.frames[index, 0] = self._frame(index)

    def observation(self) -> np.ndarray:
        """Observations of every env, float32 ``(num_envs, history * frame_dim)``."""
        return self.frames.reshape(self.num_envs, -1).astype(np.float32)

    # ------------------------------------------------------------------ step
    def step(self, damping: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        dict[str, np.ndarray]]:
        """One servo tick for every env with the agent's damping ``alpha`` [N s/m].

        Returns:
            rewards, terminated, truncated ``(num_envs,)`` and per-env info arrays (the reward
            terms, ``cost``, ``unstable``, ``pc_force``, ``applied_force``, ``observed_energy``,
            ``model_reference``, ``position``).
        """
        cfg, rows = self.config, np.arange(self.num_envs)
        k = self.steps
        intent_velocity = (self.intent[rows, k + 1] - self.intent[rows, k]) / cfg.servo_dt
        sensed = self.sensed
        state, record = act(cfg, self.state, sensed, intent_velocity, damping)
        next_sensed = sense(cfg, state)
        if self.recorder is not None:
            self.recorder.append({key: np.array(value, copy=True) for key, value in record.items()})

        f_unit, e_unit = self.force_unit, self.energy_unit
        delivered = delivered_pc_force(sensed.ve_force, record["pc_force"], cfg.max_force)
        terms = {
            "active_energy": np.maximum(0.0, next_sensed.model_reference
                                        - next_sensed.observed_energy) / e_unit,
            "pc_impulse": np.abs(delivered) / f_unit,
            "pc_magnitude": (delivered / f_unit) ** 2,
            "pc_rate": ((delivered - self.last_pc_force) / f_unit) ** 2,
            "mode_vibration": self._mode_energy(state.plant) / e_unit,
            "transparency": ((record["applied_force"] - sensed.ve_force) / f_unit) ** 2,
        }
        w = self.weights
        cost = sum(getattr(w, name) * terms[name] for name in REWARD_TERMS)

        self.state, self.sensed = state, next_sensed
        self.last_pc_force = delivered
        self.steps = k + 1
        finite = np.all(np.isfinite(state.plant), axis=1) & np.isfinite(next_sensed.observed_energy)
        x_true = np.where(finite, state.plant[:, cfg.plant.actuator_index], 0.0)
        offset = x_true - self.intent[rows, self.steps] - self.rest_offset
        runaway = ((np.abs(offset) > RUNAWAY_DISTANCE)
                   | (np.abs(np.where(finite, next_sensed.velocity, 0.0)) > RUNAWAY_VELOCITY))
        terminated = ~finite | runaway
        truncated = (self.steps >= self.episode_steps) & ~terminated
        remaining = np.maximum(self.episode_steps - self.steps, 0)
        penalty = np.where(terminated, w.termination * w.per_step_bound * (remaining + 1), 0.0)
        rewards = -np.where(np.isfinite(cost), cost, 0.0) - penalty
        if np.any(~finite):
            # Keep the state finite so the observation stays in its box; the episode ends here.
            self._sanitize(~finite)
        self._push_frames(slice(None))
        info = {name: terms[name] for name in REWARD_TERMS}
        info.update(
            cost=terms["active_energy"],
            unstable=terminated,
            pc_force=delivered,
            applied_force=record["applied_force"],
            observed_energy=record["observed_energy"],
            model_reference=record["model_reference"],
            position=record["position"],
        )
        return rewards, terminated, truncated, info

    def _mode_energy(self, plant: np.ndarray) -> np.ndarray:
        if self.config.plant.num_masses < 2:
            return np.zeros(self.num_envs)
        n = self.config.plant.num_masses
        rel_v = plant[:, n] - plant[:, n + 1]
        return 0.5 * self.reduced_mass * rel_v * rel_v

    def _sanitize(self, bad: np.ndarray) -> None:
        s = self.sensed
        for arr in (s.position, s.velocity, s.ve_force, s.observed_energy,
                    s.model_free_reference, s.model_reference, s.displacement):
            arr[bad] = 0.0
        self.state.plant[bad] = 0.0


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
