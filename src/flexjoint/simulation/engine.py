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

from .._jit import literal_entry, njit, py
from .._rk4 import rk4_stage_state, rk4_update
from .._layout import CODE_FULL_STATE, CODE_GIVEN, work_layout
from ..controllers.laws import law_initial_state
from ..controllers.registry import law_call, law_of, law_writes_trig
from ..models.plant import plant_kernel
from ..models.plant import plant_state_size
from .disturbance import disturbance_eval
from .reference import reference_eval

STATUS_OK = 0
STATUS_DIVERGED = 1


@njit(nrt=False, ir_inline=True)
def load_measurement(full_state, n, x, w, wl, l=0, S=1):
    """What the law may read: q, theta always; q', theta' only for a full-state law (else NaN).

    Entry k of x at l + k S (lanes, flexjoint/_layout.py); wl's offsets already hold l and S.
    """
    for i in range(n):                 # one loop over the joints (two loops of 2n: LLVM left one rolled)
        w[wl.meas + i * S] = x[l + i * S]
        w[wl.meas + (n + i) * S] = x[l + (n + i) * S]
        w[wl.meas + (2 * n + i) * S] = x[l + (2 * n + i) * S] if full_state == 1 else math.nan
        w[wl.meas + (3 * n + i) * S] = x[l + (3 * n + i) * S] if full_state == 1 else math.nan


def closed_loop_rhs(t, x, seg, pp, lp, rp, levels, dp, dx, do, sig, so, w, wl):
    """d/dt of (plant state, controller state) at time t on disturbance segment ``seg`` -> dx[do:], and the
    law's signals -> sig[so:].  For many evaluations of one closed loop, :func:`rhs_evaluator`."""
    rhs_evaluator(pp, lp, rp, levels, dp, seg, w, wl, np.size(x))(t, x, dx, do, sig, so)


def rhs_evaluator(pp, lp, rp, levels, dp, seg, w, wl, nx):
    """f(t, x, dx, do=0, sig=None, so=0): the closed loop's right-hand side at (t, x) -> dx[do:do + nx] (and
    the law's signals -> sig[so:]), with the arrays allocated and the compiled entry looked up once.

    It is evaluated by :func:`rk4_core` itself, the engine that every run compiles, so that no second
    compiled function holds the whole closed loop (each one generates machine code for all it calls: for
    the Panda a separate right-hand side cost a cold start 5-6 s).  The run is one step of length zero from
    (t, x) on a one-segment copy of segment ``seg`` (``levels[seg]``), with blowup = -1, so that its first
    update is refused and the engine returns after that step's stages.  The first stage is f(t, x), at
    kk[:nx], with exactly the arithmetic of a run's; its signals are recorded in row 0; the work array w
    holds what the last stage left there.
    """
    n = wl.n
    n_signals = len(law_of(lp).signals)
    nsig = n_signals * n
    bounds = np.zeros(2)
    xr, xt, kk, sg = np.zeros(nx), np.empty(nx), np.empty(4 * nx), np.empty(nsig)
    T_out, X_out, U_out, S_out, TAU_out, QD_out = allocate_outputs(2, nx, n, n_signals)
    args = (np.ascontiguousarray(pp, dtype=float)[None, :], lp, rp, bounds, _ONE_STEP,
            np.ascontiguousarray(np.asarray(levels, float)[seg:seg + 1]), np.ascontiguousarray(dp, dtype=float),
            xr, 1, -1.0, T_out, X_out, U_out, S_out, TAU_out, QD_out, w, xt, kk, sg, *law_dims(pp, lp))
    entry = literal_entry(rk4_core, args, tuple(range(len(args) - 5, len(args))))

    def f(t, x, dx, do=0, sig=None, so=0):
        bounds[0] = bounds[1] = t
        xr[:] = x
        entry(*args)
        dx[do:do + nx] = kk[:nx]
        if sig is not None:
            sig[so:so + nsig] = S_out[0]
    return f


_ONE_STEP = np.ones(1, dtype=np.int64)


def closed_loop_segments(plant, controller, reference, disturbance, x0, T: float, nominal=None):
    """One run's closed loop as plain functions, for references and studies outside the engines (scipy's
    solve_ivp, benchmarks/adaptive.py, benchmarks/stiff.py): (bounds, x, fs) with the disturbance's
    segment bounds over [0, T], the full start state x (plant state ``x0``, then the controller's reset from
    it) and per segment fs[s](t, y) -> dy/dt, a new array (:func:`rhs_evaluator` on that segment; each
    keeps its evaluator as ``fs[s].evaluator``, the in-place form rhs(t, y, dy))."""
    from .disturbance import Disturbance
    dist = disturbance or Disturbance(n=plant.n)
    pp, lp, rp = plant.kernel(), controller.kernel(nominal or plant), reference.kernel()
    bounds, levels, dp = dist.kernel(T)
    x0 = np.asarray(x0, float)
    x = np.concatenate([x0, initial_controller_state(pp, lp, rp, x0)])
    wl = py(work_layout)(int(pp[0]), plant.n, int(lp[4]), int(lp[5]))
    w = np.zeros(wl.size)
    fs = []
    for seg in range(len(bounds) - 1):
        ev = rhs_evaluator(pp, lp, rp, levels, dp, seg, w, wl, x.size)

        def f(t, y, ev=ev):
            dy = np.empty(y.size)
            ev(t, y, dy)
            return dy
        f.evaluator = ev
        fs.append(f)
    return np.asarray(bounds, float), x, fs


@njit(nrt=False, ir_inline=True)
def closed_loop_kernel(t, x, seg, pp, lp, rp, levels, dp, dx, do, sig, so, w, inputs,
                       l, S_, code_, law_, kind_, n_, n_par_, n_mc_):
    """The closed loop's right-hand side (:func:`closed_loop_rhs`) for the literal law id law_ and dimensions
    (kind_, n_, n_par_, n_mc_), inlined into the engines that call it (rk4_core, the batch lanes): a
    function of its own would generate the machine code of the whole closed loop once more on a cold start.

    ``inputs`` False reuses the reference and disturbance already in w (RK4's
    third stage is at the same time as its second; the lanes evaluate them
    outside, simulation/lanes.py).  (l, S_, code_): lane, stride and law code,
    as the law kernels' (controllers/registry.py); do and so count rows.
    """
    wl = work_layout(kind_, n_, n_par_, n_mc_, S_, l)
    n = wl.n
    if inputs:
        reference_eval(rp, t, w, wl.ref)
        disturbance_eval(levels, seg, dp, t, w, wl.tau_d)
    full = (1 if code_ & CODE_FULL_STATE else 0) if code_ & CODE_GIVEN else int(lp[l + S_])
    load_measurement(full, n, x, w, wl, l, S_)
    npl = plant_state_size(n)         # the plant's state first, then the law's
    law_call(law_, lp, x, npl, dx, do + npl, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_)
    # the law measured q exactly: the plant reads the law's trig block when the law writes one
    plant_kernel(pp, x, dx, do, w, l, S_, code_, kind_, n_, n_par_, n_mc_, law_writes_trig(law_))


@njit(nrt=False, ir_inline=True)
def _record(r, t, x, sig, w, wl, T_out, X_out, U_out, S_out, TAU_out, QD_out):
    """Row r of the outputs.  Each output records as many leading entries as it has columns: the batch
    engine keeps only q, u and q_d (X_out with n columns, S_out and TAU_out with none).  U_out's first n
    columns get u; its columns n .. 2n - 1, where it has them, are the applied-torque integrals of
    :func:`accumulate_applied`, which the engines add to row by row."""
    T_out[r] = t
    for i in range(X_out.shape[1]):
        X_out[r, i] = x[i]
    for i in range(min(U_out.shape[1], wl.n)):
        U_out[r, i] = w[wl.u + i]
    for i in range(TAU_out.shape[1]):
        TAU_out[r, i] = w[wl.tau_d + i]
    for i in range(QD_out.shape[1]):
        QD_out[r, i] = w[wl.ref + i]
    for i in range(S_out.shape[1]):
        S_out[r, i] = sig[i]


@njit(nrt=False, ir_inline=True)
def accumulate_applied(U_out, r, a, w, u_at, n):
    """U_out[r, n + i] += a w[u_at + i] for i < n: the integral of the applied torque u (at w[u_at:]) over row
    r's interval [t_r, t_r+1), a = the quadrature weight times the step (RK4: h/6, h/3, h/3, h/6 for its four
    stages; a held torque: h).  Nothing where U_out has only n columns (the batch, the right-hand side
    alone) or before the first row."""
    if U_out.shape[1] >= 2 * n and r >= 0:
        for i in range(n):
            U_out[r, n + i] += a * w[u_at + i]


def applied_torque(T, U, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, u_applied) from the engines' U (rows, 2n): u = its first n columns; u_applied[r] = the mean of the
    applied torque over [t_r, t_r+1) (the integral of columns n.. over the interval's length); the last row,
    with no interval after it, repeats u there."""
    u = np.ascontiguousarray(U[:, :n])
    ua = u.copy()
    if len(T) > 1:
        ua[:-1] = U[:-1, n:2 * n] / np.diff(T)[:, None]
    return u, ua


def dims(pp) -> tuple[int, int, int, int]:
    """The robot's kind and dimensions (kind, n, n_par, n_mc) from its packed plant: the kernels' last four
    arguments, compiled in as constants (flexjoint._jit.call_with_dims)."""
    return int(pp[0]), int(pp[1]), int(pp[2]), int(pp[3])


def law_dims(pp, lp) -> tuple[int, int, int, int, int]:
    """(law id, kind, n, n_par, n_mc): the closed-loop kernels' last five arguments (call_with_dims, extra=1)."""
    return int(lp[0]), *dims(pp)


def work_size(pp) -> int:
    """Entries of the work space for the robot of packed plant ``pp``."""
    return py(work_layout)(*dims(pp)).size


@njit(nrt=False, nogil=True)     # releases the GIL: independent runs side by side in threads (the Floquet maps)
def rk4_core(PPs, lp, rp, bounds, steps, levels, dp, x, record_every, blowup,
             T_out, X_out, U_out, S_out, TAU_out, QD_out, w, xt, kk, sig, law_, kind_, n_, n_par_, n_mc_):
    """Integrate the closed loop on preallocated work arrays; returns (status, steps taken, failing state index,
    rows recorded).  Classical RK4, no reference counting inside.

    ``PPs`` holds the packed plant of every segment (nseg rows): the plant may
    change at a segment edge (a payload picked up mid-run); the law keeps the
    nominal model it was built with.  Divergence: a plant state beyond
    ``blowup`` or any non-finite state.

    law_ is the law's registry id, (kind_, n_, n_par_, n_mc_) the robot's dimensions.  Called through
    :func:`flexjoint._jit.call_with_dims` with extra=1 (or with literal ints from compiled
    code), numba compiles the loop and every kernel below it for them:
    unrolled n-loops and constant offsets, 1.6 times faster than with
    run-time dimensions.
    """
    wl = work_layout(kind_, n_, n_par_, n_mc_)
    n = wl.n
    nx = x.shape[0]
    k = 0
    r = int(0)                        # int(0): a literal 0 would have numba compile _record twice (0 and int64)
    until_record = 0                  # steps to the next recorded one (a countdown: no integer division per step)
    nseg = steps.shape[0]
    for seg in range(nseg):
        t0 = bounds[seg]
        h = (bounds[seg + 1] - t0) / steps[seg]
        pp = PPs[seg]
        last = seg == nseg - 1
        for j in range(steps[seg] + (1 if last else 0)):
            final = last and j == steps[seg]
            t = bounds[nseg] if final else t0 + j * h
            for st in range(4):
                c = 0.0 if st == 0 else (1.0 if st == 3 else 0.5)
                rk4_stage_state(x, xt, kk, st, h, nx)
                closed_loop_kernel(t + c * h, xt, seg, pp, lp, rp, levels, dp, kk, st * nx,
                                   sig, int(0), w, st != 2, int(0), 1, 0, law_, kind_, n_, n_par_, n_mc_)
                # Every stage writes its signals at sig[0:]: stage 0's are recorded before stage 1 runs.
                # int(0), not 0: a literal 0 would make numba compile the law a second time, for it.
                if st == 0:
                    if final or until_record == 0:
                        _record(r, t, x, sig, w, wl, T_out, X_out, U_out, S_out, TAU_out, QD_out)
                        r += 1
                        until_record = record_every
                    until_record -= 1
                    if final:
                        break
                # the torque this stage applies, in RK4's quadrature of its integral over the step
                accumulate_applied(U_out, r - 1, (h / 3.0 if st == 1 or st == 2 else h / 6.0), w, wl.u, n)
            if final:
                break
            k += 1
            bad = rk4_update(x, kk, h, nx, plant_state_size(n), blowup)
            if bad >= 0:
                T_out[r] = t + h                # the failing state, for the caller to show
                for ii in range(X_out.shape[1]):
                    X_out[r, ii] = x[ii]
                return STATUS_DIVERGED, k, bad, r
    return STATUS_OK, k, -1, r


def time_grid(T: float, dt: float, edges) -> tuple[np.ndarray, np.ndarray]:
    """Segment bounds (0, edges..., T) and the number of equal steps in each (step <= dt).

    Edges are sorted and de-duplicated; those outside (0, T) are dropped.
    """
    inner = sorted({float(e) for e in edges if 0.0 < e < T})
    bounds = np.array([0.0, *inner, T], float)
    lengths = np.diff(bounds)
    steps = np.maximum(1, np.ceil(lengths / dt - 1e-9)).astype(np.int64)
    return bounds, steps


def initial_controller_state(pp, lp, rp, x_plant0, t0: float = 0.0) -> np.ndarray:
    """Controller state reset from the first measurement (q(0), theta(0) [, velocities])."""
    n = int(pp[1])
    n_par = int(lp[4])
    wl = py(work_layout)(int(pp[0]), n, n_par, int(pp[3]))
    w = np.zeros(wl.size)
    reference_eval(rp, t0, w, wl.ref)
    py(load_measurement)(int(lp[1]), n, np.ascontiguousarray(x_plant0, dtype=float), w, wl)
    xc = np.zeros(law_of(lp).state_size(n, n_par))
    law_initial_state(lp, xc, w, wl)
    return xc


def allocate_outputs(R: int, nx: int, n: int, n_signals: int, applied: bool = False):
    """The arrays rk4_core records into: T, X (plant + controller state), U, signals, tau_d, q_d; U with 2n
    columns when ``applied`` (u, then the applied torque's integrals: :func:`applied_torque`)."""
    return (np.zeros(R), np.zeros((R, nx)), np.zeros((R, 2 * n if applied else n)), np.zeros((R, n_signals * n)),
            np.zeros((R, n)), np.zeros((R, n)))


def n_records(total_steps: int, every: int) -> int:
    """Rows recorded: steps k = 0, m, 2m, ... below N, then the final time."""
    return (total_steps - 1) // every + 2
