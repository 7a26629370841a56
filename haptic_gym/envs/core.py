"""The batched core behind the single and the vector env: one compiled step for both.

:class:`HapticCore` holds ``num_envs`` episodes side by side as records (one element per env):
the servo loop's parameters and state (:mod:`haptic_gym.servo`) and the task's episode record
(:data:`haptic_gym.task.EPISODE_DTYPE`). ``reset_envs`` draws new episodes into the rows it is
given; ``step`` advances every row by one servo tick with :func:`step_envs`, a compiled loop over
envs of the servo tick (:func:`~haptic_gym.servo.act_env`, :func:`~haptic_gym.servo.sense_env`)
and the task's reward, termination and observation. The single env is the core with one env: the
same function on the same numbers, so single and vector envs give the same bits by construction.
"""

from __future__ import annotations

import numba
import numpy as np

from haptic_gym.envs.config import EnvConfig, Sampler
from haptic_gym.scenarios import Scenario, batch_config
from haptic_gym.servo import (
    act_env,
    delivered_pc_force,
    record_dtype,
    sense_env,
    start_env,
    state_dtype,
    write_record,
)
from haptic_gym.task import (
    EPISODE_DTYPE,
    INFO_KEYS,
    REWARD_TERMS,
    action_to_damping,
    episode_end,
    intent_position,
    reward_terms,
    start_episode,
    write_frame,
)

__all__ = ["TASK_DTYPE", "HapticCore", "step_envs"]

#: What the task shares across a batch: the reward weights (:data:`REWARD_TERMS` order), the
#: termination rate, the action's damping range and the observation's layout.
TASK_DTYPE = np.dtype([
    ("weights", "f8", (len(REWARD_TERMS),)),
    ("termination_rate", "f8"),  # paid per step an unstable episode was cut short by
    ("alpha_max", "f8"),         # [N s/m]
    ("privileged", "?"),
    ("frame_dim", "i8"),
    ("num_masses", "i8"),        # device masses (the internal mode needs two)
])

_COST = INFO_KEYS.index("cost")
_UNSTABLE = INFO_KEYS.index("unstable")


@numba.njit(cache=True)
def _push_frame(state, episode, task, observation: np.ndarray) -> None:
    """Shift the env's stacked frames one back and write the newest first."""
    d = task.frame_dim
    for j in range(observation.shape[0] - 1, d - 1, -1):
        observation[j] = observation[j - d]
    write_frame(state, episode.last_pc_force, episode.force_unit, task.privileged,
                observation[:d])


@numba.njit(cache=True)
def _all_finite(values: np.ndarray) -> bool:
    for value in values:
        if not np.isfinite(value):
            return False
    return True


@numba.njit(cache=True)
def step_envs(loop, task, params, state, episodes, slip, stick, holding, actions: np.ndarray,
              observation: np.ndarray, rewards: np.ndarray, terminated: np.ndarray,
              truncated: np.ndarray, info: np.ndarray, record) -> None:
    """One servo tick of every env with the agent's actions, and the task's outputs.

    Args:
        loop, task: the batch's shared records (:data:`haptic_gym.servo.LOOP_DTYPE`,
            :data:`TASK_DTYPE`), ``(1,)``.
        params, state, episodes: per-env records, ``(num_envs,)``; state and episodes advance.
        slip, stick, holding: the stick-slip tables.
        actions: ``a`` in [-1, 1] per env (validated by the env).
        observation: ``(num_envs, history * frame_dim)`` float32, advanced in place.
        rewards, terminated, truncated: ``(num_envs,)`` outputs.
        info: ``(num_envs, len(INFO_KEYS))`` output.
        record: ``(num_envs,)`` servo records of the sample just acted on.
    """
    settings, shared = loop[0], task[0]
    dt = settings.servo_dt
    weights = shared.weights
    scratch = np.empty(state[0].plant.shape[0])
    terms = np.empty(weights.shape[0])
    n_mass = shared.num_masses
    for env in range(state.shape[0]):
        s, p, episode, out = state[env], params[env], episodes[env], info[env]
        k = episode.step
        intent_now = intent_position(episode, k, dt)
        intent_next = intent_position(episode, k + 1, dt)
        damping = action_to_damping(actions[env], shared.alpha_max)
        ve_force = s.ve_force
        deficit_before = max(0.0, s.model_reference - s.observed_energy)
        record[env].plant[:] = s.plant
        pc_force, port_force, applied = act_env(settings, p, s, slip[env], stick[env],
                                                holding[env], (intent_next - intent_now) / dt,
                                                damping, scratch)
        write_record(s, pc_force, port_force, applied, record[env])
        sense_env(settings, p, s)

        delivered = delivered_pc_force(ve_force, pc_force, p.max_force)
        z = s.plant
        reward_terms(episode, ve_force, delivered, applied, deficit_before,
                     max(0.0, s.model_reference - s.observed_energy),
                     z[n_mass] if n_mass >= 2 else 0.0, z[n_mass + 1] if n_mass >= 2 else 0.0,
                     terms)
        cost = 0.0
        for j in range(terms.shape[0]):  # summed in REWARD_TERMS order, left to right
            cost += weights[j] * terms[j]
            out[j] = terms[j]
        episode.step = k + 1
        episode.last_pc_force = delivered
        finite = _all_finite(z) and np.isfinite(s.observed_energy)
        if not np.isfinite(cost):
            cost = 0.0  # pay no non-finite cost; a non-finite env ends here
        ended, time_up = episode_end(episode, z[0], s.velocity, intent_next, finite)
        penalty = 0.0
        if ended:
            penalty = shared.termination_rate * (max(episode.episode_steps - episode.step, 0)
                                                 + 1)
        rewards[env] = -cost - penalty
        terminated[env] = ended
        truncated[env] = time_up
        out[_COST] = out[0]
        out[_UNSTABLE] = 1.0 if ended else 0.0
        out[_UNSTABLE + 1] = delivered
        out[_UNSTABLE + 2] = applied
        r = record[env]
        out[_UNSTABLE + 3] = r.observed_energy
        out[_UNSTABLE + 4] = r.model_reference
        out[_UNSTABLE + 5] = r.position
        out[_UNSTABLE + 6] = damping
        if not finite:
            # Keep the state finite so the observation stays in its box; the episode ends here.
            s.plant[:] = 0.0
            s.position = s.velocity = s.displacement = 0.0
            s.ve_force = s.reference_force = 0.0
            s.observed_energy = s.model_free_reference = s.model_reference = 0.0
            episode.last_pc_force = 0.0
        _push_frame(s, episode, shared, observation[env])


@numba.njit(cache=True)
def _start_rows(loop, task, params, state, episodes, rows: np.ndarray, plant_states: np.ndarray,
                observation: np.ndarray) -> None:
    for i in range(rows.shape[0]):
        env = rows[i]
        start_env(loop[0], params[env], state[env], plant_states[i], 0.0)
        observation[env, :] = 0.0
        _push_frame(state[env], episodes[env], task[0], observation[env])


class HapticCore:
    """``num_envs`` haptic episodes stepped together.

    Args:
        num_envs: batch size.
        config: the env's configuration.
        probe_rng: generator for the one scenario drawn at construction, which fixes the
            batch's layout (plant size, VE type, friction); every episode is drawn anew at reset.
        sampler: draws each new episode's scenario (default: ``config.sampler()``); every
            scenario it draws must share the servo period, delay, encoder resolution, VE type
            and plant layout.

    Attributes:
        sampler: the episode sampler (may be replaced between episodes).
        scenarios: each env's current scenario.
        observation: ``(num_envs, history * frame_dim)`` float32, the latest frame first.
        rewards, terminated, truncated, info: the last step's outputs (``info`` columns are
            :data:`haptic_gym.task.INFO_KEYS`).
        record: the last step's servo records (:func:`haptic_gym.servo.record_dtype`).
        recorder: when a list, a copy of every step's ``record`` is appended to it.
    """

    def __init__(self, num_envs: int, config: EnvConfig, probe_rng: np.random.Generator,
                 sampler: Sampler | None = None) -> None:
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        self.num_envs = num_envs
        self.config = config
        self.sampler = config.sampler() if sampler is None else sampler
        template = self.sampler.sample(probe_rng)
        self.template = template
        self.scenarios: list[Scenario] = [template] * num_envs
        servo = self._servo_config(template)
        self.servo_dt = servo.servo_dt
        packed = servo.pack(1)
        self.loop = packed.loop

        def rows(array: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(np.repeat(array, num_envs, axis=0))

        self.params = rows(packed.params)
        self.slip, self.stick, self.holding = (rows(packed.slip), rows(packed.stick),
                                               rows(packed.holding))
        weights = config.weights
        self.task = np.zeros(1, dtype=TASK_DTYPE)
        self.task["weights"] = [getattr(weights, name) for name in REWARD_TERMS]
        self.task["termination_rate"] = weights.termination * weights.per_step_bound
        self.task["alpha_max"] = config.alpha_max
        self.task["privileged"] = config.privileged
        self.task["frame_dim"] = config.frame_dim
        self.task["num_masses"] = servo.plant.num_masses
        m = servo.plant.state_dim
        self.state = np.zeros(num_envs, dtype=state_dtype(m, int(servo.delay_steps)))
        self.episodes = np.zeros(num_envs, dtype=EPISODE_DTYPE)
        self.observation = np.zeros((num_envs, config.history * config.frame_dim),
                                    dtype=np.float32)
        self.actions = np.zeros(num_envs)
        self.rewards = np.zeros(num_envs)
        self.terminated = np.zeros(num_envs, dtype=bool)
        self.truncated = np.zeros(num_envs, dtype=bool)
        self.info = np.zeros((num_envs, len(INFO_KEYS)))
        self.record = np.zeros(num_envs, dtype=record_dtype(m))
        self.recorder: list[np.ndarray] | None = None
        for env in range(num_envs):
            start_episode(template, self.episodes[env])
        _start_rows(self.loop, self.task, self.params, self.state, self.episodes,
                    np.arange(num_envs), np.repeat(template.initial_plant_state()[None],
                                                   num_envs, axis=0), self.observation)

    def _servo_config(self, scenario: Scenario):
        return batch_config([scenario], pc=self.config.pc, observer=self.config.observer)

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
        """Start new episodes in the rows ``index``, each drawn with its own generator.

        Raises:
            ValueError: when the sampler draws a scenario the batch cannot hold (another
                servo period, delay, encoder, VE type or chain length; friction into a batch
                built without it).
        """
        index = np.asarray(index, dtype=np.int64)
        if index.size == 0:
            return
        plant_states = []
        for row, rng in zip(index, rngs, strict=True):
            scenario = self.sampler.sample(rng)
            self._check_compatible(scenario)
            packed = self._servo_config(scenario).pack(1)
            if packed.slip.shape[1]:
                if self.slip.shape[1] == 0:
                    raise ValueError("a sampler drew a device with Coulomb friction into a "
                                     "batch built without it: give the template friction too")
                self.slip[row], self.stick[row] = packed.slip[0], packed.stick[0]
                self.holding[row] = packed.holding[0]
            self.params[row] = packed.params[0]
            self.scenarios[row] = scenario
            start_episode(scenario, self.episodes[row])
            plant_states.append(scenario.initial_plant_state())
        _start_rows(self.loop, self.task, self.params, self.state, self.episodes, index,
                    np.stack(plant_states), self.observation)

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> None:
        """One servo tick of every env with the agent's actions ``a`` in [-1, 1] (validated by
        the env; the damping is ``action_to_damping(a, alpha_max)``). The outputs are in
        ``rewards``, ``terminated``, ``truncated``, ``info``, ``observation`` and ``record``."""
        self.actions[:] = actions
        step_envs(self.loop, self.task, self.params, self.state, self.episodes, self.slip,
                  self.stick, self.holding, self.actions, self.observation, self.rewards,
                  self.terminated, self.truncated, self.info, self.record)
        if self.recorder is not None:
            self.recorder.append(self.record.copy())

    def recording(self) -> dict[str, np.ndarray]:
        """The recorded steps as a rollout (``(T, num_envs)`` arrays of the servo record keys,
        ``time``, ``intent``) that :func:`haptic_gym.metrics.episode_metrics` accepts.

        Raises:
            RuntimeError: when nothing was recorded.
        """
        if not self.recorder:
            raise RuntimeError("nothing recorded: call record() before reset() and step()")
        records = np.stack(self.recorder)
        out = {key: np.ascontiguousarray(records[key]) for key in records.dtype.names}
        steps = records.shape[0]
        out["time"] = np.arange(steps) * self.servo_dt
        out["intent"] = np.stack([s.intent.position(out["time"]) for s in self.scenarios],
                                 axis=1)
        return out
