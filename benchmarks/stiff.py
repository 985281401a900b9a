"""Stiff joints: what an implicit (stiff) method would buy over the explicit steppers, measured.

    python benchmarks/stiff.py [--T 3.0] [--cases paper-1e4 paper-1e5 paper-1e6 panda] [--out FILE]

For the paper's arm and RA-OFTC at K = 1e4, 1e5 and 1e6 Nm/rad (section 6's gains, its pulses) and for the
packaged Panda scenario, at equal accuracy (max |q - q_ref| <= 1e-6 rad over the automatic RK4 step's rows):

  (a) the automatic RK4 step (simulation/stepsize.py::choose_dt): right-hand sides, 4 per step;
  (b) the Dormand-Prince 5(4) pair (simulate(method="dopri5")), the cheapest of a small tolerance grid that
      holds 1e-6 rad: right-hand sides, steps, rejections;
  (c) scipy's Radau IIA (order 5, L-stable) and BDF (orders 1-5) with our central-difference Jacobian
      (stepsize.py::central_jacobian), each the cheapest of a tolerance grid that holds 1e-6 rad: right-hand
      sides, Jacobians, LU decompositions.

q_ref: our engine's RK4 at dt = (automatic dt) / 16, rows every 4 steps, interpolated by cubic splines
(checked: its distance to a run at half that step is printed).  The implicit methods run in Python
(scipy), so their wall time says nothing about a compiled one; the table gives instead an estimate of a
compiled implementation's cost in right-hand-side equivalents: right-hand sides + 2 nx per Jacobian +
each LU decomposition and one LU solve per right-hand side (Newton iterations), and for the exponential
method its matrix-vector products, each timed as a compiled loop on this machine against one compiled
right-hand side of the same loop (rhs_wall).  A stiff
method is worth compiling where that estimate is at most a third of the pair's right-hand sides.
"""
from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.linalg import lu_factor, lu_solve

from flexjoint import simulate
from flexjoint.scenarios.run import load_scenario
from flexjoint.simulation.engine import closed_loop_segments
from flexjoint.simulation.stepsize import central_jacobian, choose_dt

TARGET = 1e-6
BEGIN = "<!-- stiff benchmark: begin (benchmarks/stiff.py measured this section; benchmarks/run.py keeps it) -->"
END = "<!-- stiff benchmark: end -->"
CASES = {"paper-1e4": ("paper", {"plant.stiffness": 1e4}), "paper-1e5": ("paper", {"plant.stiffness": 1e5}),
         "paper-1e6": ("paper", {"plant.stiffness": 1e6}), "panda": ("panda-flexible", {})}


def scenario(name, T):
    base, sets = CASES[name]
    return load_scenario(base, dict(sets, **{"simulation.dt": None, "simulation.T": T}))


def reference(sc, T, dt_auto):
    """t -> q of our RK4 at dt_auto / 16 (cubic splines through every 4th step), and its gap to dt_auto / 32."""
    kw = dict(T=T, x0=sc.x0, nominal=sc.nominal)
    a = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, dt=dt_auto / 16, record_every=4, **kw)
    b = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, dt=dt_auto / 32, record_every=8, **kw)
    sa, sb = CubicSpline(a.t, a.q), CubicSpline(b.t, b.q)
    probe = np.linspace(0, T, 20001)
    return sa, float(np.abs(sa(probe) - sb(probe)).max())


def rhs_parts(sc, T):
    """(per disturbance segment (f(t, x) -> dx, its in-place evaluator), the segments' bounds, x0)."""
    bounds, x0, fs = closed_loop_segments(sc.plant, sc.controller, sc.reference, sc.disturbance, sc.x0, T,
                                          sc.nominal)
    return [(f, f.evaluator) for f in fs], bounds, x0


def implicit(method, sc, T, rtol, atol, t_rows):
    """solve_ivp(method) piecewise over the segments, q at t_rows, and its counts."""
    fs, bounds, x = rhs_parts(sc, T)
    n = sc.plant.n
    q = np.zeros((t_rows.size, n))
    counts = dict(nfev=0, njev=0, nlu=0)
    for s, (f, ev) in enumerate(fs):
        a, b = bounds[s], bounds[s + 1]
        last = s == len(fs) - 1
        sel = (t_rows >= a) & ((t_rows <= b) if last else (t_rows < b))

        def jac(t, y, ev=ev):
            return central_jacobian(ev, t, y)
        te = t_rows[sel]
        k = te.size
        if k == 0 or te[-1] != b:
            te = np.append(te, b)                    # the segment's end state, for the next segment
        r = solve_ivp(f, (a, b), x, method=method, rtol=rtol, atol=atol, jac=jac, t_eval=te)
        if r.status != 0:
            raise RuntimeError(f"{method}: {r.message}")
        q[sel] = r.y[:n, :k].T
        x = r.y[:, -1]
        counts["nfev"] += r.nfev
        counts["njev"] += r.njev
        counts["nlu"] += r.nlu
    return q, counts


def _lu_loops():
    """A compiled LU with partial pivoting and its solve, each repeated in a loop (what a compiled stiff stepper
    would call; LAPACK through scipy costs microseconds of Python per call at these sizes)."""
    from numba import njit

    @njit(cache=False)
    def factor_many(A, LU, piv, reps):
        nx = A.shape[0]
        for _ in range(reps):
            LU[:] = A
            for k in range(nx):
                p = k
                for i in range(k + 1, nx):
                    if abs(LU[i, k]) > abs(LU[p, k]):
                        p = i
                piv[k] = p
                if p != k:
                    for j in range(nx):
                        LU[k, j], LU[p, j] = LU[p, j], LU[k, j]
                for i in range(k + 1, nx):
                    LU[i, k] /= LU[k, k]
                    f = LU[i, k]
                    for j in range(k + 1, nx):
                        LU[i, j] -= f * LU[k, j]

    @njit(cache=False)
    def solve_many(LU, piv, b, x, reps):
        nx = LU.shape[0]
        for _ in range(reps):
            x[:] = b
            for k in range(nx):
                p = piv[k]
                x[k], x[p] = x[p], x[k]
                for i in range(k + 1, nx):
                    x[i] -= LU[i, k] * x[k]
            for k in range(nx - 1, -1, -1):
                for j in range(k + 1, nx):
                    x[k] -= LU[k, j] * x[j]
                x[k] /= LU[k, k]
    return factor_many, solve_many


def phis(Z):
    """(e^Z, phi_1(Z), phi_2(Z), phi_3(Z)) from one exponential of the augmented matrix
    [[Z, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]] (its first block row)."""
    from scipy.linalg import expm
    nx = Z.shape[0]
    W = np.zeros((4 * nx, 4 * nx))
    W[:nx, :nx] = Z
    for k in range(3):
        W[k * nx:(k + 1) * nx, (k + 1) * nx:(k + 2) * nx] = np.eye(nx)
    E = expm(W)
    return tuple(E[:nx, k * nx:(k + 1) * nx] for k in range(4))


def ho4_matrices(L, h):
    """The Hochbruck-Ostermann (2005) five-stage exponential Runge-Kutta method of stiff order 4 for
    x' = L x + N(t, x), at step h: U_i = e^(c_i h L) x + h sum_j a_ij(hL) N_j, x+ = e^(hL) x + h sum b_i N_i,
    c = (0, 1/2, 1/2, 1, 1/2); its matrices, h included."""
    e, p1, p2, p3 = phis(h * L)
    e2, p12, p22, p32 = phis(0.5 * h * L)
    a52 = 0.5 * p22 - p3 + 0.25 * p2 - 0.5 * p32
    a54 = 0.25 * p22 - a52
    return dict(E=e, E2=e2, A21=h * 0.5 * p12, A31=h * (0.5 * p12 - p22), A32=h * p22, A41=h * (p1 - 2 * p2),
                A42=h * p2, A51=h * (0.5 * p12 - 2 * a52 - a54), A52=h * a52, A54=h * a54,
                B1=h * (p1 - 3 * p2 + 4 * p3), B4=h * (-p2 + 4 * p3), B5=h * (4 * p2 - 8 * p3))


def exponential(sc, T, h, L):
    """The HO4 exponential method at steps <= h (equal steps per disturbance segment), with the linear part
    L frozen: (t of the step starts, q there, right-hand sides, matrix-vector products)."""
    fs, bounds, x = rhs_parts(sc, T)
    n = sc.plant.n
    ts, qs = [0.0], [x[:n].copy()]
    nf = nmv = 0
    for s, (f, ev) in enumerate(fs):
        a, b = bounds[s], bounds[s + 1]
        k = max(1, int(np.ceil((b - a) / h - 1e-9)))
        hh = (b - a) / k
        m = ho4_matrices(L, hh)

        def N(t, u):
            return f(t, u) - L @ u
        for j in range(k):
            t = a + j * hh
            n1 = N(t, x)
            ex, e2x = m["E"] @ x, m["E2"] @ x
            u2 = e2x + m["A21"] @ n1
            n2 = N(t + hh / 2, u2)
            u3 = e2x + m["A31"] @ n1 + m["A32"] @ n2
            n3 = N(t + hh / 2, u3)
            u4 = ex + m["A41"] @ n1 + m["A42"] @ (n2 + n3)
            n4 = N(t + hh, u4)
            u5 = e2x + m["A51"] @ n1 + m["A52"] @ (n2 + n3) + m["A54"] @ n4
            n5 = N(t + hh / 2, u5)
            x = ex + m["B1"] @ n1 + m["B4"] @ n4 + m["B5"] @ n5
            nf += 5
            nmv += 5 + 2 + 1 + 2 + 2 + 3 + 3
            if not np.all(np.isfinite(x)) or np.abs(x[:4 * n]).max() > 1e6:
                return None
            ts.append(t + hh)
            qs.append(x[:n].copy())
    return np.array(ts), np.array(qs), nf, nmv


def matvec_cost(nx, t_rhs):
    """One compiled nx x nx matrix-vector product in units of one compiled right-hand side."""
    from numba import njit

    @njit(cache=False)
    def many(A, v, out, reps):
        for _ in range(reps):
            for i in range(A.shape[0]):
                acc = 0.0
                for j in range(A.shape[1]):
                    acc += A[i, j] * v[j]
                out[i] = acc + 1e-300 * out[i]
    A = np.random.default_rng(1).standard_normal((nx, nx))
    v, out = np.ones(nx), np.zeros(nx)
    many(A, v, out, 1)
    reps = 50000
    t0 = time.perf_counter()
    many(A, v, out, reps)
    return (time.perf_counter() - t0) / reps / t_rhs


def lu_cost(nx, t_rhs):
    """(one LU decomposition, one LU solve) of an nx x nx matrix, compiled, in units of one compiled
    right-hand side; checked against scipy's solve."""
    factor_many, solve_many = _lu_loops()
    A = np.random.default_rng(0).standard_normal((nx, nx)) + nx * np.eye(nx)
    LU, piv, b, x = np.empty_like(A), np.zeros(nx, np.int64), np.ones(nx), np.empty(nx)
    factor_many(A, LU, piv, 1)
    solve_many(LU, piv, b, x, 1)
    assert np.allclose(x, lu_solve(lu_factor(A), b))
    reps = 20000
    t0 = time.perf_counter()
    factor_many(A, LU, piv, reps)
    t1 = time.perf_counter()
    solve_many(LU, piv, b, x, reps)
    t2 = time.perf_counter()
    return (t1 - t0) / reps / t_rhs, (t2 - t1) / reps / t_rhs


def rhs_wall(sc, kw, dt, repeat: int = 5) -> float:
    """One compiled right-hand side of this closed loop in the RK4 engine (s): the difference of two runs at
    the same dt, T and T / 3 (best of ``repeat`` each), over the difference of their evaluations, so that
    what a run costs besides its steps (the automatic step's Jacobian, allocation) cancels."""
    def best(T):
        walls = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **dict(kw, T=T, dt=dt))
            walls.append(time.perf_counter() - t0)
        return min(walls), 4 * r.settings["simulation"]["steps"] + 1   # a row is its step's first stage
    (w1, e1), (w3, e3) = best(kw["T"]), best(kw["T"] / 3)
    return (w1 - w3) / (e1 - e3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=float, default=3.0)
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "results" / "bench" / "stiff.md"))
    args = ap.parse_args(argv)
    lines = [f"Measured {datetime.date.today().isoformat()} on {platform.processor() or platform.machine()} "
             f"({platform.python_version()}), `python benchmarks/stiff.py --T {args.T:g}`; max |q - q_ref| <= "
             f"{TARGET:g} rad over the automatic RK4 rows.", "",
             "| case | fastest eigenvalue (rad/s) | automatic RK4: dt, RHS | dopri5 (cheapest at 1e-6): RHS, steps, rtol/atol | Radau: RHS, Jacobians, LUs, error | BDF: RHS, Jacobians, LUs, error | estimated compiled cost (RHS equivalents) Radau / BDF | exponential HO4, L frozen at t = 0: cheapest step, RHS, products, error; estimated compiled cost | dopri5 / best stiff |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name in args.cases:
        T = args.T if name != "panda" else min(args.T, 1.0)
        sc = scenario(name, T)
        c = choose_dt(sc.plant, sc.controller, sc.reference, sc.disturbance, T=T, x0=sc.x0, nominal=sc.nominal)
        q_ref, ref_gap = reference(sc, T, c.dt)
        kw = dict(T=T, x0=sc.x0, nominal=sc.nominal)
        rk = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)      # compiled, loaded
        rhs_rk = 4 * rk.settings["simulation"]["steps"]
        t_rhs = rhs_wall(sc, kw, c.dt)
        e_rk = float(np.abs(rk.q - q_ref(rk.t)).max())
        nx = rk.x.shape[1]
        best = None
        for rtol in (1e-2, 1e-3, 1e-4, 1e-5):
            for atol in (1e-4, 1e-5, 1e-6, 1e-7):
                r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, method="dopri5", rtol=rtol,
                             atol=atol, **kw)
                e = float(np.abs(r.q - q_ref(r.t)).max())
                s = r.settings["simulation"]
                if e <= TARGET and (best is None or s["rhs_evaluations"] < best[0]):
                    best = (s["rhs_evaluations"], s["steps"], rtol, atol, e)
        J0 = central_jacobian(rhs_parts(sc, T)[0][0][1], 0.0, rhs_parts(sc, T)[2])
        expo = None
        for block in sorted({4 * sc.plant.n, nx}):       # the linear part: the plant's block, or all of J
            L = np.zeros_like(J0)
            L[:block, :block] = J0[:block, :block]
            mv_c = matvec_cost(block, t_rhs)               # the products act on the block (identity beyond)
            for h in (3e-4, 5e-4, 1e-3, 2e-3, 3e-3, 5e-3):
                got = exponential(sc, T, h, L)
                if got is None:
                    continue
                te, qe, nf, nmv = got
                e = float(np.abs(qe - q_ref(te)).max())
                cost = nf + nmv * mv_c
                print(f"  {name}: exponential, block {block}, h {h:g}: error {e:.2e}, cost {cost:.0f}", flush=True)
                if e <= TARGET and (expo is None or cost < expo[0]):
                    expo = (cost, h, nf, nmv, e, block, mv_c)
        imp = {}
        lu_c, sol_c = lu_cost(nx, t_rhs)
        for method in ("Radau", "BDF"):
            pick = None
            for tol in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
                try:
                    q, cnt = implicit(method, sc, T, tol, tol * 1e-2, rk.t)
                except RuntimeError:
                    continue
                e = float(np.abs(q - q_ref(rk.t)).max())
                cost = cnt["nfev"] * (1 + sol_c) + cnt["njev"] * 2 * nx + cnt["nlu"] * lu_c
                if e <= TARGET and (pick is None or cost < pick[0]):
                    pick = (cost, cnt, tol, e)
            imp[method] = pick
        fast = c.fastest

        def cell(p):
            if p is None:
                return "none held 1e-6"
            cost, cnt, tol, e = p
            return f"{cnt['nfev']}, {cnt['njev']}, {cnt['nlu']}, {e:.1e} (rtol {tol:g})"
        costs = [p[0] for p in imp.values() if p is not None] + ([expo[0]] if expo else [])
        ratio = f"{best[0] / min(costs):.2f}" if best and costs else "-"
        lines.append(
            f"| {name} (T = {T:g} s, nx = {nx}; q_ref's own gap {ref_gap:.0e}) | {fast.real:.0f} {fast.imag:+.0f}i | "
            f"{c.dt:.3g} s, {rhs_rk} (error {e_rk:.1e}) | "
            + (f"{best[0]}, {best[1]}, {best[2]:g}/{best[3]:g} (error {best[4]:.1e})" if best else "none held 1e-6")
            + f" | {cell(imp['Radau'])} | {cell(imp['BDF'])} | "
            + " / ".join(f"{p[0]:.0f}" if p else "-" for p in imp.values())
            + f" (one LU = {lu_c:.1f} RHS, one solve = {sol_c:.2f}) | "
            + (f"h {expo[1]:g} s, L on the first {expo[5]} states: {expo[2]} RHS, {expo[3]} products, error "
               f"{expo[4]:.1e}; {expo[0]:.0f} (one product = {expo[6]:.2f} RHS)" if expo else "none held 1e-6")
            + f" | {ratio} |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
