"""Scenarios through the simulation: the loop of a batch of scenarios side by side
(:func:`batch_config`, :func:`check_batch` says which can share one) and a whole batch of
episodes with a baseline PC (:func:`rollout`).

The simulation itself is :mod:`haptic_gym.sim`'s; the scenarios are
:mod:`haptic_gym.tasks.contact.scenarios`'.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields

import numpy as np

from haptic_gym.sim.friction import friction_tables
from haptic_gym.sim.loop import initial_state, packed_loop, rollout_batch
from haptic_gym.sim.params import DELAY_SUBDIVISIONS
from haptic_gym.sim.plant import flexible_plant, kinematic_probe
from haptic_gym.sim.records import RECORD_KEYS, record_dtype, records
from haptic_gym.sim.tick import ServoConfig
from haptic_gym.sim.virtual_env import VirtualEnvironment
from haptic_gym.tasks.contact.scenarios import Scenario

__all__ = ["batch_config", "check_batch", "rollout"]


def _stack_ve(ves: Sequence[VirtualEnvironment]) -> VirtualEnvironment:
    # One VE type (check_batch): its parameters stacked, one per env, unless all are equal.
    first = ves[0]
    if all(v == first for v in ves):
        return first
    kwargs = {f.name: np.array([getattr(v, f.name) for v in ves], dtype=float)
              for f in fields(first)}  # type: ignore[arg-type]
    return type(first)(**kwargs)


def check_batch(scenarios: Sequence[Scenario]) -> None:
    """That ``scenarios`` can run side by side in one batch: one compiled tick holds one servo
    period and delay, one encoder, one VE type and one plant size (probe or device, and the
    device's chain length); hands, devices and VE parameters may differ per env.

    Raises:
        ValueError: naming the first scenario that differs from the first, and in what.
    """
    if not scenarios:
        raise ValueError("a batch needs at least one scenario")
    first = scenarios[0]
    for scenario in scenarios[1:]:
        differs = ("servo period and delay" if scenario.timing != first.timing
                   else "kind (kinematic probe or device)"
                   if scenario.kinematic != first.kinematic
                   else "VE type" if type(scenario.ve) is not type(first.ve)
                   else None)
        if differs is None and not first.kinematic:
            differs = ("device chain length"
                       if scenario.device.num_masses != first.device.num_masses
                       else "encoder" if scenario.device.encoder_resolution
                       != first.device.encoder_resolution else None)
        if differs is not None:
            raise ValueError(f"the scenarios of a batch must share servo period, delay, "
                             f"encoder, VE type and device chain length: {scenario.name!r} "
                             f"has another {differs} than {first.name!r}")


def batch_config(scenarios: Sequence[Scenario], pc: str = "none", observer: str = "commanded",
                 law_options: Mapping[str, float] | None = None) -> ServoConfig:
    """One servo configuration running ``scenarios`` side by side (one env each).

    All must share timing, VE type and device chain length; hands, devices and VE parameters may
    differ per env. ``observer`` is the port the PO watches (:mod:`haptic_gym.sim.tick`);
    ``law_options`` the laws' own settings by name (:class:`~haptic_gym.sim.tick.ServoConfig`).

    Raises:
        ValueError: when the scenarios do not share timing, kind (probe or device) or
            encoder, or on an unknown ``pc``, ``observer`` or law option.
    """
    check_batch(scenarios)
    first = scenarios[0]
    dt = first.timing.servo_dt
    delay_steps, delay_switch = first.timing.delay_split
    fraction = delay_switch / DELAY_SUBDIVISIONS
    if first.kinematic:
        plant = kinematic_probe(dt)
    else:
        if all(s.device == first.device and s.hand == first.hand for s in scenarios):
            plant = flexible_plant(first.device, first.hand, dt, fraction)
        else:
            plant = flexible_plant([s.device for s in scenarios], [s.hand for s in scenarios],
                                   dt, fraction)
    max_force = np.array([s.device.max_force for s in scenarios])
    friction = np.array([s.device.coulomb_friction for s in scenarios])
    friction_plant = None
    if not first.kinematic and np.any(friction > 0):
        friction_plant = friction_tables([s.device for s in scenarios],
                                         [s.hand for s in scenarios], dt,
                                         delay_fraction=fraction)
    return ServoConfig(
        plant=plant, ve=_stack_ve([s.ve for s in scenarios]), servo_dt=dt,
        delay_steps=delay_steps, delay_switch=delay_switch,
        max_force=np.inf if first.kinematic else max_force,
        encoder_resolution=0.0 if first.kinematic else first.device.encoder_resolution,
        coulomb_friction=0.0 if first.kinematic else friction,
        pc=pc, observer=observer, law_options=dict(law_options or {}),
        friction_plant=friction_plant,
        physical_damping=0.0 if first.kinematic else np.array(
            [s.device.ground_dampings[0] for s in scenarios]),
    )


def rollout(scenarios: Sequence[Scenario] | Scenario, pc: str = "none",
            observer: str = "commanded",
            law_options: Mapping[str, float] | None = None) -> dict[str, np.ndarray]:
    """Run a batch of episodes to the end with a baseline PC.

    Learned dissipators run through the Gymnasium env instead
    (:mod:`haptic_gym.evaluation.episodes`).

    Args:
        scenarios: one scenario or a batch (run side by side).
        pc: baseline PC law (:func:`haptic_gym.sim.laws.pc_names`).
        observer: the port the PO watches, ``"commanded"`` (the paper's) or ``"delivered"``.
        law_options: the laws' own settings by name (each one not given takes its default).

    Returns:
        Every record key of :func:`haptic_gym.sim.loop.step` stacked over time ``(T, num_envs)``
        (``plant``: ``(T, num_envs, m)``), plus ``time`` ``(T,)`` [s] and ``intent``
        ``(T, num_envs)`` [m].

    Raises:
        ValueError: on an empty batch, episodes of different lengths, or as
            :func:`batch_config`.
    """
    batch = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    if not batch:
        raise ValueError("rollout needs at least one scenario")
    config = batch_config(batch, pc=pc, observer=observer, law_options=law_options)
    steps = batch[0].num_steps
    if any(s.num_steps != steps for s in batch):
        raise ValueError("a batch must share one episode length")
    intent = np.stack([s.intent_positions() for s in batch], axis=1)
    intent_velocity = np.ascontiguousarray(np.diff(intent, axis=0) / config.servo_dt)
    state = initial_state(config, np.stack([s.initial_plant_state() for s in batch]))
    packed = packed_loop(config, len(batch))
    tick_records = records((steps, len(batch)), record_dtype(config.plant.state_dim))
    rollout_batch(packed.loop, packed.params, state.data, intent_velocity, tick_records)
    out = {key: np.ascontiguousarray(tick_records[key]) for key in RECORD_KEYS}
    out["time"] = np.arange(steps) * config.servo_dt
    out["intent"] = intent[:-1]
    return out
