"""A compiled dispatch on a registry's code, written out as plain branches.

The tick calls the law a loop runs and the VE it renders by their codes (their positions in
their registries). numba can unroll a loop over a tuple of compiled functions, but it types
that tuple with its experimental first-class function type, which warns at every cold
compilation (and a test that turns warnings into errors then fails on a cold cache). So the
dispatch is generated from the registry as source, one ``if`` per code calling that code's
function by a global name, and compiled like any other function: each call is direct, there
is no function value, and the callers (cached) hold the dispatch's machine code as their own.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numba

__all__ = ["compiled_switch"]


def compiled_switch(name: str, arguments: Sequence[str], selector: str,
                    cases: Sequence[tuple[int, Callable]], default: str,
                    passed: Sequence[str] | None = None) -> Callable:
    """A compiled ``name(*arguments)`` that returns ``cases[i][1](*passed)`` for the case
    whose code equals ``selector`` (an expression over the arguments, e.g. ``"loop.pc_law"``),
    and ``default`` (an expression) when none does; ``passed`` is ``arguments`` unless given
    (the VEs' functions, for one, do not take the code they are chosen by).

    Raises:
        ValueError: on a repeated code, or a name or argument that is not an identifier.
    """
    passed = tuple(arguments if passed is None else passed)
    names = [name, *arguments, *passed]
    if not all(part.isidentifier() for part in names):
        raise ValueError(f"compiled_switch: {names!r} must all be identifiers")
    codes = [code for code, _ in cases]
    if len(set(codes)) < len(codes):
        raise ValueError(f"compiled_switch {name!r}: repeated codes in {codes}")
    call = ", ".join(passed)
    lines = [f"def {name}({', '.join(arguments)}):", f"    code = {selector}"]
    namespace: dict[str, Callable] = {}
    for code, function in cases:
        namespace[f"_case_{code}"] = function
        lines += [f"    if code == {int(code)}:", f"        return _case_{code}({call})"]
    lines.append(f"    return {default}")
    exec(compile("\n".join(lines), f"<haptic_gym.sim.switch {name}>", "exec"), namespace)
    return numba.njit(namespace[name])
