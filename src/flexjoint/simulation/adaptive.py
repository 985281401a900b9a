"""Error-controlled stepping of the closed loop: the Dormand-Prince 5(4) pair, compiled with numba.

The pair (Dormand & Prince 1980, "A family of embedded Runge-Kutta formulae",
J. Comput. Appl. Math. 6: the tableau below, as printed in Hairer, Norsett &
Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., Table II.5.2)
advances with the fifth-order solution (local extrapolation) and estimates the
local error by its difference from the embedded fourth-order one.  Its seventh
stage is the first stage of the next step (first same as last, FSAL): six
right-hand sides per accepted step.

Error norm (HNW I, eq. (II.4.11)): err = sqrt(mean_i (est_i / sc_i)^2) with
sc_i = atol_i + rtol max(|x_i|, |x_new_i|); a step is accepted when err <= 1.
The tolerances are in the units of each state entry: atol in rad for q and
theta, rad/s for their rates, the controller state's own units for its entries
(state_names lists them); rtol is relative.

Step-size control: the PI ("stabilised") controller of HNW I, Sec. II.4 and
the DOPRI5 code (Gustafsson 1991; Hairer's constants beta = 0.04,
alpha = 1/5 - 0.75 beta, safety 0.9, ratio in [0.2, 10]); after a rejection
the step does not grow.  The first trial step is the automatic RK4 step
(simulation/stepsize.py::choose_dt, from the closed loop's eigenvalues at t = 0)
in place of HNW's starting-step algorithm: it is known already, and the
controller corrects it within a step or two.

Dense output: Hairer's fourth-order continuous extension of the pair
(HNW I, Sec. II.6, and the CONTD5 routine of DOPRI5, coefficients d1..d7).
Each recorded row is the interpolated state at the record time and the law's
outputs (u, signals, q_d, tau_d) evaluated there: one more right-hand side per
row that does not fall on a step's end.

Discontinuities: the run is split into segments at every disturbance edge and
plant change (engine.time_grid's bounds); a step that would pass a segment's
end is shortened to land on it exactly (HNW's "1.01 h" rule), and the next
segment starts with a fresh first stage (FSAL does not cross a jump).  A row
recorded at a segment's edge is the next segment's, as in the RK4 engine.

Divergence: an accepted state with a plant entry beyond ``blowup`` or any
non-finite entry (the RK4 engine's rule).  A non-finite error estimate rejects
the step; a step below 1e-14 (1 + |t|) returns STATUS_STEP_TOO_SMALL.

There is one implementation: with ``NUMBA_DISABLE_JIT=1`` the same function
runs as plain Python.
"""
from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .._layout import work_layout
from ..models.plant import plant_state_size
from .engine import STATUS_DIVERGED, STATUS_OK, _record, closed_loop_kernel

STATUS_STEP_TOO_SMALL = 2
STATUS_TOO_MANY_STEPS = 3

# Dormand & Prince (1980), the DOPRI5(4) tableau (HNW I, Table II.5.2): nodes c, coefficients A (row s: stage s,
# stages counted from 0), fifth-order weights B (= row 6 of A: FSAL).
C = np.array([0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0])
A = np.zeros((7, 6))
A[1, 0] = 1.0 / 5.0
A[2, :2] = (3.0 / 40.0, 9.0 / 40.0)
A[3, :3] = (44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0)
A[4, :4] = (19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0)
A[5, :5] = (9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0)
A[6, :6] = (35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0)
# b - b_hat, the error estimate's weights over k1..k7 (HNW's DOPRI5: E1, E3..E7)
E = np.array([71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0])
# the continuous extension's d1..d7 (HNW I, Sec. II.6; DOPRI5's CONTD5), d2 = 0
D = np.array([-12715105075.0 / 11282082432.0, 0.0, 87487479700.0 / 32700410799.0,
              -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
              -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0])

# the PI controller (HNW I, Sec. II.4; DOPRI5's defaults)
SAFE = 0.9
FAC_MIN = 0.2                  # the step shrinks at most 5-fold ...
FAC_MAX = 10.0                 # ... and grows at most 10-fold per step
BETA = 0.04
ALPHA = 0.2 - 0.75 * BETA      # 1/(q + 1) - 0.75 beta, q = 4 the order of the error estimate

# phases of the one evaluation site (see dopri5_core)
_START = 0                     # first stage at a segment's start
_STAGE = 1                     # stages 2..7 of a step
_ROW = 2                       # a recorded row inside an accepted step


@njit(nrt=False, ir_inline=True)
def _stage_state(s, x, xt, kk, h, nx):
    """xt = x + h sum_j A[s, j] k_j, the state of stage s (1..6) of the pair, with the slopes k_j at kk[j nx:].
    One branch per stage with its coefficients as constants: with a loop over a row of A (and stage 7's
    reference evaluated again) a right-hand side of the paper loop took about 1.5x as long."""
    if s == 1:
        for i in range(nx):
            xt[i] = x[i] + h * (A[1, 0] * kk[i])
    elif s == 2:
        for i in range(nx):
            xt[i] = x[i] + h * (A[2, 0] * kk[i] + A[2, 1] * kk[nx + i])
    elif s == 3:
        for i in range(nx):
            xt[i] = x[i] + h * (A[3, 0] * kk[i] + A[3, 1] * kk[nx + i] + A[3, 2] * kk[2 * nx + i])
    elif s == 4:
        for i in range(nx):
            xt[i] = x[i] + h * (A[4, 0] * kk[i] + A[4, 1] * kk[nx + i] + A[4, 2] * kk[2 * nx + i]
                                + A[4, 3] * kk[3 * nx + i])
    elif s == 5:
        for i in range(nx):
            xt[i] = x[i] + h * (A[5, 0] * kk[i] + A[5, 1] * kk[nx + i] + A[5, 2] * kk[2 * nx + i]
                                + A[5, 3] * kk[3 * nx + i] + A[5, 4] * kk[4 * nx + i])
    else:                          # the fifth-order solution (A[6, 1] = 0)
        for i in range(nx):
            xt[i] = x[i] + h * (A[6, 0] * kk[i] + A[6, 2] * kk[2 * nx + i] + A[6, 3] * kk[3 * nx + i]
                                + A[6, 4] * kk[4 * nx + i] + A[6, 5] * kk[5 * nx + i])


@njit(nrt=False, ir_inline=True)
def _next_step(t, h, hmax, tend):
    """(h, t + h, lands): the trial step from t, at most hmax, shortened to land on the segment's end tend when
    it would pass it or leave less than 1 % of a step (HNW's DOPRI5 rule)."""
    h = min(h, hmax)
    if t + 1.01 * h >= tend:
        return tend - t, tend, True
    return h, t + h, False


@njit(nrt=False)
def dopri5_core(PPs, lp, rp, bounds, levels, dp, x, t_rec, rtol, atol, h0, hmax, max_steps, blowup,
                T_out, X_out, U_out, S_out, TAU_out, QD_out, w, xt, xn, kk, cont, sig, counts, t_steps,
                law_, kind_, n_, n_par_, n_mc_):
    """Integrate the closed loop with Dormand-Prince 5(4) steps (the module docstring); returns (status, index
    of the failing state entry or -1, rows recorded).  counts <- (accepted steps, rejected steps, right-hand
    sides, of which for rows inside a step).

    x: the start state, overwritten with the end state.  t_rec: the record times, increasing, from
    bounds[0] to bounds[-1].  rtol (scalar) and atol (one entry per state entry): the tolerances.
    h0: the first trial step, hmax: the largest step, max_steps: the most steps (accepted or not).
    Work arrays: xt, xn (nx), kk (8 nx: the seven stages and one row evaluation), cont (5 nx: the dense
    output of the last accepted step), sig (the law's signals).  t_steps: the accepted steps' end times, as many
    as it holds (size 0: none kept).  (law_, kind_, n_, n_par_, n_mc_): as
    engine.rk4_core's, compiled in through call_with_dims(extra=1).

    The closed loop is evaluated at one call site (a loop over phases): each site of an IR-inlined
    kernel is compiled again, and the closed loop is most of a cold start's compile time.
    """
    wl = work_layout(kind_, n_, n_par_, n_mc_)
    n = wl.n
    npl = plant_state_size(n)
    nx = x.shape[0]
    nseg = bounds.shape[0] - 1
    nrec = t_rec.shape[0]
    r = int(0)                     # rows recorded (in order)
    ir = int(0)                    # the next record time
    rows_in = int(0)               # rows of the accepted step: the interior ones end at rows_in ...
    rows_end = int(0)              # ... and its end row, if any, makes rows_end
    seg = int(0)
    pp = PPs[0]
    t = bounds[0]
    tend = bounds[1]
    h, t_new, land = _next_step(t, h0, hmax, tend)
    hnew = h
    err_old = 1e-4
    rejected = False
    accepted = 0
    nrej = 0
    nfev = 0
    nrow = 0                       # of which for rows inside a step
    phase = _START
    s = 1                          # the stage computed in phase _STAGE (1..6: k2..k7)
    while True:
        # ---- the state and time of this evaluation, and where its slope goes
        if phase == _START:
            te = t
            for i in range(nx):
                xt[i] = x[i]
            slot = 0
        elif phase == _STAGE:
            te = t_new if s >= 5 else t + C[s] * h
            _stage_state(s, x, xt, kk, h, nx)
            slot = s
        else:                       # a row at t_rec[ir] inside (t, t_new): the continuous extension
            te = t_rec[ir]
            th = (te - t) / h
            th1 = 1.0 - th
            for i in range(nx):
                xt[i] = cont[i] + th * (cont[nx + i] + th1 * (cont[2 * nx + i] + th * (cont[3 * nx + i]
                                                                                      + th1 * cont[4 * nx + i])))
            slot = 7
        inputs = not (phase == _STAGE and s == 6)    # stage 7 is at stage 6's time: its reference and disturbance
        closed_loop_kernel(te, xt, seg, pp, lp, rp, levels, dp, kk, slot * nx, sig, int(0), w, inputs,
                           int(0), 1, 0, law_, kind_, n_, n_par_, n_mc_)
        nfev += 1
        # ---- what the evaluation was for
        finish = False
        if phase == _ROW:
            nrow += 1
            _record(r, te, xt, sig, w, wl, T_out, X_out, U_out, S_out, TAU_out, QD_out)
            r += 1
            ir += 1
            finish = r >= rows_in
        elif phase == _START:
            if ir < nrec and t_rec[ir] <= t:     # a row at the segment's start: this evaluation's outputs
                _record(r, t, x, sig, w, wl, T_out, X_out, U_out, S_out, TAU_out, QD_out)
                r += 1
                ir += 1
            phase = _STAGE
            s = 1
        elif s < 6:
            s += 1
        else:
            # ---- stage 7 done: xt is the fifth-order solution at t_new, kk[6 nx:] its slope there
            err = 0.0
            for i in range(nx):
                est = 0.0
                for j in range(7):
                    est += E[j] * kk[j * nx + i]
                sc = atol[i] + rtol * max(abs(x[i]), abs(xt[i]))
                err += (h * est / sc) ** 2
            err = math.sqrt(err / nx)                    # HNW I, eq. (II.4.11)
            if err <= 1.0:
                accepted += 1
                if accepted <= t_steps.shape[0]:
                    t_steps[accepted - 1] = t_new
                bad = -1
                for i in range(nx):
                    if not (abs(xt[i]) < (blowup if i < npl else math.inf)):
                        bad = i
                        break
                if bad >= 0:
                    T_out[r] = t_new            # the failing state, for the caller to show
                    for i in range(X_out.shape[1]):
                        X_out[r, i] = xt[i]
                    counts[0], counts[1], counts[2], counts[3] = accepted, nrej, nfev, nrow
                    return STATUS_DIVERGED, bad, r
                # the PI controller (HNW I, Sec. II.4): h_new = h safe err^-alpha err_old^beta, ratio in [0.2, 10]
                fac = max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, err ** ALPHA / err_old ** BETA / SAFE))
                hnew = h / fac
                if rejected:
                    hnew = min(hnew, h)
                rejected = False
                err_old = max(err, 1e-4)
                # the continuous extension of this step (DOPRI5's CONTD5 coefficients)
                for i in range(nx):
                    ydiff = xt[i] - x[i]
                    bspl = h * kk[i] - ydiff
                    cont[i] = x[i]
                    cont[nx + i] = ydiff
                    cont[2 * nx + i] = bspl
                    cont[3 * nx + i] = ydiff - h * kk[6 * nx + i] - bspl
                    acc = 0.0
                    for j in range(7):
                        acc += D[j] * kk[j * nx + i]
                    cont[4 * nx + i] = h * acc
                    xn[i] = xt[i]
                # rows strictly inside (t, t_new), then the row at t_new itself from this stage's outputs
                # (unless t_new is an inner segment edge: the next segment's first stage records that one)
                m = 0
                while ir + m < nrec and t_rec[ir + m] < t_new:
                    m += 1
                rows_in = r + m
                rows_end = rows_in
                if ir + m < nrec and t_rec[ir + m] <= t_new and not (land and seg < nseg - 1):
                    _record(rows_in, t_new, xt, sig, w, wl, T_out, X_out, U_out, S_out, TAU_out, QD_out)
                    rows_end += 1
                if m > 0:
                    phase = _ROW
                else:
                    finish = True
            else:
                # rejected: shrink, not below a fifth (a non-finite estimate counts as the largest error)
                nrej += 1
                hnew = h / min(1.0 / FAC_MIN, err ** ALPHA / SAFE) if err == err else FAC_MIN * h
                rejected = True
                s = 1
                if not (hnew > 1e-14 * (1.0 + abs(t))):
                    counts[0], counts[1], counts[2], counts[3] = accepted, nrej, nfev, nrow
                    bad = -1
                    for i in range(nx):
                        if not (abs(xt[i]) < (blowup if i < npl else math.inf)):
                            bad = i
                            break
                    T_out[r] = t
                    for i in range(X_out.shape[1]):
                        X_out[r, i] = xt[i] if bad >= 0 else x[i]
                    return (STATUS_DIVERGED if bad >= 0 else STATUS_STEP_TOO_SMALL), bad, r
                h, t_new, land = _next_step(t, hnew, hmax, tend)
        if finish:
            # ---- the step's rows are recorded: move to its end
            ir += rows_end - r
            r = rows_end
            for i in range(nx):
                x[i] = xn[i]
            t = t_new
            if land:
                seg += 1
                if seg >= nseg:
                    break
                pp = PPs[seg]
                tend = bounds[seg + 1]
                phase = _START
            else:
                for i in range(nx):           # FSAL: the last stage is the next step's first
                    kk[i] = kk[6 * nx + i]
                phase = _STAGE
            s = 1
            if accepted + nrej >= max_steps:
                counts[0], counts[1], counts[2], counts[3] = accepted, nrej, nfev, nrow
                return STATUS_TOO_MANY_STEPS, -1, r
            h, t_new, land = _next_step(t, hnew, hmax, tend)
    counts[0], counts[1], counts[2], counts[3] = accepted, nrej, nfev, nrow
    return STATUS_OK, -1, r


# ---------------------------------------------------------------- Python side

#: the pair's default tolerances: absolute, in each state entry's unit (rad, rad/s, the controller state's
#: units), and relative.  On the packaged two-link scenarios they hold max |q - q_ref| below 1e-6 rad
#: (docs/performance.md, 'Adaptive stepping'); rtol = 1e-3 does not on soft-joints (2.2e-6 rad: RAC's Phi
#: jumps at ||s|| = l1, which the pair steps across with its error control only, locating no event).
ATOL = 1e-6
RTOL = 1e-4
METHODS = ("rk4", "dopri5")


def check_method(method) -> str:
    """``method`` as given when it is one of :data:`METHODS`, else a one-line ValueError naming it."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"simulation.method: must be 'rk4' (fixed steps, dt) or 'dopri5' (error-controlled "
                         f"steps, rtol/atol), got {method!r}")
    return method


def check_tolerances(rtol, atol, nx: int | None) -> tuple[float, np.ndarray]:
    """(rtol, atol as nx entries) for the pair, or a one-line ValueError naming the bad one.

    rtol in [1e-13, 1) (below, rounding errors of the fifth-order sum dominate); atol a positive finite
    number, or nx of them (plant then controller state, in their own units).  nx None: the state's size is
    not known yet (any number of entries passes).
    """
    if not (math.isfinite(rtol) and 1e-13 <= rtol < 1.0):
        raise ValueError(f"simulation.rtol: must be in [1e-13, 1) for method='dopri5', got {rtol}")
    if not isinstance(rtol, (int, float, np.integer, np.floating)) or isinstance(rtol, (bool, np.bool_)):
        raise ValueError(f"simulation.rtol: must be a number in [1e-13, 1), got {rtol!r}")
    many = "one per state entry" if nx is None else f"{nx} of them"
    if isinstance(atol, (bool, np.bool_, str)):
        raise ValueError(f"simulation.atol: must be a positive number or {many}, got {atol!r}")
    try:
        a = np.asarray(atol, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"simulation.atol: must be a positive number or {many}, got {atol!r}") from None
    if a.ndim == 0:
        a = np.full(1 if nx is None else nx, float(a))
    if (a.ndim != 1 if nx is None else a.shape != (nx,)) or not (np.all(np.isfinite(a)) and np.all(a > 0)):
        raise ValueError(f"simulation.atol: must be a positive finite number or {many} (plant then "
                         f"controller state), got {np.asarray(atol).tolist()}")
    return float(rtol), np.ascontiguousarray(a)


def record_times(bounds, steps, every: int) -> np.ndarray:
    """The times the RK4 engine records at on the grid (bounds, steps): step k = 0, every, 2 every, ... then the
    run's end, with the engine's arithmetic (t0 + j h in each segment).  The pair records on the same grid."""
    ts = []
    k0 = 0
    for seg in range(len(steps)):
        t0 = float(bounds[seg])
        m = int(steps[seg])
        h = (float(bounds[seg + 1]) - t0) / m
        j = np.arange(m)
        keep = (k0 + j) % every == 0
        ts.append(t0 + j[keep] * h)
        k0 += m
    ts.append(np.array([float(bounds[-1])]))
    return np.concatenate(ts)


def integrate(PPs, lp, rp, bounds, levels, dp, x0, t_rec, rtol, atol, h0, hmax, blowup, outputs, n_signals,
              dims5, max_steps: int, keep_steps: int = 0):
    """Run :func:`dopri5_core` on fresh work arrays; returns (status, failing index, rows, x_end, counts,
    step ends).  keep_steps: room for that many accepted steps' end times; the run is repeated with more
    room when it took more (it is deterministic)."""
    from .._jit import call_with_dims
    from .engine import work_size
    nx = x0.size
    n = int(PPs[0][1])
    x = np.ascontiguousarray(x0, dtype=float).copy()
    counts = np.zeros(4, dtype=np.int64)
    t_steps = np.zeros(int(keep_steps))
    status, idx, r = call_with_dims(
        dopri5_core, PPs, lp, rp, bounds, levels, dp, x, t_rec, float(rtol), atol, float(h0), float(hmax),
        int(max_steps), float(blowup), *outputs, np.zeros(work_size(PPs[0])), np.empty(nx), np.empty(nx),
        np.empty(8 * nx), np.empty(5 * nx), np.empty(n_signals * n), counts, t_steps, *dims5, extra=1)
    if keep_steps and counts[0] > keep_steps:
        return integrate(PPs, lp, rp, bounds, levels, dp, x0, t_rec, rtol, atol, h0, hmax, blowup, outputs,
                         n_signals, dims5, max_steps, int(counts[0]))
    return int(status), int(idx), int(r), x, counts, t_steps[:int(counts[0])]
