"""Allocation-free small dense linear algebra for the compiled kernels."""
from __future__ import annotations

import math

from ._jit import njit


@njit
def solve_spd(A, b, out, L):
    """Solve A x = b for symmetric positive definite A (n x n); x -> ``out``.

    Closed form for n = 2, Cholesky into the work matrix ``L`` otherwise.
    ``out`` may alias ``b``.
    """
    n = A.shape[0]
    if n == 2:
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        b0 = b[0]
        b1 = b[1]
        out[0] = (A[1, 1] * b0 - A[0, 1] * b1) / det
        out[1] = (A[0, 0] * b1 - A[1, 0] * b0) / det
        return
    for j in range(n):
        acc = A[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        L[j, j] = math.sqrt(acc)
        for i in range(j + 1, n):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * out[k]
        out[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = out[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * out[k]
        out[i] = acc / L[i, i]


@njit
def matvec(A, x, out):
    """out = A x (out must not alias x)."""
    n = A.shape[0]
    m = A.shape[1]
    for i in range(n):
        acc = 0.0
        for j in range(m):
            acc += A[i, j] * x[j]
        out[i] = acc


@njit
def norm(x):
    """Euclidean norm."""
    acc = 0.0
    for i in range(x.shape[0]):
        acc += x[i] * x[i]
    return math.sqrt(acc)


@njit
def sign(x):
    """sign() of eq. (35): 1, 0 or -1."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0
