"""Error-controlled stepping (simulate(..., method="dopri5")) against today's automatic RK4 step.

    python benchmarks/adaptive.py [--repeat N] [--scenarios NAME ...] [--rk4-reference NAME ...] [--out FILE]
                                  [--write-docs]

For each packaged two-link scenario (flexjoint.scenarios.schema.packaged(); the paper scenario with its
fixed dt = 1e-4 dropped, so that both engines choose their own steps) and record_every 1 and 10:
  (a) the automatic RK4 step (simulation/stepsize.py::choose_dt);
  (b) the Dormand-Prince 5(4) pair (simulation/adaptive.py) at a small grid of tolerances: uniform
      atol (every state entry in its own unit) and per-block atol (q, theta in rad; q', theta' in rad/s;
      the controller state in its own units, loose: it is error-controlled through rtol only in effect);
measuring max |q - q_ref| at the rows' own times against scipy's DOP853 at rtol = atol = 1e-12 on the same
compiled right-hand side (engine.rhs_evaluator), piecewise over the disturbance's edges, evaluated at the rows'
times (or, for the scenarios named by --rk4-reference, the engine's RK4 at dt = 1e-5: DOP853 at 1e-12 crawls
through the norms ||e||, ||e'|| of RA-OFTC's (23) near rest and RAC's jump of Phi at ||s|| = l1, for more
than ten minutes a run); the right-hand sides each run evaluates (RK4: 4 per step; the pair: 6 per accepted step, 6
per rejected one, 1 per segment start and 1 per row that falls inside a step); the wall time of one run
(median of --repeat, after a warm-up, in this process).  The cheapest setting of the pair that holds 1e-6 rad
is marked.  Then the cold start of each engine (--no-cold skips it).  The table goes to stdout, to --out, and with --write-docs into docs/performance.md's section
"Adaptive stepping" (replaced in place).
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from flexjoint import simulate
from flexjoint.models.plant import plant_state_size
from flexjoint.scenarios.schema import build, packaged, packaged_data
from flexjoint.simulation.engine import closed_loop_segments

from _timing import median_time as timed   # benchmarks/_timing.py: the benchmarks' one timer

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1e-6                        # rad, max |q - q_ref|


def dop853_reference(sc, T, t_out):
    """The closed loop's state at the times t_out (increasing) by DOP853 at rtol = atol = 1e-12, piecewise over
    the disturbance's edges (no plant changes in the packaged two-link scenarios); returns (t -> state, its
    right-hand sides).  Only the states at t_out are kept: a dense output of the whole run took gigabytes."""
    bounds, x, fs = closed_loop_segments(sc.plant, sc.controller, sc.reference, sc.disturbance, sc.x0, T,
                                         sc.nominal)
    t_out = np.asarray(t_out, float)
    X = np.empty((t_out.size, x.size))
    nfev = 0
    for seg, rhs in enumerate(fs):
        last = seg == len(bounds) - 2
        a, b = bounds[seg], bounds[seg + 1]
        here = (t_out >= a) & ((t_out <= b) if last else (t_out < b))
        sol = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-12, atol=1e-12,
                        t_eval=np.unique(np.concatenate([t_out[here], [b]])))
        if not sol.success:
            raise RuntimeError(f"DOP853 reference failed on segment {seg}: {sol.message}")
        X[here] = sol.y[:, :here.sum()].T
        nfev += sol.nfev
        x = sol.y[:, -1]

    def at(t):
        i = np.searchsorted(t_out, t)
        if not np.array_equal(t_out[np.minimum(i, t_out.size - 1)], t):
            raise ValueError("dop853_reference: asked at a time it did not keep")
        return X[i]
    return at, nfev


def rk4_reference(sc, T, t_out, dt: float = 1e-5):
    """The same as :func:`dop853_reference` from the engine's own RK4 at ``dt`` (the second reference;
    on the paper loop it agrees with DOP853 at 1e-12 to the figure this page prints), read at t_out through
    a cubic spline per segment between the disturbance's edges (RK4 steps onto them)."""
    from scipy.interpolate import CubicSpline
    kw = sc.simulate_kwargs()
    kw.update(dt=dt, record_every=1)
    kw.pop("rtol")
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
    bounds = np.array(r.settings["simulation"]["segments"])
    t_out = np.asarray(t_out, float)
    X = np.empty((t_out.size, r.x.shape[1]))
    for seg in range(len(bounds) - 1):
        a, b = bounds[seg], bounds[seg + 1]
        last = seg == len(bounds) - 2
        rows = (r.t >= a) & (r.t <= b)
        here = (t_out >= a) & ((t_out <= b) if last else (t_out < b))
        # a row at a (the segment's first) is the new segment's; its state is continuous across the edge
        tt, idx = np.unique(r.t[rows], return_index=True)
        X[here] = CubicSpline(tt, r.x[rows][idx], axis=0)(t_out[here])

    def at(t):
        i = np.searchsorted(t_out, t)
        if not np.array_equal(t_out[np.minimum(i, t_out.size - 1)], t):
            raise ValueError("rk4_reference: asked at a time it did not keep")
        return X[i]
    return at, 4 * r.settings["simulation"]["steps"]


def settings_grid(nx: int, npl: int, n: int):
    """(label, rtol, atol) of the pair tried on every scenario."""
    out = []
    from flexjoint.simulation.adaptive import ATOL, RTOL
    for rtol in (1e-4, 1e-3, 3e-3, 1e-2):
        default = " (the default)" if rtol == RTOL and ATOL == 1e-6 else ""
        out.append((f"uniform atol 1e-6, rtol {rtol:g}{default}", rtol, 1e-6))
    for rtol in (1e-4, 1e-3, 3e-3, 1e-2):
        a = np.full(nx, 1e3)                   # the controller state: loose (its own units)
        a[:2 * n] = 1e-6                       # q, theta (rad)
        a[2 * n:npl] = 1e-4                    # q', theta' (rad/s)
        out.append((f"per block (q, theta 1e-6 rad; rates 1e-4 rad/s; controller 1e3), rtol {rtol:g}", rtol, a))
    return out


def bench(name: str, repeat: int, reference: str = "dop853"):
    sc = build(packaged_data(name))
    kw = sc.simulate_kwargs()
    kw.pop("dt")
    kw.pop("rtol")
    T = kw["T"]
    args = (sc.plant, sc.controller, sc.reference, sc.disturbance)
    grid = simulate(*args, **dict(kw, record_every=1)).t        # every row of both record_every
    t0 = time.perf_counter()
    ref_at, ref_nfev = (dop853_reference if reference == "dop853" else rk4_reference)(sc, T, grid)
    t_ref = time.perf_counter() - t0
    rows = []
    for every in (1, 10):
        kw_e = dict(kw, record_every=every)
        rk = simulate(*args, **kw_e)
        err_rk = float(np.max(np.abs(rk.q - ref_at(rk.t)[:, :sc.plant.n])))
        rhs_rk = 4 * rk.settings["simulation"]["steps"]
        wall_rk = timed(lambda: simulate(*args, **kw_e), repeat)
        rows.append(dict(scenario=name, every=every, label=f"RK4, automatic dt {rk.settings['simulation']['dt']:.3g} s",
                         err=err_rk, steps=rk.settings["simulation"]["steps"], rejected=0, rhs=rhs_rk, row_rhs=0,
                         wall=wall_rk, rk4=True))
        nx = rk.x.shape[1]
        best = None
        for label, rtol, atol in settings_grid(nx, plant_state_size(sc.plant.n), sc.plant.n):
            r = simulate(*args, **kw_e, method="dopri5", rtol=rtol, atol=atol)
            assert np.array_equal(r.t, rk.t)                    # the same rows
            s = r.settings["simulation"]
            err = float(np.max(np.abs(r.q - ref_at(r.t)[:, :sc.plant.n])))
            row = dict(scenario=name, every=every, label=f"dopri5, {label}", err=err, steps=s["steps"],
                       rejected=s["rejected"], rhs=s["rhs_evaluations"], row_rhs=s["row_evaluations"],
                       wall=None, rk4=False, rtol=rtol, atol=atol)
            rows.append(row)
            if err <= TARGET and (best is None or row["rhs"] < best["rhs"]):
                best = row
        for row in rows:
            if row["every"] == every and not row["rk4"] and (row is best or row["label"].endswith("(the default)")):
                row["wall"] = timed(lambda row=row: simulate(*args, **kw_e, method="dopri5", rtol=row["rtol"],
                                                             atol=row["atol"]), repeat)
            if row["every"] == every:
                row["ratio_rhs"] = rhs_rk / row["rhs"]
                row["ratio_wall"] = None if row["wall"] is None else wall_rk / row["wall"]
                row["best"] = row is best
    if reference == "dop853" and name == "paper":            # how well the cheaper reference agrees
        rk_at, _ = rk4_reference(sc, T, grid)
        agree = float(np.max(np.abs(rk_at(grid) - ref_at(grid))[:, :sc.plant.n]))
    else:
        agree = None
    return rows, dict(scenario=name, ref_nfev=ref_nfev, ref_s=t_ref, reference=reference, agree=agree)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def table(rows, refs, repeat) -> str:
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    up = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    out = ["## Adaptive stepping", "",
           f"Measured {now} by `python benchmarks/adaptive.py` on {machine()}; load at the start: `{up}` "
           f"(a shared machine: wall times are of one simulate() call, the automatic step's Jacobian at t = 0 "
           f"included for both, median of {repeat}, both engines in the same process, under `nice`).", "",
           "max |q - q_ref| over the rows (rad) against the reference named below the table (scipy's DOP853 "
           "at rtol = atol = 1e-12 on the same compiled right-hand side, piecewise over the disturbance's "
           "edges, where it finishes in minutes). The paper scenario without its "
           "fixed dt (both engines choose their steps). Right-hand sides: RK4 4 per step (a row is its step's "
           "first stage); the pair 6 per step (FSAL), 1 per segment start and 1 per row that falls inside a "
           "step (\"of which rows\"). Both record the same rows (the automatic RK4 grid). **bold**: the "
           "cheapest setting of the pair that holds 1e-6 rad.", "",
           "| scenario | record_every | stepping | max error (rad) | steps (rejected) | right-hand sides "
           "(of which rows) | RK4's / these | wall (ms) | RK4's wall / this |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lab = f"**{r['label']}**" if r.get("best") else r["label"]
        wall = "" if r["wall"] is None else f"{1e3 * r['wall']:.2f}"
        rw = "" if r.get("ratio_wall") is None else f"{r['ratio_wall']:.2f}x"
        out.append(f"| {r['scenario']} | {r['every']} | {lab} | {r['err']:.2e} | {r['steps']} ({r['rejected']}) | "
                   f"{r['rhs']} ({r['row_rhs']}) | {r['ratio_rhs']:.2f}x | {wall} | {rw} |")
    def ref_line(x):
        what = ("DOP853 at rtol = atol = 1e-12" if x["reference"] == "dop853" else
                "the engine's RK4 at dt = 1e-5 s, cubic spline per segment")
        agree = "" if x["agree"] is None else f"; RK4 at 1e-5 agrees with it to {x['agree']:.1e} rad on q"
        return f"{x['scenario']}: {what}, {x['ref_nfev']} right-hand sides, {x['ref_s']:.1f} s{agree}"
    out += ["", "References: " + "; ".join(ref_line(x) for x in refs) + "."]
    return "\n".join(out) + "\n"


def dp5_stability_limit(lam) -> float:
    """The largest h with |R(h lambda)| <= 1 for every eigenvalue (Re < 0) of the pair's fifth-order
    solution, R(z) = 1 + z b^T (I - z A)^-1 1 (HNW I, Sec. IV.2), by a scan and bisection."""
    from flexjoint.simulation.adaptive import A
    AA, b = A[:6, :6], A[6]
    lam = lam[(lam.real < 0) & (np.abs(lam) > 1e-9)]

    def ok(h):
        return all(abs(1 + h * l * (b @ np.linalg.solve(np.eye(6) - h * l * AA, np.ones(6)))) <= 1 + 1e-12
                   for l in lam)
    lo, hi = 0.0, 1e-4
    while ok(hi):
        lo, hi = hi, 1.25 * hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def why(rows) -> str:
    """The paper loop's spectrum, the two methods' stability limits and the pair's steps after the transient."""
    from flexjoint.simulation.stepsize import choose_dt
    sc = build(packaged_data("paper"))
    kw = sc.simulate_kwargs()
    kw.pop("dt")
    kw.pop("rtol")
    c = choose_dt(sc.plant, sc.controller, sc.reference, sc.disturbance, x0=sc.x0)
    lam = c.eigenvalues
    fast = sorted(lam[lam.real < 0], key=lambda z: -abs(z))[:4]
    h_dp5 = dp5_stability_limit(lam)
    best = next(r for r in rows if r["scenario"] == "paper" and r["every"] == 1 and r.get("best"))
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw, method="dopri5", rtol=best["rtol"],
                 atol=best["atol"], keep_steps=True)
    ends = np.array([0.0, *r.settings["simulation"]["step_ends"]])
    h = np.diff(ends)[ends[:-1] > 0.1]
    return f"""
Why the pair saves less than the 2.5x aimed at on the paper loop: after the start-up transient its step is
bound by the fast modes, not by the slow reference.  The closed loop's fastest eigenvalues at t = 0:
{", ".join(f"{z.real:.0f}{z.imag:+.0f}i" for z in fast)} rad/s.  The pair's stability limit on this spectrum
is {h_dp5:.3g} s (RK4's {c.dt_stable:.3g} s).  Its error estimate of the fast modes grows as (h lambda)^5, and
with the cheapest setting above it steps {np.median(h):.3g} s (median; 10-90 %: {np.quantile(h, 0.1):.3g} -
{np.quantile(h, 0.9):.3g} s) after t = 0.1 s, {np.median(h) / h_dp5:.2f} of that limit.  At six right-hand sides a
step against RK4's four, that is what bounds the saving.  Most of the error estimate is the controller's
fast filter state y2 (large in its own units) and the motor velocities: with one atol for every entry the
pair takes more right-hand sides than the automatic RK4 step; a tolerance per block (loose on the
controller state) is what brings it below.  Each row inside a step costs one more right-hand side (the
law's u and signals at the interpolated state): with record_every = 1 as many as the rows.  A stiff method
is what would lift the step limit (not implemented).
"""


COLD = """
import sys, time
from flexjoint import simulate
from flexjoint.scenarios.schema import build, packaged_data
sc = build(packaged_data("paper"))
t0 = time.perf_counter()
kw = dict(method="dopri5") if sys.argv[1] == "dopri5" else {}
simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=0.01, x0=sc.x0, **kw)
print(time.perf_counter() - t0)
"""


def cold_starts() -> str:
    """The first run of each engine on an empty compile cache, each in a process of its own."""
    import tempfile
    out = {}
    for m in ("rk4", "dopri5"):
        with tempfile.TemporaryDirectory() as d:
            env = dict(os.environ, NUMBA_CACHE_DIR=d, FLEXJOINT_COMPILE_HELPER="0")
            r = subprocess.run([sys.executable, "-c", COLD, m], env=env, capture_output=True, text=True, check=True)
            out[m] = float(r.stdout.strip().splitlines()[-1])
    return (f"\nCold start (the paper loop's first run, 0.01 s, on an empty compile cache, a process each): "
            f"RK4 {out['rk4']:.1f} s, dopri5 {out['dopri5']:.1f} s.  The pair's run compiles the RK4 engine too: "
            f"the automatic step's Jacobian (the pair's first step and its record grid) is evaluated through it "
            f"(engine.rhs_evaluator).  Warm, both load from the cache.\n")


#: docs/performance.md's section of this benchmark (benchmarks/run.py --write-docs keeps it as it is)
BEGIN = "<!-- adaptive benchmark: begin (benchmarks/adaptive.py measured this section; benchmarks/run.py keeps it) -->"
END = "<!-- adaptive benchmark: end -->"


def write_docs(text: str):
    """Replace the section between BEGIN and END in docs/performance.md (appended at the end if absent)."""
    p = ROOT / "docs" / "performance.md"
    doc = p.read_text()
    block = f"{BEGIN}\n{text.rstrip()}\n{END}\n"
    start, end = doc.find(BEGIN), doc.find(END)
    if start < 0 or end < start:
        doc = doc.rstrip("\n") + "\n\n" + block
    else:
        doc = doc[:start] + block + doc[end + len(END):].lstrip("\n")
    p.write_text(doc)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenarios", nargs="*", default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold starts (a minute)")
    ap.add_argument("--rk4-reference", nargs="*", default=[], metavar="SCENARIO",
                    help="scenarios whose reference is RK4 at dt = 1e-5 instead of DOP853 at 1e-12 (DOP853 crawls "
                         "through a law's kinks)")
    a = ap.parse_args(argv)
    rows, refs = [], []
    for name in a.scenarios or packaged():
        r, ref = bench(name, a.repeat, "rk4" if name in a.rk4_reference else "dop853")
        rows += r
        refs.append(ref)
        print(f"{name}: done", file=sys.stderr)
    text = table(rows, refs, a.repeat) + (why(rows) if "paper" in (a.scenarios or packaged()) else "")
    if not a.no_cold:
        text += cold_starts()
    print(text)
    if a.out:
        Path(a.out).write_text(text)
    if a.write_docs:
        write_docs(text)


if __name__ == "__main__":
    main()
