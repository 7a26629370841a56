"""The PC baselines as policies with stable-baselines3's ``predict`` protocol.

Each policy reads the observation of a :class:`~haptic_gym.envs.haptic_env.HapticEnv` and returns
the action whose damping ``alpha = f_PC dT / dx^2 * dx`` reproduces its law's force on the current
displacement, ``f_PC = alpha dx / dT``, using the same law functions as the env's ``pc=`` plug
(:mod:`haptic_gym.sim.passivity`). So a baseline can be driven by the same evaluation loop, on the
same seeds, as a learned agent. Two differences with the plug are inherent and documented: the
observation is float32 (the energy is known to about 1e-7 relative), and the damping is capped at
the action space's ``alpha_max``.

A law whose force need not oppose the motion (``energy-bounding``, ``pspm``: they clip the VE's
force, so they can also reduce what the hand pushes in) is not a damper, and no damping action
expresses it;
a law whose force depends on a store the observation does not carry (``energy-tank``'s energy,
``virtual-coupling``'s proxy) cannot be computed from it. They run as the env's ``pc=`` plug
(:func:`env_pc_for`), exactly, and their policy adds no damping.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from haptic_gym.sim.laws import ObservedSignals, law, plug_laws
from haptic_gym.tasks.contact.task import (
    DEFAULT_ALPHA_MAX,
    FEATURES,
    OBS_VELOCITY_SCALE,
    PRIVILEGED_FEATURES,
    action_to_damping,
    damping_to_action,
    signed_log_inverse,
)

__all__ = ["CONSTANT_GRID", "NO_DAMPING", "PLUG_LAWS", "BaselinePolicy", "ConstantPolicy",
           "RandomPolicy", "RowConstants", "env_pc_for", "law_policy"]

#: Laws an agent's damping cannot express, or that read an energy store the observation lacks:
#: they run as the env's ``pc=`` plug (the registry's :func:`haptic_gym.sim.laws.plug_laws`).
PLUG_LAWS = plug_laws()


def env_pc_for(pc: str) -> str:
    """The ``pc=`` an env must be made with for :class:`BaselinePolicy` ``pc`` to run it:
    ``pc`` itself for a law of :data:`PLUG_LAWS`, ``"none"`` for the dampers."""
    return pc if pc in PLUG_LAWS else "none"

_INDEX = {name: i for i, (name, _, _) in enumerate(FEATURES + PRIVILEGED_FEATURES)}


class BaselinePolicy:
    """A PC baseline acting through the env's action space: the law's policy form
    (:attr:`haptic_gym.sim.laws.PCLaw.policy_damping`), or no damping for a plug law.

    Args:
        pc: one of :func:`haptic_gym.sim.laws.pc_names`.
        env: the env it will act in (read once for the servo period, ``alpha_max``, whether the
            observation is privileged and, for ``coupling``, the nominal VE's design damping).

    Raises:
        ValueError: on an unknown law, or ``model`` without the privileged observation.
    """

    #: Element-wise arithmetic on each row: a batch gets what each row would alone.
    batch_invariant = True

    def __init__(self, pc: str, env: Any) -> None:
        self.law = law(pc)
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        self.pc = pc
        self.servo_dt = float(base.servo_dt)
        self.alpha_max = float(base.alpha_max)
        self.frame_dim = int(base.env_config.frame_dim)
        if pc in PLUG_LAWS and base.env_config.pc != pc:
            raise ValueError(f"the {pc} baseline runs as the env's plug: make the env with "
                             f"pc={pc!r} (haptic_gym.controllers.policies.env_pc_for)")
        if self.law.privileged and not base.env_config.privileged:
            raise ValueError(f"the {pc} baseline needs the model reference: make the env with "
                             f"privileged=True")
        self.privileged = bool(base.env_config.privileged)
        # The law's parameters for the nominal device the env exposes.
        self.parameters = {parameter.field: float(np.max(base.core.params[parameter.field]))
                           for parameter in self.law.parameters}

    def damping(self, obs: np.ndarray) -> np.ndarray:
        """The law's damping ``alpha`` [N s/m] for a batch of observations ``(n, obs_dim)``."""
        frame = np.asarray(obs, dtype=float)[:, : self.frame_dim]
        dx = frame[:, _INDEX["velocity"]] * OBS_VELOCITY_SCALE * self.servo_dt
        if self.law.policy_damping is None:  # a plug law acts inside the loop
            return np.zeros(len(frame))
        signals = ObservedSignals(
            displacement=dx,
            predicted_energy=signed_log_inverse(frame[:, _INDEX["predicted_energy"]]),
            deficit=signed_log_inverse(frame[:, _INDEX["deficit"]]),
            model_deficit=(signed_log_inverse(frame[:, _INDEX["model_deficit"]])
                           if self.privileged else None),
            servo_dt=self.servo_dt, parameters=self.parameters)
        return np.asarray(self.law.policy_damping(signals), dtype=float)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's protocol: actions for one observation ``(obs_dim,)`` or a batch
        ``(n, obs_dim)``; no recurrent state."""
        obs = np.asarray(observation)
        single = obs.ndim == 1
        batch = obs[None, :] if single else obs
        action = damping_to_action(self.damping(batch), self.alpha_max)
        action = action.astype(np.float32)[:, None]
        return (action[0] if single else action), None


#: The actions over which a constant damper is tuned (on the validation split) and over which
#: the hindsight oracle picks each episode's best: no damping (-1), then 0.5 to 40 N s/m on
#: the logarithmic action map (``action_to_damping``: -0.4 is 1.6 N s/m, 0 is 9.9 N s/m, 0.3 is
#: 39 N s/m), finer around the best constants of the held-out episodes' mix.
CONSTANT_GRID = (-1.0, -0.6, -0.4, -0.3, -0.2, -0.15, -0.1, -0.05, 0.0, 0.05, 0.1, 0.15, 0.2,
                 0.3)


def _actions(observation: np.ndarray, values: np.ndarray | float, width: int = 1) -> np.ndarray:
    """``values`` shaped as SB3 answers ``observation``: ``(width,)`` for one, ``(n, width)``
    for a batch, float32 (``values`` one for all, one per row, or one per row and action)."""
    obs = np.asarray(observation)
    values = np.asarray(values, dtype=np.float32)
    if obs.ndim == 1:
        return np.broadcast_to(values.reshape(-1), (width,)).copy()
    if values.ndim == 1:
        values = values[:, None]  # one per row, held for each of its actions
    return np.broadcast_to(values, (obs.shape[0], width)).copy()


def _width(width: int) -> int:
    """``width`` (the number of actions an env takes) if it is a whole number >= 1.

    Raises:
        ValueError: otherwise.
    """
    if isinstance(width, bool) or not isinstance(width, (int, np.integer)) or width < 1:
        raise ValueError(f"width must be a whole number >= 1, got {width!r}")
    return int(width)


class ConstantPolicy:
    """The simplest dissipator: one series damping for every sample of every episode, a fixed
    ``alpha = action_to_damping(action)`` [N s/m] (the action held whatever it observes).

    Args:
        action: the action in [-1, 1] (-1: no damping).
        alpha_max: the env's upper damping [N s/m], to report :attr:`damping`.
        width: the number of actions the env takes (2 for the teleoperation envs' two
            ports), each held at ``action``.

    Raises:
        ValueError: on an action that is not a finite number in [-1, 1], or a width below 1.
    """

    def __init__(self, action: float, alpha_max: float = DEFAULT_ALPHA_MAX,
                 width: int = 1) -> None:
        if not (isinstance(action, (int, float, np.floating)) and np.isfinite(action)
                and -1.0 <= action <= 1.0):
            raise ValueError(f"a constant action must be a finite number in [-1, 1], got "
                             f"{action!r}")
        self.action = float(action)
        self.damping = float(action_to_damping(self.action, alpha_max))
        self.width = _width(width)

    #: One action for every row: a batch gets what each row would alone.
    batch_invariant = True

    @classmethod
    def from_damping(cls, damping: float, alpha_max: float = DEFAULT_ALPHA_MAX
                     ) -> ConstantPolicy:
        """The constant policy of a damping ``alpha`` in [0, alpha_max] [N s/m].

        Raises:
            ValueError: on a damping outside that range or not finite.
        """
        if not (np.isfinite(damping) and 0.0 <= damping <= alpha_max):
            raise ValueError(f"damping must be in [0, {alpha_max}] N s/m, got {damping!r}")
        return cls(float(damping_to_action(damping, alpha_max)), alpha_max)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's protocol: the constant action for one observation or a batch."""
        return _actions(observation, self.action, self.width), None


class RowConstants:
    """One constant action per row of a batch, row ``i`` holding ``actions[i]`` throughout
    (e.g. each held-out episode's hindsight constant, all of them in one batch).

    Raises:
        ValueError: on an action that is not a finite number in [-1, 1]; at ``predict``, on
            a batch of another number of rows.
    """

    batch_invariant = True

    def __init__(self, actions: list[float]) -> None:
        self.actions = np.array([ConstantPolicy(a).action for a in actions], dtype=np.float32)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's protocol: row ``i``'s action for a batch ``(len(actions), obs_dim)``."""
        obs = np.asarray(observation)
        rows = 1 if obs.ndim == 1 else obs.shape[0]
        if rows != self.actions.size:
            raise ValueError(f"RowConstants holds {self.actions.size} actions, got {rows} rows")
        return (self.actions.copy() if obs.ndim == 1 else self.actions[:, None].copy()), None


#: The action that adds no damping (``alpha = 0``): what the agent does while a law runs
#: alone as the env's ``pc=`` plug.
NO_DAMPING = -1.0


def law_policy(env: Any) -> ConstantPolicy:
    """The policy under which an env made with ``pc=LAW`` runs the law itself, exactly as
    ``gym.make(id, pc=LAW)`` stepped with ``action_space.low``: no damping added."""
    return ConstantPolicy(NO_DAMPING)


class RandomPolicy:
    """Actions drawn uniformly from [-1, 1] at every step: what acting without looking earns,
    the lower reference of a learning curve and of the score.

    Each episode has its own generator: episode ``j`` (numbered in the order the policy sees
    episodes start, row by row within a call, call after call) draws from
    ``numpy.random.default_rng([seed, j])``. So an episode's actions do not depend on how long
    the episodes before it lasted, and a batch with one episode per row draws what a single
    env playing the same episodes one after another draws (``tests/test_evaluation_batched.py``).

    Args:
        seed: the seed of every episode's generator.
        width: the number of actions the env takes, drawn in order from the row's generator
            (2 for the teleoperation envs).
    """

    batch_invariant = True

    def __init__(self, seed: int = 0, width: int = 1) -> None:
        self.seed = seed
        self.width = _width(width)
        self.episodes = 0
        self._rngs: list[np.random.Generator | None] = []

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's protocol: uniform actions (``deterministic`` changes nothing: it is the
        policy). A row starts a new episode at ``episode_start``, and on the first call (or
        when the number of rows changes)."""
        obs = np.asarray(observation)
        count = 1 if obs.ndim == 1 else obs.shape[0]
        if len(self._rngs) != count:
            starts = np.ones(count, dtype=bool)
            self._rngs = [None] * count
        elif episode_start is None:
            starts = np.zeros(count, dtype=bool)
        else:
            starts = np.asarray(episode_start, dtype=bool).reshape(count)
        for row in np.flatnonzero(starts):
            self._rngs[row] = np.random.default_rng([self.seed, self.episodes])
            self.episodes += 1
        if self.width == 1:
            draws = np.array([rng.uniform(-1.0, 1.0) for rng in self._rngs])
        else:
            draws = np.array([rng.uniform(-1.0, 1.0, self.width) for rng in self._rngs])
        return _actions(observation, draws, self.width), None
