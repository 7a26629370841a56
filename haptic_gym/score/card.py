"""The score card: its schema, its markdown, writing and loading it, comparing cards and the
leaderboard."""

from __future__ import annotations

import json
import os
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from haptic_gym.evaluation.statistics import METRICS
from haptic_gym.score.protocol import CARD_FORMAT
from haptic_gym.tasks.contact.metrics import STABILITY_CLASSES

#: What a card keeps of each episode's record.
EPISODE_KEYS = ("seed", "return", "steps", "stability",
                *(key for key, _, _ in METRICS if key != "return"))


def plain_value(value: Any) -> Any:
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    return float(value)


# ---------------------------------------------------------------------------- cards
_TRIPLE = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
#: The JSON Schema of a card (``validate_card``).
CARD_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "required": ["format", "protocol", "package_version", "episodes_fingerprint", "controller",
                 "scenarios", "normalized_score", "episodes"],
    "properties": {
        "format": {"const": CARD_FORMAT},
        "protocol": {"type": "object", "required": ["name", "env_ids", "episodes", "split"]},
        "package_version": {"type": "string"},
        "episodes_fingerprint": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "controller": {"type": "object", "required": ["name", "kind", "source", "env_kwargs"],
                       "properties": {"name": {"type": "string"}, "kind": {"type": "string"},
                                      "source": {"type": "string"},
                                      "env_kwargs": {"type": "object"}}},
        "normalized_score": _TRIPLE,
        "scenarios": {"type": "object", "additionalProperties": {
            "type": "object",
            "required": ["episodes", "seeds", "normalized_score", "mean_return", "iqm",
                         "classes", "references"],
            "properties": {
                "episodes": {"type": "integer", "minimum": 1},
                "seeds": {"type": "array", "items": {"type": "integer"}},
                "normalized_score": _TRIPLE, "mean_return": _TRIPLE,
                "iqm": {"type": "object", "required": [k for k, _, _ in METRICS],
                        "additionalProperties": _TRIPLE},
                "classes": {"type": "object", "required": list(STABILITY_CLASSES),
                            "additionalProperties": _TRIPLE},
                "references": {"type": "object", "additionalProperties": {"type": "number"}},
                "references_iqm": {"type": "object",
                                   "additionalProperties": {"type": "number"}},
                "headroom_closed": _TRIPLE,
            }}},
        "headroom_closed": _TRIPLE,
        "episodes": {"type": "array", "items": {
            "type": "object", "required": ["env_id", *EPISODE_KEYS],
            "properties": {"stability": {"enum": list(STABILITY_CLASSES)}}}},
    },
}


def validate_card(card: dict[str, Any]) -> None:
    """Check ``card`` against :data:`CARD_SCHEMA`.

    Raises:
        ValueError: naming the first field that does not conform.
    """
    try:
        import jsonschema
    except ImportError as exc:
        raise ImportError("validating a card needs jsonschema: pip install "
                          "'haptic-gym[report]'") from exc
    try:
        jsonschema.validate(card, CARD_SCHEMA)
    except jsonschema.ValidationError as exc:
        where = "/".join(str(p) for p in exc.absolute_path) or "(the card)"
        raise ValueError(f"not a valid score card at {where}: {exc.message}") from None


def _fmt(value: Sequence[float], digits: str = ".1f") -> str:
    point, low, high = value
    return f"{point:{digits}} [{low:{digits}}, {high:{digits}}]"


def markdown_card(card: dict[str, Any]) -> str:
    """The card as Markdown: the overall score, then a row per scenario."""
    controller, protocol = card["controller"], card["protocol"]
    kwargs = ", ".join(f"{k}={v!r}" for k, v in sorted(controller["env_kwargs"].items()))
    lines = [f"# Score card: `{controller['name']}` (protocol {protocol['name']})", "",
             f"- controller: {controller['kind']} `{controller['source']}`"
             + (f", env options {kwargs}" if kwargs else ""),
             f"- haptic-gym {card['package_version']}; episodes fingerprint "
             f"`{card['episodes_fingerprint'][:16]}`",
             f"- **normalised score {_fmt(card['normalized_score'])}** (0: "
             f"`{protocol['lower_reference']}`, 100: `{protocol['upper_reference']}`; "
             + ("IQM of the scenarios' IQM scores, the ids beside the aggregate left out"
                if "optimality_gap" in card else "mean over scenarios") + ", 95% CI)"]
    if "optimality_gap" in card:
        lines += [f"- optimality gap {_fmt(card['optimality_gap'], '.2f')} (mean of "
                  f"max(0, 100 - score)); probability of improvement over "
                  f"`{protocol['upper_reference']}` "
                  f"{_fmt(card['probability_of_improvement'], '.3f')} (episodes paired by "
                  f"seed)",
                  f"- one episode set to the worst return the bound allows moves the score by "
                  f"at most {card['single_episode_influence']:.3g} points"]
    headroom = "headroom_closed" in card
    if headroom:
        lines.append(f"- **headroom closed {_fmt([100 * v for v in card['headroom_closed']])}%** "
                     f"(0: `{protocol['upper_reference']}`, 100: the hindsight planner's "
                     f"ceiling; mean over the scenarios with headroom, 95% CI)")
    lines += ["", "| scenario | episodes | normalised [95% CI] | mean return [95% CI] | "
              "IQM return [95% CI] | " + " / ".join(STABILITY_CLASSES) + " | active E [mJ] "
              "(IQM) | PC impulse [N s] (IQM) | "
              + ("headroom closed [%] | " if headroom else "")
              + "references (mean return" + ("; IQM" if headroom else "") + ") |",
              "|---|---|---|---|---|---|---|---|---|" + ("---|" if headroom else "")]
    for env_id, entry in card["scenarios"].items():
        classes = " / ".join(f"{entry['classes'][c][0]:.2f}" for c in STABILITY_CLASSES)
        iqm = entry.get("references_iqm", {})
        refs = "; ".join(f"{k} {v:.4g}" + (f" ({iqm[k]:.4g})" if k in iqm else "")
                         for k, v in entry["references"].items())
        closed = ""
        if headroom:
            closed = (f"{_fmt([100 * v for v in entry['headroom_closed']])} | "
                      if "headroom_closed" in entry else "none to close | ")
        lines.append(f"| {env_id} | {entry['episodes']} | {_fmt(entry['normalized_score'])} | "
                     f"{_fmt(entry['mean_return'], '.4g')} | "
                     f"{_fmt(entry['iqm']['return'], '.4g')} | {classes} | "
                     f"{entry['iqm']['active_energy'][0] * 1e3:.3g} | "
                     f"{entry['iqm']['pc_impulse'][0]:.3g} | {closed}{refs} |")
    return "\n".join(lines) + "\n"


def _atomic_write(path: Path, text: str) -> None:
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(handle, "w") as stream:
        stream.write(text)
    os.replace(temporary, path)


#: Significant digits of a written card's floats: what the computation holds from one machine
#: to another (another CPU changes the last one or two of a float's 17), so that the same card
#: scored on another machine is the same file.
CARD_DIGITS = 12


def portable(value: Any) -> Any:
    """``value`` with every float rounded to :data:`CARD_DIGITS` significant digits."""
    if isinstance(value, float):
        return float(f"{value:.{CARD_DIGITS}g}") if np.isfinite(value) else value
    if isinstance(value, dict):
        return {k: portable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [portable(v) for v in value]
    return value


def write_card(card: dict[str, Any], folder: Path) -> None:
    """Write ``card.json`` (floats to :data:`CARD_DIGITS` significant digits) and ``card.md``
    into ``folder`` (each replaced whole: a reader sees the old file or the new one, never half
    of one)."""
    validate_card(card)
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write(folder / "card.json",
                  json.dumps(portable(card), indent=1, sort_keys=True) + "\n")
    _atomic_write(folder / "card.md", markdown_card(card))


def load_card(path: Path) -> dict[str, Any]:
    """A card from ``card.json`` (or the folder holding it), validated.

    Raises:
        ValueError: on a missing file, invalid JSON or a card that does not conform.
    """
    path = Path(path)
    path = path / "card.json" if path.is_dir() else path
    if not path.is_file():
        raise ValueError(f"no score card at {path}")
    try:
        card = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not JSON: {exc}") from exc
    validate_card(card)
    return card


def compare(cards: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The cards ranked by normalised score (highest first), after checking they are
    comparable: one protocol, one package version, one episodes fingerprint.

    Raises:
        ValueError: when two cards differ in any of the three (saying which), or on an
            invalid card.
    """
    if not cards:
        raise ValueError("nothing to compare")
    for card in cards:
        validate_card(card)
    first = cards[0]
    for card in cards[1:]:
        for key, what in (("protocol", "protocols"), ("package_version", "package versions"),
                          ("episodes_fingerprint", "episodes")):
            if card[key] != first[key]:
                raise ValueError(f"cards `{first['controller']['name']}` and "
                                 f"`{card['controller']['name']}` are not comparable: their "
                                 f"{what} differ")
    return sorted(cards, key=lambda c: (-c["normalized_score"][0], c["controller"]["name"]))


def leaderboard(cards: Sequence[dict[str, Any]], top: int | None = None) -> str:
    """The ranked list of comparable cards as Markdown (:func:`compare`); with ``top``, its
    first ``top`` lines and a count of the rest."""
    if top is not None and (isinstance(top, bool) or not isinstance(top, int) or top < 1):
        raise ValueError(f"top must be a positive integer, got {top!r}")
    ranked = compare(cards)
    protocol = ranked[0]["protocol"]
    env_ids = protocol["env_ids"]
    short = [env_id.split("/")[-1].removesuffix("-v0") for env_id in env_ids]
    lines = [f"Protocol {protocol['name']}, haptic-gym {ranked[0]['package_version']}; "
             f"normalised score, 0 = `{protocol['lower_reference']}`, 100 = "
             f"`{protocol['upper_reference']}` (mean return per scenario; overall the mean over "
             f"scenarios, 95% CI); episodes fingerprint "
             f"`{ranked[0]['episodes_fingerprint'][:16]}`.", "",
             "| rank | controller | kind | score [95% CI] | "
             + ("headroom closed [%] [95% CI] | " if "headroom_closed" in ranked[0] else "")
             + " | ".join(short) + " |",
             "|---|---|---|---|" + ("---|" if "headroom_closed" in ranked[0] else "")
             + "---|" * len(short)]
    for rank, card in enumerate(ranked[:top], 1):
        cells = [f"{card['scenarios'][e]['normalized_score'][0]:.1f}" for e in env_ids]
        closed = (f"{_fmt([100 * v for v in card['headroom_closed']])} | "
                  if "headroom_closed" in card else "")
        lines.append(f"| {rank} | `{card['controller']['name']}` | {card['controller']['kind']} "
                     f"| {_fmt(card['normalized_score'])} | {closed}" + " | ".join(cells) + " |")
    if top is not None and len(ranked) > top:
        lines += ["", f"({len(ranked) - top} more below rank {top}.)"]
    return "\n".join(lines)


def method_of(card: dict[str, Any]) -> str:
    """The method a card is a run of: its controller's ``method`` if it names one, else its
    name without a trailing ``-seedN`` (``ppo-seed3`` is a run of ``ppo``)."""
    controller = card["controller"]
    if controller.get("method"):
        return str(controller["method"])
    return re.sub(r"-seed\d+$", "", controller["name"])


def _returns_by_env(card: dict[str, Any]) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for episode in card["episodes"]:
        out.setdefault(episode["env_id"], []).append(float(episode["return"]))
    return out


def method_leaderboard(cards: Sequence[dict[str, Any]],
                       references: dict[str, dict[str, Sequence[float]]],
                       top: int | None = None, reps: int = 2000) -> str:
    """The board of an IQM protocol (``v4``) as Markdown: one row per method, its runs the
    cards of its training seeds (:func:`method_of`), ranked by the aggregate IQM over runs x
    scenarios (:func:`haptic_gym.score.aggregate.aggregate_estimates`) with its interval, the
    rank's 95% interval (:func:`~haptic_gym.score.aggregate.rank_intervals`), the optimality
    gap, the probability of improvement over the tuned constant, each aggregated scenario's
    IQM score (the mean over runs) and the ids beside the aggregate. A card whose every return
    equals an earlier card's is the same controller twice: it is folded into that row and
    named beside it. ``references`` is ``{reference: {env_id: returns}}`` of the protocol's
    lower and upper references, over the cards' seeds in order.

    Raises:
        ValueError: on cards that are not comparable (:func:`compare`) or not of an IQM
            protocol.
    """
    from haptic_gym.score.aggregate import (
        ScenarioReturns,
        aggregate_estimates,
        rank_intervals,
        run_scores,
    )

    if top is not None and (isinstance(top, bool) or not isinstance(top, int) or top < 1):
        raise ValueError(f"top must be a positive integer, got {top!r}")
    ranked = compare(cards)
    protocol = ranked[0]["protocol"]
    if protocol.get("statistics", {}).get("aggregate") is None:
        raise ValueError(f"protocol {protocol['name']} is not scored by the IQM aggregate")
    beside = list(protocol.get("beside", []))
    aggregated = [e for e in protocol["env_ids"] if e not in beside]
    lower_name, upper_name = protocol["lower_reference"], protocol["upper_reference"]
    seen: dict[tuple, tuple[str, str]] = {}
    aliases: dict[str, list[str]] = {}
    runs: dict[str, list[dict[str, list[float]]]] = {}
    kinds: dict[str, str] = {}
    for card in sorted(cards, key=lambda c: c["controller"]["name"]):
        returns = _returns_by_env(card)
        key = tuple(tuple(returns[e]) for e in protocol["env_ids"])
        name = card["controller"]["name"]
        method = method_of(card)
        if key in seen:
            original, original_method = seen[key]
            aliases.setdefault(original_method, []).append(
                f"`{name}` is `{original}`" if original != original_method else f"= `{name}`")
            continue
        seen[key] = (name, method)
        runs.setdefault(method, []).append(returns)
        kinds.setdefault(method, card["controller"]["kind"])

    # The cards hold their returns to CARD_DIGITS digits: the references are compared at the
    # same precision, so that a controller equal to a reference ties with it episode by
    # episode (at full precision the rounding alone would decide the pairs).
    lower_returns = {e: np.array(portable([float(v) for v in references[lower_name][e]]))
                     for e in protocol["env_ids"]}
    upper_returns = {e: np.array(portable([float(v) for v in references[upper_name][e]]))
                     for e in protocol["env_ids"]}

    def entries(method: str, ids: Sequence[str]) -> dict[str, ScenarioReturns]:
        return {e: ScenarioReturns(np.array([r[e] for r in runs[method]]), lower_returns[e],
                                   upper_returns[e]) for e in ids}

    estimates = {m: aggregate_estimates(entries(m, aggregated), reps) for m in runs}
    ranks = rank_intervals({m: entries(m, aggregated) for m in runs}, reps)
    order = sorted(runs, key=lambda m: (-estimates[m]["iqm"][0], m))
    short = [e.split("/")[-1] for e in protocol["env_ids"]]
    beside_names = [s for s, e in zip(short, protocol["env_ids"], strict=True) if e in beside]
    lines = [f"Protocol {protocol['name']}, haptic-gym {ranked[0]['package_version']}; per run "
             f"and scenario 100 (IQM(R) - IQM(R_{lower_name})) / (IQM(R_{upper_name}) - "
             f"IQM(R_{lower_name})); the aggregate the IQM over runs x scenarios"
             + (f" ({', '.join(beside_names)} beside it)" if beside else "")
             + "; 95% stratified bootstrap intervals over seeds and runs; episodes "
             f"fingerprint `{ranked[0]['episodes_fingerprint'][:16]}`.", "",
             "| rank [95% CI] | method | kind | runs | IQM score [95% CI] | optimality gap | "
             f"P(better than {upper_name}) [95% CI] | "
             + " | ".join(f"{s}{' (beside)' if e in beside else ''}"
                          for s, e in zip(short, protocol["env_ids"], strict=True)) + " |",
             "|---|---|---|---|---|---|---|" + "---|" * len(short)]
    for method in order[:top]:
        per_scenario = run_scores(entries(method, protocol["env_ids"])).mean(axis=0)
        cells = [f"{v:.2f}" for v in per_scenario]
        estimate, rank = estimates[method], ranks[method]
        named = f"`{method}`" + "".join(f" ({a})" for a in aliases.get(method, []))
        lines.append(
            f"| {rank[0]:.0f} [{rank[1]:.0f}, {rank[2]:.0f}] | {named} | {kinds[method]} | "
            f"{len(runs[method])} | {_fmt(estimate['iqm'], '.2f')} | "
            f"{estimate['optimality_gap'][0]:.2f} | "
            f"{_fmt(estimate['probability_of_improvement'], '.3f')} | " + " | ".join(cells) + " |")
    if top is not None and len(order) > top:
        lines += ["", f"({len(order) - top} more below rank {top}.)"]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- command
