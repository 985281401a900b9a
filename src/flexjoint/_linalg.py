"""Allocation-free small dense linear algebra on flat arrays (row-major n x n at an offset).

Every kernel takes a stride S (default 1): entry k of an operand is at its offset + k S.
The batch engine steps several runs in SIMD lanes, lane l's entry k at l + k W
(simulation/lanes.py); a single run is S = 1.
"""
from __future__ import annotations

import math

from ._jit import njit


@njit(nrt=False)
def solve_spd(n, A, ao, b, bo, out, oo, L, lo, S=1):
    """Solve A x = b, A symmetric positive definite (n x n at A[ao:]); x -> out[oo:].

    Closed form for n = 2, Cholesky into L[lo:] otherwise.  ``out`` may alias ``b``.
    Entry k of every operand is at offset + k S (S > 1: one lane of the batch's SIMD lanes).
    """
    if n == 2:
        a00 = A[ao]
        a01 = A[ao + S]
        a10 = A[ao + 2 * S]
        a11 = A[ao + 3 * S]
        det = a00 * a11 - a01 * a10
        b0 = b[bo]
        b1 = b[bo + S]
        out[oo] = (a11 * b0 - a01 * b1) / det
        out[oo + S] = (a00 * b1 - a10 * b0) / det
        return
    for j in range(n):
        acc = A[ao + (j * n + j) * S]
        for k in range(j):
            acc -= L[lo + (j * n + k) * S] ** 2
        L[lo + (j * n + j) * S] = math.sqrt(acc)
        for i in range(j + 1, n):
            acc = A[ao + (i * n + j) * S]
            for k in range(j):
                acc -= L[lo + (i * n + k) * S] * L[lo + (j * n + k) * S]
            L[lo + (i * n + j) * S] = acc / L[lo + (j * n + j) * S]
    for i in range(n):
        acc = b[bo + i * S]
        for k in range(i):
            acc -= L[lo + (i * n + k) * S] * out[oo + k * S]
        out[oo + i * S] = acc / L[lo + (i * n + i) * S]
    for i in range(n - 1, -1, -1):
        acc = out[oo + i * S]
        for k in range(i + 1, n):
            acc -= L[lo + (k * n + i) * S] * out[oo + k * S]
        out[oo + i * S] = acc / L[lo + (i * n + i) * S]


@njit(nrt=False)
def norm(n, x, xo, S=1):
    """Euclidean norm of x[xo], x[xo + S], ..., n entries.

    n = 2 is written out (the same operations as the loop): LLVM left the loop
    rolled, and a loop inside the batch's lane loop stops its vectorisation.
    """
    if n == 2:
        return math.sqrt(x[xo] * x[xo] + x[xo + S] * x[xo + S])
    acc = 0.0
    for i in range(n):
        acc += x[xo + i * S] * x[xo + i * S]
    return math.sqrt(acc)


@njit(nrt=False)
def sign(x):
    """sign() of eq. (35): 1, 0 or -1."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0
