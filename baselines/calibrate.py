"""Identify the PHANToM preset from the paper's observations without a PC and with the zero PC.

    python -m baselines.calibrate [--json FILE] [--seeds N] [--popsize P] [--maxiter G]
    python -m baselines.calibrate --continuous-delay --json baselines/results/calibration_delay.json
    python -m baselines.calibrate --delay-profile --json baselines/results/calibration_profile.json
    python -m baselines.calibrate --predictions --json baselines/results/claims_by_delay.json

The free parameters, each within a stated physical bound (:data:`BOUNDS`), are the tip mass and
its actuator / gripper split, the cable-link stiffness and damping, the actuator's physical
damping, its Coulomb backdrive friction, and the computation delay (0 or 1 sample, searched
separately; with ``--continuous-delay`` a seventh parameter of the search instead, ``tau`` in
:data:`DELAY_BOUNDS`, any fraction of a sample). The targets are the paper's observations of
the two controllers that need no reference energy, on randomised hands of calibration seeds
disjoint from the evaluation seeds (:data:`CALIBRATION_SEEDS`):

- Fig. 2: without a PC, contact with the K = 5000 N/m wall is unstable (and the PO goes
  negative): claim C1's test, the fraction of seeds where it fails;
- Fig. 3: with the zero-threshold PC the contact is not unstable at the end of the hold, the
  fraction where it is;
- Fig. 3 (poor transient): with the zero PC the contact vibrates in the first half second, the
  fraction where it does not (the first 0.5 s after the impact's first 0.05 s, judged by the
  stability class);
- Fig. 4: an internal mode near 200 Hz in contact, with the operator holding the stylus:
  ``((f_mode(nominal hand) - 200 Hz) / 20 Hz)^2``, capped at 1;
- Fig. 6: the zero PC's output is impulsive (peak delivered PC force at least half the actuator
  limit), the fraction where it is not.

The objective is their sum (0 is every target met on every seed), minimised by SciPy's
differential evolution, one candidate population a batch of rollouts. The model-reference,
model-free and resetting claims (Figs. 9-12: C3, C4, C6) take no part: they are evaluated on
the result afterwards, as predictions (``python -m baselines.benchmark``). ``--predictions``
evaluates every claim on the evaluation seeds at each of the identifications (delay 0, the
delay searched as a parameter, and the preset's one sample), both devices and both observer
ports, with nothing tuned: how much of what the claims show rides on the delay chosen.

Writes a JSON record (parameters found, bounds, objective terms, the calibration fractions,
search settings); ``baselines/results/calibration.json`` is the one the ``PHANTOM`` preset in
:mod:`haptic_gym.sim.params` is taken from (a test checks that they agree).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import scipy.optimize

from baselines.evaluate import write_json
from baselines.reporting import replace_block
from haptic_gym.sim.params import NOMINAL_HAND, PHANTOM, DeviceParams
from haptic_gym.sim.plant import internal_mode_frequency
from haptic_gym.tasks.contact.claims import randomized_batch, settled
from haptic_gym.tasks.contact.metrics import episode_metrics, fast_motion, stability_class
from haptic_gym.tasks.contact.rollout import rollout
from haptic_gym.tasks.contact.scenarios import Scenario

#: Calibration seeds: disjoint from the evaluation seeds 0..19 of every table.
CALIBRATION_SEEDS = tuple(range(1000, 1012))

#: Search bounds, each physical: (low, high, unit, why).
BOUNDS: dict[str, tuple[float, float, str, str]] = {
    "tip_mass": (0.045, 0.075, "kg", "apparent tip mass; the datasheet gives under 75 g"),
    "actuator_fraction": (0.1, 0.7, "-", "share of the tip mass on the actuator side "
                                         "(motor inertia, capstan) of the cable link"),
    "log10_link_stiffness": (3.5, 5.5, "log10 N/m", "cable / linkage stiffness, 3 kN/m-300 kN/m"),
    "log10_link_damping": (-1.5, 0.7, "log10 N s/m", "cable / linkage damping, 0.03-5 N s/m"),
    "actuator_damping": (0.0, 0.3, "N s/m", "motor viscous damping and amplifier back-EMF"),
    "coulomb_friction": (0.02, 0.08, "N", "backdrive friction around the datasheet's 0.04 N"),
}
#: Bounds of a continuous computation delay [samples], and why. The paper's loop runs on
#: RT-Linux at 2 kHz: the encoder is read, the force computed and written to the DAC within
#: the period (at most one sample), and the current amplifier adds its own lag, taken here as
#: up to half a period (a bandwidth of about 1 kHz, a bound rather than a measurement).
DELAY_BOUNDS = (0.0, 1.5, "samples", "computation within the 0.5 ms period (RT-Linux at 2 kHz) "
                                     "plus up to half a period of amplifier lag")
#: The paper's internal mode [Hz] (Fig. 4) and the width of its target [Hz].
MODE_TARGET, MODE_WIDTH = 200.0, 20.0
#: Objective terms, in the order they are summed.
TERMS = ("fig2_no_pc_unstable", "fig3_zero_pc_settles", "fig3_zero_pc_poor_transient",
         "fig4_mode_near_200_hz", "fig6_zero_pc_impulsive")
#: The transient window of Fig. 3 [s]: after the first 0.05 s of contact, 0.5 s long.
TRANSIENT = (0.05, 0.55)


def device_from(vector: Sequence[float]) -> DeviceParams:
    """The device of one parameter vector (in :data:`BOUNDS` order)."""
    tip, fraction, log_k, log_b, damping, friction = (float(v) for v in vector)
    return dataclasses.replace(
        PHANTOM, masses=(tip * fraction, tip * (1.0 - fraction)),
        link_stiffnesses=(10.0**log_k,), link_dampings=(10.0**log_b,),
        ground_dampings=(damping, PHANTOM.ground_dampings[1]), coulomb_friction=friction)


def _transient_vibrates(out: dict, env: int, scenario: Scenario) -> bool:
    contact = out["in_contact"][:, env].astype(bool)
    if not contact.any():
        return False
    dt = scenario.timing.servo_dt
    first = int(np.argmax(contact))
    window = slice(first + round(TRANSIENT[0] / dt), first + round(TRANSIENT[1] / dt))
    fast = fast_motion(out["position"][window, env], dt)
    return stability_class(fast, scenario.device.encoder_resolution) == "unstable"


def evaluate_devices(devices: Sequence[DeviceParams], delay_steps: float | Sequence[float],
                     seeds: Sequence[int] = CALIBRATION_SEEDS) -> list[dict[str, float]]:
    """The objective terms and the calibration fractions of each device, over ``seeds``, at a
    delay of ``delay_steps`` samples (one for all, or one per device; any fraction).

    The devices of one delay and their seeds run as one batch per controller (``none``,
    ``zero``): a batch shares its timing.
    """
    delays = ([float(delay_steps)] * len(devices) if np.ndim(delay_steps) == 0
              else [float(d) for d in delay_steps])
    results: list[dict[str, float]] = [{}] * len(devices)
    for delay in dict.fromkeys(delays):
        mine = [d for d in range(len(devices)) if delays[d] == delay]
        for d, result in zip(mine, _evaluate_batch([devices[d] for d in mine], delay, seeds),
                             strict=True):
            results[d] = result
    return results


def _evaluate_batch(devices: Sequence[DeviceParams], delay: float,
                    seeds: Sequence[int]) -> list[dict[str, float]]:
    batch, owner = [], []
    for d, device in enumerate(devices):
        for scenario in randomized_batch("wall-contact", seeds, device, delay):
            batch.append(scenario)
            owner.append(d)
    out_none, out_zero = rollout(batch, "none"), rollout(batch, "zero")
    m_none, m_zero = episode_metrics(out_none, batch), episode_metrics(out_zero, batch)
    owner_array = np.array(owner)
    results = []
    for d, device in enumerate(devices):
        rows = np.nonzero(owner_array == d)[0]
        fig2 = np.mean([not settled(m_none[i]) and m_none[i]["min_energy"] < 0 for i in rows])
        fig3 = np.mean([settled(m_zero[i]) for i in rows])
        fig3t = np.mean([_transient_vibrates(out_zero, i, batch[i]) for i in rows])
        fig6 = np.mean([m_zero[i]["pc_peak_force"] >= 0.5 * batch[i].device.max_force
                        for i in rows])
        mode = internal_mode_frequency(device, NOMINAL_HAND)
        mode_term = min(1.0, ((mode - MODE_TARGET) / MODE_WIDTH) ** 2)
        terms = dict(zip(TERMS, (1.0 - fig2, 1.0 - fig3, 1.0 - fig3t, mode_term, 1.0 - fig6),
                         strict=True))
        results.append({**{k: float(v) for k, v in terms.items()},
                        "objective": float(sum(terms.values())),
                        "fraction_fig2": float(fig2), "fraction_fig3_end": float(fig3),
                        "fraction_fig3_transient": float(fig3t), "fraction_fig6": float(fig6),
                        "mode_frequency_hz": float(mode)})
    return results


def calibrate(delay_steps: int, popsize: int, maxiter: int, seed: int,
              seeds: Sequence[int] = CALIBRATION_SEEDS, log: bool = True) -> dict:
    """Differential evolution over :data:`BOUNDS` at one delay; the best vector and its
    terms."""
    bounds = [(low, high) for low, high, _, _ in BOUNDS.values()]
    history: list[float] = []

    def objective(population: np.ndarray) -> np.ndarray:  # (params, candidates)
        devices = [device_from(population[:, j]) for j in range(population.shape[1])]
        values = np.array([r["objective"] for r in evaluate_devices(devices, delay_steps,
                                                                    seeds)])
        history.append(float(values.min()))
        if log:
            print(f"  delay {delay_steps}: batch of {len(devices)}, best so far "
                  f"{min(history):.3f}", flush=True)
        return values

    start = time.time()
    result = scipy.optimize.differential_evolution(
        objective, bounds, popsize=popsize, maxiter=maxiter, seed=seed, polish=False,
        vectorized=True, updating="deferred", tol=0.0, init="sobol")
    best = evaluate_devices([device_from(result.x)], delay_steps, seeds)[0]
    return {"delay_steps": delay_steps, "vector": [float(v) for v in result.x], **best,
            "evaluations": int(result.nfev), "seconds": round(time.time() - start, 1),
            "best_by_generation": history}


def calibrate_continuous(popsize: int, maxiter: int, seed: int,
                         seeds: Sequence[int] = CALIBRATION_SEEDS, log: bool = True) -> dict:
    """Differential evolution over :data:`BOUNDS` and the delay in :data:`DELAY_BOUNDS`
    together; the best vector (the delay last, in samples) and its terms."""
    bounds = [(low, high) for low, high, _, _ in BOUNDS.values()]
    bounds.append(DELAY_BOUNDS[:2])
    history: list[float] = []

    def objective(population: np.ndarray) -> np.ndarray:  # (params, candidates)
        devices = [device_from(population[:-1, j]) for j in range(population.shape[1])]
        values = np.array([r["objective"] for r in evaluate_devices(
            devices, population[-1], seeds)])
        history.append(float(values.min()))
        if log:
            print(f"  continuous delay: batch of {len(devices)}, best so far "
                  f"{min(history):.3f}", flush=True)
        return values

    start = time.time()
    result = scipy.optimize.differential_evolution(
        objective, bounds, popsize=popsize, maxiter=maxiter, seed=seed, polish=False,
        vectorized=True, updating="deferred", tol=0.0, init="sobol")
    delay = float(result.x[-1])
    best = evaluate_devices([device_from(result.x[:-1])], delay, seeds)[0]
    return {"delay_samples": delay, "vector": [float(v) for v in result.x], **best,
            "evaluations": int(result.nfev), "seconds": round(time.time() - start, 1),
            "best_by_generation": history}


def _write_record(args: argparse.Namespace, record: dict, text: str, block: str) -> int:
    """A record of its own to ``--json``, its table printed and, with ``--readme``, into
    ``block``."""
    write_json(args.json, record, digits=None)  # identified parameters: every digit
    print(text)
    if args.readme is not None:
        replace_block(args.readme, block, text)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.calibrate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, default=Path("baselines/results/calibration.json"))
    parser.add_argument("--popsize", type=int, default=10,
                        help="differential evolution population per parameter")
    parser.add_argument("--maxiter", type=int, default=20, help="generations")
    parser.add_argument("--seed", type=int, default=0, help="seed of the search")
    parser.add_argument("--delays", type=int, nargs="+", default=[0, 1],
                        help="computation delays to search [samples]")
    parser.add_argument("--readme", type=Path,
                        help="with --continuous-delay, rewrite the README's calibration-delay "
                             "block")
    parser.add_argument("--delay-profile", action="store_true",
                        help="the objective of the whole-sample searches' devices over the "
                             "delay in eighths of a sample (write it with --json elsewhere; "
                             "--readme: the calibration-profile block)")
    parser.add_argument("--predictions", action="store_true",
                        help="evaluate C1-C7 at each identification (the records of the "
                             "whole-sample and continuous-delay searches), both devices and "
                             "ports (write it with --json elsewhere; --readme: the "
                             "calibration-predictions block)")
    parser.add_argument("--prediction-seeds", type=int, default=20,
                        help="evaluation seeds of --predictions (0 .. N-1, the benchmark's)")
    parser.add_argument("--continuous-delay", action="store_true",
                        help="search the delay as a seventh parameter in DELAY_BOUNDS (write "
                             "it with --json elsewhere than the preset's record)")
    args = parser.parse_args(argv)
    if args.popsize < 1 or args.maxiter < 1 or any(d < 0 for d in args.delays):
        print("error: --popsize and --maxiter must be >= 1, --delays >= 0", file=sys.stderr)
        return 2
    if (args.continuous_delay or args.delay_profile or args.predictions) and \
            args.json.resolve() == Path("baselines/results/calibration.json").resolve():
        print("error: --continuous-delay, --delay-profile and --predictions write records of "
              "their own: give --json another file (the preset is read from "
              "baselines/results/calibration.json)", file=sys.stderr)
        return 2
    if args.predictions:
        if args.prediction_seeds < 1:
            print("error: --prediction-seeds must be >= 1", file=sys.stderr)
            return 2
        record = identification_predictions(
            Path("baselines/results/calibration.json"),
            Path("baselines/results/calibration_delay.json"), range(args.prediction_seeds))
        return _write_record(args, record, predictions_summary(record), "calibration-predictions")
    if args.continuous_delay:
        return _write_continuous(args)
    if args.delay_profile:
        profile = delay_profile(Path("baselines/results/calibration.json"))
        return _write_record(args, profile, profile_summary(profile), "calibration-profile")
    runs = [calibrate(d, args.popsize, args.maxiter, args.seed) for d in args.delays]
    best = min(runs, key=lambda r: r["objective"])
    device = device_from(best["vector"])
    record = {
        "targets": TERMS,
        "calibration_seeds": list(CALIBRATION_SEEDS),
        "bounds": {k: {"low": lo, "high": hi, "unit": unit, "why": why}
                   for k, (lo, hi, unit, why) in BOUNDS.items()},
        "search": {"method": "scipy.optimize.differential_evolution", "popsize": args.popsize,
                   "maxiter": args.maxiter, "seed": args.seed, "init": "sobol"},
        "runs": runs,
        "chosen": {"delay_steps": best["delay_steps"],
                   "masses": list(device.masses),
                   "link_stiffnesses": list(device.link_stiffnesses),
                   "link_dampings": list(device.link_dampings),
                   "ground_dampings": list(device.ground_dampings),
                   "coulomb_friction": device.coulomb_friction,
                   "objective": best["objective"],
                   **{k: best[k] for k in best if k.startswith("fraction_") or k in TERMS},
                   "mode_frequency_hz": best["mode_frequency_hz"]},
    }
    write_json(args.json, record, digits=None)  # identified parameters: every digit
    for run in runs:
        print(f"delay {run['delay_steps']}: objective {run['objective']:.3f} "
              + ", ".join(f"{k} {run[k]:.2f}" for k in TERMS))
    print(f"chosen: delay {best['delay_steps']}, {device}")
    print(args.json)
    return 0


#: The delays of the objective's profile [samples]: an eighth of a sample apart over the bounds.
PROFILE_DELAYS = tuple(np.round(np.arange(0.0, DELAY_BOUNDS[1] + 1e-9, 0.125), 3))


def delay_profile(json_path: Path) -> dict:
    """The objective of each whole-sample search's device (``calibration.json``'s runs: the
    preset's at delay 1, the other at delay 0) over :data:`PROFILE_DELAYS`, every other
    parameter held: how the targets depend on the delay alone."""
    import json

    record = json.loads(json_path.read_text())
    out = {"delays": list(PROFILE_DELAYS), "devices": {}}
    for run in record["runs"]:
        device = device_from(run["vector"])
        results = evaluate_devices([device] * len(PROFILE_DELAYS), list(PROFILE_DELAYS))
        out["devices"][f"identified at delay {run['delay_steps']}"] = {
            "objective": [r["objective"] for r in results],
            **{term: [r[term] for r in results] for term in TERMS}}
    return out


def profile_summary(profile: dict) -> str:
    """The profile as a Markdown table (a row per device, a column per delay)."""
    delays = profile["delays"]
    lines = ["| device (objective) | " + " | ".join(f"{d:g}" for d in delays) + " |",
             "|---|" + "---|" * len(delays)]
    for name, row in profile["devices"].items():
        best = delays[int(np.argmin(row["objective"]))]
        lines.append(f"| {name} (best at {best:g}) | "
                     + " | ".join(f"{v:.2f}" for v in row["objective"]) + " |")
    return "\n".join(lines)


#: The claims in the order of the predictions table: the calibration's targets, the
#: predictions, the device-free probe.
CLAIM_ORDER = ("C1", "C2", "C3", "C4", "C6", "C7", "C5")


def identifications(whole_record: Path, continuous_record: Path
                    ) -> list[tuple[str, DeviceParams, float, float]]:
    """``(name, device, delay [samples], objective)`` of each identification: the whole-sample
    searches' runs (``calibration.json``; the preset is the one at delay 1) and the search with
    the delay a parameter (``calibration_delay.json``)."""
    import json

    whole = json.loads(whole_record.read_text())
    continuous = json.loads(continuous_record.read_text())["run"]
    found = [(f"identified at delay {run['delay_steps']}", device_from(run["vector"]),
              float(run["delay_steps"]), float(run["objective"])) for run in whole["runs"]]
    found.append(("identified with the delay free",
                  device_from(continuous["vector"][:-1]), float(continuous["delay_samples"]),
                  float(continuous["objective"])))
    return sorted(found, key=lambda item: item[2])


def identification_predictions(whole_record: Path, continuous_record: Path,
                               seeds: Sequence[int]) -> dict:
    """C1-C7 on ``seeds`` at each identification (:func:`identifications`), on its flexible
    device and that device's rigid counterpart, the observer at the network's port and at the
    delivered force: nothing tuned, the fractions of seeds on which each claim holds."""
    from haptic_gym.sim.params import rigid_counterpart
    from haptic_gym.tasks.contact.claims import check_claims

    rows = []
    for name, device, delay, objective in identifications(whole_record, continuous_record):
        for device_name, chosen in (("flexible", device), ("rigid", rigid_counterpart(device))):
            for observer in ("commanded", "delivered"):
                claims = check_claims(seeds, chosen, observer, delay_samples=delay)
                rows.append({"identification": name, "delay_samples": delay,
                             "objective": objective, "device": device_name,
                             "observer": observer,
                             "claims": {k: float(v.mean()) for k, v in claims.items()}})
    return {"seeds": list(seeds), "claim_order": list(CLAIM_ORDER), "rows": rows}


def predictions_summary(record: dict) -> str:
    """The predictions record as a Markdown table: a row per identification, device and port;
    the calibration's claims, the predictions and the device-free claim in column groups."""
    from baselines.evaluate import CLAIM_ROLES

    short = {"calibration": "cal.", "prediction": "pred.", "device-free": "free"}
    order = record["claim_order"]
    head = [f"{c} ({short[CLAIM_ROLES[c].split(' ')[0]]})" for c in order]
    lines = [f"Fractions of {len(record['seeds'])} evaluation seeds on which each claim holds "
             "(cal.: a target of the identifications; pred.: a prediction; free: "
             "device-free):",
             "", "| identification (objective) | delay [samples] | device, port | "
             + " | ".join(head) + " |", "|---|---|---|" + "---|" * len(order)]
    for row in record["rows"]:
        cells = [f"{row['claims'][c]:.2f}" for c in order]
        lines.append(f"| {row['identification']} ({row['objective']:.3f}) | "
                     f"{row['delay_samples']:.3f} | {row['device']}, {row['observer']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def _write_continuous(args: argparse.Namespace) -> int:
    """The continuous-delay search's record, beside the preset's whole-sample one."""
    run = calibrate_continuous(args.popsize, args.maxiter, args.seed)
    device = device_from(run["vector"][:-1])
    record = {
        "targets": TERMS, "calibration_seeds": list(CALIBRATION_SEEDS),
        "bounds": {**{k: {"low": lo, "high": hi, "unit": unit, "why": why}
                      for k, (lo, hi, unit, why) in BOUNDS.items()},
                   "delay": dict(zip(("low", "high", "unit", "why"), DELAY_BOUNDS,
                                     strict=True))},
        "search": {"method": "scipy.optimize.differential_evolution", "popsize": args.popsize,
                   "maxiter": args.maxiter, "seed": args.seed, "init": "sobol"},
        "run": run,
        "found": {"delay_samples": run["delay_samples"], "masses": list(device.masses),
                  "link_stiffnesses": list(device.link_stiffnesses),
                  "link_dampings": list(device.link_dampings),
                  "ground_dampings": list(device.ground_dampings),
                  "coulomb_friction": device.coulomb_friction, "objective": run["objective"],
                  **{k: run[k] for k in run if k.startswith("fraction_") or k in TERMS},
                  "mode_frequency_hz": run["mode_frequency_hz"]},
    }
    write_json(args.json, record, digits=None)  # identified parameters: every digit
    text = continuous_summary(record)
    print(text)
    if args.readme is not None:
        replace_block(args.readme, "calibration-delay", text)
    print(args.json)
    return 0


def continuous_summary(record: dict) -> str:
    """The continuous-delay search's result beside the preset's whole-sample record, for the
    README (``calibration-delay`` block)."""
    found, bounds = record["found"], record["bounds"]["delay"]
    preset = {}
    preset_path = Path(__file__).resolve().parent / "results" / "calibration.json"
    if preset_path.is_file():
        import json

        preset = {r["delay_steps"]: r["objective"]
                  for r in json.loads(preset_path.read_text())["runs"]}
    whole = "; ".join(f"delay {d}: {o:.3f}" for d, o in sorted(preset.items()))
    terms = ", ".join(f"{k} {found[k]:.2f}" for k in TERMS)
    return (f"Continuous-delay search (`python -m baselines.calibrate --continuous-delay --json "
            f"baselines/results/calibration_delay.json --readme README.md`; same targets, "
            f"seeds and search settings, the delay a seventh parameter in "
            f"[{bounds['low']:g}, {bounds['high']:g}] {bounds['unit']}): "
            f"**tau = {found['delay_samples']:.3f} samples**, objective "
            f"{found['objective']:.3f} (the whole-sample searches: {whole}); {terms}; actuator "
            f"side {found['masses'][0] * 1e3:.1f} g, gripper side {found['masses'][1] * 1e3:.1f} "
            f"g, link {found['link_stiffnesses'][0] / 1e3:.1f} kN/m and "
            f"{found['link_dampings'][0]:.2f} N s/m, actuator damping "
            f"{found['ground_dampings'][0]:.3f} N s/m, friction {found['coulomb_friction']:.3f} "
            f"N, mode {found['mode_frequency_hz']:.1f} Hz.")


if __name__ == "__main__":
    sys.exit(main())
