"""The sampled-data form of the control laws: one discretisation, shared by
:class:`flexjoint.controllers.Controller.step` and the ``Sampled`` engine (simulation/sampled.py).

At sample k the law is evaluated once at the measurement and the reference of
t_k (the registered law's kernel: u_k, the signals, and the controller-state
derivative f_k), and
the controller state is advanced over the sample Ts by one of four rules:

- ``euler`` (the default): xc_(k+1) = xc_k + Ts f_k for every state.  For the
  differential filters (19)-(21) this is v_k = B (xbar_k - xbar_(k-1)) + (1 - A Ts) v_(k-1):
  a sampled ramp gives v = B/A xbar' exactly, the continuous filter's gain, at every Ts < 2/A.
- ``zoh``: the filters (20) solved exactly for an input held over the sample,
  y_(k+1) = e^(-A Ts) y_k + (e^(-A Ts) - 1) B xbar_k; Euler for the rest.
- ``tustin``: the filters by the trapezoidal (bilinear) rule with the input held,
  y_(k+1) = y_k + Ts / (1 + A Ts / 2) y'_k; Euler for the rest.
- ``rk4-held``: classical RK4 over the sample for the whole controller state,
  the measurement AND the reference held at t_k.

Why Euler is the default (measured in docs/realism.md, "How the law is
discretised"): the filters' inputs are samples of signals that move during the
sample, not held signals.  The held-input rules (zoh, tustin, rk4-held) give a
sampled ramp the gain A Ts / (1 - e^(-A Ts)), 1 + A Ts / 2 and about the former,
so the velocity estimate of (38) is 58 %, 50 % and 58 % too large at
A Ts = 1 (A = 1000, 1 kHz), and the loop loses its margin; Euler's is exact.
"""
from __future__ import annotations

import math

from .._jit import njit
from .._layout import work_layout
from ..simulation.reference import reference_eval
from .registry import get, law_call, law_n_signals, law_state_size

EULER = 0
ZOH = 1
TUSTIN = 2
RK4_HELD = 3
#: the discretisations by name (scenario key simulation.discretisation, Sampled, Controller)
DISCRETISATIONS = {"euler": EULER, "zoh": ZOH, "tustin": TUSTIN, "rk4-held": RK4_HELD}
DEFAULT = "euler"


def discretisation_code(name: str, label: str = "discretisation") -> int:
    """The kernel code of a discretisation name; ValueError naming ``label`` otherwise."""
    try:
        return DISCRETISATIONS[name]
    except (KeyError, TypeError):
        raise ValueError(f"{label}: must be one of {sorted(DISCRETISATIONS)}, got {name!r}") from None


def scratch_size(law, n: int, n_par: int) -> int:
    """Entries of the scratch array of :func:`sample_kernel` for registered ``law``: RK4 stages, u and the
    signals saved."""
    law = get(law) if isinstance(law, str) else law
    nc = law.state_size(n, n_par)
    return 5 * nc + n + len(law.signals) * n


@njit(nrt=False)
def _filter_factor(method, a):
    """Step factor g of y_(k+1) = y_k + g Ts y'_k for a filter state of rate a = A Ts (see the docstring)."""
    if method == ZOH:
        if a < 1e-8:
            return 1.0 - 0.5 * a
        return -math.expm1(-a) / a             # (1 - e^(-A Ts)) / (A Ts): the exact solution of (20), input held
    if method == TUSTIN:
        return 1.0 / (1.0 + 0.5 * a)           # trapezoidal rule on (20), input held
    return 1.0                                 # forward Euler


@njit(nrt=False, ir_inline=True)   # typed in its callers (the sampled engine, controller_step): no level of its own
def sample_kernel(method, lp, xc, dxc, sig, w, Ts, advance, scratch, rates, law_, kind_, n_, n_par_, n_mc_):
    """One sample of the law: u_k -> w[wl.u:], signals -> sig, f_k -> dxc; then (if ``advance``) xc over Ts.

    The measurement (wl.meas) and the reference (wl.ref) of t_k must be in w.
    ``rates``: the linear rate A (1/s) of each state entry that is a filter state
    (registry.Law.rates), 0 for the others; only zoh and tustin read it.
    """
    z = int(0)                          # int64 offsets: one compilation of the law serves every caller
    wl = work_layout(kind_, n_, n_par_, n_mc_)
    n = wl.n
    nc = law_state_size(law_, n_, n_par_)
    nsig = law_n_signals(law_) * n
    rk4 = advance and method == RK4_HELD
    xt = 0                              # rk4-held's scratch: the stage state, the four slopes, u_k, signals
    kk = nc
    us = 5 * nc
    ss = us + n
    # One call site of the law for every stage: each call site is a copy of the law in the machine code
    # (the engines inline it), and the law is the largest part of every engine that runs this.
    for st in range(4 if rk4 else 1):
        if st == 0:
            src, dst, do = xc, dxc, z                 # f_k at xc_k -> dxc
        else:
            c = 1.0 if st == 3 else 0.5
            for i in range(nc):
                scratch[xt + i] = xc[i] + c * Ts * scratch[kk + (st - 1) * nc + i]
            src, dst, do = scratch, scratch, kk + st * nc
        law_call(law_, lp, src, z, dst, do, sig, z, w, z, 1, 0, kind_, n_, n_par_, n_mc_)
        if st == 0 and rk4:
            for i in range(n):
                scratch[us + i] = w[wl.u + i]
            for i in range(nsig):
                scratch[ss + i] = sig[i]
            for i in range(nc):
                scratch[kk + i] = dxc[i]
    if not advance:
        return
    if rk4:
        for i in range(nc):
            xc[i] += Ts / 6.0 * (scratch[kk + i] + 2.0 * scratch[kk + nc + i] + 2.0 * scratch[kk + 2 * nc + i]
                                 + scratch[kk + 3 * nc + i])
        for i in range(n):
            w[wl.u + i] = scratch[us + i]         # u_k and the signals of t_k, not of the last stage
        for i in range(nsig):
            sig[i] = scratch[ss + i]
        return
    for i in range(nc):
        g = _filter_factor(method, rates[i] * Ts) if method != EULER else 1.0
        xc[i] += g * Ts * dxc[i]                  # filters (20): g of the rule; the rest (36), (37): Euler


#: status codes of :func:`controller_step`, checked before anything is changed
ST_OK = 0
ST_NOT_RESET = 1
ST_T = 2
ST_T_ORDER = 3
ST_DT = 4
ST_INPUT = 5          # + k: the k-th measured / reference vector holds NaN or inf


@njit(nrt=False, ir_inline=True)   # typed in its callers (guarded_step, the MuJoCo loop): no level of its own
def controller_step(method, lp, rp, ref_given, xc, dxc, sig, w, scratch, rates, meta, t, dt, advance,
                    q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot, law_, kind_, n_, n_par_, n_mc_):
    """Controller.step (advance = 1) and reset's torque (advance = 0) in one compiled call.

    meta = (time of the last sample, reset?, full-state?, may the next t equal it?).  Every input is
    checked first: on a bad one the status says which, and nothing is changed.
    """
    wl = work_layout(kind_, n_, n_par_, n_mc_)
    n = wl.n
    full = meta[2] != 0.0
    if not (abs(t) < math.inf):
        return ST_T
    if advance:
        if meta[1] == 0.0:
            return ST_NOT_RESET
        if not (t > meta[0] or (meta[3] != 0.0 and t == meta[0])):    # the first step may be at reset's t
            return ST_T_ORDER
        if not (dt > 0.0 and dt < math.inf):
            return ST_DT
    for i in range(n):
        if not (abs(q[i]) < math.inf):
            return ST_INPUT + 0
        if not (abs(theta[i]) < math.inf):
            return ST_INPUT + 1
        if full and not (abs(qdot[i]) < math.inf):
            return ST_INPUT + 2
        if full and not (abs(thetadot[i]) < math.inf):
            return ST_INPUT + 3
        if ref_given and not (abs(q_d[i]) < math.inf):
            return ST_INPUT + 4
        if ref_given and not (abs(q_d_dot[i]) < math.inf):
            return ST_INPUT + 5
        if ref_given and not (abs(q_d_ddot[i]) < math.inf):
            return ST_INPUT + 6
    for i in range(n):
        w[wl.meas + i] = q[i]
        w[wl.meas + n + i] = theta[i]
        w[wl.meas + 2 * n + i] = qdot[i] if full else math.nan      # output feedback: never read
        w[wl.meas + 3 * n + i] = thetadot[i] if full else math.nan
    if ref_given:
        for i in range(n):
            w[wl.ref + i] = q_d[i]
            w[wl.ref + n + i] = q_d_dot[i]
            w[wl.ref + 2 * n + i] = q_d_ddot[i]
    else:
        reference_eval(rp, t, w, wl.ref)
    sample_kernel(method, lp, xc, dxc, sig, w, dt, advance, scratch, rates, law_, kind_, n_, n_par_, n_mc_)
    meta[0] = t
    return ST_OK
