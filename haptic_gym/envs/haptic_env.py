"""The contact task's single Gymnasium env: its batched core with one env
(:class:`~haptic_gym.envs.base.TaskEnv`), and its scope."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from haptic_gym.envs.base import TaskEnv, validate_action, validate_single_action
from haptic_gym.envs.render import SCOPE_KEYS, ScopeRenderer
from haptic_gym.sim.tick import delivered_pc_force
from haptic_gym.tasks.contact import SPEC as CONTACT
from haptic_gym.tasks.contact.options import make_sampler

__all__ = ["HapticEnv", "make_sampler", "validate_action", "validate_single_action"]


class HapticEnv(TaskEnv):
    """
    ## Description
    A human hand pushes a flexible haptic device (a PHANToM with a ~200 Hz internal mode) into a
    stiff virtual environment rendered at 2 kHz (1 kHz for the Fig. 7 probe). The sampled-data
    loop makes the rendering active; the agent is a **series passivity controller** (PC): at every
    servo tick it chooses a damping ``alpha >= 0`` that the loop adds to the VE force,
    ``f_PC = alpha dx / dT``. The task is to keep contact stable and the port passive with as
    little, and as smooth, PC force as possible. From "Stable Haptic Interaction with Reference
    Energy Following Scheme" (Ryu, Preusche, Hannaford, Hirzinger).

    ## Physics
    Device and hand are integrated exactly over each servo period (zero-order-hold force, held
    intention velocity, ``expm`` of the augmented system), with exact stick-slip Coulomb friction
    on the actuator mass (:mod:`haptic_gym.sim.friction`); the encoder quantises (0.03 mm), the
    force reaches the actuator one sample late (the calibrated delay) and saturates (8.5 N); the
    passivity observer watches the network's output ``f_1`` (``observer``); see
    :mod:`haptic_gym.sim.plant` and :mod:`haptic_gym.sim.tick`. Sign
    convention: power into the VE port is positive; forces are port forces (the force on the
    device is their negative). This env runs the compiled tick on one env
    (:func:`haptic_gym.tasks.contact.core.step_envs`); the vector env runs the same function over
    many,
    and the two give the same bits.

    ## Action Space
    **A step is one decision**: the action held for ``action_repeat`` servo ticks of ``dT``
    (0.5 ms at 2 kHz; 1 ms for the active-wall probe): one tick by default, 10 (5 ms) for the
    shipped agents and ``python -m agents.train``. Training budgets, ``agent.json``'s
    ``timesteps`` and the episode's length in steps count decisions; the reward and the reward
    terms in ``info`` sum the step's ticks.

    ``Box(-1, 1, (1,), float32)``: ``alpha = alpha_max (1e4^((a+1)/2) - 1) / (1e4 - 1)`` N s/m,
    logarithmic over four decades, 0 at ``a = -1`` (no damping), ``alpha_max`` (default 1000) at
    ``a = 1``. Finite actions outside [-1, 1] are clipped; NaN or infinite actions raise
    ``ValueError``. With ``action_type="force"`` the action is a PC force instead,
    ``f_PC = a F_max`` [N] (``F_max`` the episode's actuator limit; clipped to [-1, 1] alike, so
    an asked force beyond the limit is clipped to it), of either sign, added to the VE's force
    where the built-in laws act, ``f_1 = f_2 + f_PC``, before the delay and the saturation; the
    PO counts it as it counts theirs, so a force that generates energy pays the active-energy
    term. ``action_type="newtons"`` takes ``f_PC`` in newtons, unclipped (the built-in laws'
    forces are not clipped either: the zero PC's ``-W / dx`` can ask many times ``F_max``, and
    the device saturates ``f_1``): ``Box(-inf, inf, (1,), float64)``, the mode of
    :class:`haptic_gym.controllers.classical.ControllerPolicy`, not one to learn in. With ``pc=`` a
    baseline PC runs inside the loop and the agent's damping adds to
    it (a shield under the agent); ``a = -1`` then runs the baseline alone. With
    ``action_repeat=k`` one step holds the damping for ``k`` servo ticks (a decision period of
    ``k dT``; the PC force ``alpha dx / dT`` still follows every tick's displacement).

    ## Observation Space
    ``Box(-50, 50, (history * d,), float32)``, the latest frame first, each frame:

    | index | feature | unit | scaling |
    |---|---|---|---|
    | 0 | encoder position x(k) | m | x / 0.01 |
    | 1 | velocity estimate dx / dT | m/s | v / 0.5 |
    | 2 | VE force f_2(k) (port) | N | f / F (F = actuator limit) |
    | 3 | observed energy E_obsv (Eqn. 3's W) | J | slog |
    | 4 | model-free reference E_mf (Eqn. 6) | J | slog |
    | 5 | deficit E_obsv - E_mf | J | slog |
    | 6 | predicted energy E_obsv + f_2 dx (Eqn. 3) | J | slog |
    | 7 | last delivered PC force | N | f / F |
    | 8 | in contact | - | 0 / 1 |
    | 9 | model reference S + D (``privileged=True`` only) | J | slog |
    | 10 | model deficit E_obsv - S - D (``privileged=True`` only) | J | slog |

    ``slog(E) = sign(E) log(1 + |E| / 1e-4 J)``. Every feature is clipped to [-50, 50]. The
    model-based reference is the VE's own model: privileged, behind ``privileged=True``.

    With ``informed=True`` the observation ends with the episode's physical parameters, constant
    over the episode (``(history * d + 8,)``): the hand's mass, stiffness and damping, the
    device's mass, link stiffness and link damping, each ``log`` of its ratio to the nominal
    hand's or the calibrated PHANToM's, the wall's ``log(K / 4000 N/m)`` and its ``B`` [N s/m]
    (:data:`haptic_gym.tasks.contact.task.INFORMED_FEATURES`). Off by default; an informed agent is
    not a
    blind controller (the score protocol refuses the option): it measures what inferring the
    hand costs. The episodes, rewards and info are the same with it or without it.

    ## Rewards
    Minus the weighted sum (:class:`haptic_gym.tasks.contact.task.RewardWeights`) of the terms of
    the id's version's table (``-v1``: :data:`haptic_gym.tasks.contact.task.REWARD_TABLE`, the
    table below; ``-v0``: :data:`~haptic_gym.tasks.contact.task.REWARD_TABLE_V0`; each row is
    one term, its weight and its formula; ``F`` the actuator's force limit,
    ``E_unit = F^2 / 2K``). On ``-v1`` every term reads the physical port (the delivered,
    saturated force and the actuator's true displacement, against the VE as rendered), never
    the law's own observer, and each is saturated at its full scale: a servo tick costs at
    most the sum of the weights, and an episode returns at least ``-(sum of the weights)
    (ticks + 1)``. On ``-v0`` the active energy is the law's observer's deficit and no term is
    bounded. Each term is in ``info`` every step; ``info["cost"]`` is the active-energy term
    (Safety-Gymnasium's convention). An unstable end pays once the full-scale cost (the sum of
    the weights) of every tick it cut short and one more, so on ``-v1`` ending early never
    pays. With ``action_repeat=k`` the reward and each term in ``info`` are
    summed over the step's ticks (in tick order), so an episode's return does not depend on
    ``k`` but for the rounding of that sum.

    ## Starting State
    Device and hand at rest in static equilibrium at the first intention point (e.g. 2 cm above
    the wall), the PO at zero. ``HapticGym/Randomized-v0`` draws a hand, device, wall and approach
    each episode from :data:`haptic_gym.tasks.contact.splits.RANDOMIZED_RANGES` within its split.

    ## Episode End
    ``-v1``: ``terminated`` (``info["unstable"] = True``) when the energy the physical port
    generated, ``info["generated_energy"]``, exceeds what the hand and the VE can store at the
    actuator's full force, ``F^2 / (2 k_h) + F^2 / (2 K)``
    (:func:`haptic_gym.tasks.contact.task.failure_energy`): growth, not a transient; the
    numerical guards (a non-finite state, the device 50 cm from where the intention would
    hold it, 50 m/s) end it too. ``-v0``: ``terminated`` when the state becomes non-finite, the
    device strays more than 5 cm from where the hand's intention would hold it, or moves
    faster than 5 m/s (which also ends a soft hand's own overshoot). Both: ``truncated`` at the
    end of the scenario (2.5 s for the wall contact). With
    ``action_repeat`` a step stops at the tick the episode ends on (the last step of an episode
    may be shorter: ``env.unwrapped.core.ticks`` says how many ticks a step took).

    ## Arguments
    The task's options (:class:`~haptic_gym.tasks.contact.options.EnvConfig`, where each is
    declared):

    {options}

    and ``render_mode`` (``rgb_array``: a labelled scope of position against the wall, forces
    and observed energy against the reference, one frame per step, every servo tick drawn in
    it; needs matplotlib).

    ## Info
    Every reward term (dimensionless), ``cost``, ``unstable`` (bool), ``pc_force`` [N],
    ``applied_force`` [N], ``observed_energy`` [J], ``model_reference`` [J], ``position`` [m],
    ``agent_damping`` [N s/m] (the agent's alpha; 0 with a force action) and
    ``generated_energy`` [J] (the physical port's ``max(0, S_r + D_r - W)``, on both versions). With
    ``action_repeat`` the reward terms and ``cost`` are the step's sums, the rest the values at
    its last tick.

    ## Version History
    * v0: initial release; ``action_repeat`` added later with a default (1) that leaves every
      trajectory as it was; ``action_type`` added later with a default (``damping``) that
      leaves every trajectory as it was; ``computation_delay`` added later, its default
      (``None``, the scenario's own delay) leaving every trajectory as it was; ``informed``
      added later, off by default; the native vector env's default autoreset made
      ``NEXT_STEP`` (Gymnasium's) later, every episode as it was; ``info["generated_energy"]``
      added later.
    * v1: the same episodes (the same seeds draw the same scenarios); every cost term read at
      the physical port and saturated at its full scale (the per-step bound holds, so the
      termination penalty deters ending early); ``transparency`` against the VE's force as the
      actuator can display it, not the unsaturated one; failure when the port has generated
      more energy than the hand and the VE can store, the distance and speed rules kept only
      as numerical guards (50 cm, 50 m/s).

    Raises:
        ValueError: on an unknown or out-of-range argument (:class:`EnvConfig`) or
            ``render_mode``; a NaN or infinite action.
        RuntimeError: on ``step`` before ``reset`` or after the episode ended.
    """

    #: One ``rgb_array`` frame per step (a servo tick unless ``action_repeat``): ``RecordVideo``
    #: plays them at ``render_fps``, 50 frames/s against the 2 kHz servo rate, i.e. 40x slow
    #: motion at one tick a step (pass ``fps=`` to it for another rate).
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    task = CONTACT

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        super().__init__(render_mode=render_mode, **options)
        #: The options (:class:`~haptic_gym.tasks.contact.options.EnvConfig`).
        self.env_config = config = self.options
        self.weights, self.alpha_max = config.weights, config.alpha_max
        self.action_type = config.action_type
        self.scenario_name, self.split, self.pc = config.scenario, config.split, config.pc
        self.observer = config.observer
        self._renderer: ScopeRenderer | None = None
        #: The controller the scope's title names (set it to label a learned policy).
        self.scope_label = f"pc={config.pc}"

    def _on_reset(self) -> None:
        if self.render_mode == "rgb_array":
            # The wall (if any) and the scenario may change between episodes; the scope's
            # figure is made at the first render() and kept.
            wall = getattr(self.scenario.ve, "wall_position", None)
            wall = None if wall is None else float(np.ravel(wall)[0])
            title = f"{self.scenario.name}, {self.scope_label}"
            if self._renderer is None:
                self._renderer = ScopeRenderer(self.servo_dt, title=title, wall_position=wall)
                self._scope_ticks = np.zeros(
                    (self._renderer.samples, self.core.records.dtype.itemsize), np.uint8)
                # The core's record buffer (made once, with the core) as bytes, a tick a row.
                self._record_bytes = np.asarray(self.core.records).view(np.uint8)
            else:
                self._renderer.clear(title, wall)
            self._scope_pushed = self._scope_flushed = 0

    def _after_step(self) -> None:
        if self._renderer is not None:
            self._push_scope()

    def _push_scope(self) -> None:
        """Every servo tick of the last step into the scope's ring of records, as bytes (one
        slice copy, under a microsecond: nothing is converted or drawn until
        :meth:`render`)."""
        ticks_taken, ring = self._record_bytes, self._scope_ticks
        n, size = int(self.core.ticks[0]), ring.shape[0]
        start = self._scope_pushed % size
        if n > size:  # only the newest window is kept, its first tick in row (pushed + n)
            ring[:] = np.roll(ticks_taken[n - size : n], (start + n) % size, axis=0)
        elif start + n <= size:
            ring[start : start + n] = ticks_taken[:n]
        else:
            head = size - start
            ring[start:] = ticks_taken[:head]
            ring[: n - head] = ticks_taken[head:n]
        self._scope_pushed += n

    def _flush_scope(self) -> None:
        """The ticks recorded since the last frame into the scope, as ``info`` reports a
        tick."""
        ring, renderer = self._scope_ticks, self._renderer
        pending = min(self._scope_pushed - self._scope_flushed, ring.shape[0])
        if pending <= 0:
            return
        rows = (self._scope_pushed - pending + np.arange(pending)) % ring.shape[0]
        ticks = ring[rows].view(self.core.records.dtype).ravel()
        delivered = delivered_pc_force(ticks["ve_force"], ticks["pc_force"],
                                       self.core.params["max_force"][0])
        columns = {"position": ticks["position"], "pc_force": delivered,
                   "applied_force": ticks["applied_force"],
                   "observed_energy": ticks["observed_energy"],
                   "model_reference": ticks["model_reference"]}
        renderer.push_block(np.column_stack([columns[key] for key in SCOPE_KEYS]),
                            elapsed=self._scope_pushed - self._scope_flushed)
        self._scope_flushed = self._scope_pushed

    def logged_rollout(self) -> dict[str, np.ndarray]:
        """The logged ticks as a rollout (``(T, 1)`` arrays, ``time``, ``intent``) that
        :func:`haptic_gym.tasks.contact.metrics.episode_metrics` accepts.

        Raises:
            RuntimeError: when nothing was logged.
        """
        return self.core.logged_rollout()

    def render(self):
        """The labelled scope (:class:`~haptic_gym.envs.render.ScopeRenderer`) of the last
        0.25 s as an RGB ``uint8`` image, with ``render_mode="rgb_array"`` after a reset;
        ``None`` otherwise."""
        if self._renderer is None:
            return None
        self._flush_scope()
        return self._renderer.image()
