"""The batched core behind the single and the vector env: one compiled step for both.

:class:`HapticCore` holds ``num_envs`` episodes side by side as records (one element per env):
the servo loop's parameters and state (:mod:`haptic_gym.sim.tick`) and the task's episode record
(:data:`haptic_gym.tasks.contact.task.EPISODE_DTYPE`). ``reset_envs`` draws new episodes into the
rows it is
given; ``step`` advances every row by one servo tick with :func:`step_envs`, a compiled loop over
envs of the servo tick (:func:`~haptic_gym.sim.tick.act_env`,
:func:`~haptic_gym.sim.tick.sense_env`)
and the task's reward, termination and observation. The single env is the core with one env: the
same function on the same numbers, so single and vector envs give the same bits by construction.
"""

from __future__ import annotations

import numba
import numpy as np

from haptic_gym import checks
from haptic_gym._threads import chunk_bounds, run_chunks, thread_count
from haptic_gym.sim.records import (
    compiled_entry_point,
    fill,
    record_dtype,
    records,
    row_records,
    state_dtype,
)
from haptic_gym.sim.tick import start_env, tick_env
from haptic_gym.tasks.contact.options import EnvConfig, Sampler
from haptic_gym.tasks.contact.rollout import batch_config, check_batch
from haptic_gym.tasks.contact.scenarios import Scenario
from haptic_gym.tasks.contact.task import (
    EPISODE_DTYPE,
    INFO_KEYS,
    OUTPUT_KEYS,
    SUMMED_OUTPUTS,
    StepOutputs,
    agent_command,
    decode_outputs,
    informed_features,
    intent_position,
    observation_frame,
    start_episode,
    task_record,
    task_step,
)

__all__ = ["PARALLEL_MIN_ENVS", "HapticCore", "step_envs", "step_one_env"]

_TRUNCATED, _UNSTABLE = OUTPUT_KEYS.index("truncated"), OUTPUT_KEYS.index("unstable")
#: Batches of at least this many envs are cut into chunks stepped on threads
#: (:mod:`haptic_gym._threads`; smaller ones would pay more for the hand-over than they
#: gain).
PARALLEL_MIN_ENVS = 256


# Each env's row of the observation is a record (one nested array), like its parameters and
# state, and its outputs come back as a tuple written into its column of the outputs: no view
# of a batch's array is made per env (each would take a reference count all threads share).
@numba.njit(cache=True, inline="always")
def _push_frame(state, episode, task, observation: np.ndarray) -> None:
    """Shift the env's stacked frames one back and write the newest first."""
    d = task.frame_dim
    for j in range(observation.shape[0] - 1, d - 1, -1):
        observation[j] = observation[j - d]
    frame = observation_frame(state, episode.last_pc_force, episode.force_unit, task.privileged)
    for j in range(d):
        observation[j] = frame[j]


@numba.njit(cache=True, inline="always")
def _all_finite(values: np.ndarray) -> bool:
    for value in values:
        if not np.isfinite(value):
            return False
    return True


@numba.njit(cache=True, inline="always")
def _tick_task(settings, shared, params, state, episode, action: float,
               record) -> tuple[float, ...]:
    """One servo tick of one env and the task's outputs for it (:data:`OUTPUT_KEYS`)."""
    dt = settings.servo_dt
    intent_now = episode.intent
    intent_next = intent_position(episode, episode.step + 1, dt)
    agent_damping, agent_force = agent_command(shared, action, params.max_force)
    ve_force = state.ve_force
    deficit_before = max(0.0, state.model_reference - state.observed_energy)
    generated_before = max(0.0, state.rendered_reference - state.port_work)
    pc_force, _, applied = tick_env(settings, params, state, (intent_next - intent_now) / dt,
                                    agent_damping, record, agent_force)
    finite = _all_finite(state.plant) and np.isfinite(state.observed_energy)
    outputs = task_step(shared, episode, state, record, ve_force, pc_force, applied,
                        params.max_force, deficit_before, generated_before, intent_next,
                        agent_damping, finite)
    if not finite:
        # Keep the state finite so the observation stays in its box; the episode ended.
        fill(state.plant, 0.0)
        state.position = state.velocity = state.displacement = 0.0
        state.ve_force = state.reference_force = 0.0
        state.observed_energy = state.model_free_reference = state.model_reference = 0.0
        episode.last_pc_force = 0.0
    return outputs


@numba.njit(cache=True, inline="always")
def step_one_env(settings, shared, params, state, episode, action: float,
                 observation: np.ndarray, records, outputs: np.ndarray, env: int) -> int:
    """One agent step of one env (the body of :func:`step_envs`'s loop over envs, for a
    kernel that loops otherwise, e.g. the threading benchmark's ``prange``): the action held
    over ``action_repeat`` servo ticks (the record buffer's length; fewer when the episode
    ends within them), each tick's record in ``records[tick, env]``; the outputs
    (:data:`OUTPUT_KEYS`) written into ``outputs[:, env]``, the reward, its terms and
    the cost summed over the ticks in tick order, the rest the last tick's; then the frame.
    Returns the ticks taken."""
    ticks = 0
    for tick in range(records.shape[0]):
        values = _tick_task(settings, shared, params, state, episode, action,
                            records[tick, env])
        ticks += 1
        for key in range(len(values)):
            if tick > 0 and SUMMED_OUTPUTS[key]:
                outputs[key, env] += values[key]
            else:
                outputs[key, env] = values[key]
        if values[_UNSTABLE] != 0.0 or values[_TRUNCATED] != 0.0:
            break
    _push_frame(state, episode, shared, observation)
    return ticks


@numba.njit(cache=True, nogil=True)
def step_envs(loop, task, params, state, episodes, actions: np.ndarray,
              observation: np.ndarray, outputs: np.ndarray, records, ticks: np.ndarray) -> None:
    """One agent step of every env (``action_repeat`` servo ticks, fewer where an episode
    ends within them) with the agent's actions, and the task's outputs.

    Args:
        loop, task: the batch's shared records (:data:`haptic_gym.sim.records.LOOP_DTYPE`,
            :data:`TASK_DTYPE`), ``(1,)``.
        params, state, episodes: per-env records, ``(num_envs,)``; state and episodes advance.
        actions: ``a`` per env, finite (checked by the env), read as the task's action type
            says (:func:`haptic_gym.tasks.contact.task.agent_command`: clipped to [-1, 1] here but
            for
            ``"newtons"``).
        observation: ``(num_envs,)`` records of ``values``, ``history * frame_dim`` float32
            (:func:`row_records`), advanced in place.
        outputs: ``(len(OUTPUT_KEYS), num_envs)``: reward, truncation and ``info``, a row per
            key.
        records: ``(action_repeat, num_envs)`` servo records of the samples just acted on;
            its length is the action repeat, the ticks one action is held for.
        ticks: ``(num_envs,)`` receives the servo ticks each env took.
    """
    for env in range(state.shape[0]):
        ticks[env] = step_one_env(loop[0], task[0], params[env], state[env], episodes[env],
                               actions[env], observation[env].values, records, outputs, env)


@numba.njit(cache=True)
def _start_rows(loop, task, params, state, episodes, rows: np.ndarray, plant_states: np.ndarray,
                observation: np.ndarray) -> None:
    for i in range(rows.shape[0]):
        env = rows[i]
        start_env(loop[0], params[env], state[env], plant_states[i], 0.0)
        episodes[env].intent = intent_position(episodes[env], 0, loop[0].servo_dt)
        fill(observation[env].values, 0.0)
        _push_frame(state[env], episodes[env], task[0], observation[env].values)


class HapticCore:
    """``num_envs`` haptic episodes stepped together.

    Args:
        num_envs: batch size.
        config: the env's configuration.
        probe_rng: generator for the one scenario drawn at construction, which fixes the
            batch's layout (plant size, VE type, friction); every episode is drawn anew at
            reset (default: seeded 0).
        sampler: draws each new episode's scenario (default: ``config.sampler()``); every
            scenario it draws must share the servo period, delay, encoder resolution, VE type
            and plant layout.

    Attributes:
        sampler: the episode sampler (may be replaced between episodes).
        scenarios: each env's current scenario.
        observation: ``(num_envs, history * frame_dim)`` float32, the latest frame first.
        outputs: the last step's ``(len(OUTPUT_KEYS), num_envs)`` outputs, a row per key;
            ``rewards``, ``terminated``, ``truncated`` and ``info`` read them.
        records: the last step's servo records (:func:`haptic_gym.sim.records.record_dtype`),
            ``(action_repeat, num_envs)``: tick ``r`` of env ``i`` in ``records[r, i]``, for
            ``r < ticks[i]``.
        ticks: the servo ticks each env took on the last step (``action_repeat``, or fewer
            when its episode ended within them).
        tick_log: when a list, a copy of every tick's records is appended to it, a
            ``(ticks, num_envs)`` block per step (``ticks`` the most any env took).

    Raises:
        ValueError: on a batch size below 1; at reset, as :meth:`reset_envs`.
    """

    def __init__(self, num_envs: int, config: EnvConfig,
                 probe_rng: np.random.Generator | None = None,
                 sampler: Sampler | None = None) -> None:
        checks.whole("num_envs", num_envs, 1)
        if probe_rng is None:
            probe_rng = np.random.default_rng(0)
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

        self.params = np.repeat(packed.params, num_envs, axis=0).view(np.recarray)
        self.task = task_record(config.weights, config.alpha_max, config.privileged,
                                config.frame_dim, servo.plant.num_masses, config.action_type,
                                config.task_version)
        m = servo.plant.state_dim
        self.state = records(num_envs, state_dtype(m, servo.delay_queue_length))
        self.episodes = records(num_envs, EPISODE_DTYPE)
        # The kernel takes the record arrays, Python their plain (num_envs, width) views.
        self._observation_rows = row_records(num_envs, config.history * config.frame_dim,
                                             np.float32)
        self.observation = self._observation_rows["values"]
        # The informed block (``informed=True``): constant over an episode, set at its reset.
        self.informed = np.zeros((num_envs, config.informed_dim), np.float32)
        self.actions = np.zeros(num_envs)
        self.outputs = np.zeros((len(OUTPUT_KEYS), num_envs))
        self.records = records((config.action_repeat, num_envs), record_dtype(m))
        self.ticks = np.zeros(num_envs, dtype=np.int64)
        threads = thread_count() if num_envs >= PARALLEL_MIN_ENVS else 1
        self._chunks = chunk_bounds(num_envs, min(threads, num_envs))
        self.tick_log: list[np.ndarray] | None = None
        self._compiled_step = None
        self._packed_scenario: Scenario | None = None
        self._packed_params: np.record | None = None
        plant_states = np.stack([start_episode(template, self.episodes[env])
                                 for env in range(num_envs)])
        if config.informed:
            self.informed[:] = informed_features(template)
        _start_rows(self.loop, self.task, self.params, self.state, self.episodes,
                    np.arange(num_envs), plant_states, self._observation_rows)

    def __getstate__(self) -> dict:
        # The compiled entry point is not picklable; a copy finds it again on its first step.
        # The plain view and the chunks' views are remade from the copied records (a copied
        # view has its own memory).
        state = {**self.__dict__, "_compiled_step": None}
        del state["observation"]
        state.pop("_chunk_args", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.observation = self._observation_rows["values"]

    def _step_args(self) -> list[tuple]:
        """The kernel's arguments, one tuple per chunk of rows (views of the batch's arrays;
        the whole arrays for a batch of one chunk)."""
        whole = (self.loop, self.task, self.params, self.state, self.episodes, self.actions,
                 self._observation_rows, self.outputs, self.records, self.ticks)
        if len(self._chunks) == 1:
            return [whole]
        return [(self.loop, self.task, self.params[a:b], self.state[a:b],
                 self.episodes[a:b], self.actions[a:b], self._observation_rows[a:b],
                 self.outputs[:, a:b], self.records[:, a:b], self.ticks[a:b])
                for a, b in self._chunks]

    def _servo_config(self, scenario: Scenario):
        return batch_config([scenario], pc=self.config.pc, observer=self.config.observer)

    # ------------------------------------------------------------------ episodes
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
            check_batch([self.template, scenario])
            if scenario is not self._packed_scenario:  # a preset draws one scenario each time
                self._packed_params = self._servo_config(scenario).pack(1).params[0]
                self._packed_scenario = scenario
            params = self._packed_params
            if params["slip"].shape != self.params["slip"].shape[1:]:
                if params["coulomb_friction"] > 0.0:
                    raise ValueError("a sampler drew a device with Coulomb friction into a "
                                     "batch built without it: give the template friction too")
                # A frictionless device in a batch with friction: its tables are never read.
                row_params = self.params[row]
                for name in self.params.dtype.names:
                    if name not in ("slip", "stick", "holding"):
                        row_params[name] = params[name]
            else:
                self.params[row] = params
            self.scenarios[row] = scenario
            if self.config.informed:
                self.informed[row] = informed_features(scenario)
            plant_states.append(start_episode(scenario, self.episodes[row]))
        _start_rows(self.loop, self.task, self.params, self.state, self.episodes, index,
                    np.stack(plant_states), self._observation_rows)

    def observed(self, row: int | None = None) -> np.ndarray:
        """A copy of what the envs observe, ``(num_envs, obs_dim)`` (one row's ``(obs_dim,)``
        with ``row``): the stacked frames, then the informed block when ``informed``."""
        frames = self.observation if row is None else self.observation[row]
        if not self.config.informed:
            return frames.copy()
        informed = self.informed if row is None else self.informed[row]
        return np.concatenate([frames, informed], axis=-1)

    # ------------------------------------------------------------------ step
    def advance(self, actions: np.ndarray | float) -> None:
        """One agent step of every env with the agent's actions ``a`` (finite, checked by the
        env; read as ``action_type`` says, :func:`haptic_gym.tasks.contact.task.agent_command`),
        held for
        ``action_repeat`` servo ticks. The outputs are in ``outputs`` (``rewards``,
        ``terminated``, ``truncated``, ``info``), ``observation``, ``records`` and ``ticks``."""
        self.actions[:] = actions
        if self._compiled_step is None:
            # The first step compiles (or loads) the kernel for these argument types, then
            # every chunk calls its machine code directly; views are made once per batch.
            self._chunk_args = self._step_args()
            step_envs(*self._chunk_args[0])
            self._compiled_step = compiled_entry_point(step_envs, *self._chunk_args)
            run_chunks(self._compiled_step, self._chunk_args[1:])
        else:
            run_chunks(self._compiled_step, self._chunk_args)
        if self.tick_log is not None:
            self.tick_log.append(self.records[: self.ticks.max()].copy())

    def step(self, actions: np.ndarray | float) -> StepOutputs:
        """:meth:`advance`, and the step's outputs decoded from one copy of ``outputs`` (the
        caller's to keep)."""
        self.advance(actions)
        return decode_outputs(self.outputs.copy())

    def row_outputs(self, row: int) -> StepOutputs:
        """The last step's outputs of env ``row`` as Python values (the single env's path)."""
        return decode_outputs(self.outputs[:, row].tolist())

    @property
    def last_tick_records(self) -> np.ndarray:
        """Each env's record of the last tick it took on the last step ``(num_envs,)``."""
        if self.records.shape[0] == 1:
            return self.records[0]
        return self.records[self.ticks - 1, np.arange(self.num_envs)].view(np.recarray)

    def outputs_of_step(self) -> StepOutputs:
        """The last step's outputs, decoded (:func:`haptic_gym.tasks.contact.task.decode_outputs`):
        views
        of ``outputs``, valid until the next step."""
        return decode_outputs(self.outputs)

    @property
    def rewards(self) -> np.ndarray:
        """The last step's rewards ``(num_envs,)`` (a view)."""
        return self.outputs_of_step().rewards

    @property
    def terminated(self) -> np.ndarray:
        """Whether each env's episode ended unstable on the last step."""
        return self.outputs_of_step().terminated

    @property
    def truncated(self) -> np.ndarray:
        """Whether each env's episode ran out of time on the last step."""
        return self.outputs_of_step().truncated

    @property
    def info(self) -> np.ndarray:
        """The last step's ``info`` values ``(num_envs, len(INFO_KEYS))`` (a view)."""
        return self.outputs[len(OUTPUT_KEYS) - len(INFO_KEYS):].T

    def logged_rollout(self) -> dict[str, np.ndarray]:
        """The logged steps (:attr:`tick_log`) as a rollout (``(T, num_envs)`` arrays of the
        servo record keys, ``time``, ``intent``) that
        :func:`haptic_gym.tasks.contact.metrics.episode_metrics`
        accepts.

        Raises:
            RuntimeError: when nothing was recorded.
        """
        if not self.tick_log:
            raise RuntimeError("nothing logged: call log_ticks() before reset() and step()")
        recorded = np.concatenate(self.tick_log)
        out = {key: np.ascontiguousarray(recorded[key]) for key in recorded.dtype.names}
        steps = recorded.shape[0]
        out["time"] = np.arange(steps) * self.servo_dt
        out["intent"] = np.stack([s.intent.position(out["time"]) for s in self.scenarios],
                                 axis=1)
        return out
