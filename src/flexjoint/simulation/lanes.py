"""W runs stepped together in SIMD lanes: the batch engine's RK4 (simulation/batch.py).

A batch member is a scalar RK4 run whose cost is arithmetic (docs/performance.md):
one run per core cannot go faster than the scalar floor.  Here W members of a
batch share one buffer, entry k of lane l at l + k W (flexjoint/_layout.py), and
every stage evaluates the same compiled right-hand side (engine.closed_loop_kernel,
the one implementation of the law and the plant) for lanes l = 0 .. W - 1 in one
loop.  All lanes read the same rows at constant offsets and run the same control
flow (the law's switches are compiled in as a literal code, _layout.law_code), so
that LLVM's loop vectoriser turns the loop into SIMD code (AVX2: 4 lanes per
instruction; what that took is in docs/performance-notes.md, "SIMD lanes").
The arithmetic of each lane is that of the single-run engine, operation for
operation (no reassociation), so a lane's results equal the single run's.

Divergence is per lane: a lane whose state leaves the bounds is marked, stops
recording and restarts from its initial state (so that its arithmetic stays finite)
while the others go on.  The reference and the disturbance are evaluated outside
the vectorised loop (once for all lanes when every member has the same).
"""
from __future__ import annotations

import math

from .._jit import njit
from .._layout import plant_layout_dims, work_layout
from ..controllers.registry import law_n_signals, law_packed_size, law_state_size
from ..models.plant import plant_state_size
from .disturbance import disturbance_eval
from .engine import STATUS_DIVERGED, STATUS_OK, closed_loop_kernel
from .reference import reference_eval

#: lanes per group: two AVX2 vectors of doubles
LANES = 8


@njit(nrt=False)
def lane_rows(buf, law_, kind, n, n_par, n_mc):
    """Row offsets of the lane buffer: x, x of the stage, the RK4 sum of slopes, the stage's slope, plant, law,
    signals, work; and the rows in all.

    ``buf``: any array of 16 entries or more (the layouts read its head); law_: the law's registry id.
    """
    nx = plant_state_size(n) + law_state_size(law_, n, n_par)  # plant state + controller state
    npp = plant_layout_dims(buf, n, n_par, n_mc).size
    nlp = law_packed_size(law_, n, n_par, n_mc)
    X = 0
    XT = X + nx
    ACC = XT + nx
    DX = ACC + nx
    PP = DX + nx
    LP = PP + npp
    SG = LP + nlp
    WK = SG + law_n_signals(law_) * n
    return nx, X, XT, ACC, DX, PP, LP, SG, WK, WK + work_layout(kind, n, n_par, n_mc).size


@njit(nrt=False)
def _lane_inputs(t, seg, mem, RP, LEVELS, DP, shared, tmp, buf, W, ref_row, tau_row, n):
    """q_d, q_d', q_d'' and tau_d at t for every lane (lane l is member mem[l]) into their rows of buf."""
    for l in range(W):
        if l == 0 or not shared:
            b = mem[l]
            reference_eval(RP[b], t, tmp, 0)
            disturbance_eval(LEVELS[b], seg, DP[b], t, tmp, 3 * n)
        for k in range(3 * n):
            buf[(ref_row + k) * W + l] = tmp[k]
        for k in range(n):
            buf[(tau_row + k) * W + l] = tmp[3 * n + k]


@njit(nrt=False, inline=False)
def lanes_rhs(t, buf, seg, tmp, levels0, W_, code_, law_, kind_, n_, n_par_, n_mc_):
    """The right-hand side of every lane at its stage state (XT rows) -> DX rows: the loop that LLVM vectorises.

    A function of its own, so that nothing in the loop is live after it, and
    with every operand a slice of one buffer at a constant offset, so that
    LLVM proves the lanes independent without run-time checks (which it does
    not emit for a trip count this small).  The length test lets LLVM drop
    numba's clamping of the slices' starts (with it the loop stayed scalar).
    """
    W = W_
    _nx, _X, XT, _ACC, DX, PP, LP_, SG, WK, rows = lane_rows(buf, law_, kind_, n_, n_par_, n_mc_)
    if buf.shape[0] < rows * W:
        return                                       # never (lanes_run's buffer); it tells LLVM the slices' offsets
    xs = buf[XT * W:]
    dxs = buf[DX * W:]
    pps = buf[PP * W:]
    lps = buf[LP_ * W:]
    sgs = buf[SG * W:]
    wks = buf[WK * W:]
    for l in range(W):
        closed_loop_kernel(t, xs, seg, pps, lps, tmp, levels0, tmp, dxs, 0, sgs, 0, wks, False,
                           l, W, code_, law_, kind_, n_, n_par_, n_mc_)


@njit(nrt=False)
def _rk4_combine(buf, st, a, W_, law_, kind_, n_, n_par_, n_mc_):
    """After stage st < 3: add its slope (DX) to the RK4 sum (ACC) with weight 1, 2, 2 and set the next stage's
    state XT = x + a DX.  The sum is (((k1 + 2 k2) + 2 k3) + k4), as engine.rk4_core's, operation for operation
    (k4 is added by :func:`_rk4_update`)."""
    W = W_
    nx, X, XT, ACC, DX, _PP, _LP, _SG, _WK, rows = lane_rows(buf, law_, kind_, n_, n_par_, n_mc_)
    if buf.shape[0] < rows * W:
        return
    x = buf[X * W:]
    xt = buf[XT * W:]
    acc = buf[ACC * W:]
    dx = buf[DX * W:]
    m = nx * W
    if st == 0:
        for k in range(m):
            acc[k] = dx[k]
            xt[k] = x[k] + a * dx[k]
    else:
        for k in range(m):
            acc[k] = acc[k] + 2.0 * dx[k]
            xt[k] = x[k] + a * dx[k]


@njit(nrt=False)
def _rk4_update(buf, h6, blowup, W_, law_, kind_, n_, n_par_, n_mc_):
    """x += h/6 (RK4 sum + k4, k4 in DX) and XT = x, for every lane; returns how many entries left the bounds
    (all lanes together)."""
    W = W_
    nx, X, XT, ACC, DX, _PP, _LP, _SG, _WK, rows = lane_rows(buf, law_, kind_, n_, n_par_, n_mc_)
    if buf.shape[0] < rows * W:
        return 0
    x = buf[X * W:]
    xt = buf[XT * W:]
    acc = buf[ACC * W:]
    dx = buf[DX * W:]
    bad = 0
    for k in range(nx * W):
        xi = x[k] + h6 * (acc[k] + dx[k])
        x[k] = xi
        xt[k] = xi
        bad += 0 if abs(xi) < (blowup if k < plant_state_size(n_) * W else math.inf) else 1
    return bad


@njit(nrt=False, ir_inline=True)   # one call site (the batch kernel): no compiled level of its own
def lanes_run(buf, tmp, levels0, mem, PPs, LP, RP, LEVELS, DP, X0, shared, bounds, steps, blowup, T_out, E_out,
              U_out, status, t_fail, i_fail, W_, code_, law_, kind_, n_, n_par_, n_mc_):
    """RK4 of W_ members (lane l: member mem[l]) in lockstep; records e = q_d - q and u of lane l at E_out[l],
    U_out[l] (what the metrics read).

    ``buf``: zeros, lane_rows(...)[-1] * W_ entries; ``tmp``: 4 n entries; ``levels0``: (1, n).
    Allocates nothing (compiled without numba's runtime, as engine.rk4_core).  Per lane: status (STATUS_OK or
    STATUS_DIVERGED), t_fail and i_fail (the time and the state index that left the bounds).
    (W_, code_, law_, kind_, n_, n_par_, n_mc_): lanes, law code and robot dimensions, literal ints.
    """
    W = W_
    n = n_
    nx, X, XT, _ACC, _DX, PP, LP_, _SG, WK, _rows = lane_rows(buf, law_, kind_, n_, n_par_, n_mc_)
    wl = work_layout(kind_, n_, n_par_, n_mc_)          # rows (the lanes' offsets are l + row W)
    wks = buf[WK * W:]
    npp = PPs.shape[2]
    for l in range(W):
        b = mem[l]
        status[l] = STATUS_OK
        for k in range(nx):
            buf[(X + k) * W + l] = X0[b, k]
            buf[(XT + k) * W + l] = X0[b, k]
        for k in range(LP.shape[1]):
            buf[(LP_ + k) * W + l] = LP[b, k]
    alive = W
    r = 0
    nseg = steps.shape[0]
    for seg in range(nseg):
        t0 = bounds[seg]
        h = (bounds[seg + 1] - t0) / steps[seg]
        for l in range(W):
            b = mem[l]
            for k in range(npp):
                buf[(PP + k) * W + l] = PPs[b, seg, k]
        last = seg == nseg - 1
        for j in range(steps[seg] + (1 if last else 0)):
            final = last and j == steps[seg]
            t = bounds[nseg] if final else t0 + j * h
            for st in range(4):
                c = 0.0 if st == 0 else (1.0 if st == 3 else 0.5)
                if st != 2:                          # stage 3 is at stage 2's time (as engine.rk4_core)
                    _lane_inputs(t + c * h, seg, mem, RP, LEVELS, DP, shared, tmp, buf, W, WK + wl.ref,
                                 WK + wl.tau_d, n)
                lanes_rhs(t + c * h, buf, seg, tmp, levels0, W_, code_, law_, kind_, n_, n_par_, n_mc_)
                if st == 0:
                    T_out[r] = t
                    for l in range(W):
                        if status[l] == STATUS_OK:
                            for i in range(n):
                                E_out[l, r, i] = wks[(wl.ref + i) * W + l] - buf[(X + i) * W + l]
                                U_out[l, r, i] = wks[(wl.u + i) * W + l]
                    r += 1
                    if final:
                        break
                if st < 3:
                    cn = 1.0 if st == 2 else 0.5         # the next stage's c
                    _rk4_combine(buf, st, cn * h, W_, law_, kind_, n_, n_par_, n_mc_)
            if final:
                break
            nbad = _rk4_update(buf, h / 6.0, blowup, W_, law_, kind_, n_, n_par_, n_mc_)
            if nbad == 0 and alive == W:
                continue
            for l in range(W):
                if status[l] != STATUS_OK:
                    for k in range(nx):              # a finite state, so the lane's arithmetic stays finite
                        buf[(X + k) * W + l] = X0[mem[l], k]
                        buf[(XT + k) * W + l] = X0[mem[l], k]
                    continue
                bad = -1
                for i in range(nx):
                    xi = buf[(X + i) * W + l]
                    if not (abs(xi) < (blowup if i < plant_state_size(n) else math.inf)) and bad < 0:
                        bad = i
                if bad >= 0:
                    status[l] = STATUS_DIVERGED
                    t_fail[l] = t + h
                    i_fail[l] = bad
                    alive -= 1
            if alive == 0:
                return r
    return r
