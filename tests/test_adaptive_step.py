"""Error-controlled stepping (simulate(..., method="dopri5"), flexjoint.simulation.adaptive).

Setup choices (ours, documented here):

- The paper scenario's two-link arm and RA-OFTC (per-joint different masses, stiffness, gains, disturbance
  levels), over T = 0.3 s: the start-up transient (where the error of the automatic RK4 step sits, t of
  about 6 ms) and a disturbance pulse on [0.1013, 0.2027) whose edges are multiples of no step the pair
  takes by chance.
- The reference is independent of the engine's stepping: scipy's DOP853 at rtol = atol = 1e-12 on the same
  compiled right-hand side (engine.rhs_evaluator), piecewise over the pulse's edges, read at the rows' times
  through its dense output.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexjoint import simulate
from flexjoint._jit import py
from flexjoint._layout import work_layout
from flexjoint.controllers import RAOFTC
from flexjoint.models import FlexibleJointPlant, two_link
from flexjoint.scenarios.schema import build, packaged_data
from flexjoint.simulation import DivergenceError, Disturbance, Pulse, SimResult, section6_disturbance
from flexjoint.simulation.adaptive import A, C, D, E, record_times
from flexjoint.simulation.engine import closed_loop_segments, rhs_evaluator, time_grid
from flexjoint.simulation.result import state_names

T = 0.3
PULSE = Disturbance(n=2, pulses=(Pulse(0.1013, 0.2027, (3.0, 2.0)),))


@pytest.fixture(scope="module")
def paper():
    return build(packaged_data("paper"))


def _run(sc, dist=PULSE, **kw):
    kw.setdefault("T", T)
    return simulate(sc.plant, sc.controller, sc.reference, dist, x0=sc.x0, method="dopri5", **kw)


@pytest.fixture(scope="module")
def dop853(paper):
    """The DOP853 reference (rtol = atol = 1e-12) of the paper loop under PULSE: a function of t -> state."""
    return dop853_reference(paper)


def dop853_reference(sc, dist=PULSE):
    """The DOP853 reference (rtol = atol = 1e-12) of scenario ``sc``'s loop under ``dist`` over [0, T],
    piecewise over the disturbance's edges: a function of t -> state."""
    bounds, x, fs = closed_loop_segments(sc.plant, sc.controller, sc.reference, dist, sc.x0, T)
    pieces = []
    for seg, rhs in enumerate(fs):
        sol = solve_ivp(rhs, (bounds[seg], bounds[seg + 1]), x, method="DOP853", rtol=1e-12, atol=1e-12,
                        dense_output=True)
        assert sol.success
        pieces.append(sol.sol)
        x = sol.y[:, -1]

    def at(t):
        t = np.asarray(t, float)
        seg = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(pieces) - 1)
        return np.stack([pieces[s](ti) for s, ti in zip(seg, t)])
    return at


# --------------------------------------------------------------------------
# The tableau (Dormand & Prince 1980) and its dense output
# --------------------------------------------------------------------------
def test_tableau_order_conditions():
    """The fifth-order weights satisfy the order conditions up to order 5 that involve only sums of c (the
    quadrature ones), the rows of A sum to c, and the embedded weights b - E are of order 4 but not 5."""
    b = A[6]
    c = C[:6]
    assert np.allclose(A[:, :6].sum(axis=1), C, atol=1e-15)
    for k in range(5):
        assert b @ c ** k == pytest.approx(1.0 / (k + 1), abs=1e-15)
    bh = np.concatenate([b, [0.0]]) - E
    cc = C
    for k in range(4):
        assert bh @ cc ** k == pytest.approx(1.0 / (k + 1), abs=1e-15)
    assert abs(bh @ cc ** 4 - 0.2) > 1e-4
    # the continuous extension (HNW I, II.6) is exact on polynomials up to degree 4 at every theta:
    # y' = p'(t) integrated from 0 over one step h = 1 reproduces p(theta)
    rng = np.random.default_rng(1)
    for deg in range(5):
        coef = rng.normal(size=deg + 1)
        p = np.polynomial.Polynomial(coef)
        k = np.array([p.deriv()(ci) for ci in C])
        y0, y1 = p(0.0), p(0.0) + b @ k[:6]
        cont = [y0, y1 - y0, k[0] - (y1 - y0), (y1 - y0) - k[6] - (k[0] - (y1 - y0)), D @ k]
        for th in (0.1, 0.37, 0.5, 0.81):
            y = cont[0] + th * (cont[1] + (1 - th) * (cont[2] + th * (cont[3] + (1 - th) * cont[4])))
            assert y == pytest.approx(p(th), abs=1e-12)


# --------------------------------------------------------------------------
# Accuracy against the independent reference
# --------------------------------------------------------------------------
def test_default_tolerances_meet_one_microradian(paper, dop853):
    r = _run(paper)
    ref = dop853(r.t)
    assert np.max(np.abs(r.q - ref[:, :2])) < 1e-6
    assert np.all(np.isfinite(r.x)) and r.settings["simulation"]["method"] == "dopri5"


def test_error_follows_the_tolerance(paper, dop853):
    """Tighter tolerances give proportionally smaller errors (and more steps): the error is controlled."""
    errs, steps = [], []
    for rtol, atol in ((1e-3, 1e-6), (1e-6, 1e-9), (1e-9, 1e-12)):
        r = _run(paper, rtol=rtol, atol=atol)
        errs.append(float(np.max(np.abs(r.x[:, :8] - dop853(r.t)[:, :8]))))
        steps.append(r.settings["simulation"]["steps"])
    assert errs[1] < 1e-2 * errs[0] and errs[2] < 1e-2 * errs[1], errs
    assert errs[2] < 1e-8, errs                 # the plant state, rad and rad/s (theta' errs most)
    assert steps[0] < steps[1] < steps[2]


def test_rows_interpolated_inside_steps_are_accurate(paper, dop853):
    """The dense output: at rtol = 1e-3, atol = 1e-6 most rows fall inside a step, and they err below 1e-6 rad,
    where interpolating linearly between the exact states at the steps' ends would err more."""
    r = _run(paper, rtol=1e-3, atol=1e-6, keep_steps=True)
    ends = np.array([0.0, *r.settings["simulation"]["step_ends"]])
    inside = ~np.isin(r.t, ends)
    assert inside.sum() > 0.5 * len(r.t)
    err = np.max(np.abs(r.q - dop853(r.t)[:, :2]), axis=1)
    assert np.max(err[inside]) < 1e-6
    q_ends = dop853(ends)[:, :2]
    linear = np.column_stack([np.interp(r.t, ends, q_ends[:, j]) for j in range(2)])
    assert np.max(np.abs(linear - dop853(r.t)[:, :2])) > 10 * np.max(err[inside])


def test_recorded_outputs_are_the_law_at_the_recorded_state(paper):
    """u, the law's signals, q_d and tau_d of every row are the closed loop evaluated at that row's (t, x)."""
    r = _run(paper)
    plant, spec, ref = paper.plant, paper.controller, paper.reference
    pp, lp, rp = plant.kernel(), spec.kernel(plant), ref.kernel()
    bounds, levels, dp = PULSE.kernel(T)
    wl = py(work_layout)(int(pp[0]), plant.n, int(lp[4]), int(lp[5]))
    w = np.zeros(wl.size)
    fs = [rhs_evaluator(pp, lp, rp, levels, dp, s, w, wl, r.x.shape[1]) for s in range(len(bounds) - 1)]
    dx = np.empty(r.x.shape[1])
    rows = np.linspace(0, len(r.t) - 1, 40).astype(int)
    for i in rows:
        seg = min(int(np.searchsorted(bounds, r.t[i], side="right")) - 1, len(fs) - 1)
        fs[seg](r.t[i], r.x[i], dx)
        np.testing.assert_allclose(r.u[i], w[wl.u:wl.u + 2], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(r.tau_d[i], w[wl.tau_d:wl.tau_d + 2], rtol=0, atol=0)
        np.testing.assert_allclose(r.q_d[i], w[wl.ref:wl.ref + 2], rtol=1e-14, atol=1e-15)


# --------------------------------------------------------------------------
# The record grid and the discontinuities
# --------------------------------------------------------------------------
def test_rows_land_on_the_automatic_rk4_grid(paper):
    """The pair records at exactly the times the automatic RK4 run records at (record_every included)."""
    for every in (1, 7):
        a = _run(paper, record_every=every)
        b = simulate(paper.plant, paper.controller, paper.reference, PULSE, T=T, x0=paper.x0,
                     record_every=every)
        assert np.array_equal(a.t, b.t)
        assert a.settings["simulation"]["dt"] == b.settings["simulation"]["dt"]
        bounds, steps = time_grid(T, b.settings["simulation"]["dt"], PULSE.edges(T))
        assert np.array_equal(record_times(bounds, steps, every), a.t)


def test_steps_land_exactly_on_pulse_edges_and_levels_switch_there(paper):
    r = _run(paper, keep_steps=True)
    ends = np.array(r.settings["simulation"]["step_ends"])
    assert np.all(np.diff(ends) > 0) and ends[-1] == T
    for edge in (0.1013, 0.2027):
        assert edge in ends                                   # bit-exact: the step was shortened onto it
    # the row at each edge is the new level (right-continuous, as the RK4 engine records)
    i_on = int(np.flatnonzero(r.t >= 0.1013)[0])
    assert r.tau_d[i_on - 1].tolist() == [0.0, 0.0] and r.tau_d[i_on].tolist() == [3.0, 2.0]
    i_off = int(np.flatnonzero(r.t >= 0.2027)[0])
    assert r.tau_d[i_off - 1].tolist() == [3.0, 2.0] and r.tau_d[i_off].tolist() == [0.0, 0.0]


def test_steps_land_on_a_plant_change(paper):
    changed = _changed_plant(paper.plant)
    r = _run(paper, dist=None, T=0.1, plant_changes=[(0.0437, changed)], keep_steps=True)
    assert 0.0437 in r.settings["simulation"]["step_ends"]
    assert r.settings["simulation"]["segments"] == [0.0, 0.0437, 0.1]
    # the same edge with the plant unchanged: the same steps up to it, and the change matters after it only
    s = _run(paper, dist=None, T=0.1, plant_changes=[(0.0437, paper.plant)], keep_steps=True)
    before = r.t <= 0.0437
    assert np.array_equal(r.x[before], s.x[before])
    assert np.max(np.abs(r.q[~before] - s.q[~before])) > 1e-6


def _changed_plant(plant):
    """The plant with its motor inertias 20 % larger (a change the law does not know of)."""
    from dataclasses import replace
    return replace(plant, J=tuple(1.2 * np.asarray(plant.J, float)))


# --------------------------------------------------------------------------
# Divergence, bad input
# --------------------------------------------------------------------------
@pytest.mark.parametrize("K, spec, T_", [(100.0, RAOFTC.section6(), 1.0), (1e4, RAOFTC.section6(KP=-5.0), 0.2)])
def test_divergence_raises_with_time_signal_and_partial_result(ref, K, spec, T_):
    plant = FlexibleJointPlant(two_link(), K=K)
    with pytest.raises(DivergenceError) as info:
        simulate(plant, spec, ref, section6_disturbance(), T=T_, method="dopri5")
    err = info.value
    assert 0.0 < err.t <= T_
    assert err.signal in state_names(2, 5) and err.signal in str(err)
    assert not (abs(err.value) < 1e6)
    part = err.result
    assert isinstance(part, SimResult) and 1 <= len(part.t) and part.t[-1] < err.t
    for arr in (part.t, part.x, part.u, *part.signals.values()):
        assert np.all(np.isfinite(arr))


@pytest.mark.parametrize("kw, name", [
    (dict(rtol=0.0), "rtol"), (dict(rtol=-1e-3), "rtol"), (dict(rtol=1.5), "rtol"), (dict(rtol=float("nan")), "rtol"),
    (dict(rtol=1e-20), "rtol"), (dict(atol=0.0), "atol"), (dict(atol=-1.0), "atol"), (dict(atol=float("inf")), "atol"),
    (dict(atol="tight"), "atol"), (dict(atol=[1e-6, 1e-6]), "atol"), (dict(atol=np.full(20, -1.0)), "atol"),
    (dict(dt=1e-4), "dt"), (dict(method="rk45"), "method")])
def test_bad_tolerances_are_refused_in_one_line(paper, kw, name):
    method = kw.pop("method", "dopri5")
    with pytest.raises(ValueError) as info:
        simulate(paper.plant, paper.controller, paper.reference, PULSE, T=0.01, x0=paper.x0, method=method, **kw)
    msg = str(info.value)
    assert msg.startswith(f"simulation.{name}:") and "\n" not in msg, msg


def test_rk4_refuses_atol_and_keeps_its_meaning(paper):
    with pytest.raises(ValueError, match=r"^simulation\.atol: only method='dopri5'"):
        simulate(paper.plant, paper.controller, paper.reference, PULSE, T=0.01, x0=paper.x0, atol=1e-6)
    a = simulate(paper.plant, paper.controller, paper.reference, PULSE, T=0.01, x0=paper.x0, dt=1e-4)
    b = simulate(paper.plant, paper.controller, paper.reference, PULSE, T=0.01, x0=paper.x0, dt=1e-4, method="rk4")
    assert np.array_equal(a.x, b.x) and "method" not in a.settings["simulation"]


def test_what_the_pair_does_not_run_is_refused_in_one_line(paper):
    from flexjoint.controllers.open_loop import OpenLoop
    from flexjoint.simulation.sampled import Sampled
    base = (paper.plant, paper.controller, paper.reference, PULSE)
    cases = [(dict(sampled=Sampled(rate=1e4)), "simulation.method: 'dopri5' runs the continuous loop only"),
             (dict(physics="mujoco"), "simulation.method: 'dopri5' runs on our engine only"),
             (dict(controller=OpenLoop(torque=lambda t: np.zeros(2))), "simulation.method: open-loop depends on")]
    for kw, start in cases:
        args = (base[0], kw.pop("controller", base[1]), *base[2:])
        with pytest.raises(ValueError) as info:
            simulate(*args, T=0.01, x0=paper.x0, method="dopri5", **kw)
        assert str(info.value).startswith(start) and "\n" not in str(info.value), str(info.value)
    with pytest.raises(ValueError, match=r"^simulation\.keep_steps: only method='dopri5'"):
        simulate(*base, T=0.01, x0=paper.x0, keep_steps=True)


def test_per_entry_atol(paper, dop853):
    """atol per state entry (plant then controller state): loose on the controller's fast filter state y2."""
    nx = len(state_names(2, 5, "ra-oftc"))
    atol = np.full(nx, 1e-6)
    atol[10:12] = 1e3
    r = _run(paper, rtol=1e-3, atol=atol)
    assert r.settings["simulation"]["atol"] == atol.tolist()
    assert np.max(np.abs(r.q - dop853(r.t)[:, :2])) < 1e-6
    assert r.settings["simulation"]["steps"] < _run(paper, rtol=1e-3, atol=1e-6).settings["simulation"]["steps"]


# --------------------------------------------------------------------------
# The same function without the JIT
# --------------------------------------------------------------------------
def test_numba_disable_jit_gives_the_same_run(paper):
    code = textwrap.dedent("""
        import json, sys
        import numpy as np
        from flexjoint import simulate
        from flexjoint.scenarios.schema import build, packaged_data
        from flexjoint.simulation import Disturbance, Pulse
        sc = build(packaged_data("paper"))
        d = Disturbance(n=2, pulses=(Pulse(0.005, 0.0123, (3.0, 2.0)),))
        r = simulate(sc.plant, sc.controller, sc.reference, d, T=0.02, x0=sc.x0, method="dopri5")
        s = r.settings["simulation"]
        print(json.dumps({"x": r.x.tolist(), "u": r.u.tolist(), "t": r.t.tolist(),
                          "counts": [s["steps"], s["rejected"], s["rhs_evaluations"]]}))
    """)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    py_run = json.loads(out.stdout.strip().splitlines()[-1])
    d = Disturbance(n=2, pulses=(Pulse(0.005, 0.0123, (3.0, 2.0)),))
    r = _run(paper, dist=d, T=0.02)
    s = r.settings["simulation"]
    assert py_run["counts"] == [s["steps"], s["rejected"], s["rhs_evaluations"]]
    assert np.array_equal(np.array(py_run["t"]), r.t)
    np.testing.assert_allclose(np.array(py_run["x"]), r.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.array(py_run["u"]), r.u, rtol=1e-10, atol=1e-10)


# ---- the method key of scenarios and the CLI --------------------------------------------------------------
def test_a_scenario_can_choose_the_pair(paper):
    """simulation.method = "dopri5" (with its rtol and atol) runs exactly simulate(method="dopri5"); the row
    grid and the settings say which integrator made the run."""
    from flexjoint.scenarios import run_scenario
    from flexjoint.scenarios.schema import set_path
    d = packaged_data("paper")
    d = set_path(d, "simulation", {"T": 0.05, "method": "dopri5", "rtol": 1e-5, "atol": 2e-7})
    sc = build(d)
    assert sc.simulate_kwargs()["method"] == "dopri5" and sc.simulate_kwargs()["atol"] == 2e-7
    r = run_scenario("paper", {"simulation": {"T": 0.05, "method": "dopri5", "rtol": 1e-5, "atol": 2e-7}})
    ref = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=0.05, x0=sc.x0, method="dopri5",
                   rtol=1e-5, atol=2e-7)
    np.testing.assert_array_equal(r.x, ref.x)
    s = r.settings["simulation"]
    assert s["method"] == "dopri5" and s["rtol"] == 1e-5 and s["atol"] == 2e-7
    loose = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=0.05, x0=sc.x0, method="dopri5")
    assert loose.settings["simulation"]["steps"] < s["steps"]       # the scenario's tolerances were used
    rk = run_scenario("paper", {"simulation.T": 0.05})
    assert "method" not in rk.settings["simulation"] and rk.u_applied is not None   # RK4, as before


def test_the_scenario_refuses_what_the_pair_cannot_run_all_at_once():
    from flexjoint.scenarios.schema import ScenarioError, set_path
    d = set_path(packaged_data("paper"), "simulation", {"T": 0.05, "dt": 1e-4, "atol": -1.0, "rtol": -2.0,
                                                        "control_rate": 1e3, "method": "dopri5"})
    with pytest.raises(ScenarioError) as exc:
        build(d)
    msg = str(exc.value)
    for needle in ("simulation.rtol: must be positive",
                   'simulation.dt: method = "dopri5" chooses its own steps',
                   'simulation.method: "dopri5" runs the continuous loop only'):
        assert needle in msg, (needle, msg)
    d = set_path(packaged_data("paper"), "simulation", {"T": 0.05, "atol": -1.0, "method": "dopri5"})
    with pytest.raises(ScenarioError, match=r"simulation.atol: must be a positive finite number or 20 of them"):
        build(d)
    with pytest.raises(ScenarioError, match=r"simulation.atol: must be a positive finite number or 20 of them "
                                            r"\(plant then controller state\), got \[1.0, 2.0\]"):
        build(set_path(d, "simulation.atol", [1.0, 2.0]))       # refused at load, before any run
    with pytest.raises(ScenarioError, match=r"simulation.rtol: must be in \[1e-13, 1\) for method='dopri5'"):
        build(set_path(set_path(d, "simulation.atol", 1e-6), "simulation.rtol", 2.0))
    with pytest.raises(ScenarioError, match='simulation.atol: only method = "dopri5" takes atol'):
        build(set_path(packaged_data("paper"), "simulation.atol", 1e-6))
    with pytest.raises(ScenarioError, match="simulation.method"):
        build(set_path(packaged_data("paper"), "simulation.method", "euler"))


def test_flexjoint_run_takes_the_method(tmp_path, capsys):
    from flexjoint.cli.main import main
    out = tmp_path / "d"
    assert main(["run", "paper", "--method", "dopri5", "--set", "simulation.T=0.05", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "--method dopri5 chooses its own steps: the scenario's simulation.dt = 0.0001 s is not used" in err
    assert json.loads((out / "metrics.json").read_text())
    settings = json.loads(str(np.load(out / "signals.npz")["settings"]))
    assert settings["simulation"]["method"] == "dopri5"
    with pytest.raises(SystemExit) as e:
        main(["run", "paper", "--method", "euler", "--out", str(tmp_path / "e")])
    assert e.value.code == 2 and not (tmp_path / "e").exists()
    capsys.readouterr()
    assert main(["run", "paper", "--method", "dopri5", "--plant", "mujoco", "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == ("flexjoint: error: --plant mujoco: MuJoCo steps with its own RK4 at a fixed timestep; drop "
                       "--method dopri5, or run on our engine (--plant ours)") and not (tmp_path / "m").exists()


def test_sweeps_run_the_pair_one_by_one():
    from flexjoint.scenarios.schema import set_path
    from flexjoint.studies.sweep import batchable
    assert batchable(build(packaged_data("paper")))
    assert not batchable(build(set_path(set_path(packaged_data("paper"), "simulation.dt", None),
                                        "simulation.method", "dopri5")))


def test_the_pair_meets_one_microradian_with_motor_friction(paper):
    """Motor friction's smooth Coulomb term (a tanh of theta' / 0.01 rad/s, per joint different) is continuous
    and steep: the pair at its defaults still meets 1e-6 rad against DOP853 on the same closed loop, for
    RA-OFTC and RAC (benchmarks/kinks.py gives the 3-s figures)."""
    for law in ("ra-oftc", "rac"):
        d = packaged_data("paper")
        d = {**d, "controller": {"kind": law}, "plant": {**d["plant"], "motor_viscous": [0.05, 0.03],
                                                          "motor_coulomb": [0.5, 0.3]}}
        sc = build(d)
        assert tuple(np.atleast_1d(sc.plant.motor_coulomb)) == (0.5, 0.3)
        r = _run(sc)
        ref = dop853_reference(sc)(r.t)
        assert ref.shape == r.x.shape
        err = np.max(np.abs(r.q - ref[:, :2]))
        assert err < 1e-6, (law, err)
        free = build(packaged_data("paper") | {"controller": {"kind": law}})
        assert np.max(np.abs(_run(free).q[-1] - r.q[-1])) > 1e-5    # the friction acts: the runs differ
