"""Batch runs: N scenarios that differ in their parameters, in one compiled call, over all cores.

    runs = [BatchRun(plant, controller, reference, disturbance, params={"k": k}) for k in ks]
    out = run_batch(runs, T=3.0, dt=5e-4)
    out.table          # pandas: one row per run, its params, every Table I metric, diverged or not
    out.signals        # optional decimated e and u, shape (N, rows, 2n)

Runs in a batch must share the robot's size, the reference's shape and the
disturbance's switching edges (their magnitudes may differ), because they
share one time grid.  A run that diverges is marked in its row (with the time
and the state that blew up); it never stops the batch.
"""
from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from .._jit import literal_entry, njit
from .._layout import law_code
from ..controllers.registry import law_of
from ..metrics import kernels as mk
from ..metrics.table1 import MetricSettings, metric_names
from .disturbance import Disturbance
from .engine import STATUS_OK, dims, initial_controller_state, n_records, time_grid
from .lanes import LANES, lane_rows, lanes_run
from .result import state_names
from .limits import check_run
from .simulate import BLOWUP


@dataclass(frozen=True)
class BatchRun:
    """One member of a batch; ``params`` are copied into its row of the table."""

    plant: object
    controller: object
    reference: object
    disturbance: Disturbance | None = None
    x0: np.ndarray | None = None
    params: dict = field(default_factory=dict)
    plant_changes: tuple = ()       # (t, plant) pairs, as simulate()
    nominal: object = None          # the model the law is built from (default: the plant)


@dataclass
class BatchResult:
    table: object                 # pandas.DataFrame
    signals: np.ndarray | None    # (N, rows, 2n): e then u, every ``decimate``-th step
    t_signals: np.ndarray | None
    wall_s: float


@njit(nogil=True)
def batch_kernel(PP3, LP, RP, bounds, steps, LEVELS, DP, X0, shared, MEM, NREAL, blowup, AMP, ms, dec_every, DEC,
                 VALS, CODES, STATUS, TFAIL, IFAIL, th, nth, W_, code_, law_, kind_, n_, n_par_, n_mc_):
    """Run the groups th, th + nth, ... of W_ members each in SIMD lanes: RK4 runs, Table I rows, decimated e
    and u.  One call per thread (:func:`_run_batch_law` starts nth of them; the kernel releases the GIL), each
    with its own work arrays; groups of one batch cost alike, so striding balances them.

    Group g's lane l is member MEM[g, l]; its first NREAL[g] lanes are members
    of their own, the rest repeat one (their results are dropped).  (W_, code_, law_):
    lanes, the law's structural code and its registry id; (kind_, n_, n_par_, n_mc_): the robot's
    dimensions (call through _jit.call_with_dims).

    Threads, not numba's prange: a parallel kernel is compiled twice over (numba outlines the loop's body into
    a kernel of its own, which holds the whole lane engine again), and the batch's cold start was the slowest
    of all the engines' (docs/performance-notes.md).
    """
    G = MEM.shape[0]
    total = 0
    for s_ in range(steps.shape[0]):
        total += steps[s_]
    R = (total - 1) + 2
    n = n_
    W = W_
    rows = lane_rows(LP[0], law_, kind_, n_, n_par_, n_mc_)[-1]
    buf = np.empty(rows * W)
    T_out = np.empty(R)
    E_out = np.empty((W, R, n))       # e = q_d - q and u only: what the metrics need
    U_out = np.empty((W, R, n))
    st = np.zeros(W, dtype=np.int64)
    tf = np.zeros(W)
    fi = np.full(W, -1, dtype=np.int64)
    tmp = np.zeros(4 * n)
    levels0 = np.zeros((1, n))
    for g in range(th, G, nth):
        buf[:] = 0.0
        lanes_run(buf, tmp, levels0, MEM[g], PP3, LP, RP, LEVELS, DP, X0, shared, bounds, steps, blowup,
                  T_out, E_out, U_out, st, tf, fi, W_, code_, law_, kind_, n_, n_par_, n_mc_)
        for l in range(NREAL[g]):
            b = MEM[g, l]
            STATUS[b] = st[l]
            if st[l] != STATUS_OK:
                TFAIL[b] = tf[l]
                IFAIL[b] = fi[l]
                for j in range(VALS.shape[1]):
                    VALS[b, j] = math.nan
                    CODES[b, j] = -1
                continue
            E = E_out[l]
            U = U_out[l]
            mk.table1_row(T_out, E, U, AMP[b], ms[0], ms[1], ms[2], ms[3], VALS[b], CODES[b])
            if dec_every > 0:
                rr = 0
                for kk in range(0, R, dec_every):
                    for i in range(n):
                        DEC[b, rr, i] = E[kk, i]
                        DEC[b, rr, n + i] = U[kk, i]
                    rr += 1


def _threads(threads) -> int:
    """Threads for a batch: ``threads``, else NUMBA_NUM_THREADS when set, else every core."""
    if threads:
        return max(1, int(threads))
    env = os.environ.get("NUMBA_NUM_THREADS")
    return max(1, int(env)) if env and env.isdigit() else default_threads()


def _in_threads(nth: int, fn) -> None:
    """fn(0), ..., fn(nth - 1), each in a thread of its own (fn releases the GIL); the first error is raised."""
    if nth == 1:
        fn(0)
        return
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(nth) as ex:
        for f in [ex.submit(fn, th) for th in range(nth)]:
            f.result()


def lane_groups(idx, W: int):
    """Members ``idx`` in groups of W lanes: (MEM (G, W), NREAL (G,)); a short last group repeats its last member."""
    idx = np.asarray(idx, dtype=np.int64)
    G = -(-len(idx) // W)
    MEM = np.empty((G, W), dtype=np.int64)
    NREAL = np.empty(G, dtype=np.int64)
    for g in range(G):
        part = idx[g * W:(g + 1) * W]
        NREAL[g] = len(part)
        MEM[g, :len(part)] = part
        MEM[g, len(part):] = part[-1]
    return MEM, NREAL


def _stack(rows, what):
    sizes = {np.asarray(r).size for r in rows}
    if len(sizes) != 1:
        raise ValueError(f"batch: every run needs the same {what} layout (got sizes {sorted(sizes)}); "
                         "split the batch by robot / reference shape")
    return np.ascontiguousarray(np.vstack(rows))


def run_batch(runs, *, T: float = 3.0, dt: float = 5e-4, metrics: MetricSettings = MetricSettings(),
              amplitude=None, decimate: int | None = None, blowup: float = BLOWUP, chunk: int | None = None,
              progress: bool = False, threads: int | None = None, check_dt: bool = True) -> BatchResult:
    """Run every BatchRun; returns a table of metrics (and decimated e, u when ``decimate`` is set).

    Runs of different registered laws are batched law by law (their states and
    parameters differ in size) and the rows come back in the order of ``runs``.
    See :func:`_run_batch_law` for the options.
    """
    import pandas as pd

    from ..controllers.registry import law_of_spec
    runs = list(runs)
    kw = dict(T=T, dt=dt, metrics=metrics, decimate=decimate, blowup=blowup, chunk=chunk, progress=progress,
              threads=threads, check_dt=check_dt)
    laws = [law_of_spec(r.controller).name for r in runs]
    if len(set(laws)) <= 1:
        return _run_batch_law(runs, amplitude=amplitude, **kw)
    amp = None if amplitude is None else np.broadcast_to(np.asarray(amplitude, float), (len(runs), runs[0].plant.n))
    parts, order, wall = [], [], 0.0
    for name in dict.fromkeys(laws):
        idx = [i for i, k in enumerate(laws) if k == name]
        out = _run_batch_law([runs[i] for i in idx], amplitude=None if amp is None else amp[idx], **kw)
        parts.append(out)
        order += idx
        wall += out.wall_s
    table = pd.concat([p.table for p in parts], ignore_index=True)
    inv = np.argsort(order)
    table = table.iloc[inv].reset_index(drop=True)
    sig = np.concatenate([p.signals for p in parts])[inv] if decimate else None
    return BatchResult(table, sig, parts[0].t_signals, wall)


def _run_batch_law(runs, *, T: float = 3.0, dt: float = 5e-4, metrics: MetricSettings = MetricSettings(),
                   amplitude=None, decimate: int | None = None, blowup: float = BLOWUP, chunk: int | None = None,
                   progress: bool = False, threads: int | None = None, check_dt: bool = True) -> BatchResult:
    """Run every BatchRun; returns a table of metrics (and decimated e, u when ``decimate`` is set).

    ``chunk``: members per compiled call (default: all at once, or about 2 % of
    the batch when ``progress`` is on, to report progress between calls).
    ``threads``: numba threads (default: all cores).
    ``check_dt``: refuse a dt beyond RK4's stability boundary, as simulate() does:
    the first run is checked before the batch, every diverged run after it.
    """
    import pandas as pd

    runs = list(runs)
    if not runs:
        raise ValueError("batch: no runs given")
    if not (np.isfinite(dt) and 0 < dt <= T):
        raise ValueError(f"simulation.dt: must be in (0, T = {T}] s, got {dt}")
    if decimate is not None and (int(decimate) != decimate or decimate < 1):
        raise ValueError(f"batch.decimate: must be a positive integer, got {decimate}")
    n = runs[0].plant.n
    nth_guess = _threads(threads)
    check_run(T, dt, floats_per_record=nth_guess * (2 * n * LANES + 1)      # the size guard: work arrays and
              + (-(-len(runs) * 2 * n // int(decimate)) if decimate else 0))  # decimated signals
    if check_dt:
        _check_stable_dt(runs[:1], [0], T, dt)
    dists = [r.disturbance or Disturbance(n=n) for r in runs]
    edges = dists[0].edges(T)
    for d in dists:
        if d.edges(T) != edges:
            raise ValueError("batch: every run needs the same disturbance switching times "
                             f"(got {edges} and {d.edges(T)}); split the batch by disturbance timing")
    bounds, steps = time_grid(T, dt, edges + [float(t) for t, _ in runs[0].plant_changes])
    from .simulate import plant_segments
    for r in runs:
        if [float(t) for t, _ in r.plant_changes] != [float(t) for t, _ in runs[0].plant_changes]:
            raise ValueError("batch: every run needs the same plant-change times; split the batch")
    # Objects that members share (one reference, one disturbance, often one plant) are packed once.
    memo: dict = {}

    def once(tag, obj, fn):
        key = (tag, id(obj))
        if key not in memo:
            memo[key] = fn(obj)
        return memo[key]

    mids = [0.5 * (a + b) for a, b in zip(bounds[:-1], bounds[1:])]
    PP = _stack([once("plant", r.plant, lambda p: p.kernel()) for r in runs], "robot")
    PP3 = np.repeat(PP[:, None, :], len(steps), axis=1)         # the plant of every segment
    for i, r in enumerate(runs):
        if r.plant_changes:
            segs = plant_segments(r.plant, r.plant_changes, bounds)
            if segs.shape != PP3[i].shape:
                raise ValueError("batch: a changed plant must have the robot layout of the batch's plants")
            PP3[i] = segs
    LP = _stack([r.controller.kernel(r.nominal or r.plant) for r in runs], "controller")
    RP = _stack([once("ref", r.reference, lambda x: x.kernel()) for r in runs], "reference")
    LEVELS = np.ascontiguousarray(np.stack([once("lev", d, lambda d: np.array([d.level(m) for m in mids]))
                                            for d in dists]))
    DP = _stack([once("sin", d, lambda d: np.concatenate(d.sine_arrays())) for d in dists], "disturbance")
    X0 = []
    for r, pp, lp, rp in zip(runs, PP, LP, RP):
        xp0 = once("rest", r.plant, lambda p: p.rest_state(np.zeros(n))) if r.x0 is None else np.asarray(r.x0, float)
        X0.append(np.concatenate([xp0, initial_controller_state(pp, lp, rp, xp0)]))
    X0 = _stack(X0, "state")
    if amplitude is None:
        AMP = np.ascontiguousarray(np.vstack([once("amp", r.reference, lambda x: x.peak_amplitude()) for r in runs]))
    else:
        AMP = np.ascontiguousarray(np.broadcast_to(np.asarray(amplitude, float), (len(runs), n)).copy())
    ms = np.array([metrics.band_frac, metrics.t_dist_on, metrics.t_dist_off, metrics.rms_sample], float)
    N = len(runs)
    R = n_records(int(steps.sum()), 1)
    dec = int(decimate) if decimate else 0
    R_dec = (R + dec - 1) // dec if dec else 1
    DEC = np.zeros((N, R_dec, 2 * n) if dec else (1, 1, 1))
    names = metric_names(n)
    VALS = np.zeros((N, len(names)))
    CODES = np.zeros((N, len(names)), dtype=np.int64)
    STATUS = np.zeros(N, dtype=np.int64)
    TFAIL = np.full(N, np.nan)
    IFAIL = np.full(N, -1, dtype=np.int64)

    # Members run in SIMD lanes of W (simulation/lanes.py); a group shares the law's structural code.
    W = LANES
    codes = np.array([np.bitwise_or.reduce([law_code(LP[i], pp) for pp in PP3[i]]) for i in range(N)])  # any segment
    laws = LP[:, 0].astype(np.int64)                   # the law's registry id: groups never mix laws
    keys = laws * (1 << 24) + codes
    shared = bool(np.all(RP == RP[0]) and np.all(LEVELS == LEVELS[0]) and np.all(DP == DP[0]))
    groups = []
    for key in np.unique(keys):
        MEM, NREAL = lane_groups(np.flatnonzero(keys == key), W)
        groups += [((int(key) & ((1 << 24) - 1), int(key) >> 24), MEM[g:g + 1], NREAL[g:g + 1])
                   for g in range(len(NREAL))]
    if chunk is None:
        chunk = max(1, N // 50) if progress else N
    nth = _threads(threads)
    chunk_groups = nth * max(1, -(-chunk // (W * nth)))    # groups per call: a multiple of the threads
    t0 = time.perf_counter()
    done = 0
    a = 0
    while a < len(groups):
        code = groups[a][0]
        b = a
        while b < len(groups) and b - a < chunk_groups and groups[b][0] == code:
            b += 1
        MEM = np.ascontiguousarray(np.vstack([m for _, m, _ in groups[a:b]]))
        NREAL = np.concatenate([r for _, _, r in groups[a:b]])
        k = min(nth, b - a)
        args = (PP3, LP, RP, bounds, steps, LEVELS, DP, X0, shared, MEM, NREAL, float(blowup), AMP, ms, dec, DEC,
                VALS, CODES, STATUS, TFAIL, IFAIL, 0, k, W, code[0], code[1], *dims(PP3[0, 0]))
        entry = _entry(args)                               # compiled (or loaded) once, here, then called per thread
        _in_threads(k, lambda th: entry(*args[:21], th, *args[22:]))
        done += int(NREAL.sum())
        a = b
        if progress:
            el = time.perf_counter() - t0
            print(f"\rbatch: {done}/{N} runs, {el:.1f} s, {done / el:.0f} runs/s", end="", file=sys.stderr,
                  flush=True)
    wall = time.perf_counter() - t0
    if progress:
        print(file=sys.stderr)

    snames = state_names(n, int(LP[0, 4]), law_of(LP[0]))
    diverged = STATUS != STATUS_OK
    if check_dt and diverged.any():
        idx = np.flatnonzero(diverged)
        _check_stable_dt([runs[i] for i in idx], idx, T, dt)
    out = {"controller": [r.controller.name for r in runs], "diverged": diverged,
           "t_diverged": np.where(diverged, TFAIL, np.nan),
           "diverged_signal": [snames[IFAIL[i]] if diverged[i] else "" for i in range(N)]}
    for j, name in enumerate(names):
        out[name] = np.where(CODES[:, j] == mk.OK, VALS[:, j], np.nan)
    table = pd.DataFrame([r.params for r in runs])      # one row per run: its params, then what it gave
    for key in [k for k in out if k in table.columns]:  # a param named like an output gives way, in its place
        table[key] = out.pop(key)
    table = pd.concat([table, pd.DataFrame(out)], axis=1)
    t_sig = None
    if dec:
        t_full = np.concatenate([np.concatenate([np.linspace(a, b, s, endpoint=False)
                                                 for a, b, s in zip(bounds[:-1], bounds[1:], steps)]), [T]])
        t_sig = t_full[::dec]
    return BatchResult(table, DEC if dec else None, t_sig, wall)


def _entry(args):
    """batch_kernel's compiled entry for ``args`` (W, code, law and the robot's dimensions compiled in)."""
    m = len(args)
    return literal_entry(batch_kernel, args, tuple(range(m - 7, m)))


def _check_stable_dt(runs, index, T, dt):
    """ValueError, as simulate() words it, if dt is beyond RK4's stability boundary for any of ``runs``."""
    from .stepsize import dt_stable_or_none
    bad = []
    for i, r in zip(index, runs):
        lim = dt_stable_or_none(r.plant, r.controller, r.reference, r.disturbance, dt=dt, nominal=r.nominal,
                                x0=None if r.x0 is None else np.asarray(r.x0, float)[:r.plant.state_size])
        if lim is not None:
            bad.append((int(i), lim))
    if bad:
        i, lim = min(bad, key=lambda b: b[1])
        many = f" for {len(bad)} runs (run {i} the tightest)" if len(bad) > 1 else f" for run {i}"
        raise ValueError(f"simulation.dt: {dt:g} s is beyond RK4's stability boundary{many}; use dt <= "
                         f"{lim:.3g} s (a diverged row there would be a numerical artefact, not instability)")


def default_threads() -> int:
    return os.cpu_count() or 1
