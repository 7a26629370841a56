"""Small dense linear algebra in a fixed order of operations: the matrix exponential of the
exact zero-order-hold discretisation, its products and its solve, compiled loops with no BLAS.

Why not ``scipy.linalg.expm``: its products go through BLAS, whose kernels are chosen for the
CPU at run time (OpenBLAS's Haswell kernels on one machine, SkylakeX's on another), and they
sum in different orders, so the discrete plant differed in its last bits from one x86-64 CPU to
another, and with it every unquantised state and the metrics read from it (the mode excitation
in the twelfth digit). Here every sum runs in index order on every machine, so the same
matrices give the same bits everywhere (``tests/test_sim_linalg.py`` runs it under other
OpenBLAS kernels and NumPy CPU features). The matrices are 3 to 10 wide: loops cost nothing.

The exponential is scaling and squaring with the [13/13] Pade approximant (N. J. Higham, SIAM
J. Matrix Anal. Appl. 26(4), 2005), the squarings chosen from the norms of the matrix's powers
(A. H. Al-Mohy and N. J. Higham, SIAM J. Matrix Anal. Appl. 31(3), 2009, Algorithm 5.1), as
SciPy's; it agrees with SciPy's to a few units in the last place on the plant's matrices
(tested).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["expm", "matmul", "solve"]

#: The [13/13] Pade coefficients ``b_0 .. b_13`` (Higham 2005, Table 2.3's degree 13).
_PADE13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                    1187353796428800.0, 129060195264000.0, 10559470521600.0,
                    670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0,
                    16380.0, 182.0, 1.0])
#: Higham's ``theta_13``: the 1-norm up to which the [13/13] approximant needs no scaling.
_THETA13 = 5.371920351148152


@numba.njit(cache=True)
def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for 2-D arrays, each entry summed in index order."""
    n, k = a.shape
    m = b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            total = 0.0
            for r in range(k):
                total += a[i, r] * b[r, j]
            out[i, j] = total
    return out


@numba.njit(cache=True)
def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``a x = b`` (``b`` 2-D), by Gaussian elimination with partial pivoting in
    index order.

    Raises:
        ValueError: when ``a`` is singular (a zero pivot).
    """
    n = a.shape[0]
    lu = a.copy()
    x = b.copy()
    for col in range(n):
        pivot = col
        for row in range(col + 1, n):
            if abs(lu[row, col]) > abs(lu[pivot, col]):
                pivot = row
        if lu[pivot, col] == 0.0:
            raise ValueError("solve: the matrix is singular")
        if pivot != col:
            for j in range(n):
                lu[col, j], lu[pivot, j] = lu[pivot, j], lu[col, j]
            for j in range(x.shape[1]):
                x[col, j], x[pivot, j] = x[pivot, j], x[col, j]
        for row in range(col + 1, n):
            factor = lu[row, col] / lu[col, col]
            if factor != 0.0:
                for j in range(col, n):
                    lu[row, j] -= factor * lu[col, j]
                for j in range(x.shape[1]):
                    x[row, j] -= factor * x[col, j]
    for col in range(n - 1, -1, -1):
        for j in range(x.shape[1]):
            total = x[col, j]
            for r in range(col + 1, n):
                total -= lu[col, r] * x[r, j]
            x[col, j] = total / lu[col, col]
    return x


@numba.njit(cache=True)
def _norm1(a: np.ndarray) -> float:
    """The 1-norm, the largest column sum of magnitudes."""
    norm = 0.0
    for j in range(a.shape[1]):
        column = 0.0
        for i in range(a.shape[0]):
            column += abs(a[i, j])
        norm = max(norm, column)
    return norm


@numba.njit(cache=True)
def _expm_one(a: np.ndarray) -> np.ndarray:
    eye = np.eye(a.shape[0])  # finite: expm() checks before it calls
    a2 = matmul(a, a)
    a4 = matmul(a2, a2)
    a6 = matmul(a2, a4)
    # The squarings from the norms of A's powers (Al-Mohy & Higham 2009, Algorithm 5.1's
    # eta_5 = min(max(d_6, d_8), max(d_8, d_10)), d_k = ||A^k||^(1/k)), not from ||A||:
    # the plant's matrices are far from normal (||A dT|| in the hundreds, its spectral
    # radius near one), and squarings taken for ||A|| alone cost digits.
    d6 = _norm1(a6) ** (1.0 / 6.0)
    d8 = _norm1(matmul(a4, a4)) ** (1.0 / 8.0)
    d10 = _norm1(matmul(a4, a6)) ** (1.0 / 10.0)
    eta = min(max(d6, d8), max(d8, d10))
    squarings = max(0, math.ceil(math.log2(eta / _THETA13))) if eta > 0.0 else 0
    scale = 2.0 ** -squarings
    s1, s2, s3 = scale, scale * scale, scale ** 4
    scaled, a2, a4, a6 = a * s1, a2 * s2, a4 * s3, a6 * (s2 * s3)
    b = _PADE13
    u_inner = matmul(a6, b[13] * a6 + b[11] * a4 + b[9] * a2) \
        + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * eye
    u = matmul(scaled, u_inner)
    v = matmul(a6, b[12] * a6 + b[10] * a4 + b[8] * a2) \
        + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * eye
    result = solve(v - u, v + u)
    for _ in range(squarings):
        result = matmul(result, result)
    return result


@numba.njit(cache=True)
def _expm_stack(stack: np.ndarray) -> np.ndarray:
    out = np.empty_like(stack)
    for k in range(stack.shape[0]):
        out[k] = _expm_one(np.ascontiguousarray(stack[k]))
    return out


def expm(a: np.ndarray) -> np.ndarray:
    """The matrix exponential ``e^A`` of a square matrix, or of each of a stack ``(..., n,
    n)`` (each slice the bits of its own call), in a fixed order of operations.

    Raises:
        ValueError: on a non-square or non-finite matrix.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim < 2 or a.shape[-1] != a.shape[-2]:
        raise ValueError(f"expm takes square matrices, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("expm: the matrix has non-finite entries")
    stack = np.ascontiguousarray(a.reshape(-1, a.shape[-1], a.shape[-1]))
    return _expm_stack(stack).reshape(a.shape)
