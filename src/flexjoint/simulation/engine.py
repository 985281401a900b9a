"""Fixed-step RK4 over plant and controller states together, compiled with numba.

There is one implementation: with ``NUMBA_DISABLE_JIT=1`` the same functions
run as plain Python.  ``cache=True`` keeps a second process from compiling
again.  Steps land exactly on every switching time of the disturbance: the
run is split into segments at the edges and each segment into equal steps no
longer than ``dt``.
"""
from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from .._scratch import make_scratch
from ..controllers.laws import N_SIGNALS, law_eval, law_initial_state, state_size
from ..models.plant import plant_rhs
from .disturbance import disturbance_eval
from .reference import reference_eval

STATUS_OK = 0
STATUS_DIVERGED = 1


@njit
def closed_loop_rhs(t, x, seg, pk, lk, rk, levels, sa, sw, sp, dx, sig, ws):
    """d/dt of (plant state, controller state) at time t on disturbance segment ``seg``."""
    n = pk.n
    reference_eval(rk, t, ws.qdes, ws.qdes_d, ws.qdes_dd)
    disturbance_eval(levels, seg, sa, sw, sp, t, ws.tau_d)
    q = x[0:n]
    th = x[n:2 * n]
    if lk.full_state == 1:
        qd = x[2 * n:3 * n]
        thd = x[3 * n:4 * n]
    else:
        qd = ws.nanvec                         # output feedback: velocities are not measured
        thd = ws.nanvec
    law_eval(lk, x[4 * n:], q, th, qd, thd, ws.qdes, ws.qdes_d, ws.qdes_dd, ws.u, dx[4 * n:], sig, ws)
    plant_rhs(pk, x[0:4 * n], ws.u, ws.tau_d, dx[0:4 * n], ws)


@njit
def _record(r, t, x, sig, ws, T_out, X_out, U_out, S_out, TAU_out, QD_out):
    T_out[r] = t
    for i in range(x.shape[0]):
        X_out[r, i] = x[i]
    for i in range(ws.u.shape[0]):
        U_out[r, i] = ws.u[i]
        TAU_out[r, i] = ws.tau_d[i]
        QD_out[r, i] = ws.qdes[i]
    for i in range(sig.shape[0]):
        S_out[r, i] = sig[i]


@njit
def rk4_run(pk, lk, rk, bounds, steps, levels, sa, sw, sp, x0, record_every, blowup,
            T_out, X_out, U_out, S_out, TAU_out, QD_out, ws):
    """Integrate the closed loop; returns (status, step of failure, state index, rows recorded)."""
    nx = x0.shape[0]
    x = x0.copy()
    xt = np.empty(nx)
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    sig = np.empty(S_out.shape[1])
    dummy = np.empty(S_out.shape[1])
    k = 0
    r = 0
    nseg = steps.shape[0]
    for seg in range(nseg):
        t0 = bounds[seg]
        h = (bounds[seg + 1] - t0) / steps[seg]
        for j in range(steps[seg]):
            t = t0 + j * h
            closed_loop_rhs(t, x, seg, pk, lk, rk, levels, sa, sw, sp, k1, sig, ws)
            if k % record_every == 0:
                _record(r, t, x, sig, ws, T_out, X_out, U_out, S_out, TAU_out, QD_out)
                r += 1
            for i in range(nx):
                xt[i] = x[i] + 0.5 * h * k1[i]
            closed_loop_rhs(t + 0.5 * h, xt, seg, pk, lk, rk, levels, sa, sw, sp, k2, dummy, ws)
            for i in range(nx):
                xt[i] = x[i] + 0.5 * h * k2[i]
            closed_loop_rhs(t + 0.5 * h, xt, seg, pk, lk, rk, levels, sa, sw, sp, k3, dummy, ws)
            for i in range(nx):
                xt[i] = x[i] + h * k3[i]
            closed_loop_rhs(t + h, xt, seg, pk, lk, rk, levels, sa, sw, sp, k4, dummy, ws)
            for i in range(nx):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            k += 1
            for i in range(nx):
                if not (abs(x[i]) < blowup):
                    # record the failing state so the caller can show it
                    T_out[r] = t + h
                    for ii in range(nx):
                        X_out[r, ii] = x[ii]
                    return STATUS_DIVERGED, k, i, r
    seg = nseg - 1
    closed_loop_rhs(bounds[nseg], x, seg, pk, lk, rk, levels, sa, sw, sp, k1, sig, ws)
    _record(r, bounds[nseg], x, sig, ws, T_out, X_out, U_out, S_out, TAU_out, QD_out)
    r += 1
    return STATUS_OK, k, -1, r


def time_grid(T: float, dt: float, edges) -> tuple[np.ndarray, np.ndarray]:
    """Segment bounds (0, edges..., T) and the number of equal steps in each (step <= dt)."""
    bounds = np.array([0.0, *[e for e in edges if 0.0 < e < T], T], float)
    lengths = np.diff(bounds)
    steps = np.maximum(1, np.ceil(lengths / dt - 1e-9)).astype(np.int64)
    return bounds, steps


def initial_controller_state(pk, lk, rk, x_plant0, t0: float = 0.0) -> np.ndarray:
    """Controller state reset from the first measurement (q(0), theta(0) [, velocities])."""
    n = pk.n
    ws = make_scratch(n, lk.n_par)
    qdes = np.zeros(n), np.zeros(n), np.zeros(n)
    reference_eval(rk, t0, *qdes)
    xc = np.zeros(state_size(n, lk.n_par))
    sig = np.zeros(N_SIGNALS * n)
    qd = x_plant0[2 * n:3 * n] if lk.full_state else np.full(n, np.nan)
    thd = x_plant0[3 * n:4 * n] if lk.full_state else np.full(n, np.nan)
    law_initial_state(lk, x_plant0[:n].copy(), x_plant0[n:2 * n].copy(), np.ascontiguousarray(qd),
                      np.ascontiguousarray(thd), *qdes, xc, np.zeros(n), np.zeros_like(xc), sig, ws)
    return xc


def n_records(total_steps: int, every: int) -> int:
    """Rows recorded: steps k = 0, m, 2m, ... below N, then the final time."""
    return (total_steps - 1) // every + 2
