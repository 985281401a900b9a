"""Reference trajectories q_d(t) with q_d' and q_d'' (section 4.1 asks for twice differentiable, bounded)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from .._trig import sin_cos


REF_SINES = 0
REF_QUINTIC = 1
REF_SPLINE = 2


@njit(nrt=False)
def reference_eval(rp, t, out, oo):
    """q_d, q_d', q_d'' at t -> out[oo:oo+n], out[oo+n:oo+2n], out[oo+2n:oo+3n].

    rp[0] is the kind: sum of sines, quintic point-to-point move, or cubic
    spline through samples (see the classes below for each packing).
    """
    kind = int(rp[0])
    if kind == REF_SINES:
        _sines(rp, t, out, oo)
    elif kind == REF_QUINTIC:
        _quintic(rp, t, out, oo)
    else:
        _spline(rp, t, out, oo)


@njit(nrt=False, ir_inline=True)
def _sines(rp, t, out, oo):
    """rp = [0, n, m | amp (n m) | omega (n m) | phase (n m) | offset (n)]."""
    n = int(rp[1])
    m = int(rp[2])
    A0 = 3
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
            sn, cs = sin_cos(arg)
            A = rp[A0 + k]
            a0 += A * sn
            a1 += A * wk * cs
            a2 -= A * wk * wk * sn
        out[oo + i] = a0
        out[oo + n + i] = a1
        out[oo + 2 * n + i] = a2


@njit(nrt=False, ir_inline=True)
def _quintic(rp, t, out, oo):
    """rp = [1, n, t0, t1 | q0 (n) | q1 (n)]: rest-to-rest minimum-jerk move, held outside [t0, t1]."""
    n = int(rp[1])
    t0 = rp[2]
    t1 = rp[3]
    D = t1 - t0
    tau = min(max((t - t0) / D, 0.0), 1.0)
    s0 = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    s1 = 30.0 * tau * tau * (1.0 - tau) ** 2 / D
    s2 = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (D * D)
    if t < t0 or t > t1:
        s1 = 0.0
        s2 = 0.0
    for i in range(n):
        dq = rp[4 + n + i] - rp[4 + i]
        out[oo + i] = rp[4 + i] + dq * s0
        out[oo + n + i] = dq * s1
        out[oo + 2 * n + i] = dq * s2


@njit(nrt=False, ir_inline=True)
def _spline(rp, t, out, oo):
    """rp = [2, n, nk | knots (nk) | coefficients ((nk - 1) x 4 x n)]: q = sum_p c_p (t - t_k)^p.

    Held at the end values (zero velocity and acceleration) outside the knots.
    """
    n = int(rp[1])
    nk = int(rp[2])
    K0 = 3
    C0 = K0 + nk
    if t <= rp[K0] or t >= rp[K0 + nk - 1]:
        j = 0 if t <= rp[K0] else nk - 2
        h = 0.0 if t <= rp[K0] else rp[K0 + nk - 1] - rp[K0 + nk - 2]
        for i in range(n):
            c = C0 + (j * 4) * n + i
            out[oo + i] = rp[c] + rp[c + n] * h + rp[c + 2 * n] * h * h + rp[c + 3 * n] * h ** 3
            out[oo + n + i] = 0.0
            out[oo + 2 * n + i] = 0.0
        return
    lo = 0
    hi = nk - 1
    while hi - lo > 1:                       # bisection for the interval
        mid = (lo + hi) // 2
        if rp[K0 + mid] <= t:
            lo = mid
        else:
            hi = mid
    h = t - rp[K0 + lo]
    for i in range(n):
        c = C0 + (lo * 4) * n + i
        c0 = rp[c]
        c1 = rp[c + n]
        c2 = rp[c + 2 * n]
        c3 = rp[c + 3 * n]
        out[oo + i] = c0 + h * (c1 + h * (c2 + h * c3))
        out[oo + n + i] = c1 + h * (2.0 * c2 + 3.0 * h * c3)
        out[oo + 2 * n + i] = 2.0 * c2 + 6.0 * h * c3


class _Reference:
    """Shared Python side: evaluation through the kernel."""

    def __call__(self, t):
        """(q_d, q_d', q_d'') at time t."""
        n = self.n
        out = np.zeros(3 * n)
        reference_eval(self.kernel(), float(t), out, 0)
        return out[:n], out[n:2 * n], out[2 * n:]


@dataclass(frozen=True)
class SumOfSines(_Reference):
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
        return np.concatenate([[REF_SINES, n, m], amp.ravel(), np.atleast_2d(np.asarray(self.omega, float)).ravel(),
                               np.atleast_2d(np.asarray(self.phase, float)).ravel(),
                               np.asarray(self.offset, float)])

    def peak_amplitude(self) -> np.ndarray:
        """Amplitude bound per joint, sum of |amplitude| (the metrics' band reference)."""
        return np.abs(np.atleast_2d(np.asarray(self.amplitude, float))).sum(axis=1)



@dataclass(frozen=True)
class Quintic(_Reference):
    """Rest-to-rest move from q0 to q1 over [t0, t1] with s = 10 tau^3 - 15 tau^4 + 6 tau^5; held outside."""

    q0: tuple
    q1: tuple
    t0: float
    t1: float

    def __post_init__(self):
        if len(self.q0) != len(self.q1):
            raise ValueError(f"reference.q1: needs {len(self.q0)} entries like q0, got {len(self.q1)}")
        if not (np.isfinite(self.t0) and np.isfinite(self.t1) and self.t1 > self.t0):
            raise ValueError(f"reference.t1: must be after t0 = {self.t0}, got {self.t1}")

    @property
    def n(self) -> int:
        return len(self.q0)

    def kernel(self) -> np.ndarray:
        return np.concatenate([[REF_QUINTIC, self.n, self.t0, self.t1], np.asarray(self.q0, float),
                               np.asarray(self.q1, float)])

    def peak_amplitude(self) -> np.ndarray:
        """|q1 - q0| per joint (or 1e-3 rad for a joint that does not move)."""
        d = np.abs(np.asarray(self.q1, float) - np.asarray(self.q0, float))
        return np.where(d > 0, d, 1e-3)


@dataclass(frozen=True)
class SampledReference(_Reference):
    """A clamped cubic spline through samples (t_k, q_k) (for example a CSV file); held outside."""

    t: tuple
    q: tuple   # (len(t), n)

    def __post_init__(self):
        t = np.asarray(self.t, float)
        q = np.asarray(self.q, float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("reference.t: needs at least 2 strictly increasing times")
        if q.ndim != 2 or q.shape[0] != t.size:
            raise ValueError(f"reference.q: needs one row per time ({t.size}), got shape {q.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise ValueError("reference: samples must be finite")

    @property
    def n(self) -> int:
        return np.asarray(self.q).shape[1]

    def kernel(self) -> np.ndarray:
        from scipy.interpolate import CubicSpline
        t = np.asarray(self.t, float)
        q = np.asarray(self.q, float)
        cs = CubicSpline(t, q, bc_type="clamped", axis=0)
        # scipy: c[p, k, i] multiplies (t - t_k)^(3 - p)
        coef = np.stack([cs.c[3], cs.c[2], cs.c[1], cs.c[0]], axis=1)     # (nk - 1, 4, n), power ascending
        return np.concatenate([[REF_SPLINE, self.n, t.size], t, coef.ravel()])

    def peak_amplitude(self) -> np.ndarray:
        q = np.asarray(self.q, float)
        a = 0.5 * (q.max(axis=0) - q.min(axis=0))
        return np.where(a > 0, a, 1e-3)

    @classmethod
    def from_csv(cls, path, columns=None) -> "SampledReference":
        """CSV with a header: a column ``t`` and one column per joint (``columns`` picks them)."""
        import pandas as pd
        from pathlib import Path
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"reference.file: no such file {str(p)!r}")
        df = pd.read_csv(p)
        if "t" not in df.columns:
            raise ValueError(f"reference.file: {p.name} needs a 't' column, has {list(df.columns)}")
        cols = list(columns) if columns else [c for c in df.columns if c != "t"]
        missing = [c for c in cols if c not in df.columns]
        if missing:
            raise ValueError(f"reference.columns: {missing} not in {p.name} (columns {list(df.columns)})")
        return cls(tuple(df["t"].to_numpy(float)), tuple(map(tuple, df[cols].to_numpy(float))))


def section6_reference(n: int = 2) -> SumOfSines:
    """q_d,i = 1/(10 pi) sin(10 pi t + pi/6) rad, section 6 (as printed)."""
    return SumOfSines(amplitude=[[1.0 / (10.0 * math.pi)]] * n, omega=[[10.0 * math.pi]] * n,
                      phase=[[math.pi / 6.0]] * n, offset=[0.0] * n)
