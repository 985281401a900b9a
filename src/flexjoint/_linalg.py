"""Allocation-free small dense linear algebra on flat arrays (row-major n x n at an offset)."""
from __future__ import annotations

import math

from ._jit import njit


@njit(nrt=False)
def solve_spd(n, A, ao, b, bo, out, oo, L, lo):
    """Solve A x = b, A symmetric positive definite (n x n at A[ao:]); x -> out[oo:].

    Closed form for n = 2, Cholesky into L[lo:] otherwise.  ``out`` may alias ``b``.
    """
    if n == 2:
        a00 = A[ao]
        a01 = A[ao + 1]
        a10 = A[ao + 2]
        a11 = A[ao + 3]
        det = a00 * a11 - a01 * a10
        b0 = b[bo]
        b1 = b[bo + 1]
        out[oo] = (a11 * b0 - a01 * b1) / det
        out[oo + 1] = (a00 * b1 - a10 * b0) / det
        return
    for j in range(n):
        acc = A[ao + j * n + j]
        for k in range(j):
            acc -= L[lo + j * n + k] ** 2
        L[lo + j * n + j] = math.sqrt(acc)
        for i in range(j + 1, n):
            acc = A[ao + i * n + j]
            for k in range(j):
                acc -= L[lo + i * n + k] * L[lo + j * n + k]
            L[lo + i * n + j] = acc / L[lo + j * n + j]
    for i in range(n):
        acc = b[bo + i]
        for k in range(i):
            acc -= L[lo + i * n + k] * out[oo + k]
        out[oo + i] = acc / L[lo + i * n + i]
    for i in range(n - 1, -1, -1):
        acc = out[oo + i]
        for k in range(i + 1, n):
            acc -= L[lo + k * n + i] * out[oo + k]
        out[oo + i] = acc / L[lo + i * n + i]


@njit(nrt=False)
def norm(n, x, xo):
    """Euclidean norm of x[xo:xo+n]."""
    acc = 0.0
    for i in range(n):
        acc += x[xo + i] * x[xo + i]
    return math.sqrt(acc)


@njit(nrt=False)
def sign(x):
    """sign() of eq. (35): 1, 0 or -1."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0
