"""The two number types the one transition function runs on: NumPy batches and Python floats.

Every law of the servo loop (:mod:`haptic_gym.physics`, :mod:`haptic_gym.passivity`,
:mod:`haptic_gym.virtual_env`, :mod:`haptic_gym.servo`) and the task's reward
(:mod:`haptic_gym.envs.core`) is written once, with arithmetic operators and the few
element-wise operations below. Given ``(num_envs,)`` arrays it advances a batch (the vector env,
the evaluation scripts, the metrics); given Python floats it advances one env without NumPy's
per-call overhead (about 1 µs per call on a small array, some 150 calls per tick), which was most
of the single env's cost (``python -m haptic_gym.bench`` measures it). It is the same source code on
both, not a second copy of the physics.

The two are **bit-identical**: ``+ - * /`` and comparisons are IEEE 754 double operations in both,
NumPy's ``multiply`` and ``add`` are separate ufuncs (no fused multiply-add), rounding is
half-to-even in both, and the plant's matrix product is accumulated in the same fixed order.
Transcendental functions are the exception: NumPy's SIMD ``power``, ``log1p``, ``expm1``, ``tanh``
can differ from the C library's (``math``) in the last bit, so the float path calls the NumPy
ufunc for those too (a one-argument ufunc on a Python float costs about 0.1 µs; a two-argument one
such as ``power`` several times that, which is why the action map uses ``expm1``).
``tests/test_backend.py`` checks every operation and the whole tick, for every VE and PC law,
bit for bit.

Non-finite values: a Python float overflows to ``inf`` like NumPy for ``*`` and ``+``, but
``**`` raises, so the loop squares by multiplication; a NaN anywhere ends the episode (the env
checks finiteness each step), and the two paths are not promised to agree after it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["NUMPY", "SCALAR", "Ops", "ops_for"]


@dataclass(frozen=True, eq=False)
class Ops:
    """Element-wise operations the loop needs beyond ``+ - * /`` and comparisons, for one
    number type. Each field is a function; on arrays each is the NumPy function of that name.

    Attributes:
        name: ``"numpy"`` or ``"scalar"``.
        where: ``where(condition, a, b)``.
        maximum: ``maximum(a, b)``, NaN-propagating, ``b`` on ties.
        clip: ``clip(x, low, high)`` as ``minimum(maximum(x, low), high)``.
        rint: round half to even, keeping the sign of zero.
        logical_and, logical_or, logical_not: on conditions.
        isfinite: element-wise.
        all, any: one bool for the whole batch.
        all_finite: whether every entry is finite (one bool).
        power, tanh: through NumPy's ufuncs on both types (see the module docstring).
        full_like: ``full_like(x, value)``: an array like ``x``, or ``value`` itself.
        column: column ``j`` of a plant state: ``z[:, j]`` of a batch, ``z[j]`` of one env.
        rows_finite: whether each env's plant state is finite.
        state_finite: whether every env's plant state is finite (one bool).
        shift_in: ``(oldest, queue')`` of a delay line: the oldest entry leaves, a new enters.
    """

    name: str
    where: Callable[[Any, Any, Any], Any]
    maximum: Callable[[Any, Any], Any]
    clip: Callable[[Any, Any, Any], Any]
    rint: Callable[[Any], Any]
    logical_and: Callable[[Any, Any], Any]
    logical_or: Callable[[Any, Any], Any]
    logical_not: Callable[[Any], Any]
    isfinite: Callable[[Any], Any]
    all: Callable[[Any], bool]
    any: Callable[[Any], bool]
    all_finite: Callable[[Any], bool]
    power: Callable[[Any, Any], Any]
    tanh: Callable[[Any], Any]
    full_like: Callable[[Any, Any], Any]
    column: Callable[[Any, int], Any]
    rows_finite: Callable[[Any], Any]
    state_finite: Callable[[Any], bool]
    shift_in: Callable[[Any, Any], tuple[Any, Any]]

    def __reduce__(self) -> tuple[Callable[[str], Ops], tuple[str]]:
        # Pickled (and deep-copied) by name: the two records are module singletons.
        return _ops_named, (self.name,)


def _numpy_clip(x: Any, low: Any, high: Any) -> Any:
    # np.clip's Python wrapper costs more than the work on a 1024-array; for the loop's bounds
    # (never zero, so no signed-zero tie) this is the same.
    return np.minimum(np.maximum(x, low), high)


def _numpy_shift_in(queue: np.ndarray, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return queue[:, 0], np.concatenate([queue[:, 1:], value[:, None]], axis=1)


#: Operations on ``(num_envs,)`` NumPy arrays.
NUMPY = Ops(
    name="numpy", where=np.where, maximum=np.maximum, clip=_numpy_clip, rint=np.rint,
    logical_and=np.logical_and, logical_or=np.logical_or, logical_not=np.logical_not,
    # The array methods, not np.all / np.any, whose Python wrappers cost more on small batches.
    isfinite=np.isfinite, all=lambda x: bool(np.asarray(x).all()),
    any=lambda x: bool(np.asarray(x).any()), all_finite=lambda x: bool(np.isfinite(x).all()),
    power=np.power, tanh=np.tanh,
    full_like=lambda x, value: np.full_like(x, value, dtype=type(value)),
    column=lambda z, j: z[:, j], rows_finite=lambda z: np.isfinite(z).all(axis=1),
    state_finite=lambda z: bool(np.isfinite(z).all()),
    shift_in=_numpy_shift_in,
)


def _scalar_maximum(a: float, b: float) -> float:
    # NumPy's maximum propagates NaN from either side and returns b on ties (signed zeros).
    if a != a or b != b:
        return math.nan
    return a if a > b else b


def _scalar_clip(x: float, low: float, high: float) -> float:
    # NUMPY.clip is minimum(maximum(x, low), high); both return their second argument on ties.
    if x != x:
        return x
    x = x if x > low else low
    return x if x < high else high


def _scalar_rint(x: float) -> float:
    # round() is half-to-even like np.rint; copysign keeps rint's signed zero.
    try:
        return math.copysign(float(round(x)), x)
    except (OverflowError, ValueError):  # inf, NaN: rint returns them unchanged
        return x


#: Operations on Python floats (one env).
SCALAR = Ops(
    name="scalar", where=lambda condition, a, b: a if condition else b,
    maximum=_scalar_maximum, clip=_scalar_clip, rint=_scalar_rint,
    logical_and=lambda a, b: bool(a) and bool(b), logical_or=lambda a, b: bool(a) or bool(b),
    logical_not=lambda a: not a, isfinite=math.isfinite, all=bool, any=bool,
    all_finite=math.isfinite, power=lambda base, exponent: float(np.power(base, exponent)),
    tanh=lambda x: float(np.tanh(x)), full_like=lambda x, value: value,
    column=lambda z, j: z[j], rows_finite=lambda z: all(map(math.isfinite, z)),
    state_finite=lambda z: all(map(math.isfinite, z)),
    shift_in=lambda queue, value: (queue[0], (*queue[1:], value)),
)


def _ops_named(name: str) -> Ops:
    return {"numpy": NUMPY, "scalar": SCALAR}[name]


def ops_for(value: Any) -> Ops:
    """:data:`SCALAR` for a Python float, :data:`NUMPY` for anything else (arrays)."""
    return SCALAR if type(value) is float else NUMPY
