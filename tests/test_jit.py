"""The package's JIT plumbing: literal specialisation from Python, background compilation."""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from flexjoint import RAOFTC
from flexjoint._jit import call_with_dims, njit
from flexjoint._layout import work_layout
from flexjoint.controllers.raoftc import raoftc_kernel as law_kernel
from flexjoint.scenarios.paper import PaperScenario
from flexjoint.simulation.engine import closed_loop_kernel, closed_loop_rhs, initial_controller_state, rk4_core


@njit(nrt=False)
def _sum_first(x, kind_, n_, n_par_, n_mc_):
    s = 0.0
    for i in range(n_ * n_par_ + kind_ + n_mc_):
        s += x[i]
    return s


def test_call_with_dims_compiles_the_literal_values_and_keys_on_them():
    x = np.arange(40.0)
    assert call_with_dims(_sum_first, x, 0, 2, 5, 1) == sum(range(11))
    assert call_with_dims(_sum_first, x, 1, 3, 4, 2) == sum(range(15))     # other values: other code
    assert call_with_dims(_sum_first, x, 0, 2, 5, 1) == sum(range(11))
    if hasattr(_sum_first, "signatures"):                                   # jitted: literal signatures only
        assert len(_sum_first.signatures) == 2
        assert all("Literal[int]" in str(s) for s in _sum_first.signatures)


def test_python_and_engine_share_one_law_specialisation():
    sc = PaperScenario()
    plant, ref = sc.plant(), sc.reference()
    pp, lp, rp = plant.kernel(), RAOFTC().kernel(plant), ref.kernel()
    wl = work_layout(0, 2, 5, 1)
    xp = plant.rest_state(np.zeros(2))
    x = np.concatenate([xp, initial_controller_state(pp, lp, rp, xp)])
    x[0] += 0.01
    dx = np.zeros_like(x)
    _, levels, dp = sc.disturbance().kernel(3.0)
    closed_loop_rhs(0.3, x, 0, pp, lp, rp, levels, dp, dx, 0, np.zeros(40), 0, np.zeros(wl.size), wl)
    assert np.all(np.isfinite(dx)) and np.any(dx != 0)
    if hasattr(law_kernel, "signatures"):
        # single-run signatures (stride S = 1; the batch's lanes compile their own, S = W): exactly one,
        # no second, generic compile
        # (other tests of the same session compile the law for other robots: kind and n tell them apart)
        single = [s for s in law_kernel.signatures if str(s[9]) == "Literal[int](1)"
                  and str(s[11]) == "Literal[int](0)" and str(s[12]) == "Literal[int](2)"]
        assert len(single) == 1, law_kernel.signatures
        # the right-hand side from Python is the engine's own rk4_core (one compiled function for runs,
        # Jacobians and this): one signature for the paper's law and robot, and the closed loop is inlined
        # into it, never compiled on its own
        single = [s for s in rk4_core.signatures if str(s[20]) == f"Literal[int]({int(lp[0])})"
                  and str(s[21]) == "Literal[int](0)" and str(s[22]) == "Literal[int](2)"]
        assert len(single) == 1, rk4_core.signatures
        assert closed_loop_kernel.signatures == []


def test_closed_loop_rhs_is_the_derivative_a_run_integrates():
    """closed_loop_rhs (a zero-length step of rk4_core) is the run's own right-hand side: one classical RK4
    step assembled in numpy from four of its evaluations equals simulate's one step bit for bit, and its
    signals are the run's first recorded row."""
    from flexjoint import simulate
    sc = PaperScenario()
    plant, ref, dist = sc.plant(), sc.reference(), sc.disturbance()
    spec = RAOFTC.section6()      # gains given: spec.kernel and simulate pack the same law
    pp, lp, rp = plant.kernel(), spec.kernel(plant), ref.kernel()
    wl = work_layout(0, 2, 5, 1)
    xp = plant.rest_state(np.array([0.1, -0.2]))
    x = np.concatenate([xp, initial_controller_state(pp, lp, rp, xp)])
    _, levels, dp = dist.kernel(3.0)
    w = np.zeros(wl.size)
    sig = np.zeros(40)
    h = 1e-3

    def f(t, xs, s=None):
        out = np.zeros_like(xs)
        closed_loop_rhs(t, xs, 0, pp, lp, rp, levels, dp, out, 0, np.zeros(40) if s is None else s, 0, w, wl)
        return out
    k1 = f(0.0, x, sig)
    k2 = f(0.5 * h, x + (0.5 * h) * k1)
    k3 = f(0.5 * h, x + (0.5 * h) * k2)
    k4 = f(h, x + h * k3)
    x1 = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    r = simulate(plant, spec, ref, dist, T=h, dt=h, x0=x)
    assert np.array_equal(r.x[-1], x1)
    assert np.any(k1 != 0.0)
    names = list(r.signals)
    assert np.array_equal(sig[:len(names) * 2], np.concatenate([r.signals[k][0] for k in names]))


_BACKGROUND = textwrap.dedent("""
    from flexjoint._jit import compile_in_background, is_cached
    from flexjoint.metrics.kernels import table1_row
    before = is_cached(table1_row)
    p = compile_in_background("flexjoint.metrics.kernels:compile_kernels", min_cores=1)
    p.wait(timeout=120)
    print(before, p.returncode, is_cached(table1_row))
""")


def test_compile_in_background_fills_the_cache(seeded_cache):
    """A helper process compiles the metrics kernels into the shared cache (here one without them)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(seeded_cache("flexjoint.metrics.")))
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _BACKGROUND], env=env, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "0", "True"]


def test_a_command_on_a_cold_cache_compiles_the_metrics_beside(monkeypatch, tmp_path):
    """`flexjoint run` and `flexjoint simulate` start a helper for the metrics kernels (which they reach after the
    run) when the cache lacks them and no helper of the process is at work; none when they are cached or one is."""
    from flexjoint import _jit
    from flexjoint.cli.main import main
    from flexjoint.metrics import kernels
    started = []
    monkeypatch.setattr(_jit, "compile_in_background", lambda target, **kw: started.append(target))
    monkeypatch.setattr(_jit, "is_cached", lambda fn: fn is not kernels.table1_row)
    assert main(["run", "paper", "--set", "simulation.T=0.002", "--out", str(tmp_path / "a")]) == 0
    assert main(["simulate", "--T", "0.002", "--out", str(tmp_path / "b")]) == 0
    assert started == ["flexjoint.metrics.kernels:compile_kernels"] * 2
    monkeypatch.setattr(_jit, "_STARTED", [subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])])
    try:
        assert _jit.helper_running() and kernels.compile_beside() is None        # one at work: no second
    finally:
        _jit._STARTED[0].kill()
        _jit._STARTED[0].wait()
    assert not _jit.helper_running()
    monkeypatch.setattr(_jit, "is_cached", lambda fn: True)
    assert kernels.compile_beside() is None and len(started) == 2               # cached: none


_NDOF_HELPER = textwrap.dedent("""
    from flexjoint._jit import is_cached
    from flexjoint.models import urdf
    from flexjoint.models.ndof import ndof_M
    from flexjoint.models.robots import three_link_arm
    before = is_cached(ndof_M)
    three_link_arm()                       # a URDF robot on a cold cache starts the helper
    p = urdf._HELPER[0]
    p.wait(timeout=400)
    three_link_arm()                       # once per process
    from flexjoint.metrics.kernels import table1_row
    print(before, p.returncode, is_cached(ndof_M), len(urdf._HELPER), ndof_M.signatures == [], is_cached(table1_row),
          table1_row.signatures == [])
""")


def test_a_urdf_robot_on_a_cold_cache_compiles_the_ndof_kernels_beside(seeded_cache):
    """Loading a URDF robot on a cache without the n-DOF kernels starts one helper process that compiles the
    kernels every run needs (models/plant.py::compile_ndof_kernels) into the shared cache, while this process
    goes on; this process compiled none of them itself.  (The cache is a copy of the session's less the n-DOF,
    plant and metrics kernels: the helper is started by their absence, and compiles them, the metrics last.)"""
    pytest.importorskip("pinocchio")
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core: no helper (it would only compete)")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(seeded_cache("flexjoint.models.ndof.",
                                                           "flexjoint.models.plant.plant_kernel",
                                                           "flexjoint.metrics.")))
    env.pop("NUMBA_DISABLE_JIT", None)
    env.pop("FLEXJOINT_COMPILE_HELPER", None)
    out = subprocess.run([sys.executable, "-c", _NDOF_HELPER], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split() == ["False", "0", "True", "1", "True", "True", "True"]   # the metrics last


# ---- n-DOF robots: the engines take n at run time, one compilation for every robot

def _ndof_plant():
    pytest.importorskip("pinocchio")
    from flexjoint import FlexibleJointPlant
    from flexjoint.models.robots import two_link_arm
    return FlexibleJointPlant(two_link_arm().rigid_model(J=(0.11, 0.07), base=True), K=(1.2e4, 8e3))


def test_shared_ndof_engines_and_a_literal_n_compilation_give_the_same_run():
    """An n-DOF robot runs the engines compiled for every n (n an int64 in the signature), unless asked for its
    own literal-n compilation (flexjoint._jit.specialise); both runs are the same bit for bit."""
    from flexjoint import SpongComposite, simulate, _jit
    from flexjoint.simulation.reference import SumOfSines
    plant = _ndof_plant()
    ref = SumOfSines([[0.1], [0.2]], [[3.0], [2.0]], [[0.5], [1.0]], [0.0, 0.1])
    # 0.02 / -0.03 rad off the reference (a start at q = (0.02, -0.03), 0.3 rad off joint 2's, had the composite
    # law's rule apply 1203 Nm at the URDF's 1000 Nm joint 1: its effort check refuses it now)
    x0 = plant.rest_state(ref(0.0)[0] + np.array([0.02, -0.03]))
    pp = plant.kernel()
    dims = tuple(int(v) for v in pp[:4])

    def n_types():
        return {str(s[-3]) for s in getattr(rk4_core, "signatures", []) if str(s[-4]) == f"Literal[int]({dims[0]})"}
    _jit.specialise(*dims, on=False)
    try:
        a = simulate(plant, SpongComposite(), ref, None, T=0.03, dt=1e-4, x0=x0)
        if hasattr(rk4_core, "signatures"):
            assert "int64" in n_types()
        _jit.specialise(*dims, on=True)
        b = simulate(plant, SpongComposite(), ref, None, T=0.03, dt=1e-4, x0=x0)
        if hasattr(rk4_core, "signatures"):
            assert f"Literal[int]({dims[1]})" in n_types()
    finally:
        _jit.specialise(*dims, on=None)
    assert np.abs(a.x[:, :2] - a.x[0, :2]).max() > 1e-4                  # it moved
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)


_NEW_ROBOT = textwrap.dedent("""
    import json, sys
    from flexjoint.scenarios import schema
    from flexjoint.simulation.simulate import simulate
    from flexjoint._jit import cache_report
    sc = schema.load(sys.argv[1])
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=0.01, dt=1e-4, x0=sc.x0)
    rep = cache_report()
    print(json.dumps({"misses": rep["misses"], "compiled": rep["compiled"], "n": sc.plant.n}))
""")


def test_a_robot_never_seen_compiles_nothing(tmp_path, seeded_cache):
    """Once an n-DOF robot has run a law, a robot never seen (a 4-DOF arm with its own J and K) runs the same
    law with nothing to compile: a fresh process on a copy of this session's cache reports no miss."""
    pytest.importorskip("pinocchio")
    import json
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        import compile_times
    finally:
        sys.path.pop(0)
    from flexjoint.scenarios import schema
    from flexjoint.simulation.simulate import simulate
    # the shared engines, compiled (or loaded) in this session
    data = schema.set_path(schema.packaged_data("three-link-tracking"), "controller", {"kind": "spong-composite"})
    sc = schema.build(data)
    simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=0.001, dt=1e-4, x0=sc.x0)
    (tmp_path / "arm4.urdf").write_text(compile_times.ARM4_URDF)
    (tmp_path / "arm4.toml").write_text(compile_times.ARM4_TOML)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(seeded_cache()), FLEXJOINT_COMPILE_HELPER="0")
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _NEW_ROBOT, str(tmp_path / "arm4.toml")], env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["n"] == 4
    assert got["misses"] == 0, got["compiled"]


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="numba's compiler flags: JIT only")
def test_the_faster_flag_comparisons_give_numbas_own_results():
    """flexjoint/_numba_flags.py replaces numba's TargetConfig.values and __hash__; on the flags of a real
    compilation (recorded as numba's overload cache sees them) and on flags with options set at random, both
    give exactly numba's own dict (values and order), hash and equality."""
    import random

    import numba
    from numba.core import compiler, targetconfig

    from flexjoint import _numba_flags as nf
    assert nf.INSTALLED and compiler.Flags.values is nf.values and compiler.Flags.__hash__ is nf.hash_flags
    seen = []
    top = targetconfig.ConfigStack.top_or_none

    def record(cls):
        f = top.__func__(cls)
        if f is not None:
            seen.append(f.copy())
        return f
    targetconfig.ConfigStack.top_or_none = classmethod(record)
    try:
        k = random.Random(7).randint(1, 10 ** 9)     # a function no cache holds: it compiles here

        @numba.njit(error_model="numpy")
        def f(n):
            a = np.empty(n)
            for i in range(n):
                a[i] = math.sin(i) + k
            return a.sum()
        import math
        f(3)
    finally:
        targetconfig.ConfigStack.top_or_none = top
    assert seen, "no flags recorded"
    rng = random.Random(0)
    bools = [name for name, o in compiler.Flags.options.items() if isinstance(o.default, bool)]
    for _ in range(20):
        g = compiler.Flags()
        for name in rng.sample(bools, 6):
            setattr(g, name, rng.random() < 0.5)
        seen.append(g)
    seen.append(compiler.Flags())
    own_values, own_hash = nf.ORIGINAL["values"], nf.ORIGINAL["__hash__"]
    for a in seen:
        assert list(a.values().items()) == list(own_values(a).items())
        assert hash(a) == own_hash(a)
        for b in seen[:8]:
            assert (a == b) == (own_values(a) == own_values(b))
    # the set options matter: two flags that differ in one option compare unequal, as numba's do
    g, h = compiler.Flags(), compiler.Flags()
    h.nrt = not g.nrt
    assert g != h and own_values(g) != own_values(h) and g == compiler.Flags()
