"""The paper's claims C1-C7 as checks over randomised hands and devices.

Each claim is evaluated per seed (one randomised scenario, every controller on it) and reported
as the fraction of seeds on which it holds. The tests assert documented floors (or, where the
model does not reproduce a claim, the physical mechanism that breaks it); ``baselines.evaluate``
prints the same fractions. Definitions are in :data:`CLAIMS`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from haptic_gym.sim.laws import pc_names
from haptic_gym.sim.params import RIGID_PHANTOM, DeviceParams
from haptic_gym.sim.tick import delivered_pc_force
from haptic_gym.sim.virtual_env import SpringDamperWall
from haptic_gym.tasks.contact.metrics import (
    energy_after_bounces,
    episode_metrics,
    fast_motion,
    stability_class,
)
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import Scenario, make_scenario, randomize

__all__ = [
    "CLAIMS",
    "RIGID_PHANTOM",
    "TRANSIENT_WINDOW",
    "WALL_CONTROLLERS",
    "check_claims",
    "check_claims_and_parts",
    "randomized_batch",
    "run_batch",
    "settled",
    "wall_contact_claim_parts",
    "wall_contact_claims",
]

#: Length of the start of contact in which "temporarily unstable" is judged (C6) [s].
TRANSIENT_WINDOW = 0.5


def settled(metrics: dict) -> bool:
    """"Stable" in the paper's sense: the stability class is not ``"unstable"``.

    The paper's position plots (Figs. 3, 9, 10, 12) are drawn on a millimetre scale, on which a
    limit cycle of a few 0.03 mm encoder counts cannot be told from rest, and it calls those
    contacts stable; the claims therefore count ``"limit-cycle"`` as stable, and the tables
    report the three classes apart.
    """
    return metrics["stability"] != "unstable"

CLAIMS: dict[str, str] = {
    "C1": "wall-contact, no PC: unstable at the end of the hold and the PO goes negative",
    "C2": "wall-contact, zero PC: not unstable at the end, with impulsive PC output "
          "(peak delivered PC force >= half the actuator limit)",
    "C3": "wall-contact, model PC: not unstable; PC peak and impulse below zero PC's "
          "(impulse < 1/2) and less internal-mode excitation than zero PC",
    "C4": "wall-contact, model-free PC: not unstable; PC impulse above model PC's, below zero "
          "PC's",
    "C5": "active-wall: with B < 0 the PO after each bounce is below the one before; "
          "with B = 0 it stays within 2% of that drift",
    "C6": "resetting: PO positive at contact; zero PC idle and contact unstable over the last "
          "0.1 s of the first 0.5 s; model and model-free PCs act in it and are not unstable at "
          "the end",
    "C7": "active-display: model and model-free PCs display > 80% of the intended release, "
          "zero PC < 20%",
}


def randomized_batch(name: str, seeds: Sequence[int], device: DeviceParams | None = None,
                     delay_samples: float | None = None, **overrides: float) -> list[Scenario]:
    """One randomised scenario per seed (hand and device; for the kinematic ``active-wall``,
    whose motion is imposed, the wall's K in [400, 1000] N/m and B in [-80, -20] N s/m).

    ``device`` replaces the preset's device before randomisation (e.g. :data:`RIGID_PHANTOM`);
    ``delay_samples`` the preset's computation delay, in servo periods, any fraction
    (:meth:`TimingParams.with_delay`).
    """
    base = make_scenario(name, **overrides)
    if device is not None:
        base = dataclasses.replace(base, device=device)
    if delay_samples is not None:
        base = dataclasses.replace(base, timing=base.timing.with_delay(delay_samples))
    batch = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        if base.kinematic:
            ve = SpringDamperWall(stiffness=float(rng.uniform(400.0, 1000.0)),
                                  damping=float(rng.uniform(-80.0, -20.0)))
            batch.append(dataclasses.replace(base, ve=ve))
        else:
            batch.append(randomize(base, rng))
    return batch


def run_batch(scenarios: Sequence[Scenario], controllers: Sequence[str] | None = None,
              observer: str = "commanded"
              ) -> dict[str, tuple[dict[str, np.ndarray], list[dict]]]:
    """Roll every controller out on the batch: ``{pc: (rollout, metrics per env)}``; every
    registered law by default."""
    if controllers is None:
        controllers = pc_names()
    return {pc: (out := rollout(scenarios, pc, observer=observer),
                 episode_metrics(out, scenarios))
            for pc in controllers}


def _first_contact_window(out: dict[str, np.ndarray], env: int, duration: float) -> np.ndarray:
    contact = out["in_contact"][:, env].astype(bool)
    start = int(np.argmax(contact)) if contact.any() else 0
    dt = out["time"][1] - out["time"][0]
    mask = np.zeros_like(contact)
    mask[start : start + round(duration / dt)] = True
    return mask


#: The controllers claims C1-C4 compare.
WALL_CONTROLLERS = ("none", "zero", "model", "model-free")


def wall_contact_claim_parts(scenarios: Sequence[Scenario], metrics: dict[str, list[dict]]
                             ) -> dict[str, dict[str, np.ndarray]]:
    """The parts of C1-C4 per env of a ``wall-contact`` batch (each claim is their
    conjunction, :func:`wall_contact_claims`), from each controller's episode metrics
    (``{pc: [metrics per env]}`` for :data:`WALL_CONTROLLERS`)."""
    rows: dict[str, dict[str, list[bool]]] = {}

    def part(claim: str, name: str, value: bool) -> None:
        rows.setdefault(claim, {}).setdefault(name, []).append(bool(value))

    for i, sc in enumerate(scenarios):
        none, zero = metrics["none"][i], metrics["zero"][i]
        model, free = metrics["model"][i], metrics["model-free"][i]
        part("C1", "no PC unstable", not settled(none))
        part("C1", "PO negative", none["min_energy"] < 0)
        part("C2", "zero PC not unstable", settled(zero))
        part("C2", "zero PC peak >= half the actuator limit",
             zero["pc_peak_force"] >= 0.5 * sc.device.max_force)
        part("C3", "model PC not unstable", settled(model))
        part("C3", "model PC peak < zero PC's", model["pc_peak_force"] < zero["pc_peak_force"])
        part("C3", "model PC impulse < half zero PC's",
             model["pc_impulse"] < 0.5 * zero["pc_impulse"])
        part("C3", "model PC mode excitation < zero PC's",
             model["mode_excitation"] < zero["mode_excitation"])
        part("C4", "model-free PC not unstable", settled(free))
        part("C4", "model-free PC impulse > model PC's", free["pc_impulse"] > model["pc_impulse"])
        part("C4", "model-free PC impulse < zero PC's", free["pc_impulse"] < zero["pc_impulse"])
    return {claim: {name: np.array(values) for name, values in parts.items()}
            for claim, parts in rows.items()}


def wall_contact_claims(scenarios: Sequence[Scenario], metrics: dict[str, list[dict]]
                        ) -> dict[str, np.ndarray]:
    """C1-C4 per env of a ``wall-contact`` batch: the conjunction of each claim's parts
    (:func:`wall_contact_claim_parts`)."""
    return _conjunction(wall_contact_claim_parts(scenarios, metrics))


def _conjunction(parts: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Each claim per env: all of its parts hold."""
    return {claim: np.logical_and.reduce(list(named.values())) for claim, named in parts.items()}


def check_claims(seeds: Sequence[int], device: DeviceParams | None = None,
                 observer: str = "commanded", delay_samples: float | None = None
                 ) -> dict[str, np.ndarray]:
    """Evaluate C1-C7 on ``seeds``: ``{claim: bool array over seeds}``.

    ``device`` replaces the preset device of the PHANToM scenarios and ``delay_samples`` their
    computation delay [servo periods] (C5's probe has neither); ``observer`` is the port the PO
    watches (:mod:`haptic_gym.sim.tick`).
    """
    return check_claims_and_parts(seeds, device, observer, delay_samples)[0]


def check_claims_and_parts(seeds: Sequence[int], device: DeviceParams | None = None,
                           observer: str = "commanded", delay_samples: float | None = None
                           ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, np.ndarray]]]:
    """:func:`check_claims`, and the parts of C1-C4 (:func:`wall_contact_claim_parts`) from the
    same wall-contact rollouts."""
    result: dict[str, np.ndarray] = {}

    wall = randomized_batch("wall-contact", seeds, device, delay_samples)
    runs = run_batch(wall, WALL_CONTROLLERS, observer)
    parts = wall_contact_claim_parts(wall, {pc: runs[pc][1] for pc in runs})
    result.update(_conjunction(parts))

    active = randomized_batch("active-wall", seeds)
    passive = [dataclasses.replace(s, ve=dataclasses.replace(s.ve, damping=0.0)) for s in active]
    out_a, out_p = rollout(active, "none"), rollout(passive, "none")
    c5 = []
    for i in range(len(active)):
        e_a, e_p = energy_after_bounces(out_a, i), energy_after_bounces(out_p, i)
        drift = abs(e_a[-1]) if e_a.size else 0.0
        c5.append(e_a.size >= 2 and bool(np.all(np.diff(e_a) < 0)) and e_a[0] < 0
                  and bool(np.all(np.abs(e_p) <= 0.02 * drift)))
    result["C5"] = np.array(c5)

    reset = randomized_batch("resetting", seeds, device, delay_samples)
    runs = run_batch(reset, ("zero", "model", "model-free"), observer)
    c6 = []
    for i, sc in enumerate(reset):
        ok = True
        for pc in ("zero", "model", "model-free"):
            out, metrics = runs[pc]
            window = _first_contact_window(out, i, TRANSIENT_WINDOW)
            k0 = int(np.argmax(window))
            f_pc = delivered_pc_force(out["ve_force"][:, i], out["pc_force"][:, i],
                                      sc.device.max_force)
            acted = bool(np.any(f_pc[window] != 0.0))
            if pc == "zero":
                # The fast part over the whole window, then its last 0.1 s (the 50 ms average
                # ends 25 ms inside the window, so the judged stretch does too).
                fast = fast_motion(out["position"][window, i], sc.timing.servo_dt)
                tail = fast[-round(0.1 / sc.timing.servo_dt):]
                ok &= bool(out["observed_energy"][k0, i] > 0 and not acted
                           and stability_class(tail, sc.device.encoder_resolution)
                           == "unstable")
            else:
                ok &= acted and settled(metrics[i])
        c6.append(ok)
    result["C6"] = np.array(c6)

    display = randomized_batch("active-display", seeds, device, delay_samples)
    runs = run_batch(display, ("zero", "model", "model-free"), observer)
    c7 = []
    for i in range(len(display)):
        frac = {pc: runs[pc][1][i]["displayed_release_fraction"] for pc in runs}
        c7.append(frac["model"] > 0.8 and frac["model-free"] > 0.8 and frac["zero"] < 0.2)
    result["C7"] = np.array(c7)
    return result, parts
