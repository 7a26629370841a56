"""Episode metrics: one module used by every script, the tests and the Gymnasium env.

All functions take a rollout (:func:`haptic_gym.tasks.contact.rollout.rollout`: arrays ``(T,
num_envs)``)
and the scenarios that produced it, and return one value per env. Units are SI and stated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from haptic_gym.sim.plant import internal_mode_frequency
from haptic_gym.sim.tick import delivered_pc_force
from haptic_gym.sim.virtual_env import (
    GRAVITY,
    DampedFieldWall,
    HeldMass,
    HuntCrossleyWall,
    SpringDamperWall,
)
from haptic_gym.tasks.contact.scenarios import Scenario

__all__ = [
    "GROWTH_RATIO",
    "LIMIT_CYCLE_COUNTS",
    "METRIC_NAMES",
    "MODE_BAND",
    "REST_COUNTS",
    "STABILITY_CLASSES",
    "STABILITY_WINDOW",
    "TABLE_METRICS",
    "energy_after_bounces",
    "episode_metrics",
    "fast_motion",
    "stability_class",
]

#: Stability classes, best first (Diolaiti, Niemeyer, Barbagli & Salisbury, IEEE T-RO 22(2)
#: 2006, separate stable rest, bounded limit cycles of a few encoder quanta, and instability).
STABILITY_CLASSES = ("stable", "limit-cycle", "unstable")
#: At rest: the encoder reading's fast part spans at most this many counts peak to peak over
#: the final window. One count is the reading toggling between two neighbouring counts, which a
#: device at rest exactly on a count boundary does under any hand tremor; the half count above it
#: absorbs the moving average's residue.
REST_COUNTS = 1.5
#: A bounded limit cycle: at most this many counts peak to peak. Quantisation and friction
#: "buzz" is bounded by a few quanta (Diolaiti et al. 2006; Abbott & Okamura, IEEE T-RO 21(5)
#: 2005, bound it by the energy of a count against the friction); ten counts (0.3 mm on the
#: PHANToM) keeps those and calls anything larger, which the hand feels as a rattle of the
#: wall, unstable.
LIMIT_CYCLE_COUNTS = 10.0
#: Oscillation counts as growing when its RMS over the last third of the final window exceeds
#: the first third's by this factor (and it is above rest): unstable however small it still is.
GROWTH_RATIO = 1.5
#: Length of the final window of the intended contact in which stability is judged [s].
STABILITY_WINDOW = 0.3
#: Length of the moving average removed before judging oscillation [s]: motion slower than about
#: 1 / this (the arm's own swing with a held mass, voluntary motion) is not instability.
SLOW_MOTION_WINDOW = 0.05
#: Band around the internal mode, as fractions of its frequency, for ``mode_excitation``.
MODE_BAND = (0.7, 1.4)

METRIC_NAMES = (
    "stability",
    "stable",
    "oscillation_amplitude",
    "oscillation_counts",
    "max_penetration",
    "min_energy",
    "min_energy_vs_reference",
    "active_energy",
    "pc_peak_force",
    "pc_impulse",
    "pc_force_rate",
    "mode_excitation",
    "pc_dissipated_energy",
    "transparency_error",
    "displayed_release_fraction",
)


def _window(time: np.ndarray, start: float, end: float) -> np.ndarray:
    mask = (time >= start) & (time < end)
    return mask


def fast_motion(x: np.ndarray, servo_dt: float) -> np.ndarray:
    """``x`` less its centred moving average over :data:`SLOW_MOTION_WINDOW` (an odd number of
    samples, centred exactly), over the samples where that average lies wholly inside ``x``
    (so ``len(x) - 2 * half-width`` samples: padding the ends would fold the end values into
    the fast part). A signal no longer than the average is returned less its mean."""
    half = max(0, round(SLOW_MOTION_WINDOW / (2.0 * servo_dt)))
    width = 2 * half + 1
    if x.size <= width:
        return x - math.fsum(x) / x.size if x.size else x
    return _centred_fast_part(np.ascontiguousarray(x, dtype=float), half)


@numba.njit(cache=True)
def _centred_fast_part(x: np.ndarray, half: int) -> np.ndarray:
    """``x[j] - mean(x[j - half .. j + half])`` for every ``j`` whose window lies in ``x``,
    each window's sum in index order over the differences from its centre (exact for the
    encoder's quantised positions, and zero for a still window). Not ``np.convolve``: its
    products go through BLAS, whose kernels, chosen per CPU, sum in their own orders."""
    width = 2 * half + 1
    out = np.empty(x.size - 2 * half)
    for j in range(out.size):
        centre = x[j + half]
        total = 0.0
        for i in range(width):
            total += x[j + i] - centre
        out[j] = -(total / width)
    return out


def stability_class(fast: np.ndarray, resolution: float, lost_contact: bool = False) -> str:
    """The stability class of a final window from the fast part of the encoder position.

    Args:
        fast: encoder position less its slow motion over the final window [m].
        resolution: the encoder quantum ``q`` [m]; for an ideal encoder (0) one micrometre
            stands in for it.
        lost_contact: the device left the wall while the hand was pushing into it (a
            bounce-off): unstable whatever the amplitude.

    Returns:
        ``"unstable"`` if it bounced off, oscillates over :data:`LIMIT_CYCLE_COUNTS` counts
        peak to peak, or grows (:data:`GROWTH_RATIO`) while above rest; ``"stable"`` if it
        spans at most :data:`REST_COUNTS` counts; ``"limit-cycle"`` between the two.
    """
    q = resolution if resolution > 0 else 1e-6
    if fast.size == 0 or not np.all(np.isfinite(fast)):
        return "unstable"
    counts = float(np.ptp(fast)) / q
    if lost_contact or counts > LIMIT_CYCLE_COUNTS:
        return "unstable"
    if counts <= REST_COUNTS:
        return "stable"
    third = max(1, fast.size // 3)
    early = float(np.sqrt(np.mean(fast[:third] ** 2)))
    late = float(np.sqrt(np.mean(fast[-third:] ** 2)))
    return "unstable" if late > GROWTH_RATIO * max(early, 0.25 * q) else "limit-cycle"


def _mode_excitation(out: dict[str, np.ndarray], scenario: Scenario, env: int,
                     mask: np.ndarray) -> float:
    """Mean elastic energy of the link deflection band-passed around the internal mode [J]."""
    if scenario.kinematic or scenario.device.num_masses < 2 or mask.sum() < 16:
        return 0.0
    deflection = out["plant"][mask, env, 0] - out["plant"][mask, env, 1]
    deflection = deflection - math.fsum(deflection) / deflection.size
    freq = internal_mode_frequency(scenario.device, scenario.hand)
    spectrum = np.fft.rfft(deflection)
    bins = np.fft.rfftfreq(deflection.size, scenario.timing.servo_dt)
    keep = (bins >= MODE_BAND[0] * freq) & (bins <= MODE_BAND[1] * freq)
    band = np.fft.irfft(np.where(keep, spectrum, 0.0), n=deflection.size)
    return float(0.5 * scenario.device.link_stiffnesses[0] * math.fsum(band * band) / band.size)


def episode_metrics(out: dict[str, np.ndarray], scenarios: Sequence[Scenario]) -> list[dict]:
    """Every metric of :data:`METRIC_NAMES` for each env of a rollout.

    Metrics:
        stability: the class of :func:`stability_class` (``"stable"``, ``"limit-cycle"``,
            ``"unstable"``) of the encoder position, less its :data:`SLOW_MOTION_WINDOW`
            moving average, over the last :data:`STABILITY_WINDOW` s of the intended contact
            (``Scenario.settle_end``); unstable too if any value went non-finite, or if the
            device lost the wall in that window while the hand's intention was inside it. For
            the kinematic probe (Fig. 7), where the motion is imposed, it is ``"stable"`` if
            the port stayed passive (final observed energy >= -1 mJ), else ``"unstable"``.
        stable: ``stability == "stable"``.
        oscillation_amplitude: half the peak-to-peak of that fast part [m] (``nan`` for the
            kinematic probe, whose motion is imposed).
        oscillation_counts: its peak-to-peak in encoder counts [-] (``nan`` without an
            encoder).
        max_penetration: deepest encoder position behind the wall surface ``x = 0`` [m].
        min_energy: min of ``E_obsv`` [J].
        min_energy_vs_reference: min of ``E_obsv - (S + D)`` [J] (model reference).
        active_energy: energy the port generated beyond the model reference, the sum of the
            rises of the deficit ``d = max(0, S + D - E_obsv)`` [J] (each burst of generation
            counts; dissipation in between does not cancel it). The reward's active-energy
            term is its per-step share.
        pc_peak_force: max of abs(delivered PC force) [N]
            (:func:`haptic_gym.sim.tick.delivered_pc_force`).
        pc_impulse: integral of abs(delivered PC force) dt [N s].
        pc_force_rate: max abs(change of delivered PC force) / dT [N/s].
        mode_excitation: mean elastic energy of the link deflection in :data:`MODE_BAND`
            around the internal mode, over the intended contact [J].
        pc_dissipated_energy: work the PC absorbed, ``sum f_PC(k) dx(k+1)`` [J].
        transparency_error: RMS over the episode of the applied force minus the VE's ideal
            force at the encoder position [N]: what the dissipator, the saturation and the delay
            take from what the VE means to display (a PC that cancels the wall, letting the hand
            sink in, scores badly; so does one that damps free motion).
        displayed_release_fraction: for a held mass, energy released into the hand over the
            lowering, divided by ``m g`` times the intended drop [-]; ``nan`` otherwise.
    """
    time = out["time"]
    results = []
    for env, scenario in enumerate(scenarios):
        dt = scenario.timing.servo_dt
        x = out["position"][:, env]
        energy = out["observed_energy"][:, env]
        max_force = np.inf if scenario.kinematic else scenario.device.max_force
        f_pc = delivered_pc_force(out["ve_force"][:, env], out["pc_force"][:, env], max_force)
        start, end = scenario.contact_window
        settle = end if scenario.settle_end is None else scenario.settle_end
        final = _window(time, settle - STABILITY_WINDOW, settle)
        finite = bool(np.all(np.isfinite(out["plant"][:, env])))
        resolution = 0.0 if scenario.kinematic else scenario.device.encoder_resolution
        # The slow motion is removed within the window: a centred average reaching past it
        # would fold the hand's withdrawal after the hold into the "fast" part.
        fast = fast_motion(x[final], dt) if final.any() and finite else np.array([np.inf])
        # The kinematic probe's motion is imposed: it has no oscillation of its own.
        # An episode cut short before the window has no amplitude (nan, as inf - inf would
        # give, without NumPy's warning).
        amplitude = (float("nan") if scenario.kinematic or not np.isfinite(fast).all()
                     else 0.5 * float(np.ptp(fast)))
        if scenario.kinematic:
            stability = "stable" if finite and float(energy[-1]) >= -1e-3 else "unstable"
        else:
            pushing = out["intent"][final, env] < 0.0 if _is_wall(scenario) else None
            lost = bool(pushing is not None and np.any(
                pushing & ~out["in_contact"][final, env].astype(bool)))
            stability = stability_class(fast, resolution, lost) if finite else "unstable"
        ve_force = out["ve_force"][:, env]
        applied = out["applied_force"][:, env]
        release = float("nan")
        if isinstance(scenario.ve, HeldMass):
            intent = out["intent"][:, env]
            # An episode cut short (unstable) may end before the window: clamp both ends.
            i0, i1 = np.minimum(np.searchsorted(time, [start, end]), time.size - 1)
            drop = intent[i0] - intent[i1]
            intended = float(np.asarray(scenario.ve.mass) * GRAVITY * drop)
            release = float((energy[i0] - energy[i1]) / intended) if intended > 0 else float("nan")
        dx_next = out["displacement"][1:, env]
        results.append({
            "stability": stability,
            "stable": stability == "stable",
            "oscillation_amplitude": amplitude,
            "oscillation_counts": (2.0 * amplitude / resolution if resolution > 0
                                   else float("nan")),
            "max_penetration": float(max(0.0, -x.min())) if not isinstance(scenario.ve, HeldMass)
            else 0.0,
            "min_energy": float(energy.min()),
            "min_energy_vs_reference": float(np.min(energy - out["model_reference"][:, env])),
            "active_energy": float(np.sum(np.maximum(0.0, np.diff(
                np.maximum(0.0, out["model_reference"][:, env] - energy))))),
            "pc_peak_force": float(np.abs(f_pc).max()),
            "pc_impulse": float(np.abs(f_pc).sum() * dt),
            "pc_force_rate": float(np.abs(np.diff(f_pc)).max() / dt) if f_pc.size > 1 else 0.0,
            "mode_excitation": _mode_excitation(out, scenario, env, _window(time, start, end)),
            "pc_dissipated_energy": float(np.sum(f_pc[:-1] * dx_next)),
            "transparency_error": float(np.sqrt(np.mean((applied - ve_force) ** 2))),
            "displayed_release_fraction": release,
        })
    return results


def _is_wall(scenario: Scenario) -> bool:
    """Whether the scenario is a contact with a wall at ``x = 0`` that the hand pushes into."""
    return isinstance(scenario.ve, (SpringDamperWall, DampedFieldWall, HuntCrossleyWall))


def energy_after_bounces(out: dict[str, np.ndarray], env: int = 0) -> np.ndarray:
    """``E_obsv`` at the end of each contact ("bounce") of a probe with the wall [J] (Fig. 7).

    A bounce ends at a sample where the VE leaves contact.
    """
    contact = out["in_contact"][:, env].astype(bool)
    ends = np.nonzero(contact[:-1] & ~contact[1:])[0] + 1
    return out["observed_energy"][ends, env]


#: The metrics the tables show, ``(record key, label, scale)`` (the JSON records have all of
#: them): the baseline table's columns, and the score card's physical metrics.
TABLE_METRICS = (
    ("oscillation_amplitude", "osc. amp. [mm]", 1e3),
    ("oscillation_counts", "osc. p-p [counts]", 1.0),
    ("max_penetration", "max pen. [mm]", 1e3),
    ("min_energy", "min E_obsv [mJ]", 1e3),
    ("pc_peak_force", "PC peak [N]", 1.0),
    ("pc_impulse", "PC impulse [N s]", 1.0),
    ("mode_excitation", "mode exc. [uJ]", 1e6),
    ("transparency_error", "transp. err. [N]", 1.0),
    ("displayed_release_fraction", "release shown [-]", 1.0),
)
