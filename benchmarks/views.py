"""Named views against offsets in a law's kernel: the same law written both ways, timed in one process.

    python benchmarks/views.py [--rounds 3]

The law is spong-composite ((S1)-(S3), controllers/spong_composite.py): its packaged kernel reads every
entry as ``a[offset + i * S]``; the copy here takes strided views once at the top (``q = w[o:o + n S:S]``,
docs/performance-notes.md, 'Named views in the kernels') and writes the equations on them.  Both give the
same results bit for bit.  Measured, alternating the two, on the same warm machine: one RK4 step of the
paper loop (two-link arm, dt = 5e-4, nothing recorded), the batch (400 runs of 1 s, runs per second), one
closed-loop right-hand side of the Panda; then whether LLVM vectorises the batch's lane loop
(lanes.lanes_rhs compiled for Intel Haswell, as tests/test_batch.py checks it).
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import ndof  # noqa: E402

from flexjoint import FlexibleJointPlant, simulate, two_link  # noqa: E402
from flexjoint._jit import njit  # noqa: E402
from flexjoint._layout import work_layout  # noqa: E402
from flexjoint.controllers import _baseline as bl, registry  # noqa: E402
from flexjoint.controllers.spong_composite import SpongComposite  # noqa: E402
from flexjoint.models.rigid import rigid_Cv, rigid_G, rigid_M, rigid_trig  # noqa: E402
from flexjoint.scenarios.paper import PaperScenario  # noqa: E402
from flexjoint.simulation.batch import BatchRun, run_batch  # noqa: E402


@njit(nrt=False, ir_inline=True)
def strided(a, o, m, S):
    """Entries o, o + S, ..., o + (m - 1) S of a, as a view."""
    return a[o:o + m * S:S]


@njit(nrt=False)
def spong_views_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """(S1)-(S3) of controllers/spong_composite.py on named views: the same arithmetic in the same order."""
    S = S_
    n = n_
    kind = kind_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    bo = bl.baseline_layout(n_, n_par_, n_mc_, S, l)
    KP = strided(lp, bo.G, n, S)
    KD = strided(lp, bo.G + n * S, n, S)
    KV = strided(lp, bo.G + 2 * n * S, n, S)
    J = strided(lp, bo.J, n, S)
    K = strided(lp, bo.K, n, S)
    q = strided(w, wl.meas, n, S)
    qd = strided(w, wl.meas + 2 * n * S, n, S)
    thd = strided(w, wl.meas + 3 * n * S, n, S)
    q_d = strided(w, wl.ref, n, S)
    dq_d = strided(w, wl.ref + n * S, n, S)
    ddq_d = strided(w, wl.ref + 2 * n * S, n, S)
    sb = l + so * S
    e_s = strided(sig, sb, n, S)
    us_s = strided(sig, sb + n * S, n, S)
    uf_s = strided(sig, sb + 2 * n * S, n, S)
    u = strided(w, wl.u, n, S)
    M = strided(w, wl.Mh, n * n, S)
    Cq = strided(w, wl.Cqr, n, S)
    G = strided(w, wl.Gh, n, S)
    a = strided(w, wl.alpha, n, S)
    rigid_trig(kind, n, lp, bo.mc, w, wl.meas, w, wl.tl, S)
    rigid_M(kind, n, lp, bo.P, lp, bo.mc, w, wl.tl, w, wl.Mh, S)
    rigid_Cv(kind, n, lp, bo.P, lp, bo.mc, w, wl.tl, w, wl.meas + 2 * n * S, w, wl.meas + 2 * n * S, w, wl.Cqr, S)
    rigid_G(kind, n, lp, bo.P, lp, bo.mc, w, wl.tl, w, wl.Gh, S)
    for i in range(n):
        e = q_d[i] - q[i]
        e_s[i] = e
        a[i] = ddq_d[i] + KD[i] * (dq_d[i] - qd[i]) + KP[i] * e            # (S1)
    for i in range(n):
        acc = Cq[i] + G[i]
        for j in range(n):
            acc += M[i * n + j] * a[j]
        acc += J[i] * a[i]
        us_s[i] = acc                                                    # (S1)
        uf_s[i] = -KV[i] * math.sqrt(K[i]) * (thd[i] - qd[i])            # (S2)
        u[i] = us_s[i] + uf_s[i]                                         # (S3)


@dataclass(frozen=True)
class SpongViews(SpongComposite):
    """spong-composite with the kernel above."""

    key = "spong-views"


def register_views():
    if "spong-views" not in registry._BY_NAME:
        base = registry.get("spong-composite")
        registry.register(registry.Law(
            name="spong-views", title="Composite (views)", spec=SpongViews, kernel=spong_views_kernel,
            state_size=base.state_size, packed_size=base.packed_size, signals=base.signals,
            initial_state=base.initial_state, writes_trig=True, full_state=True, code=base.code, listed=False))


def batch_rate(spec_cls, n_runs=400, T=1.0, repeat=5):
    rng = np.random.default_rng(0)
    sc = PaperScenario()
    ref, dist = sc.reference(), sc.disturbance()
    P = np.array(two_link().P)
    runs = [BatchRun(FlexibleJointPlant(two_link(P=P * rng.uniform(0.8, 1.2, 5)), K=float(rng.choice([5e3, 1e4, 3e4]))),
                     spec_cls(KP_slow=float(rng.uniform(300, 500))), ref, dist) for _ in range(n_runs)]
    run_batch(runs[:8], T=T, dt=5e-4)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run_batch(runs, T=T, dt=5e-4)
        ts.append(time.perf_counter() - t0)
    return n_runs / min(ts), n_runs / statistics.median(ts)


_PROBE = """
import sys
import numba
from numba import types
sys.path.insert(0, sys.argv[1])
import views
views.register_views()
from flexjoint._layout import law_code
from flexjoint.scenarios.paper import PaperScenario
from flexjoint.simulation import lanes
plant = PaperScenario().plant()
pp = plant.kernel()
for spec in (views.SpongComposite(), views.SpongViews()):
    lp = spec.kernel(plant)
    kind, n, n_par, n_mc = (int(v) for v in pp[:4])
    sig = (types.float64, types.float64[::1], types.int64, types.float64[::1], types.float64[:, ::1],
           *(types.literal(v) for v in (lanes.LANES, law_code(lp, pp), int(lp[0]), kind, n, n_par, n_mc)))
    fresh = numba.njit(_nrt=False, error_model="numpy")(lanes.lanes_rhs.py_func)
    fresh.compile(sig)
    ir = fresh.inspect_llvm(sig)
    body = ir[ir.index("define"):]
    print(type(spec).__name__, "VECTORISED" if " x double>" in body[:body.index(chr(10) + "}" + chr(10))] else "SCALAR")
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    register_views()
    sc = PaperScenario()
    plant2, ref2, dist2 = sc.plant(), sc.reference(), sc.disturbance()
    x2 = plant2.rest_state(np.zeros(2))
    _, pplant, _, pref, _, px0 = ndof.robot_scenario("panda")
    a = simulate(plant2, SpongComposite(), ref2, dist2, T=0.3, dt=1e-4)
    b = simulate(plant2, SpongViews(), ref2, dist2, T=0.3, dt=1e-4)
    print("bit-identical:", bool(np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)))
    rows = {}
    for rnd in range(args.rounds):
        for cls in (SpongComposite, SpongViews):
            rk = ndof.rk4_step_ns(plant2, cls(), ref2, dist2, x2, T=3.0, dt=5e-4, repeat=7)
            pr = ndof.closed_loop_rhs_ns(pplant, cls(), pref, px0)
            br = batch_rate(cls)
            rows.setdefault(cls.__name__, []).append((rk[0], pr[0], br[0]))
            print(f"round {rnd} {cls.__name__:15s} RK4 step {rk[0]:7.0f} ns  Panda rhs {pr[0]:7.0f} ns  "
                  f"batch {br[0]:6.0f} runs/s (min / best of repeats)", flush=True)
    for k, v in rows.items():
        v = np.array(v)
        print(f"{k:15s} best of rounds: RK4 step {v[:, 0].min():.0f} ns, Panda rhs {v[:, 1].min():.0f} ns, "
              f"batch {v[:, 2].max():.0f} runs/s")
    env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(os.environ.get("TMPDIR", "/tmp"), "flexjoint-views-probe"),
               NUMBA_CPU_NAME="haswell", NUMBA_CPU_FEATURES="")
    out = subprocess.run([sys.executable, "-c", _PROBE, str(HERE)], env=env, capture_output=True, text=True)
    print(out.stdout.strip() or out.stderr[-2000:])


if __name__ == "__main__":
    main()
