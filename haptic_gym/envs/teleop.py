"""The teleoperation task's single and native vector envs: its batched core
(:class:`haptic_gym.tasks.teleop.core.TeleopCore`) with one row and with ``num_envs``
(:mod:`haptic_gym.envs.base`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from haptic_gym.envs.base import TaskEnv, TaskVectorEnv
from haptic_gym.tasks.teleop import SPEC as TELEOP
from haptic_gym.tasks.teleop.core import TeleopCore
from haptic_gym.tasks.teleop.options import DEFAULT_ACTION_REPEAT
from haptic_gym.tasks.teleop.task import TELEOP_INFO_KEYS

__all__ = ["DEFAULT_ACTION_REPEAT", "TELEOP_INFO_KEYS", "TeleopCore", "TeleopEnv",
           "TeleopVectorEnv"]


class TeleopEnv(TaskEnv):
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
    (:data:`haptic_gym.tasks.teleop.task.TELEOP_FEATURES`): master and slave position from the start
    (/0.01 m), velocity (/0.5 m/s) and force (/F); the contact force (/F); the two ports'
    observers and the network energy (``slog``, the one-port env's); in contact; the episode's
    phase; the last action. The agent is centralised: it sees both sites without the channel's
    delay (a deployable dissipator at the slave would see the master's values delayed).

    ## Rewards
    Minus the weighted sum (:class:`haptic_gym.tasks.teleop.task.TeleopRewardWeights`) of the
    terms of the id's version's table (``-v1``: each term saturated at its full scale,
    :data:`~haptic_gym.tasks.teleop.task.TELEOP_REWARD_TABLE_V1`; ``-v0``:
    :data:`haptic_gym.tasks.teleop.task.TELEOP_REWARD_TABLE`), each summed over the step's servo
    samples; an unstable end pays once ``termination`` times the full-scale cost for every
    sample it cut short (and, on ``-v1``, one more).

    ## Starting State
    Master, hand and slave at rest 2 cm above the remote wall's surface, the energies zero.

    ## Episode End
    ``terminated`` when the state becomes non-finite, a device strays more than 0.1 m from
    the start or moves faster than 5 m/s (``info["unstable"]``); ``truncated`` when the hand's
    intention ends (1.51 s).

    ## Arguments
    The task's options (:class:`~haptic_gym.tasks.teleop.options.TeleopOptions`, where each
    is declared):

    {options}

    ## Info
    Every reward term, ``cost``, ``unstable``, ``master_force``, ``slave_force``,
    ``contact_force`` [N], ``network_energy`` [J], ``drift`` (master minus slave position)
    [m], ``master_damping``, ``slave_damping`` [N s/m].

    ## Version History
    * v0: initial release; the vector env's default autoreset made ``NEXT_STEP``
      (Gymnasium's) later, every episode as it was.
    * v1: the same episodes; each cost term saturated at its full scale per servo sample
      (:data:`haptic_gym.tasks.teleop.task.TELEOP_REWARD_TABLE_V1`) and an unstable end paying
      one sample more than it cut short, so a sample costs at most the per-step bound and
      ending early never pays.

    Raises:
        ValueError: on an unknown or out-of-range argument, a ``render_mode``, or a NaN or
            infinite action.
        RuntimeError: on ``step`` before ``reset`` or after the episode ended.
    """

    task = TELEOP

    def logged_records(self) -> np.ndarray:
        """The logged samples' records of the episode ``(samples, fields)``
        (:meth:`TeleopCore.logged_records`).

        Raises:
            RuntimeError: when nothing was logged.
        """
        return self.core.logged_records(0)


class TeleopVectorEnv(TaskVectorEnv):
    """``num_envs`` copies of :class:`TeleopEnv` stepped as one batch: the same options,
    spaces, reward and info, plus ``num_envs`` and ``autoreset_mode`` (each of Gymnasium's
    three, as :class:`~haptic_gym.envs.base.TaskVectorEnv` implements them; ``NEXT_STEP`` by
    default). Env ``i`` seeded with ``seed + i`` follows exactly the trajectory of a single env
    seeded with ``seed + i``.

    Raises:
        ValueError: as :class:`~haptic_gym.envs.base.TaskVectorEnv`.
    """

    task = TELEOP

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        self.weights, self.alpha_max = self.core.weights, self.core.alpha_max
