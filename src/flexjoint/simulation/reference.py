"""Reference trajectories q_d(t) with q_d' and q_d'' (section 4.1 asks for twice differentiable, bounded)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit


@njit
def reference_eval(rp, t, out, oo):
    """Sum of sines packed as rp = [n, m | amp (n m) | omega (n m) | phase (n m) | offset (n)].

    q_d,i(t) = offset_i + sum_k amp_ik sin(omega_ik t + phase_ik) -> out[oo + i],
    q_d' -> out[oo + n + i], q_d'' -> out[oo + 2 n + i].
    """
    n = int(rp[0])
    m = int(rp[1])
    A0 = 2
    W0 = A0 + n * m
    F0 = W0 + n * m
    O0 = F0 + n * m
    for i in range(n):
        a0 = rp[O0 + i]
        a1 = 0.0
        a2 = 0.0
        for j in range(m):
            k = i * m + j
            wk = rp[W0 + k]
            arg = wk * t + rp[F0 + k]
            sn = math.sin(arg)
            cs = math.cos(arg)
            A = rp[A0 + k]
            a0 += A * sn
            a1 += A * wk * cs
            a2 -= A * wk * wk * sn
        out[oo + i] = a0
        out[oo + n + i] = a1
        out[oo + 2 * n + i] = a2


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
        for name in ("amplitude", "omega", "phase", "offset"):
            if not np.all(np.isfinite(np.asarray(getattr(self, name), float))):
                raise ValueError(f"reference.{name}: must be finite")

    @property
    def n(self) -> int:
        return np.atleast_2d(np.asarray(self.amplitude)).shape[0]

    def kernel(self) -> np.ndarray:
        """Packed for :func:`reference_eval`."""
        amp = np.atleast_2d(np.asarray(self.amplitude, float))
        n, m = amp.shape
        return np.concatenate([[n, m], amp.ravel(), np.atleast_2d(np.asarray(self.omega, float)).ravel(),
                               np.atleast_2d(np.asarray(self.phase, float)).ravel(),
                               np.asarray(self.offset, float)])

    def peak_amplitude(self) -> np.ndarray:
        """Amplitude bound per joint, sum of |amplitude| (the metrics' band reference)."""
        return np.abs(np.atleast_2d(np.asarray(self.amplitude, float))).sum(axis=1)

    def __call__(self, t):
        """(q_d, q_d', q_d'') at time t."""
        n = self.n
        out = np.zeros(3 * n)
        reference_eval(self.kernel(), float(t), out, 0)
        return out[:n], out[n:2 * n], out[2 * n:]


def section6_reference(n: int = 2) -> SumOfSines:
    """q_d,i = 1/(10 pi) sin(10 pi t + pi/6) rad, section 6 (as printed)."""
    return SumOfSines(amplitude=[[1.0 / (10.0 * math.pi)]] * n, omega=[[10.0 * math.pi]] * n,
                      phase=[[math.pi / 6.0]] * n, offset=[0.0] * n)
