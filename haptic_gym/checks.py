"""The validation rules, each written once: every layer that takes a value from a user checks it
with these, so a rule and its message cannot drift apart between layers.

Each raises ``ValueError`` naming the argument, what it must be and what it got. A task's
options record (:class:`haptic_gym.tasks.contact.options.EnvConfig`) checks what the env
takes; the lower layers that are public entry points of their own
(:class:`haptic_gym.sim.tick.ServoConfig`, :func:`haptic_gym.sim.plant.flexible_plant`,
:class:`haptic_gym.sim.params.TimingParams`) check the same values with the same rules, and keep
only the invariants a configuration cannot see (array shapes, batch layouts).
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable

import numpy as np

__all__ = ["choice", "nonnegative", "positive", "whole"]


def choice(kind: str, value: object, choices: Iterable[str]) -> str:
    """``value`` if it is one of ``choices``.

    Raises:
        ValueError: ``unknown <kind> <value>; choose one of ...``.
    """
    options = tuple(choices)
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"unknown {kind} {value!r}; choose one of {', '.join(options)}")
    return value


def _as_floats(name: str, value: object) -> np.ndarray:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None


def positive(name: str, value: object, unit: str) -> None:
    """That ``value`` (a number, or each element of an array) is finite and > 0.

    Raises:
        ValueError: ``<name> must be finite and > 0 [<unit>], got ...``.
    """
    values = _as_floats(name, value)
    if not (np.all(np.isfinite(values)) and np.all(values > 0)):
        raise ValueError(f"{name} must be finite and > 0 [{unit}], got {value!r}")


def nonnegative(name: str, value: object, unit: str) -> None:
    """That ``value`` (a number, or each element of an array) is finite and >= 0.

    Raises:
        ValueError: ``<name> must be finite and >= 0 [<unit>], got ...``.
    """
    values = _as_floats(name, value)
    if not (np.all(np.isfinite(values)) and np.all(values >= 0)):
        raise ValueError(f"{name} must be finite and >= 0 [{unit}], got {value!r}")


def whole(name: str, value: object, minimum: int) -> int:
    """``value`` as an ``int`` if it is a whole number (an integer type, not a bool) >= ``minimum``.

    Raises:
        ValueError: ``<name> must be a whole number >= <minimum>, got ...``.
    """
    if (isinstance(value, bool) or not isinstance(value, numbers.Integral)
            or value < minimum):
        raise ValueError(f"{name} must be a whole number >= {minimum}, got {value!r}")
    return int(value)
