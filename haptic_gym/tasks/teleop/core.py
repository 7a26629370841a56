"""The teleoperation task's batched core: ``num_envs`` teleoperators of the two-port model
(:class:`~haptic_gym.sim.teleop.TeleopBatch`) with the task's reward and observation, the one
implementation under the single and the vector env (:mod:`haptic_gym.envs.teleop`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from haptic_gym import checks
from haptic_gym.sim import teleop as sim
from haptic_gym.sim.params import PHANTOM, HandParams
from haptic_gym.tasks.contact.task import action_to_damping
from haptic_gym.tasks.spec import StepOutputs
from haptic_gym.tasks.teleop.options import TeleopOptions
from haptic_gym.tasks.teleop.task import (
    RUNAWAY_DISTANCE,
    RUNAWAY_VELOCITY,
    TELEOP_FEATURES,
    TELEOP_REWARD_TERMS,
    TELEOP_SCENARIOS,
    energy_unit,
    finish_step,
    force_unit,
    observe,
    reward_rows,
    start_scenario,
    teleop_wall_contact,
)

__all__ = ["TeleopCore"]

_F = {name: i for i, name in enumerate(sim.RECORD_FIELDS)}


class TeleopCore:
    """``num_envs`` teleoperators stepped as one batch (:class:`~haptic_gym.sim.teleop.
    TeleopBatch`), with the task's reward and observation: the one implementation under the
    single and the vector env.

    Raises:
        ValueError: on a ``num_envs`` below 1 or options that are not a
            :class:`~haptic_gym.tasks.teleop.options.TeleopOptions`.
    """

    def __init__(self, num_envs: int, options: TeleopOptions | None = None) -> None:
        self.num_envs = checks.whole("num_envs", num_envs, 1)
        options = TeleopOptions() if options is None else options
        if not isinstance(options, TeleopOptions):
            raise ValueError(f"options must be TeleopOptions, got {options!r}")
        self.options = options
        scenario, self.split = options.scenario, options.split
        self.architecture, self.stabiliser = options.architecture, options.stabiliser
        self.weights = weights = options.weights
        self.alpha_max, self.action_repeat = options.alpha_max, options.action_repeat
        self.scenario_name = scenario
        self._builder = TELEOP_SCENARIOS[scenario][0]
        nominal = teleop_wall_contact()
        self.servo_dt = nominal.servo_dt
        self.horizon = nominal.num_steps
        self.batch = sim.teleop_batch(num_envs, self.horizon, PHANTOM, HandParams(),
                                      self.servo_dt)
        n = num_envs
        self.scenarios: list = [None] * n
        self.start_positions = np.zeros(n)
        self.num_steps = np.zeros(n, dtype=np.int64)
        self.force_units = np.ones(n)
        self.energy_units = np.ones(n)
        self.last_deficit = np.zeros(n)
        self.last_record = np.zeros((n, len(sim.RECORD_FIELDS)))
        self.last_action = np.full((n, 2), -1.0)
        self.samples = np.zeros(n, dtype=np.int64)  # samples taken this episode
        self._weights = reward_rows(weights)
        #: Every row's records of every step, with the samples each counted, when logging
        #: (:meth:`TeleopEnv.log_ticks`, :meth:`TeleopVectorEnv.log_ticks`).
        self.tick_log: list[tuple[np.ndarray, np.ndarray]] | None = None
        self._termination_rate = weights.termination * weights.per_step_bound
        #: The runaway thresholds of the episode's end [m], [m/s].
        self.runaway_distance, self.runaway_velocity = RUNAWAY_DISTANCE, RUNAWAY_VELOCITY
        self._records = np.empty((n, self.action_repeat, len(sim.RECORD_FIELDS)))
        self._ticks = np.zeros(n, dtype=np.int64)

    def logged_records(self, row: int = 0) -> np.ndarray:
        """Row ``row``'s records of every sample logged since logging started ``(samples,
        fields)`` (:data:`~haptic_gym.sim.teleop.RECORD_FIELDS`): one episode's, as
        :func:`haptic_gym.tasks.teleop.task.episode_metrics` takes them, when read as it ends (the
        single
        env clears the log at each reset; a vector env's row that autoresets goes on
        appending its next episode).

        Raises:
            RuntimeError: when nothing was logged.
        """
        if not self.tick_log:
            raise RuntimeError("nothing logged: call log_ticks() before reset()")
        return np.concatenate([records[row, : ticks[row]] for records, ticks in self.tick_log])

    def reset_envs(self, index: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Start a new episode in each row of ``index``, drawn from its generator."""
        for row, rng in zip(index, rngs, strict=True):
            scenario = self._builder(rng, self.split)
            start_scenario(self.batch, int(row), scenario, self.architecture, self.stabiliser,
                           rng)
            self.scenarios[row] = scenario
            self.start_positions[row] = scenario.start_position
            self.num_steps[row] = scenario.num_steps
            self.force_units[row] = force_unit(scenario)
            self.energy_units[row] = energy_unit(scenario)
            self.last_deficit[row] = 0.0
            record = np.zeros(len(sim.RECORD_FIELDS))
            for name in ("master_position", "slave_position", "gripper_position"):
                record[_F[name]] = scenario.start_position
            self.last_record[row] = record
            self.last_action[row] = -1.0
            self.samples[row] = 0

    def observed(self, row: int | None = None) -> np.ndarray:
        """The observation of every env ``(num_envs, d)`` (or of ``row``), float32
        (:data:`~haptic_gym.tasks.teleop.task.TELEOP_FEATURES`)."""
        obs = np.empty((self.num_envs, len(TELEOP_FEATURES)), dtype=np.float32)
        observe(self.last_record, self.start_positions, self.force_units, self.samples,
                self.num_steps, self.last_action, obs)
        return obs if row is None else obs[row]

    def advance(self, actions: np.ndarray) -> None:
        """:meth:`step`, its outputs kept for :meth:`row_outputs`."""
        self._last_outputs = self.step(actions)

    def row_outputs(self, row: int) -> StepOutputs:
        """The last step's outputs of env ``row`` as Python values (the single env's path)."""
        rewards, terminated, truncated, info = self._last_outputs
        return StepOutputs(float(rewards[row]), bool(terminated[row]), bool(truncated[row]),
                           {key: value[row].item() for key, value in info.items()})

    def step(self, actions: np.ndarray) -> StepOutputs:
        """One decision of every env: ``actions`` ``(num_envs, 2)`` finite, clipped here to
        [-1, 1], each mapped to a damping (:func:`~haptic_gym.tasks.contact.task.action_to_damping`)
        held
        for ``action_repeat`` samples; the step's outputs, arrays over the envs."""
        a = np.clip(np.asarray(actions, dtype=float).reshape(self.num_envs, 2), -1.0, 1.0)
        damping = action_to_damping(a, self.alpha_max)
        records = self.batch.run(damping, self.action_repeat, out=self._records)
        n = self.num_envs
        terms, rewards = np.empty((n, len(TELEOP_REWARD_TERMS))), np.empty(n)
        terminated, truncated = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
        finish_step(records, self.start_positions, self.num_steps, self.samples,
                    self.last_deficit, self.force_units, self.energy_units, self._weights,
                    self._termination_rate, self.runaway_distance, self.runaway_velocity,
                    self.last_record, terms, rewards, terminated, truncated, self._ticks,
                    self.options.task_version >= 1)
        if self.tick_log is not None:
            self.tick_log.append((records.copy(), self._ticks.copy()))
        self.last_action[:] = a
        info: dict[str, Any] = {name: terms[:, i] for i, name in enumerate(TELEOP_REWARD_TERMS)}
        info["cost"] = terms[:, 0].copy()
        info["unstable"] = terminated
        r = self.last_record
        info["master_force"] = r[:, _F["master_force"]].copy()
        info["slave_force"] = r[:, _F["slave_force"]].copy()
        info["contact_force"] = r[:, _F["contact_force"]].copy()
        info["network_energy"] = r[:, _F["network_energy"]].copy()
        info["drift"] = r[:, _F["master_position"]] - r[:, _F["slave_position"]]
        info["master_damping"] = damping[:, 0].copy()
        info["slave_damping"] = damping[:, 1].copy()
        return StepOutputs(rewards, terminated, truncated, info)
