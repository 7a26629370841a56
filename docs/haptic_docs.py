"""The documentation's own Sphinx extension.

- Writes one page per registered environment id into ``environments/`` when the build starts
  (:func:`write_env_pages`): its spec, its spaces as instantiated, the scenario's timing and the
  sections of :class:`haptic_gym.envs.HapticEnv`'s docstring, so the pages follow the code.
- Adapts docstrings for autodoc: a module docstring's indented ``python -m`` usage lines become a
  literal block, and the environments' Markdown docstrings (rendered on the environment pages)
  are replaced in the API reference by a pointer to those pages.
- Documents the compiled functions (numba ``njit`` dispatchers and ``vectorize`` ufuncs), which
  autodoc would otherwise skip as not being functions: each is documented as the Python
  function it was compiled from.
"""

from __future__ import annotations

import inspect
import re
from pathlib import Path
from typing import Any

ENV_DIR = Path(__file__).resolve().parent / "environments"


def _usage_as_literal(lines: list[str]) -> None:
    for i, line in enumerate(lines):
        if line.startswith("    python -m"):
            lines[i:i] = ["Usage::", ""]
            return


def compiled_source(obj: Any) -> Any:
    """The Python function a numba dispatcher or vectorised ufunc was compiled from, or
    ``None`` for anything else."""
    source = getattr(obj, "py_func", None)
    if source is None and type(obj).__module__.startswith("numba"):
        source = getattr(obj, "__wrapped__", None)
    return source if inspect.isfunction(source) else None


def _document_compiled_functions() -> None:
    """Make autodoc (Sphinx 9) document a module's compiled functions as functions. It picks
    an object's type by ``inspect.isroutine``, which a ``vectorize`` ufunc fails, and skips a
    member whose ``__module__`` is not the module's, which for a ufunc is numba's."""
    # A private function of Sphinx 9's autodoc (the docs extra pins sphinx>=9,<10); the site
    # test fails if the compiled laws ever drop out of the API page again.
    from sphinx.ext.autodoc._dynamic import _member_finder

    original = _member_finder._best_object_type_for_member

    def best_object_type(member, member_name, is_attr, *, parent_obj_type, parent_props):
        source = compiled_source(member)
        if parent_obj_type == "module" and source is not None:
            if getattr(member, "__module__", None) != source.__module__:
                try:
                    member.__module__ = source.__module__
                except (AttributeError, TypeError):
                    pass
            return "function"
        return original(member, member_name, is_attr, parent_obj_type=parent_obj_type,
                        parent_props=parent_props)

    _member_finder._best_object_type_for_member = best_object_type


def _split_grouped_attributes(lines: list[str]) -> None:
    """One ``:ivar:`` field per name where a docstring's Attributes section groups several
    (``tuning_seed, tuning_episodes: ...``): Sphinx would read the first name as the second's
    type. Each name gets the group's description."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        match = re.match(r":ivar ((?:\w+, )+\w+): ?(.*)", lines[i])
        if not match:
            out.append(lines[i])
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].startswith(" "):
            j += 1
        for field in match.group(1).split(", "):
            out += [f":ivar {field}: {match.group(2)}", *lines[i + 1:j]]
        i = j
    lines[:] = out


def _protocol_signature(app, what, name, obj, options, signature, return_annotation):
    # A typing.Protocol's constructor is typing's (*args, **kwargs), not the protocol's.
    if what == "class" and getattr(obj, "_is_protocol", False):
        return "", return_annotation
    return None


def process_docstring(app, what, name, obj, options, lines) -> None:
    _split_grouped_attributes(lines)
    if what == "module":
        _usage_as_literal(lines)
    if what == "class" and any(line.strip() == "## Description" for line in lines):
        lines[:] = [
            "A Gymnasium environment of the haptic contact task. Its description, action and",
            "observation spaces, rewards, starting state, episode end and arguments are on the",
            ":doc:`environment pages </environments/index>`.",
        ]


def setup(app):
    from env_pages import write_env_pages

    app.connect("builder-inited", lambda app: write_env_pages(ENV_DIR))
    app.connect("autodoc-process-docstring", process_docstring)
    app.connect("autodoc-process-signature", _protocol_signature)
    _document_compiled_functions()
    return {"parallel_read_safe": True, "parallel_write_safe": True}
