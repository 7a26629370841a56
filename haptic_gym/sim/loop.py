"""Batches of envs through the compiled tick from Python: the loop's state, one step, the start
of a batch, and the whole-episode loop.

The tick itself, per env, is :mod:`haptic_gym.sim.tick`'s; :func:`tick_batch` and
:func:`rollout_batch` loop it over a batch of records (:mod:`haptic_gym.sim.records`). The
builder of a batch from scenarios is :mod:`haptic_gym.tasks.contact.rollout`'s.
"""

from __future__ import annotations

import numba
import numpy as np

from haptic_gym.sim.passivity import predicted_energy
from haptic_gym.sim.records import RECORD_KEYS, PackedLoop, record_dtype, records, state_dtype
from haptic_gym.sim.tick import ServoConfig, start_env, tick_env

__all__ = [
    "ServoState",
    "initial_state",
    "packed_loop",
    "rollout_batch",
    "step",
    "tick_batch",
]


class ServoState:
    """The loop's state for a batch of envs after sensing sample ``k``: a structured array
    ``data`` with one :func:`state_dtype` record per env; each field reads as an attribute
    (``state.plant`` is ``(num_envs, m)``, ``state.observed_energy`` ``(num_envs,)``)."""

    __slots__ = ("data",)

    def __init__(self, data: np.ndarray) -> None:
        self.data = data

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.data[name]
        except (KeyError, ValueError):
            raise AttributeError(f"ServoState has no field {name!r}") from None

    @property
    def predicted_energy(self) -> np.ndarray:
        """One-step-ahead ``E_obsv(k) + f_2(k) dx(k)`` (Eqn. 3) [J], ``f_2`` at the observed
        port."""
        return predicted_energy(self.data["observed_energy"], self.data["reference_force"],
                                self.data["displacement"])


@numba.njit(cache=True)
def tick_batch(loop, params, state, intent_velocity: np.ndarray, agent_damping: np.ndarray,
               record) -> None:
    """:func:`tick_env` for every env."""
    for env in range(state.shape[0]):
        tick_env(loop[0], params[env], state[env], intent_velocity[env], agent_damping[env],
                 record[env])


@numba.njit(cache=True)
def rollout_batch(loop, params, state, intent_velocity: np.ndarray, records) -> None:
    """:func:`tick_batch` for every sample of ``intent_velocity`` ``(T, num_envs)``, no agent;
    ``records`` ``(T, num_envs)`` receives every tick's record."""
    no_damping = np.zeros(state.shape[0])
    for k in range(intent_velocity.shape[0]):
        tick_batch(loop, params, state, intent_velocity[k], no_damping, records[k])


@numba.njit(cache=True)
def _start_batch(loop, params, state, plant_state: np.ndarray,
                 initial_energy: np.ndarray) -> None:
    for env in range(state.shape[0]):
        start_env(loop[0], params[env], state[env], plant_state[env], initial_energy[env])


def initial_state(config: ServoConfig, plant_state: np.ndarray,
                  initial_energy: np.ndarray | float = 0.0) -> ServoState:
    """The loop at rest before sample 0, sensed at sample 0.

    Args:
        config: the loop.
        plant_state: initial plant states ``(num_envs, m)``.
        initial_energy: initial PO energy [J] (0: a fresh observer).

    Raises:
        ValueError: on a plant state of the wrong shape or non-finite values.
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
    packed = packed_loop(config, n)
    data = records(n, state_dtype(z.shape[1], config.delay_queue_length))
    _start_batch(packed.loop, packed.params, data, z,
                 np.ascontiguousarray(np.broadcast_to(initial_energy, (n,)), dtype=float))
    return ServoState(data)


def packed_loop(config: ServoConfig, num_envs: int) -> PackedLoop:
    """``config.pack(num_envs)``, packed once per configuration and batch size (the
    configuration is frozen)."""
    cache = config.__dict__.setdefault("_packed", {})
    if num_envs not in cache:
        cache[num_envs] = config.pack(num_envs)
    return cache[num_envs]


def step(config: ServoConfig, state: ServoState, intent_velocity: np.ndarray,
         agent_damping: np.ndarray | None = None) -> tuple[ServoState, dict[str, np.ndarray]]:
    """Advance every env by one servo period (:func:`act_env`, then :func:`sense_env`).

    Args:
        config: the loop.
        state: its state sensed at sample ``k``; not modified.
        intent_velocity: held intention velocity over ``[t_k, t_k+1)`` [m/s], ``(num_envs,)``.
        agent_damping: extra series-PC damping ``alpha(k) >= 0`` [N s/m]; ``None`` for none.

    Returns:
        The state sensed at ``k + 1`` and a record of sample ``k`` (arrays ``(num_envs,)``):
        ``position``, ``displacement``, ``velocity``, ``ve_force``, ``pc_force`` (commanded),
        ``port_force`` (the network's output ``f_1`` applied over ``[t_k, t_k+1)``, before
        saturation), ``applied_force`` (``sat(f_1)``, what the actuator delivered over it),
        ``observed_energy``, ``model_reference`` (``S + D``), ``model_free_reference``,
        ``predicted_energy`` (Eqn. 3), ``in_contact``, ``plant`` (the plant state at ``t_k``).

    Raises:
        ValueError: on a non-finite intention velocity or a negative or non-finite damping.
    """
    n = state.data.shape[0]
    velocity = np.ascontiguousarray(np.broadcast_to(intent_velocity, (n,)), dtype=float)
    if not np.all(np.isfinite(velocity)):
        raise ValueError("intent_velocity holds NaN or inf")
    damping = np.zeros(n)
    if agent_damping is not None:
        damping = np.ascontiguousarray(np.broadcast_to(agent_damping, (n,)), dtype=float)
        if not (np.all(np.isfinite(damping)) and np.all(damping >= 0.0)):
            raise ValueError("agent_damping must be finite and >= 0 N s/m (a PC only "
                             "dissipates)")
    packed = packed_loop(config, n)
    new = state.data.copy()
    record = records(n, record_dtype(config.plant.state_dim))
    tick_batch(packed.loop, packed.params, new, velocity, damping, record)
    return ServoState(new), {key: record[key] for key in RECORD_KEYS}
