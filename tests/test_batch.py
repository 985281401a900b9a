"""Batch runs: one compiled call over many scenarios equals the runs one by one; divergence is contained."""
import numpy as np
import pytest

from flexjoint import RAC, RAOFTC, FlexibleJointPlant, simulate, two_link
from flexjoint.metrics import table1_metrics
from flexjoint.simulation import Disturbance, Pulse
from flexjoint.simulation.batch import BatchRun, run_batch

T, DT = 1.5, 2e-4


def _runs(ref, dist):
    P = np.array(two_link().P)
    return [
        BatchRun(FlexibleJointPlant(two_link(), K=1e4), RAOFTC.section6(), ref, dist, params={"case": "nominal"}),
        BatchRun(FlexibleJointPlant(two_link(P=P * 1.15), K=3e3), RAOFTC.section6(P_hat0=tuple(P)), ref, dist,
                 params={"case": "heavier, softer"}),
        BatchRun(FlexibleJointPlant(two_link(), K=1e4), RAC.section6(Ks=60.0), ref,
                 Disturbance(n=2, pulses=(Pulse(1.0, 2.0, (1.0, -1.0)),)), params={"case": "rac"}),
    ]


def test_batch_rows_equal_runs_one_by_one(ref, dist):
    runs = _runs(ref, dist)
    out = run_batch(runs, T=T, dt=DT, decimate=7)
    assert list(out.table["case"]) == ["nominal", "heavier, softer", "rac"]
    assert not out.table["diverged"].any()
    for i, r in enumerate(runs):
        res = simulate(r.plant, r.controller, r.reference, r.disturbance, T=T, dt=DT)
        m = table1_metrics(res, r.reference.peak_amplitude())
        for key, v in m.items():
            got = out.table.loc[i, key]
            if isinstance(v, float):
                assert got == v, (i, key)
            else:
                assert np.isnan(got), (i, key)
        np.testing.assert_array_equal(out.signals[i, :, :2], res.e[::7])
        np.testing.assert_array_equal(out.signals[i, :, 2:], res.u[::7])
    np.testing.assert_allclose(out.t_signals, res.t[::7], atol=1e-12)


def test_a_diverging_member_does_not_disturb_the_others(ref, dist):
    runs = _runs(ref, dist)
    bad = BatchRun(FlexibleJointPlant(two_link(), K=100.0), RAOFTC.section6(), ref, dist, params={"case": "K=100"})
    mixed = run_batch([runs[0], bad, runs[1]], T=T, dt=DT)
    clean = run_batch([runs[0], runs[1]], T=T, dt=DT)
    assert list(mixed.table["diverged"]) == [False, True, False]
    row = mixed.table.iloc[1]
    assert 0.1 < row["t_diverged"] < 0.3 and row["diverged_signal"].startswith(("q", "theta"))
    assert np.isnan(row["rms[all]"])
    cols = [c for c in clean.table.columns if "[" in c]
    np.testing.assert_array_equal(mixed.table.iloc[[0, 2]][cols].to_numpy(), clean.table[cols].to_numpy())


def test_chunked_batch_with_progress_equals_one_call(ref, dist, capsys):
    runs = _runs(ref, dist)[:2] * 3
    a = run_batch(runs, T=0.5, dt=DT)
    b = run_batch(runs, T=0.5, dt=DT, chunk=2, progress=True)
    assert "batch: 6/6 runs" in capsys.readouterr().err
    cols = [c for c in a.table.columns if "[" in c]
    np.testing.assert_array_equal(a.table[cols].to_numpy(), b.table[cols].to_numpy())


def test_batch_refuses_members_that_cannot_share_a_grid(ref, dist):
    runs = _runs(ref, dist)
    other = BatchRun(runs[0].plant, RAOFTC.section6(), ref, Disturbance(n=2, pulses=(Pulse(0.5, 2.0, (1.0, 1.0)),)))
    with pytest.raises(ValueError, match="same disturbance switching times"):
        run_batch([runs[0], other], T=T, dt=DT)
    with pytest.raises(ValueError, match="batch.decimate"):
        run_batch(runs, T=T, dt=DT, decimate=0)


def test_lanes_with_shared_inputs_and_a_padded_group_equal_runs_one_by_one(ref, dist):
    """10 members, one reference and disturbance for all (evaluated once per stage for every lane):
    two groups of LANES lanes, the second padded.  Every row equals its run alone, exactly."""
    from flexjoint.simulation.lanes import LANES
    ks = np.linspace(3e3, 2e4, 10)
    runs = [BatchRun(FlexibleJointPlant(two_link(), K=float(k)), RAOFTC.section6(), ref, dist, params={"k": k}) for k in ks]
    assert LANES < len(runs) < 2 * LANES
    out = run_batch(runs, T=0.5, dt=DT)
    for i, r in enumerate(runs):
        res = simulate(r.plant, r.controller, r.reference, r.disturbance, T=0.5, dt=DT)
        m = table1_metrics(res, r.reference.peak_amplitude())
        for key, v in m.items():
            if isinstance(v, float):
                assert out.table.loc[i, key] == v, (i, key)


_VECTORISED = """
import numba
from numba import types
from flexjoint import RAOFTC
from flexjoint._layout import law_code
from flexjoint.scenarios.paper import PaperScenario
from flexjoint.simulation import lanes
plant = PaperScenario().plant()
pp = plant.kernel()
lp = RAOFTC.section6().kernel(plant)
kind, n, n_par, n_mc = (int(v) for v in pp[:4])
sig = (types.float64, types.float64[::1], types.int64, types.float64[::1], types.float64[:, ::1],
       *(types.literal(v) for v in (lanes.LANES, law_code(lp, pp), int(lp[0]), kind, n, n_par, n_mc)))
fresh = numba.njit(_nrt=False, error_model="numpy")(lanes.lanes_rhs.py_func)
fresh.compile(sig)
ir = fresh.inspect_llvm(sig)
body = ir[ir.index("define"):]
print("VECTORISED" if " x double>" in body[:body.index(chr(10) + "}" + chr(10))] else "SCALAR")
"""


def test_the_lane_loop_is_vectorised(tmp_path):
    """LLVM turns lanes_rhs's loop over the lanes (the whole closed loop) into vector code.  A change that
    stops it (a rolled inner loop, a run-time offset, a masked store) leaves the batch 4 times slower with
    the same results, so it is checked here, on the optimised IR of a fresh compilation.

    Whether LLVM vectorises also depends on its cost model for the CPU: for AMD Zen 3 (znver3) it keeps
    the same loop scalar.  So on x86-64 the check compiles for one fixed AVX2 target, Intel Haswell (code
    that every AVX2 machine runs), in a process of its own; elsewhere for the host."""
    import os
    import platform
    import subprocess
    import sys
    pytest.importorskip("numba")
    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        pytest.skip("NUMBA_DISABLE_JIT=1")
    # the session's cache: the callees for this target are compiled once, and lanes_rhs afresh every time
    # (the fresh copy is never cached); entries for another CPU target are keyed apart (flexjoint/_cache.py)
    env = dict(os.environ)
    if platform.machine().lower() in ("x86_64", "amd64"):
        env.update(NUMBA_CPU_NAME="haswell", NUMBA_CPU_FEATURES="")
    out = subprocess.run([sys.executable, "-c", _VECTORISED], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == "VECTORISED", "the lane loop of lanes_rhs is no longer vectorised"
