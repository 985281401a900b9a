"""flexjoint speed benchmark: our engine against what a user would otherwise write.

    python benchmarks/run.py [--quick] [--out FILE | --write-docs]

Measures in one process (warm-up, then the median of --repeat runs):
  (a) the paper scenario (RA-OFTC implementable, 3 s) on our engine at dt = 1e-4 and at the automatic dt;
  (b) the same loop with scipy.integrate.solve_ivp (RK45, rtol 1e-6, atol 1e-8, piecewise over the edges),
      written from the same equations in benchmarks/baselines.py;
  (c) the same loop with python-control (nlsys / interconnect / input_output_response), if installed;
  (d) batches of paper-scenario runs with varied stiffness, P (+-20 %) and gains, on all cores, dt = 5e-4;
  (e) `flexjoint paper` as a whole process, cold (empty numba cache) and warm;
  (f) one `Controller.step` call from Python (the standalone controller in a user's loop);
  (g)-(j) n-DOF robots from URDF (the 7-DOF Panda; needs flexjoint[robots], skipped with --no-ndof):
      one closed-loop right-hand side against Pinocchio's calls for the same work, the 3-s loop against
      Pinocchio + solve_ivp at equal accuracy, batch runs per second, cold starts (benchmarks/ndof.py);
  (m1)-(m4) the closed loop on MuJoCo against mj_step alone, per robot (benchmarks/mujoco_loop.py; its own
      section of the page, skipped with --no-mujoco);
  (k) compile time: each engine cold per robot size, a robot never seen, `flexjoint paper` and
      `flexjoint compare` cold and warm (benchmarks/compile_times.py; skipped with --no-compile);
plus the cost of one right-hand side against its arithmetic floor.
Accuracy: max |q - q_ref| against DOP853 (rtol = atol = 1e-12, piecewise; it takes about 25 min, so it is
cached in benchmarks/.cache, and --quick without that cache takes our own RK4 at dt = 1e-5 instead, which
agrees with it to about 2e-14 rad).
Writes the page to results/bench/performance.md (--out), or to docs/performance.md with --write-docs.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import baselines  # noqa: E402

from flexjoint import RAOFTC, simulate  # noqa: E402
from flexjoint.scenarios.paper import PaperScenario  # noqa: E402
from flexjoint.simulation.batch import BatchRun, run_batch  # noqa: E402
from flexjoint.simulation.stepsize import choose_dt  # noqa: E402


def timed(fn, repeat):
    fn()                                        # warm-up (compile, caches)
    ts = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out, len(ts)


def max_err(t, q, t_ref, q_ref):
    """max |q - q_ref| at the run's own output times.

    The reference is DOP853's dense output on a 1e-5 s grid; a cubic spline through it
    errs by about (1e-5)^4 |d4q/dt4| / 384, far below 1e-12 rad.
    """
    from scipy.interpolate import CubicSpline
    cs = CubicSpline(t_ref, q_ref, axis=0)
    return float(np.max(np.abs(q - cs(np.clip(t, t_ref[0], t_ref[-1])))))


def rhs_cost_ns(sc):
    """ns per closed-loop right-hand side, in a compiled loop (median of 5)."""
    from numba import njit
    from flexjoint._layout import work_layout
    from flexjoint._jit import call_with_dims
    from flexjoint.simulation.engine import closed_loop_kernel, initial_controller_state
    plant, ref = sc.plant(), sc.reference()
    pp, lp, rp = plant.kernel(), RAOFTC.section6().kernel(plant), ref.kernel()
    wl = work_layout(0, 2, 5, 1)
    w = np.zeros(wl.size)
    xp = plant.rest_state(np.zeros(2))
    x = np.concatenate([xp, initial_controller_state(pp, lp, rp, xp)])
    dx = np.zeros_like(x)
    sig = np.zeros(40)
    levels = np.zeros((1, 2))
    dp = np.zeros(6)

    @njit
    def loop(N, x, pp, lp, rp, levels, dp, dx, sig, w, law_, kind_, n_, n_par_, n_mc_):
        for k in range(N):
            x[0] += 1e-12                       # defeat loop-invariant hoisting
            closed_loop_kernel(0.1 + 1e-7 * k, x, 0, pp, lp, rp, levels, dp, dx, 0, sig, 0, w, True,
                               0, 1, 0, law_, kind_, n_, n_par_, n_mc_)
    args = (x, pp, lp, rp, levels, dp, dx, sig, w, int(lp[0]), int(pp[0]), wl.n, wl.n_par, wl.n_mc)
    call_with_dims(loop, 10, *args, extra=1)
    N = 200_000
    ts = []
    for _ in range(5):
        t0 = time.perf_counter()
        call_with_dims(loop, N, *args, extra=1)
        ts.append((time.perf_counter() - t0) / N * 1e9)
    return statistics.median(ts)


def trig_cost_ns():
    """This machine's unit costs (ns): cos; a sin and cos of one argument (LLVM pairs them into one
    sincos call); a scalar flop in a dependent chain (latency); a scalar flop in 8 independent
    chains (throughput)."""
    from numba import njit
    import math

    @njit
    def f(N, x):
        acc = 0.0
        for k in range(N):
            acc += math.cos(x[k & 1023])
        return acc

    @njit
    def f2(N, x):
        acc = 0.0
        for k in range(N):
            v = x[k & 1023]
            acc += math.sin(v) * math.cos(v)
        return acc

    @njit
    def g(N, x):
        acc = 1.0
        for k in range(N):
            acc = acc * 0.999999 + x[k & 1023]    # dependent multiply-add chain: latency-bound scalar flops
        return acc

    @njit
    def h(N, x):
        a = b = c = d = e = f_ = g_ = h_ = 1.0    # eight independent chains: throughput-bound scalar flops
        for k in range(N):
            v = x[k & 1023]
            a = a * 0.999999 + v
            b = b * 0.999998 + v
            c = c * 0.999997 + v
            d = d * 0.999996 + v
            e = e * 0.999995 + v
            f_ = f_ * 0.999994 + v
            g_ = g_ * 0.999993 + v
            h_ = h_ * 0.999992 + v
        return a + b + c + d + e + f_ + g_ + h_
    x = np.random.default_rng(0).random(1024)
    N = 10_000_000
    out = []
    for fn, flops in ((f, 1), (f2, 1), (g, 2), (h, 16)):
        fn(10, x)
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            fn(N, x)
            ts.append((time.perf_counter() - t0) / N * 1e9 / flops)
        out.append(min(ts))
    return tuple(out)


def rk4_step_ns(sc):
    """ns per RK4 step of the paper loop (RA-OFTC, dt = 5e-4, 3 s, nothing recorded), median of 7."""
    from flexjoint._jit import call_with_dims
    from flexjoint.simulation.engine import (allocate_outputs, initial_controller_state, law_dims, n_records,
                                             rk4_core, time_grid, work_size)
    plant, ref, dist = sc.plant(), sc.reference(), sc.disturbance()
    pp, lp, rp = plant.kernel(), RAOFTC.section6().kernel(plant), ref.kernel()
    xp = plant.rest_state(np.zeros(2))
    x0 = np.concatenate([xp, initial_controller_state(pp, lp, rp, xp)])
    bounds, steps = time_grid(3.0, 5e-4, dist.edges(3.0))
    levels = np.array([dist.level(0.5 * (a + b)) for a, b in zip(bounds[:-1], bounds[1:])])
    dp = np.concatenate(dist.sine_arrays())
    PPs = np.ascontiguousarray(np.vstack([pp] * len(steps)))
    N = int(steps.sum())
    outs = allocate_outputs(n_records(N, 10 ** 9), x0.size, 2, 10)
    w, xt, kk, sig = np.zeros(work_size(pp)), np.empty(x0.size), np.empty(4 * x0.size), np.empty(40)
    ts = []
    for _ in range(8):
        t0 = time.perf_counter()
        call_with_dims(rk4_core, PPs, lp, rp, bounds, steps, levels, dp, x0.copy(), 10 ** 9, 1e6, *outs,
                       w, xt, kk, sig, *law_dims(pp, lp), extra=1)
        ts.append((time.perf_counter() - t0) / N * 1e9)
    return statistics.median(ts[1:])


def controller_step_us(sc, calls=20000):
    """Median and 99th percentile (us) of one Controller.step call from Python (RA-OFTC, float64 inputs,
    the measurement moving), and the bytes of traced memory that 10^4 calls leave behind."""
    import tracemalloc

    from flexjoint import Controller
    plant, ref = sc.plant(), sc.reference()
    ctrl = Controller(RAOFTC.section6(), plant, ref)
    x = plant.rest_state(np.zeros(2))
    q, th = x[:2].copy(), x[2:4].copy()
    ctrl.reset(0.0, q, th)
    dt = 1e-4
    ts = np.empty(calls)
    clock = time.perf_counter
    for k in range(calls):
        q[0] = x[0] + 1e-4 * math.sin(k * dt)
        t0 = clock()
        ctrl.step(k * dt, q, th, dt)
        ts[k] = clock() - t0
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    for k in range(calls, calls + 10000):
        ctrl.step(k * dt, q, th, dt)
    left = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    return float(np.median(ts[1000:]) * 1e6), float(np.percentile(ts[1000:], 99) * 1e6), left


def batch_runs(n_runs, seed=0):
    rng = np.random.default_rng(seed)
    sc = PaperScenario()
    ref, dist = sc.reference(), sc.disturbance()
    from flexjoint import FlexibleJointPlant, two_link
    P = np.array(two_link().P)
    runs = []
    for i in range(n_runs):
        k = float(rng.choice([5e3, 1e4, 3e4]))
        plant = FlexibleJointPlant(two_link(P=P * rng.uniform(0.8, 1.2, 5)), K=k)
        ctrl = RAOFTC.section6(Ks=float(rng.uniform(60, 100)), Lambda=float(rng.uniform(15, 25)), P_hat0=tuple(P))
        runs.append(BatchRun(plant, ctrl, ref, dist, params={"k": k}))
    return runs


def paper_process(cold: bool):
    env = dict(os.environ, MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as d:
        if cold:
            env["NUMBA_CACHE_DIR"] = str(Path(d) / "numba")
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flexjoint", "paper", "--out", str(Path(d) / "out"), "--quiet"],
                       check=True, env=env, capture_output=True)
        return time.perf_counter() - t0


CACHE = HERE / ".cache" / "dop853_reference.npz"


def reference_solution(T, quick=False):
    """(t, q, wall s, what): DOP853, rtol = atol = 1e-12, piecewise, cached in benchmarks/.cache (it takes about
    25 min); with ``quick`` and no cache, our RK4 at dt = 1e-5 instead (its own error is about 1e-14 rad)."""
    src = (HERE / "baselines.py").read_bytes()
    import hashlib
    key = hashlib.sha1(src + repr(T).encode() + b"dense-1e-5").hexdigest()
    if CACHE.exists():
        d = np.load(CACHE)
        if str(d["key"]) == key:
            return d["t"], d["q"], float(d["wall"]), "DOP853 at rtol = atol = 1e-12"
    if quick:
        sc = PaperScenario()
        t0 = time.perf_counter()
        r = simulate(sc.plant(), RAOFTC.section6(), sc.reference(), sc.disturbance(), T=T, dt=1e-5)
        return r.t, r.q, time.perf_counter() - t0, "our RK4 at dt = 1e-5 (it agrees with DOP853 at 1e-12 to 2e-14 rad)"
    print("reference: DOP853, rtol = atol = 1e-12 (minutes; cached afterwards) ...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    t, x = baselines.run_solve_ivp(T=T, method="DOP853", rtol=1e-12, atol=1e-12,
                                   t_eval=np.linspace(0.0, T, int(round(T / 1e-5)) + 1))
    wall = time.perf_counter() - t0
    CACHE.parent.mkdir(exist_ok=True)
    np.savez_compressed(CACHE, t=t, q=x[:, :2], wall=wall, key=key)
    return t, x[:, :2], wall, "DOP853 at rtol = atol = 1e-12"


def kept_section(out: Path, begin: str, end_mark: str) -> list[str]:
    """The section between ``begin`` and ``end_mark`` of the page being rewritten (or of docs/performance.md),
    kept as it is: another benchmark measures it (benchmarks/adaptive.py, benchmarks/stiff.py)."""
    for p in (out, HERE.parent / "docs" / "performance.md"):
        doc = p.read_text() if p.exists() else ""
        start, end = doc.find(begin), doc.find(end_mark)
        if 0 <= start < end:
            return ["", doc[start:end + len(end_mark)]]
    return []


def adaptive_section(out: Path) -> list[str]:
    """benchmarks/adaptive.py's section, kept (kept_section)."""
    import adaptive
    return kept_section(out, adaptive.BEGIN, adaptive.END)


def stiff_section(out: Path) -> list[str]:
    """benchmarks/stiff.py's section, kept (kept_section)."""
    import stiff
    return kept_section(out, stiff.BEGIN, stiff.END)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="fewer repeats of the slow baselines (b), (c)")
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--out", default=str(HERE.parent / "results" / "bench" / "performance.md"),
                    help="where the page goes (default results/bench/performance.md)")
    ap.add_argument("--write-docs", action="store_true", help="write the page to docs/performance.md")
    ap.add_argument("--no-ndof", action="store_true", help="skip the n-DOF (Panda) section (g)-(j)")
    ap.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo section (benchmarks/mujoco_loop.py)")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time section (k)")
    args = ap.parse_args(argv)
    if args.write_docs:
        args.out = str(HERE.parent / "docs" / "performance.md")
    t_start = time.perf_counter()
    slow_repeat = 1 if args.quick else args.repeat
    sc = PaperScenario()
    plant, ref, dist = sc.plant(), sc.reference(), sc.disturbance()
    T = 3.0
    rows = []
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731

    say("unit costs of this machine ...")
    cos_ns, pair_ns, flop_ns, flop_tp_ns = trig_cost_ns()      # first, in a quiet process
    t_ref, q_ref, ref_wall, ref_what = reference_solution(T, quick=args.quick)
    t_ref, uniq = np.unique(t_ref, return_index=True)
    q_ref = q_ref[uniq]

    say("(b) solve_ivp RK45 ...")
    wb, (tb, xb), nb = timed(lambda: baselines.run_solve_ivp(T=T, method="RK45", rtol=1e-6, atol=1e-8),
                             slow_repeat)
    eb = max_err(tb, xb[:, :2], t_ref, q_ref)
    rows.append(("(b) scipy solve_ivp RK45, rtol 1e-6, atol 1e-8, piecewise", wb, eb, nb))

    say("(a) flexjoint engine ...")
    auto = choose_dt(plant, RAOFTC.section6(), ref, dist, T=T)
    for label, dt in (("(a) flexjoint RK4, dt = 1e-4", 1e-4), (f"(a) flexjoint RK4, automatic dt = {auto.dt:.3g}", None)):
        wa, ra, na = timed(lambda: simulate(plant, RAOFTC.section6(), ref, dist, T=T, dt=dt), args.repeat)
        ea = max_err(ra.t, ra.q, t_ref, q_ref)
        rows.insert(len(rows) - 1, (label, wa, ea, na))

    try:
        import control  # noqa: F401
        say("(c) python-control ...")
        wc, (tc_, qc), nc = timed(lambda: baselines.run_python_control(T=T), slow_repeat)
        ec = max_err(tc_, qc, t_ref, q_ref)
        rows.append(("(c) python-control nlsys + interconnect + input_output_response (RK45)", wc, ec, nc))
    except ImportError:
        rows.append(("(c) python-control: not installed (pip install control)", float("nan"), float("nan"), 0))

    say("(d) batches ...")
    batch = []
    for nrun in (args.batch // 4, args.batch // 2, args.batch):
        runs = batch_runs(nrun)
        run_batch(runs[:4], T=T, dt=5e-4)       # warm-up / compile
        whole, inner = [], []
        for _ in range(args.repeat):            # the whole call: packing the runs, the runs, the table
            t0 = time.perf_counter()
            out = run_batch(runs, T=T, dt=5e-4)
            whole.append(time.perf_counter() - t0)
            inner.append(out.wall_s)
        w = statistics.median(whole)
        batch.append((nrun, w, nrun / w, int(out.table["diverged"].sum()), statistics.median(inner)))

    compile_lines, compile_figs = [], None
    if not args.no_compile:
        import compile_times
        compile_lines, compile_figs = compile_times.report(say=say)
    if compile_figs is not None:                # (e) is (k)'s flexjoint paper, cold and warm
        cold, warm = compile_figs["commands"]["paper_cold"], compile_figs["commands"]["paper_warm"]
    else:
        say("(e) flexjoint paper processes ...")
        cold = paper_process(cold=True)
        warm = statistics.median([paper_process(cold=False) for _ in range(3)])

    say("right-hand side and RK4 step cost ...")
    rhs_ns = rhs_cost_ns(sc)
    step_ns = rk4_step_ns(sc)
    say("(f) Controller.step from Python ...")
    ctl_med, ctl_p99, ctl_left = controller_step_us(sc)

    ndof_lines = []
    if not args.no_ndof:
        try:
            import pinocchio  # noqa: F401
            from flexjoint.models.robots import panda_urdf
            panda_urdf()
        except ImportError as e:
            ndof_lines = ["## n-DOF robots (URDF)\n", f"Not measured: {e} (pip install 'flexjoint[robots]').\n"]
        else:
            import ndof
            ndof_lines, _ = ndof.ndof_report(quick=args.quick, repeat=min(args.repeat, 3), say=say)

    mujoco_lines = []
    if not args.no_mujoco:
        import mujoco_loop
        say("(m) the closed loop on MuJoCo ...")
        mujoco_lines = mujoco_loop.mujoco_report(quick=args.quick, repeat=min(args.repeat, 3), say=say) + [""]

    base = wb
    lines = []
    lines.append("# Performance\n")
    lines.append("Made by `python benchmarks/run.py" + (" --quick" if args.quick else "") + f"` on {time.strftime('%Y-%m-%d')}.")
    lines.append(f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                 f"Python {platform.python_version()}, {platform.platform()}.")
    lines.append("Wall times are medians after a warm-up; ratios are against (b) in the same process. "
                 f"Accuracy is max |q - q_ref| against {ref_what} (which took {ref_wall:.1f} s).\n")
    lines.append("| run | wall (s) | speed-up vs (b) | max error (rad) | repeats |")
    lines.append("|---|---|---|---|---|")
    for label, w, e, nrep in rows:
        lines.append(f"| {label} | {w:.4g} | {base / w:.4g} | {e:.2e} | {nrep} |")
    lines.append("")
    lines.append(f"(d) batches of paper-scenario runs (RA-OFTC, K in {{5e3, 1e4, 3e4}}, P within +-20 %, "
                 f"K_s and Lambda varied), dt = 5e-4, {os.cpu_count()} cores:\n")
    lines.append("Wall time of the whole `run_batch` call (packing the runs, the runs and their Table I rows, "
                 f"the table), median of {args.repeat}; in brackets the compiled part alone.\n")
    lines.append("| runs | wall (s) | runs per second | diverged |")
    lines.append("|---|---|---|---|")
    for nrun, w, rate, nd, inner in batch:
        lines.append(f"| {nrun} | {w:.3f} ({inner:.3f}) | {rate:.0f} ({nrun / inner:.0f}) | {nd} |")
    lin = (batch[-1][1] / batch[-1][0]) / (batch[0][1] / batch[0][0])
    lines.append(f"\nCost per run at {batch[-1][0]} runs over cost per run at {batch[0][0]}: {lin:.2f} "
                 "(1.00 is linear).\n")
    lines.append(f"(e) `flexjoint paper` as a process: cold (empty numba cache) {cold:.1f} s, warm {warm:.1f} s.\n")
    lines.append(f"(f) `Controller.step` called from Python (RA-OFTC, float64 inputs, one call per sample): "
                 f"median {ctl_med:.2f} us, 99th percentile {ctl_p99:.2f} us per call, against "
                 f"{step_ns / 1000:.2f} us per RK4 step of the engine's whole closed loop (plant included). "
                 f"Memory left behind by 10^4 calls (tracemalloc): {ctl_left} bytes.\n")
    lines.append("## One RK4 step against its arithmetic floor\n")
    # per right-hand side, by hand (docs/performance-notes.md): 22 flops and 2 sin/cos pairs in the reference,
    # 357 flops, 1 sin/cos pair, 2 single cos and 3 sqrt in the plant and the law (one trig block: the plant
    # reads the law's).  An RK4 step evaluates the right-hand side 4 times and the reference 3 times (stages 2
    # and 3 share their time).
    F_REF, P_REF, F_REST, P_REST, C_REST, SQ = 22, 2, 357, 1, 2, 3
    sqrt_ns = 2.0

    def floor(flop):
        return (3 * (F_REF * flop + P_REF * pair_ns) + 4 * (F_REST * flop + P_REST * pair_ns + C_REST * cos_ns
                                                             + SQ * sqrt_ns))
    floor_lat, floor_tp = floor(flop_ns), floor(flop_tp_ns)
    lines.append(f"Measured: {step_ns:.0f} ns per RK4 step of the paper loop (RA-OFTC, recording off), "
                 f"{step_ns / 4:.0f} ns per right-hand side; {rhs_ns:.0f} ns per right-hand side alone, "
                 "in a compiled loop.")
    lines.append(f"Count (by hand, docs/performance-notes.md), per RK4 step: 4 right-hand sides of "
                 f"{F_REF + F_REST} flops, {2 * (P_REF + P_REST) + C_REST} sin/cos ({P_REF + P_REST} sin/cos pairs "
                 f"of one argument and {C_REST} single cos) and {SQ} sqrt, less one reference evaluation "
                 f"({F_REF} flops, {P_REF} pairs): stages 2 and 3 share their time.")
    lines.append(f"This machine: {cos_ns:.1f} ns per cos, {pair_ns:.1f} ns per sin/cos pair, {sqrt_ns:.0f} ns per "
                 f"sqrt (assumed); {flop_ns:.2f} ns per flop in a dependent chain (latency-bound), "
                 f"{flop_tp_ns:.2f} ns per flop in eight independent chains (throughput-bound).")
    lines.append(f"Floor per RK4 step, throughput-bound: {floor_tp:.0f} ns (we are at {step_ns / floor_tp:.2f} times "
                 f"it); latency-bound: {floor_lat:.0f} ns ({step_ns / floor_lat:.2f} times).\n")
    # the performance targets, measured
    a_auto = [r for r in rows if r[0].startswith("(a) flexjoint RK4, automatic")][0]
    a_fixed = [r for r in rows if r[0].startswith("(a) flexjoint RK4, dt = 1e-4")][0]
    c_row = [r for r in rows if r[0].startswith("(c)")][0]
    best_a = min((r for r in (a_auto, a_fixed) if r[2] <= 1e-6), key=lambda r: r[1], default=a_fixed)
    lines.append("## Targets\n")
    lines.append("| target | measured | met |")
    lines.append("|---|---|---|")
    ra = base / best_a[1]
    lines.append(f"| (a) >= 1000 x faster than (b), max error <= 1e-6 rad | {ra:.0f} x ({best_a[0][4:]}, "
                 f"error {best_a[2]:.1e}) | {'yes' if ra >= 1000 and best_a[2] <= 1e-6 else 'no'} |")
    rc = c_row[1] / best_a[1] if np.isfinite(c_row[1]) else float("nan")
    lines.append(f"| (a) >= 3000 x faster than (c) | {rc:.0f} x | {'yes' if rc >= 3000 else 'no'} |")
    lines.append(f"| one RK4 step within 1.5 x the arithmetic floor | {step_ns / floor_tp:.2f} x (throughput floor), "
                 f"{step_ns / floor_lat:.2f} x (latency floor) | {'yes' if step_ns / floor_tp <= 1.5 else 'no'} |")
    lines.append(f"| (d) >= 2000 runs/s on 2 cores at dt = 5e-4, linear in N | {batch[-1][2]:.0f} runs/s, "
                 f"cost ratio {lin:.2f} | {'yes' if batch[-1][2] >= 2000 else 'no'} (linear: "
                 f"{'yes' if abs(lin - 1) < 0.15 else 'no'}) |")
    lines.append(f"| (e) cold < 10 s, warm < 3 s | {cold:.1f} s, {warm:.1f} s | "
                 f"{'yes' if cold < 10 else 'no'} / {'yes' if warm < 3 else 'no'} |")
    lines.append(f"| (f) Controller.step <= 10 us median from Python | {ctl_med:.2f} us | "
                 f"{'yes' if ctl_med <= 10 else 'no'} |")
    lines.append("")
    lines.extend(compile_lines)
    lines.extend(ndof_lines)
    lines.extend(mujoco_lines)
    lines.append((HERE / "performance_notes.md").read_text() if (HERE / "performance_notes.md").exists() else "")
    lines.append(f"\n(The whole benchmark took {time.perf_counter() - t_start:.0f} s.)")
    lines.extend(adaptive_section(Path(args.out)))
    lines.extend(stiff_section(Path(args.out)))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    say(f"wrote {args.out}")


if __name__ == "__main__":
    main()
