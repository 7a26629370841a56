"""Env options declared once: a task's options record is a frozen dataclass whose fields say
each option's default, unit and meaning (:func:`option`); the single and the vector env take
exactly its fields (:func:`make_options`, :func:`options_signature`), its ``__post_init__``
validates them, and the docs' options table is printed from it (:func:`options_table`).

A new option is one field (and its check in ``__post_init__``) and a test.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["UnknownOptionError", "make_options", "option", "option_defaults", "options_doc",
           "options_signature", "options_table"]

_MISSING = dataclasses.MISSING


class UnknownOptionError(TypeError, ValueError):
    """An option the record has no field for: a ``TypeError``, as Python's own for an
    unexpected keyword, and a ``ValueError``, as every other bad option."""


def option(default: Any = _MISSING, *, doc: str, unit: str = "-",
           default_factory: Any = _MISSING) -> Any:
    """A field of an options record: its default (or ``default_factory``), its unit and what
    it does (one sentence, Markdown, as the options table prints it)."""
    metadata = {"doc": doc, "unit": unit}
    if default_factory is not _MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def option_defaults(record: type) -> dict[str, Any]:
    """Each field's default (a factory's product) of an options record."""
    out = {}
    for f in dataclasses.fields(record):
        if f.default is not _MISSING:
            out[f.name] = f.default
        elif f.default_factory is not _MISSING:
            out[f.name] = f.default_factory()
    return out


def make_options(record: type, options: Mapping[str, Any], what: str) -> Any:
    """``record(**options)``, with an unknown option refused by name.

    Raises:
        UnknownOptionError: naming the unknown options and the known ones.
        ValueError: (from the record's validation) naming the first option out of its range.
    """
    known = [f.name for f in dataclasses.fields(record)]
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise UnknownOptionError(f"unknown option(s) {', '.join(map(repr, unknown))} of {what}; "
                         f"choose from {', '.join(known)}")
    return record(**options)


def options_signature(record: type, before: Sequence[inspect.Parameter] = (),
                      after: Sequence[inspect.Parameter] = ()) -> inspect.Signature:
    """The constructor signature of an env over ``record``: ``before``, then every option as a
    keyword with its default, then ``after`` (what :func:`inspect.signature` and ``help``
    show; the constructor itself takes ``**options``)."""
    hints = inspect.get_annotations(record)
    params = list(before)
    for f in dataclasses.fields(record):
        default = (f.default if f.default is not _MISSING
                   else None if f.default_factory is not _MISSING else inspect.Parameter.empty)
        params.append(inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY,
                                        default=default, annotation=hints.get(f.name, f.type)))
    params += list(after)
    return inspect.Signature(params)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def options_table(record: type) -> str:
    """The options of ``record`` as a Markdown table: name, default, unit, meaning."""
    lines = ["| option | default | unit | meaning |", "|---|---|---|---|"]
    for f in dataclasses.fields(record):
        if f.default is not _MISSING:
            default = f"`{f.default!r}`"
        elif f.default_factory is not _MISSING:
            default = f"`{type(f.default_factory()).__name__}()`"
        else:
            default = "(required)"
        lines.append(f"| `{f.name}` | {default} | {_cell(f.metadata.get('unit', '-'))} | "
                     f"{_cell(f.metadata.get('doc', ''))} |")
    return "\n".join(lines)


def _default_text(f: dataclasses.Field) -> str:
    if f.default is not _MISSING:
        return repr(f.default)
    if f.default_factory is not _MISSING:
        return f"{type(f.default_factory()).__name__}()"
    return "required"


def options_doc(record: type, indent: str = "    ") -> str:
    """The options of ``record`` as the lines of a docstring's Arguments section: one item per
    field, ``name`` (default, unit): meaning, each line starting with ``indent``."""
    import textwrap

    lines = []
    for f in dataclasses.fields(record):
        unit = f.metadata.get("unit", "-")
        head = f"- ``{f.name}`` (default ``{_default_text(f)}``" + (
            f", [{unit}]): " if unit != "-" else "): ")
        text = (head + str(f.metadata.get("doc", ""))).replace("`", "``").replace(
            "````", "``")
        lines += textwrap.wrap(text, 96 - len(indent), initial_indent=indent,
                               subsequent_indent=indent + "  ", break_on_hyphens=False,
                               break_long_words=False)
    return "\n".join(lines)
