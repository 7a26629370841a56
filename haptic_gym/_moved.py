"""Deprecated aliases for names that moved to another module: a module-level ``__getattr__``
(PEP 562) that finds a moved name in its new home, with a DeprecationWarning naming it."""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable
from typing import Any

__all__ = ["moved_names"]


def moved_names(module: str, homes: dict[str, str]) -> Callable[[str], Any]:
    """The ``__getattr__`` of ``module`` for names that moved, ``{name: new module}``.

    Raises (from the returned function):
        AttributeError: for a name that is neither the module's nor moved.
    """
    def __getattr__(name: str) -> Any:
        if name not in homes:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        warnings.warn(f"{module}.{name} moved to {homes[name]}.{name}", DeprecationWarning,
                      stacklevel=2)
        return getattr(importlib.import_module(homes[name]), name)

    return __getattr__
