"""The teleoperation envs: a batched core of the two-port model, its single and vector envs."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from haptic_gym import checks
from haptic_gym.envs.haptic_env import validate_action
from haptic_gym.envs.vector import HapticVectorEnv, autoreset_mode_of
from haptic_gym.sim import teleop as sim
from haptic_gym.sim.params import PHANTOM, HandParams
from haptic_gym.splits import check_split
from haptic_gym.task import DEFAULT_ALPHA_MAX, OBS_BOUND, StepOutputs, action_to_damping
from haptic_gym.teleop import (
    RUNAWAY_DISTANCE,
    RUNAWAY_VELOCITY,
    TELEOP_FEATURES,
    TELEOP_REWARD_TERMS,
    TELEOP_SCENARIOS,
    TeleopRewardWeights,
    energy_unit,
    finish_step,
    force_unit,
    observe,
    reward_rows,
    start_scenario,
    teleop_wall_contact,
)

__all__ = ["TELEOP_INFO_KEYS", "TeleopCore", "TeleopEnv", "TeleopVectorEnv"]

#: ``info`` of every step: the reward terms (sums over the step's ticks), ``cost`` (the
#: active-energy term), ``unstable``, then the values at the step's last tick.
TELEOP_INFO_KEYS = (*TELEOP_REWARD_TERMS, "cost", "unstable", "master_force", "slave_force",
                    "contact_force", "network_energy", "drift", "master_damping",
                    "slave_damping")
_F = {name: i for i, name in enumerate(sim.RECORD_FIELDS)}
#: The default decision period: 10 servo samples (5 ms, 200 Hz).
DEFAULT_ACTION_REPEAT = 10


class TeleopCore:
    """``num_envs`` teleoperators stepped as one batch (:class:`~haptic_gym.sim.teleop.
    TeleopBatch`), with the task's reward and observation: the one implementation under the
    single and the vector env.

    Raises:
        ValueError: naming an unknown scenario, split, architecture or stabiliser, or a weight,
            ``alpha_max`` or ``action_repeat`` out of range.
    """

    def __init__(self, num_envs: int, scenario: str = "wall-contact", split: str = "train",
                 architecture: str = "position-force", stabiliser: str = "none",
                 weights: TeleopRewardWeights | dict | None = None,
                 alpha_max: float = DEFAULT_ALPHA_MAX,
                 action_repeat: int = DEFAULT_ACTION_REPEAT) -> None:
        self.num_envs = checks.whole("num_envs", num_envs, 1)
        checks.choice("scenario", scenario, TELEOP_SCENARIOS)
        self.split = check_split(split)
        self.architecture = checks.choice("architecture", architecture, sim.ARCHITECTURES)
        self.stabiliser = checks.choice("stabiliser", stabiliser, sim.STABILISERS)
        if weights is None:
            weights = TeleopRewardWeights()
        elif isinstance(weights, dict):
            weights = TeleopRewardWeights(**weights)
        elif not isinstance(weights, TeleopRewardWeights):
            raise ValueError(f"weights must be TeleopRewardWeights or a dict, got {weights!r}")
        self.weights = weights
        checks.positive("alpha_max", alpha_max, "N s/m")
        self.alpha_max = float(alpha_max)
        self.action_repeat = checks.whole("action_repeat", action_repeat, 1)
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
        :func:`haptic_gym.teleop.episode_metrics` takes them, when read as it ends (the single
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
        (:data:`~haptic_gym.teleop.TELEOP_FEATURES`)."""
        obs = np.empty((self.num_envs, len(TELEOP_FEATURES)), dtype=np.float32)
        observe(self.last_record, self.start_positions, self.force_units, self.samples,
                self.num_steps, self.last_action, obs)
        return obs if row is None else obs[row]

    def step(self, actions: np.ndarray) -> StepOutputs:
        """One decision of every env: ``actions`` ``(num_envs, 2)`` finite, clipped here to
        [-1, 1], each mapped to a damping (:func:`~haptic_gym.task.action_to_damping`) held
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
                    self.last_record, terms, rewards, terminated, truncated, self._ticks)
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


def _spaces() -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-OBS_BOUND, OBS_BOUND, (len(TELEOP_FEATURES),), np.float32)
    act = spaces.Box(-1.0, 1.0, (2,), np.float32)
    return obs, act


class TeleopEnv(gym.Env):
    """
    ## Description
    A hand moves a master PHANToM whose motion a remote 1-DOF slave follows across a delayed
    channel; the slave meets a stiff wall and the contact force comes back. The agent is a
    **dissipator at both ports**: every step it chooses a damping at the master and one at the
    slave, ``f <- f - alpha v``, added to the teleoperator's forces before its stabiliser
    (``stabiliser``; none by default). The task is to keep the contact stable and the network
    between the devices passive, with as little correction as possible, while the slave tracks
    the master in free motion and the master displays the contact force in contact.

    ## Physics
    :mod:`haptic_gym.sim.teleop`: the calibrated flexible master with its hand and stick-slip
    friction, the slave and its wall contact, both stepped exactly over each servo period
    (2 kHz); encoders, the actuators' one-sample delay and their limits; a channel each way
    with its own delay, jitter and loss (:mod:`haptic_gym.sim.channel`). The single and the
    vector env run the same batched core (:class:`haptic_gym.envs.teleop.TeleopCore`) and give
    the same bits.

    ## Action Space
    **A step is one decision**: the action held for ``action_repeat`` servo samples of
    0.5 ms (default 10: a decision every 5 ms). Training budgets and the episode's length in
    steps count decisions; the reward and its terms in ``info`` sum the step's samples.

    ``Box(-1, 1, (2,), float32)``: ``[a_m, a_s]``, each mapped to a damping ``alpha =
    alpha_max (1e4^((a+1)/2) - 1) / (1e4 - 1)`` N s/m (the one-port env's map: 0 at -1,
    ``alpha_max`` at 1), held for ``action_repeat`` servo samples (default 10: 5 ms). Finite
    actions outside [-1, 1] are clipped; NaN or infinite ones raise ``ValueError``. The agent
    acts at both ports (a documented choice: a master-only or slave-only dissipator is the
    same agent with one action held at -1).

    ## Observation Space
    ``Box(-50, 50, (14,), float32)``, of the step's last servo sample
    (:data:`haptic_gym.teleop.TELEOP_FEATURES`): master and slave position from the start
    (/0.01 m), velocity (/0.5 m/s) and force (/F); the contact force (/F); the two ports'
    observers and the network energy (``slog``, the one-port env's); in contact; the episode's
    phase; the last action. The agent is centralised: it sees both sites without the channel's
    delay (a deployable dissipator at the slave would see the master's values delayed).

    ## Rewards
    Minus the weighted sum (:class:`haptic_gym.teleop.TeleopRewardWeights`) of the terms of
    :data:`haptic_gym.teleop.TELEOP_REWARD_TABLE`, each summed over the step's servo samples;
    an unstable end pays once ``termination`` times the full-scale cost for every sample it
    cut short.

    ## Starting State
    Master, hand and slave at rest 2 cm above the remote wall's surface, the energies zero.

    ## Episode End
    ``terminated`` when the state becomes non-finite, a device strays more than 0.1 m from
    the start or moves faster than 5 m/s (``info["unstable"]``); ``truncated`` when the hand's
    intention ends (1.51 s).

    ## Arguments
    ``scenario`` (``wall-contact``, ``randomized``), ``split`` (the randomised hands',
    ``train`` / ``validation`` / ``test``), ``architecture`` (``position-force``,
    ``position-position``), ``stabiliser`` (``none``, ``wave``, ``tdpa``, ``tdpn``:
    :data:`haptic_gym.sim.teleop.STABILISERS`), ``weights``, ``alpha_max`` [N s/m],
    ``action_repeat``.

    ## Info
    Every reward term, ``cost``, ``unstable``, ``master_force``, ``slave_force``,
    ``contact_force`` [N], ``network_energy`` [J], ``drift`` (master minus slave position)
    [m], ``master_damping``, ``slave_damping`` [N s/m].

    ## Version History
    * v0: initial release; the vector env's default autoreset made ``NEXT_STEP``
      (Gymnasium's) later, every episode as it was.

    Raises:
        ValueError: on an unknown or out-of-range argument, a ``render_mode``, or a NaN or
            infinite action.
        RuntimeError: on ``step`` before ``reset`` or after the episode ended.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, scenario: str = "wall-contact", split: str = "train",
                 architecture: str = "position-force", stabiliser: str = "none",
                 weights: TeleopRewardWeights | dict | None = None,
                 alpha_max: float = DEFAULT_ALPHA_MAX,
                 action_repeat: int = DEFAULT_ACTION_REPEAT,
                 render_mode: str | None = None) -> None:
        super().__init__()
        if render_mode is not None:
            raise ValueError(f"the teleoperation env does not render, got {render_mode!r}")
        self.core = TeleopCore(1, scenario, split, architecture, stabiliser, weights,
                               alpha_max, action_repeat)
        self.observation_space, self.action_space = _spaces()
        self.feature_names = TELEOP_FEATURES
        self.render_mode = None
        self._episode_over = True

    @property
    def servo_dt(self) -> float:
        """Servo period [s]."""
        return self.core.servo_dt

    @property
    def scenario(self):
        """The scenario of the current episode."""
        return self.core.scenarios[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.core.reset_envs(np.array([0]), [self.np_random])
        self._episode_over = False
        if self.core.tick_log is not None:
            self.core.tick_log.clear()
        return self.core.observed(0), {}

    def log_ticks(self, enabled: bool = True) -> None:
        """Start (or stop) keeping every servo sample's record of the episode, for
        :meth:`logged_records`."""
        self.core.tick_log = [] if enabled else None

    def logged_records(self) -> np.ndarray:
        """The logged samples' records of the episode ``(samples, fields)``
        (:meth:`TeleopCore.logged_records`).

        Raises:
            RuntimeError: when nothing was logged.
        """
        return self.core.logged_records(0)

    def step(self, action):
        if self._episode_over:
            raise RuntimeError("the episode has ended: call reset() before step()")
        a = validate_action(action, (1, 2), clip=False)
        rewards, terminated, truncated, info = self.core.step(a)
        self._episode_over = bool(terminated[0] or truncated[0])
        info = {key: value[0].item() for key, value in info.items()}
        return (self.core.observed(0), float(rewards[0]), bool(terminated[0]),
                bool(truncated[0]), info)


class TeleopVectorEnv(HapticVectorEnv):
    """``num_envs`` copies of :class:`TeleopEnv` stepped as one batch: the same arguments,
    spaces, reward and info, plus ``num_envs`` and ``autoreset_mode`` (each of Gymnasium's
    three, as :class:`~haptic_gym.envs.vector.HapticVectorEnv` implements them). Env ``i``
    seeded with ``seed + i`` follows exactly the trajectory of a single env seeded with
    ``seed + i``.

    Raises:
        ValueError: as :class:`TeleopEnv`, on a ``num_envs`` below 1 or an unknown
            ``autoreset_mode``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [],
                                          "autoreset_mode": AutoresetMode.NEXT_STEP}
    info_keys: ClassVar[tuple[str, ...]] = TELEOP_INFO_KEYS

    def __init__(self, num_envs: int = 1, scenario: str = "wall-contact", split: str = "train",
                 architecture: str = "position-force", stabiliser: str = "none",
                 weights: TeleopRewardWeights | dict | None = None,
                 alpha_max: float = DEFAULT_ALPHA_MAX,
                 action_repeat: int = DEFAULT_ACTION_REPEAT,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None) -> None:
        checks.whole("num_envs", num_envs, 1)
        if render_mode is not None:
            raise ValueError("the vector env does not render")
        mode = autoreset_mode_of(autoreset_mode)
        core = TeleopCore(num_envs, scenario, split, architecture, stabiliser, weights,
                          alpha_max, action_repeat)
        self.weights, self.alpha_max = core.weights, core.alpha_max
        self.feature_names = TELEOP_FEATURES
        self._batch(core, *_spaces(), mode)

    @property
    def servo_dt(self) -> float:
        """Servo period [s]."""
        return self.core.servo_dt

    def _advance(self, actions: np.ndarray) -> StepOutputs:
        return self.core.step(actions)

    def log_ticks(self, enabled: bool = True) -> None:
        """Start (or stop) keeping every row's servo samples (:meth:`TeleopCore.
        logged_records`); meant for one episode per row (autoreset ``DISABLED``)."""
        self.core.tick_log = [] if enabled else None
