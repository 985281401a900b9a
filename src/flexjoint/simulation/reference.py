"""Reference trajectories q_d(t) with q_d' and q_d'' (section 4.1 asks for twice differentiable, bounded)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from .._jit import njit


class RefKernel(NamedTuple):
    amp: np.ndarray     # (n, m)
    omega: np.ndarray   # (n, m) rad/s
    phase: np.ndarray   # (n, m) rad
    offset: np.ndarray  # (n,)


@njit
def reference_eval(rk, t, qd, qd_d, qd_dd):
    """q_d,i(t) = offset_i + sum_m amp_im sin(omega_im t + phase_im) and its two derivatives."""
    n = rk.amp.shape[0]
    m = rk.amp.shape[1]
    for i in range(n):
        a0 = rk.offset[i]
        a1 = 0.0
        a2 = 0.0
        for j in range(m):
            w = rk.omega[i, j]
            arg = w * t + rk.phase[i, j]
            sn = math.sin(arg)
            cs = math.cos(arg)
            A = rk.amp[i, j]
            a0 += A * sn
            a1 += A * w * cs
            a2 -= A * w * w * sn
        qd[i] = a0
        qd_d[i] = a1
        qd_dd[i] = a2


@dataclass(frozen=True)
class SumOfSines:
    """q_d,i(t) = offset_i + sum_m amplitude_im sin(omega_im t + phase_im).

    The section-6 reference is one term per joint: see :func:`section6_reference`.
    """

    amplitude: tuple
    omega: tuple
    phase: tuple
    offset: tuple

    def __post_init__(self):
        amp = np.atleast_2d(np.asarray(self.amplitude, float))
        n, m = amp.shape
        for name in ("omega", "phase"):
            arr = np.atleast_2d(np.asarray(getattr(self, name), float))
            if arr.shape != (n, m):
                raise ValueError(f"reference.{name}: needs shape {(n, m)} like amplitude, got {arr.shape}")
        if np.asarray(self.offset, float).shape != (n,):
            raise ValueError(f"reference.offset: needs {n} entries")

    @property
    def n(self) -> int:
        return np.atleast_2d(np.asarray(self.amplitude)).shape[0]

    def kernel(self) -> RefKernel:
        return RefKernel(np.atleast_2d(np.asarray(self.amplitude, float)),
                         np.atleast_2d(np.asarray(self.omega, float)),
                         np.atleast_2d(np.asarray(self.phase, float)),
                         np.asarray(self.offset, float))

    def peak_amplitude(self) -> np.ndarray:
        """Amplitude bound per joint, sum of |amplitude| (the metrics' band reference)."""
        return np.abs(np.atleast_2d(np.asarray(self.amplitude, float))).sum(axis=1)

    def __call__(self, t):
        """(q_d, q_d', q_d'') at time t."""
        out = [np.zeros(self.n) for _ in range(3)]
        reference_eval(self.kernel(), float(t), *out)
        return tuple(out)


def section6_reference(n: int = 2) -> SumOfSines:
    """q_d,i = 1/(10 pi) sin(10 pi t + pi/6) rad, section 6 (as printed)."""
    return SumOfSines(amplitude=[[1.0 / (10.0 * math.pi)]] * n, omega=[[10.0 * math.pi]] * n,
                      phase=[[math.pi / 6.0]] * n, offset=[0.0] * n)
