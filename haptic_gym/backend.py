"""The two number types the one transition function runs on: NumPy batches and Python floats.

Every law of the servo loop (:mod:`haptic_gym.physics`, :mod:`haptic_gym.passivity`,
:mod:`haptic_gym.virtual_env`, :mod:`haptic_gym.servo`) and the task's reward
(:mod:`haptic_gym.envs.core`) is written once, with arithmetic operators and the few
element-wise operations below. Given ``(num_envs,)`` arrays it advances a batch (the vector env,
the evaluation scripts, the metrics); given Python floats it advances one env without NumPy's
per-call overhead (about 1 µs per call on a small array, some 150 calls per tick), which is most of
the single env's cost (`python -m haptic_gym.bench` measures it). It is the same source code on
both, not a second copy of the physics.

The two are **bit-identical**: ``+ - * /`` and comparisons are IEEE 754 double operations in both,
NumPy's ``multiply`` and ``add`` are separate ufuncs (no fused multiply-add), rounding is
half-to-even in both, and the plant's matrix product is accumulated in the same fixed order.
Transcendental functions are the exception: NumPy's SIMD ``power``, ``log1p``, ``tanh`` can differ
from the C library's (``math``) in the last bit, so the float path calls the NumPy ufunc for those
too (a one-argument ufunc on a Python float costs about 0.1 µs). ``tests/test_backend.py`` checks
every operation and the whole tick, for every VE and PC law, bit for bit.

Non-finite values: a Python float overflows to ``inf`` like NumPy for ``*`` and ``+``, but
``**`` raises, so the loop squares by multiplication; a NaN anywhere ends the episode (the env
checks finiteness each step), and the two paths are not promised to agree after it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["NUMPY", "SCALAR", "Ops", "ops_for"]


class Ops:
    """Element-wise operations the loop needs beyond ``+ - * /`` and comparisons."""

    name = "abstract"

    @staticmethod
    def where(condition: Any, a: Any, b: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def clip(x: Any, low: Any, high: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def rint(x: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def logical_and(a: Any, b: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def logical_or(a: Any, b: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def logical_not(a: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def isfinite(x: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def all(x: Any) -> bool:
        raise NotImplementedError

    @staticmethod
    def all_finite(x: Any) -> bool:
        """Whether every entry is finite (one bool for the whole batch)."""
        raise NotImplementedError

    @staticmethod
    def any(x: Any) -> bool:
        raise NotImplementedError

    @staticmethod
    def power(base: Any, exponent: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def tanh(x: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def full_like(x: Any, value: Any) -> Any:
        raise NotImplementedError

    @staticmethod
    def column(z: Any, j: int) -> Any:
        """Column ``j`` of a plant state: ``z[:, j]`` of a batch, ``z[j]`` of one env."""
        raise NotImplementedError

    @staticmethod
    def rows_finite(z: Any) -> Any:
        """Whether every entry of each env's plant state is finite."""
        raise NotImplementedError

    @staticmethod
    def shift_in(queue: Any, value: Any) -> tuple[Any, Any]:
        """``(oldest, queue')`` of a delay line: the oldest entry leaves, ``value`` enters."""
        raise NotImplementedError


class _NumpyOps(Ops):
    name = "numpy"
    where = staticmethod(np.where)
    maximum = staticmethod(np.maximum)
    rint = staticmethod(np.rint)

    @staticmethod
    def clip(x: Any, low: Any, high: Any) -> Any:
        # np.clip's Python wrapper costs more than the work on a 1024-array; this is the same
        # for the loop's bounds (never zero, so no signed-zero tie).
        return np.minimum(np.maximum(x, low), high)
    logical_and = staticmethod(np.logical_and)
    logical_or = staticmethod(np.logical_or)
    logical_not = staticmethod(np.logical_not)
    isfinite = staticmethod(np.isfinite)
    power = staticmethod(np.power)
    tanh = staticmethod(np.tanh)

    @staticmethod
    def all(x: Any) -> bool:
        return bool(np.all(x))

    @staticmethod
    def all_finite(x: Any) -> bool:
        return bool(np.isfinite(x).all())

    @staticmethod
    def any(x: Any) -> bool:
        return bool(np.any(x))

    @staticmethod
    def full_like(x: Any, value: Any) -> Any:
        return np.full_like(x, value, dtype=type(value))

    @staticmethod
    def column(z: Any, j: int) -> Any:
        return z[:, j]

    @staticmethod
    def rows_finite(z: Any) -> Any:
        return np.all(np.isfinite(z), axis=1)

    @staticmethod
    def shift_in(queue: Any, value: Any) -> tuple[Any, Any]:
        return queue[:, 0], np.concatenate([queue[:, 1:], value[:, None]], axis=1)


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


class _ScalarOps(Ops):
    name = "scalar"

    @staticmethod
    def where(condition: Any, a: Any, b: Any) -> Any:
        return a if condition else b

    maximum = staticmethod(_scalar_maximum)
    clip = staticmethod(_scalar_clip)
    rint = staticmethod(_scalar_rint)

    @staticmethod
    def logical_and(a: Any, b: Any) -> bool:
        return bool(a) and bool(b)

    @staticmethod
    def logical_or(a: Any, b: Any) -> bool:
        return bool(a) or bool(b)

    @staticmethod
    def logical_not(a: Any) -> bool:
        return not a

    isfinite = staticmethod(math.isfinite)

    @staticmethod
    def all(x: Any) -> bool:
        return bool(x)

    all_finite = staticmethod(math.isfinite)

    @staticmethod
    def any(x: Any) -> bool:
        return bool(x)

    @staticmethod
    def power(base: float, exponent: float) -> float:
        return float(np.power(base, exponent))

    @staticmethod
    def tanh(x: float) -> float:
        return float(np.tanh(x))

    @staticmethod
    def full_like(x: Any, value: Any) -> Any:
        return value

    @staticmethod
    def column(z: Any, j: int) -> Any:
        return z[j]

    @staticmethod
    def rows_finite(z: Any) -> bool:
        return all(map(math.isfinite, z))

    @staticmethod
    def shift_in(queue: Any, value: Any) -> tuple[Any, Any]:
        return queue[0], (*queue[1:], value)


def _bound(ops: type[Ops]) -> Ops:
    """An instance with every operation in its own ``__dict__``: the loop looks them up a few
    dozen times per tick, and an instance attribute is found faster than a class staticmethod."""
    instance = ops()
    for name in dir(Ops):
        if not name.startswith("_"):
            instance.__dict__[name] = getattr(ops, name)
    return instance


#: Operations on ``(num_envs,)`` NumPy arrays.
NUMPY: Ops = _bound(_NumpyOps)
#: Operations on Python floats (one env).
SCALAR: Ops = _bound(_ScalarOps)


def ops_for(value: Any) -> Ops:
    """:data:`SCALAR` for a Python float, :data:`NUMPY` for anything else (arrays)."""
    return SCALAR if type(value) is float else NUMPY
