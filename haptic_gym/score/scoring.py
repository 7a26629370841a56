"""What scoring a task takes, declared once per task (:class:`Scoring`, named by its
:class:`~haptic_gym.tasks.spec.TaskSpec`): its protocols, how a POLICY string is scored into a
card, how a card is written and shown, and how cards are ranked. The score command finds a
protocol's task through the specs and never names a task's ids.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["Scoring", "scoring_of_cards", "scoring_of_protocol"]


@dataclass(frozen=True)
class Scoring:
    """A task's scoring.

    Attributes:
        protocols: its protocols by name.
        card_format: the ``format`` its cards carry.
        score: ``score(policy, env_kwargs, name, protocol, workers, show_progress) -> card``
            (``policy`` a POLICY string of the task's kinds).
        write_card: ``write_card(card, folder)``: ``card.json`` and ``card.md``.
        markdown: ``markdown(card) -> str``.
        leaderboard: ``leaderboard(paths) -> str``: cards (their folders or ``card.json``
            files) ranked; refused unless comparable.
        write_references: ``write_references(protocol, show_progress) -> Path`` (the shipped
            references' file it wrote), or ``None`` where each card plays its references.
    """

    protocols: Mapping[str, Any]
    card_format: str
    score: Callable[..., dict[str, Any]]
    write_card: Callable[[dict[str, Any], Path], None]
    markdown: Callable[[dict[str, Any]], str]
    leaderboard: Callable[[Sequence[Path]], str]
    write_references: Callable[[Any, bool], Path] | None = None


def _scorings() -> list[Scoring]:
    from haptic_gym.tasks import task_specs

    return [spec.load("scoring") for spec in task_specs() if spec.scoring is not None]


def scoring_of_protocol(name: str) -> tuple[Scoring, Any]:
    """The scoring that has protocol ``name``, and the protocol.

    Raises:
        ValueError: naming every task's protocols, on a name none has.
    """
    scorings = _scorings()
    for scoring in scorings:
        if name in scoring.protocols:
            return scoring, scoring.protocols[name]
    known = [p for scoring in scorings for p in scoring.protocols]
    raise ValueError(f"unknown protocol {name!r}; choose one of {', '.join(known)}")


def scoring_of_cards(cards: Sequence[Mapping[str, Any]]) -> Scoring:
    """The scoring whose card format every card carries.

    Raises:
        ValueError: on cards of several formats, or of a format no task scores.
    """
    formats = {card.get("format") for card in cards}
    if len(formats) != 1:
        raise ValueError(f"cards of different formats are not comparable: "
                         f"{sorted(map(str, formats))}")
    (card_format,) = formats
    for scoring in _scorings():
        if scoring.card_format == card_format:
            return scoring
    raise ValueError(f"no registered task scores cards of format {card_format!r}")
