"""Tests of the compiled RK4 engine (flexjoint.simulation.engine) and simulate().

Setup choices (documented here because they are ours):

- Order test: section-6 setup (K = 1e4 I, default RA-OFTC, section-6 reference),
  T = 0.3 s, dt = 4e-4 .. 5e-5 against a reference at dt = 6.25e-6.  In this
  range RK4 is already asymptotic: successive error ratios are 16.3-17.2 and the
  reference's own error is ~1e-7 of the coarsest error, so neither K = 3000 nor a
  shorter T was needed.  The section-6 disturbance starts at 1 s, outside the
  window, so a second variant puts a pulse on [0.1013, 0.2027) (edges that are
  not multiples of any dt used): if a step straddled a jump the error would be
  O(dt) and the slope would drop to ~1.
- Sampled (Controller.step) loop: the torque is held over each plant step and
  the law's state advanced by the sampled-data rule (Euler, controllers/discrete.py),
  so it differs from the continuous engine at first order in dt (measured: 0.12 %
  of max |e| at dt = 1e-4; the RK4 rule with a moving reference that it replaced
  gave 27 %).  The test asserts < 0.5 % at 1e-4 AND that halving dt halves the gap
  (measured ratio 0.500), which a wrong law or wrong state handling would not do.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest

from flexjoint.controllers import RAC, RAOFTC, Controller
from flexjoint.controllers.adaptive import N_SIGNALS, SIGNALS
from flexjoint.controllers.laws import law_eval
from flexjoint.models import FlexibleJointPlant, two_link
from flexjoint.simulation import DivergenceError, Disturbance, Pulse, SimResult, section6_disturbance, simulate
from flexjoint.simulation.engine import initial_controller_state, time_grid
from flexjoint.simulation.result import state_names
from flexjoint._layout import work_layout

ONLY_ENDS = 10 ** 9          # record_every that keeps only the first and the final rows


def _rk4_step(f, t, x, h):
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


# --------------------------------------------------------------------------
# Convergence order 4
# --------------------------------------------------------------------------
PULSE_INSIDE = Disturbance(n=2, pulses=(Pulse(0.1013, 0.2027, (3.0, 2.0)),))


@pytest.mark.parametrize("dist", [section6_disturbance(), PULSE_INSIDE], ids=["section6", "pulse-inside"])
def test_rk4_order_four(plant, ref, dist):
    T = 0.3
    run = lambda dt: simulate(plant, RAOFTC.section6(), ref, dist, T=T, dt=dt, record_every=ONLY_ENDS)  # noqa: E731
    x_ref = run(6.25e-6).x[-1]
    dts = np.array([4e-4, 2e-4, 1e-4, 5e-5])
    finals = [run(dt).x[-1] for dt in dts]
    # two error measures: link angles alone, and the whole state (plant + controller) per
    # component relative to its size (the filter state y2 is ~ 1e2, the angles ~ 1e-2)
    err_q = np.array([np.abs(x[:2] - x_ref[:2]).max() for x in finals])
    err_all = np.array([(np.abs(x - x_ref) / (1.0 + np.abs(x_ref))).max() for x in finals])
    for err in (err_q, err_all):
        slope = np.polyfit(np.log(dts), np.log(err), 1)[0]
        assert 3.5 < slope < 4.5, (slope, err)
        assert np.all(err[:-1] / err[1:] > 11)          # every halving, not only on average
    if dist is PULSE_INSIDE:                            # the pulse does change the answer a lot
        x_nopulse = simulate(plant, RAOFTC.section6(), ref, None, T=T, dt=1e-4, record_every=ONLY_ENDS).x[-1]
        assert np.abs(x_nopulse[:2] - x_ref[:2]).max() > 1e4 * err_q.max()


# --------------------------------------------------------------------------
# Steps land on the disturbance edges
# --------------------------------------------------------------------------
@pytest.mark.parametrize("T, dt, edges", [(3.0, 3e-4, [1.0, 2.0]),
                                          (0.5, 1e-4, [0.1013, 0.2027]),
                                          (1.0, 0.07, [0.013, 0.5, 0.50001, 0.99])])
def test_time_grid_contains_edges_and_respects_dt(T, dt, edges):
    bounds, steps = time_grid(T, dt, edges)
    assert bounds[0] == 0.0 and bounds[-1] == T
    for e in edges:
        assert e in bounds                               # exactly, not approximately
    h = np.diff(bounds) / steps
    assert np.all(h > 0)
    assert np.all(h <= dt * (1 + 1e-12))
    assert np.all(steps == np.ceil(np.diff(bounds) / dt - 1e-9))   # as few steps as allowed


def test_recorded_times_hit_edges_and_tau_switches_there(plant, ref):
    dt = 3e-4
    assert not float(1.0 / dt).is_integer()              # 3333.33 steps: a uniform grid misses t = 1
    assert 1.0 not in np.arange(0, 2.1, dt)
    r = simulate(plant, RAOFTC.section6(), ref, section6_disturbance(), T=2.1, dt=dt, record_every=1)
    assert 1.0 in r.t and 2.0 in r.t
    assert np.all(np.diff(r.t) > 0) and np.diff(r.t).max() <= dt * (1 + 1e-12)
    on = (r.t >= 1.0) & (r.t < 2.0)
    np.testing.assert_array_equal(r.tau_d[on], np.broadcast_to([3.0, 2.0], (on.sum(), 2)))
    np.testing.assert_array_equal(r.tau_d[~on], 0.0)
    i1 = int(np.flatnonzero(r.t == 1.0)[0])
    i2 = int(np.flatnonzero(r.t == 2.0)[0])
    assert r.tau_d[i1 - 1].tolist() == [0.0, 0.0] and r.tau_d[i1].tolist() == [3.0, 2.0]
    assert r.tau_d[i2 - 1].tolist() == [3.0, 2.0] and r.tau_d[i2].tolist() == [0.0, 0.0]
    assert r.settings["simulation"]["segments"] == [0.0, 1.0, 2.0, 2.1]


# --------------------------------------------------------------------------
# Divergence is reported, not returned
# --------------------------------------------------------------------------
@pytest.mark.parametrize("K, spec, T, dt", [(100.0, RAOFTC.section6(), 1.0, 1e-4),       # unstable plant/gains
                                            (100.0, RAC.section6(), 1.0, 1e-4),
                                            (1e4, RAOFTC.section6(KP=-5.0), 0.2, 1e-4)])  # destabilising fast gain
def test_divergence_raises_with_time_signal_and_partial_result(ref, K, spec, T, dt):
    plant = FlexibleJointPlant(two_link(), K=K)
    with pytest.raises(DivergenceError) as info:
        simulate(plant, spec, ref, section6_disturbance(), T=T, dt=dt)
    err = info.value
    assert 0.0 < err.t <= T
    assert err.signal in state_names(2, 5)
    assert f"t = {err.t:.6g} s" in str(err)
    assert err.signal in str(err)
    assert not (abs(err.value) < 1e6)                    # beyond the blow-up limit (or non-finite)
    part = err.result
    assert isinstance(part, SimResult)
    assert 1 <= len(part.t) and part.t[-1] < err.t
    assert part.x.shape == (len(part.t), 8 + 2 * 2 + 5 + 3)
    for arr in (part.t, part.x, part.u, *part.signals.values()):
        assert np.all(np.isfinite(arr))                  # no NaN rows handed back


# --------------------------------------------------------------------------
# RA-OFTC never reads velocities
# --------------------------------------------------------------------------
def test_engine_run_of_output_feedback_law_is_finite(plant, ref):
    r = simulate(plant, RAOFTC.section6(), ref, PULSE_INSIDE, T=0.25, dt=1e-4)
    for arr in (r.x, r.u, *r.signals.values()):
        assert np.all(np.isfinite(arr))
    assert np.abs(r.u).max() > 1.0                      # it did something


def _law_kernel_call(lk, n, n_par, xc, q, th, qd, thd, qdes):
    """Call the compiled law directly, bypassing Controller (which would NaN the velocities itself)."""
    wl = work_layout(0, n, n_par, 1)
    w = np.zeros(wl.size)
    w[wl.meas:wl.meas + 4 * n] = np.concatenate([q, th, qd, thd])
    w[wl.ref:wl.ref + 3 * n] = np.concatenate(qdes)
    dxc, sig = np.zeros_like(xc), np.zeros(N_SIGNALS * n)
    law_eval(lk, xc, 0, dxc, 0, sig, 0, w, wl)
    return w[wl.u:wl.u + n].copy(), dxc, sig


def test_nan_velocities_discriminate_between_laws(plant, ref):
    """The engine's NaN proof works: the kernel stays finite for RA-OFTC, turns NaN for RAC."""
    x0 = plant.rest_state(np.zeros(2))
    nan = np.full(2, np.nan)
    qdes = ref(0.01)
    for spec, finite in ((RAOFTC.section6(), True), (RAC.section6(), False)):
        lk = spec.kernel(plant)
        xc = initial_controller_state(plant.kernel(), lk, ref.kernel(), x0)
        u, dxc, sig = _law_kernel_call(lk, 2, 5, xc, x0[:2], x0[2:4], nan, nan.copy(), qdes)
        assert bool(np.all(np.isfinite(u)) and np.all(np.isfinite(dxc))) is finite


def test_controller_derivative_ignores_velocities_for_raoftc_only(plant, ref):
    rng = np.random.default_rng(3)
    x0 = plant.rest_state(np.zeros(2))
    q, th = x0[:2] + 1e-3, x0[2:4] - 2e-3
    garbage = dict(qdot=rng.normal(size=2) * 1e3, thetadot=np.array([np.nan, np.inf]))

    ctrl = Controller(RAOFTC.section6(), plant, ref)
    ctrl.reset(0.0, x0[:2], x0[2:4])
    xc = ctrl.state + rng.normal(size=ctrl.state.size) * 1e-3
    u0, d0, s0 = ctrl.derivative(0.02, xc, q, th)
    u1, d1, s1 = ctrl.derivative(0.02, xc, q, th, **garbage)
    np.testing.assert_array_equal(u0, u1)
    np.testing.assert_array_equal(d0, d1)
    for name in SIGNALS:
        np.testing.assert_array_equal(s0[name], s1[name])
    assert np.all(np.isfinite(u0))

    rac = Controller(RAC.section6(), plant, ref)
    rac.reset(0.0, x0[:2], x0[2:4], np.zeros(2), np.zeros(2))
    xc = rac.state
    ua, da, _ = rac.derivative(0.02, xc, q, th, qdot=np.zeros(2), thetadot=np.zeros(2))
    ub, db, _ = rac.derivative(0.02, xc, q, th, qdot=np.array([0.1, -0.2]), thetadot=np.array([0.3, 0.0]))
    assert np.abs(ua - ub).max() > 1e-3
    assert np.abs(da - db).max() > 0
    with pytest.raises(ValueError, match="full-state"):
        rac.derivative(0.02, xc, q, th)


# --------------------------------------------------------------------------
# The standalone step API reproduces the engine
# --------------------------------------------------------------------------
def test_python_rk4_over_rhs_and_derivative_reproduces_engine(plant, ref):
    T, dt = 0.05, 1e-4
    dist = Disturbance(n=2, pulses=(Pulse(0.0213, 0.0371, (3.0, -2.0)),))
    r = simulate(plant, RAOFTC.section6(), ref, dist, T=T, dt=dt, record_every=1)
    ctrl = Controller(RAOFTC.section6(), plant, ref)
    xp0 = plant.rest_state(np.zeros(2))
    ctrl.reset(0.0, xp0[:2], xp0[2:4])
    x = np.concatenate([xp0, ctrl.state])
    np.testing.assert_allclose(x, r.x[0], rtol=0, atol=1e-12)    # same controller reset as the engine

    def f_on(seg_level):
        def f(t, z):
            u, dxc, _ = ctrl.derivative(t, z[8:], z[:2], z[2:4])
            return np.concatenate([plant.rhs(z[:8], u, seg_level), dxc])
        return f

    bounds, steps = time_grid(T, dt, dist.edges(T))
    xs, us, ts = [], [], []
    for a, b, m in zip(bounds[:-1], bounds[1:], steps):
        level = dist.level(0.5 * (a + b))                          # constant on the segment
        f = f_on(level)
        h = (b - a) / m
        for j in range(m):
            t = a + j * h
            ts.append(t)
            xs.append(x)
            us.append(ctrl.derivative(t, x[8:], x[:2], x[2:4])[0])
            x = _rk4_step(f, t, x, h)
    ts.append(T)
    xs.append(x)
    xs = np.array(xs)
    np.testing.assert_allclose(np.array(ts), r.t, rtol=0, atol=1e-15)
    scale = 1.0 + np.abs(r.x).max(axis=0)
    assert (np.abs(xs - r.x) / scale).max() < 1e-9
    np.testing.assert_allclose(np.array(us), r.u[:-1], rtol=1e-9, atol=1e-9)


def _sampled_loop(plant, ref, dist, T, dt):
    """Controller.reset, then Controller.step held over each RK4 plant step; returns e at the steps."""
    ctrl = Controller(RAOFTC.section6(), plant, ref)
    x = plant.rest_state(np.zeros(2))
    u0 = ctrl.reset(0.0, x[:2], x[2:4])
    N = int(round(T / dt))
    h = T / N
    e = np.empty((N + 1, 2))
    for j in range(N):
        t = j * h
        e[j] = ref(t)[0] - x[:2]
        u = ctrl.step(t, x[:2], x[2:4], h)
        td = dist(t)
        x = _rk4_step(lambda s, z: plant.rhs(z, u, td), t, x, h)
    e[N] = ref(T)[0] - x[:2]
    assert np.all(np.isfinite(e))
    return e, u0


def test_sampled_step_loop_tracks_engine(plant, ref):
    T = 0.3
    dist = section6_disturbance()
    eng = simulate(plant, RAOFTC.section6(), ref, dist, T=T, dt=1e-4, record_every=1)
    e1, u0 = _sampled_loop(plant, ref, dist, T, 1e-4)
    np.testing.assert_allclose(u0, eng.u[0], rtol=1e-12)          # same law, same first torque
    assert e1.shape == eng.e.shape
    emax = np.abs(eng.e).max()
    gap1 = np.abs(e1 - eng.e).max()
    assert gap1 < 0.005 * emax                                    # observed 0.0012
    # the gap is first order in the sample time: it halves with it (engine on the same grid)
    eng2 = simulate(plant, RAOFTC.section6(), ref, dist, T=T, dt=5e-5, record_every=2)
    e2, _ = _sampled_loop(plant, ref, dist, T, 5e-5)
    gap2 = np.abs(e2[::2] - eng2.e).max()
    assert 0.45 < gap2 / gap1 < 0.55                              # observed 0.500


# --------------------------------------------------------------------------
# NUMBA_DISABLE_JIT=1 runs the same code as plain Python
# --------------------------------------------------------------------------
_SUBPROCESS = textwrap.dedent("""
    import sys
    import numpy as np
    import numba
    assert numba.config.DISABLE_JIT, "NUMBA_DISABLE_JIT not honoured"
    from flexjoint.models import plant as plant_mod
    assert not hasattr(plant_mod.plant_kernel, "signatures"), "plant_kernel is still a numba dispatcher"
    from flexjoint import FlexibleJointPlant, RAOFTC, simulate, two_link
    from flexjoint.simulation import section6_reference
    from flexjoint.simulation import Disturbance, Pulse
    dist = Disturbance(n=2, pulses=(Pulse(0.0041, 0.0077, (3.0, 2.0)),))
    r = simulate(FlexibleJointPlant(two_link(), K=1e4), RAOFTC.section6(), section6_reference(), dist,
                 T=0.01, dt=1e-4, record_every=1000)
    np.save(sys.argv[1], r.x[-1])
""")


def test_disable_jit_matches_jitted(tmp_path, plant, ref):
    out = tmp_path / "final.npy"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run([sys.executable, "-c", _SUBPROCESS, str(out)], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    x_py = np.load(out)
    dist = Disturbance(n=2, pulses=(Pulse(0.0041, 0.0077, (3.0, 2.0)),))
    x_jit = simulate(plant, RAOFTC.section6(), ref, dist, T=0.01, dt=1e-4, record_every=1000).x[-1]
    assert np.allclose(x_py, x_jit, rtol=1e-10, atol=1e-10)
    assert np.abs(x_jit[:2] - plant.rest_state(np.zeros(2))[:2]).max() > 1e-4   # it moved


# --------------------------------------------------------------------------
# SimResult exports
# --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_result(plant, ref):
    return simulate(plant, RAOFTC.section6(), ref, PULSE_INSIDE, T=0.12, dt=1e-4, record_every=10)


def _expected_columns(n=2, n_par=5):
    cols = ["t"] + state_names(n, n_par)
    for i in range(1, n + 1):                      # joints count from 1, as in the metrics (rms[1])
        cols += [f"q_d[{i}]", f"u[{i}]", f"u_applied[{i}]", f"tau_d[{i}]"]
    for name in SIGNALS:
        cols += [f"{name}[{i}]" for i in range(1, n + 1)]
    return cols


def test_state_names_layout():
    names = state_names(2, 5)
    assert names[:8] == ["q[1]", "q[2]", "theta[1]", "theta[2]", "qdot[1]", "qdot[2]",
                         "thetadot[1]", "thetadot[2]"]
    assert names[8:12] == ["y1[1]", "y1[2]", "y2[1]", "y2[2]"]
    assert names[12:] == [f"P_hat[{j}]" for j in range(1, 6)] + [f"d_hat[{j}]" for j in range(1, 4)]


def test_to_csv(tmp_path, small_result):
    r = small_result
    path = tmp_path / "run.csv"
    r.to_csv(path)
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    assert header == _expected_columns()
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (len(r.t), len(header))
    np.testing.assert_allclose(data[:, 0], r.t, rtol=1e-15)
    np.testing.assert_allclose(data[:, 1:1 + r.x.shape[1]], r.x, rtol=1e-15)
    col = header.index("tau_d[2]")
    np.testing.assert_array_equal(data[:, col], r.tau_d[:, 1])
    col = header.index("u_applied[1]")
    np.testing.assert_allclose(data[:, col], r.u_applied[:, 0], rtol=1e-15)
    col = header.index("Phi[1]")
    np.testing.assert_allclose(data[:, col], r.signals["Phi"][:, 0], rtol=1e-15)
    # every value is written as a decimal that reads back to the same float64: the file is the run, exactly
    np.testing.assert_array_equal(data, np.column_stack(list(r.columns().values())))


def test_to_csv_writes_non_finite_values_and_reads_back_exactly(tmp_path, small_result):
    """A diverged run's partial trace may hold inf and NaN; extremes and signed zeros keep their bits."""
    import dataclasses
    r = small_result
    x = r.x.copy()
    x[1, 0], x[2, 1], x[3, 2], x[4, 3] = np.nan, np.inf, -np.inf, -0.0
    x[5, 0], x[5, 1] = 5e-324, 1.7976931348623157e308
    bad = dataclasses.replace(r, x=x)
    path = tmp_path / "bad.csv"
    bad.to_csv(path)
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    want = np.column_stack(list(bad.columns().values()))
    np.testing.assert_array_equal(data, want)
    assert np.signbit(data[4, 4]) and data[5, 1] == 5e-324


def test_to_pandas(small_result):
    r = small_result
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert df.index.name == "t"
    assert list(df.columns) == _expected_columns()[1:]
    np.testing.assert_array_equal(df.index.to_numpy(), r.t)
    np.testing.assert_array_equal(df["q[1]"].to_numpy(), r.q[:, 0])
    np.testing.assert_array_equal(df["u[2]"].to_numpy(), r.u[:, 1])
    np.testing.assert_array_equal(df["v2[2]"].to_numpy(), r.signals["v2"][:, 1])
    np.testing.assert_array_equal(df[["e[1]", "e[2]"]].to_numpy(), r.signals["e"])


def test_npz_round_trip(tmp_path, small_result):
    r = small_result
    path = tmp_path / "run.npz"
    r.to_npz(path)
    back = SimResult.from_npz(path)
    for name in ("t", "x", "u", "tau_d", "q_d"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name))
    assert back.n == r.n and back.n_par == r.n_par
    assert back.controller == r.controller == "RA-OFTC"
    assert set(back.signals) == set(SIGNALS)
    for k in SIGNALS:
        np.testing.assert_array_equal(back.signals[k], r.signals[k])
    assert back.settings == json.loads(json.dumps(r.settings))
    np.testing.assert_array_equal(back.e, r.e)
    np.testing.assert_array_equal(back.d_hat, r.d_hat)


def test_npz_of_an_earlier_version_compressed_reads_back(tmp_path, small_result):
    """to_npz writes an uncompressed file now; the compressed files that earlier versions wrote still read."""
    import zipfile
    r = small_result
    plain, packed = tmp_path / "now.npz", tmp_path / "before.npz"
    r.to_npz(plain)
    with zipfile.ZipFile(plain) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_STORED}
        names = z.namelist()
    d = dict(np.load(plain))
    np.savez_compressed(packed, **d)
    with zipfile.ZipFile(packed) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED} and z.namelist() == names
    back = SimResult.from_npz(packed)
    for name in ("t", "x", "u", "tau_d", "q_d", "u_applied"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name))
    for k in SIGNALS:
        np.testing.assert_array_equal(back.signals[k], r.signals[k])
    assert back.settings == json.loads(json.dumps(r.settings)) and back.law == r.law
