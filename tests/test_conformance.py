"""Conformance suite: every registered controller, through every engine, by the registry's contract alone.

Parametrised over ``registry.names()`` as collected when this module is imported, so that a law gets
the whole suite by being registered (controllers/registry.py).  Nothing here reads a law's internals:
only the ``Law`` fields (packed_size, state_size, signals, full_state, initial_state, rates, freeze,
tuning_space), its parameter dataclass (fields and defaults, ``spec.kernel(plant)``) and the public
engines.  Every law runs with its default parameters on the paper's two-link arm
(FlexibleJointPlant(two_link(), K=1e4), section6_reference(), section6_disturbance()); a law whose
defaults are not meant for this arm may ship a packaged scenario named like the law, whose
controller is then used instead (see :func:`spec_of`).

The end of the file registers a toy law (a motor-side PD, zero state) defined here and shows that
it runs through simulate, Controller.step, the Sampled engine and run_batch with no other code
changed: the worked example for docs/extending.md.  It is registered by a module fixture after the
names were collected (so the parametrised tests never see it) and unregistered afterwards.

Tolerances: "bit for bit" where the same compiled code runs twice (determinism, batch lane vs
single run, as tests/test_batch.py); 1e-12 where two compilations of the same arithmetic meet
(NUMBA_DISABLE_JIT, Controller.step vs the Sampled engine, Controller.derivative vs the engine,
which evaluates the reference in Python).  The batch members differ in stiffness and, by +-5 %, in every
float gain, so that a lane that reads another lane's entry shows (a stride dropped from one gain read
of pd-gravity was caught; with equal gains it would not have been); a velocity read added to RA-OFTC's
kernel was caught by the output-feedback, shape and NUMBA_DISABLE_JIT checks; the closed-loop check
(check_closed_loop_is_the_plant) fails on the engine before Law.writes_trig, where the plant of a law
that wrote no trig block (spong-composite, the toy) computed with a stale one.

Cost (2 shared cores): about 4.5 s with numba's cache warm; a cold cache adds about 20 s of compilation
per law (most of it the batch lanes' parallel kernel), about 2 min for five laws and the toy.
"""
from __future__ import annotations

import math
import os
import pickle
import re
import subprocess
import sys
import textwrap
import warnings
from dataclasses import MISSING, asdict, dataclass, fields, replace
from functools import lru_cache

import numpy as np
import pytest
from numba.extending import register_jitable

import flexjoint  # noqa: F401  (registers the packaged laws)
from flexjoint import Controller, FlexibleJointPlant, simulate, two_link
from flexjoint._jit import njit, py
from flexjoint._layout import work_layout
from flexjoint.controllers import registry
from flexjoint.controllers.laws import law_eval
from flexjoint.metrics import table1_metrics
from flexjoint.scenarios.schema import ControllerModel, ScenarioError, build, packaged, packaged_data, set_path
from flexjoint.simulation import Disturbance, Pulse, section6_disturbance, section6_reference
from flexjoint.simulation.reference import SumOfSines
from flexjoint.simulation.batch import BatchRun, run_batch
from flexjoint.simulation.engine import closed_loop_rhs, initial_controller_state
from flexjoint.simulation.result import state_names
from flexjoint.simulation.sampled import Sampled, Sensors
from flexjoint.studies.sweep import _for_controller

#: every registered law, collected at import (the toy law below is registered later, by a fixture)
NAMES = registry.names()

PLANT = FlexibleJointPlant(two_link(), K=1e4)
REF = section6_reference()
DIST = section6_disturbance()
N = PLANT.n
N_PAR = PLANT.rigid.n_par
N_MC = len(PLANT.rigid.mc)
T_RUN, DT = 0.2, 1e-4                 # the engine run of the shape / determinism / derivative checks
H = 1e-4                              # plant step of the user loop and of the Sampled engine
RATE, T_LOOP = 2000, 0.05             # controller rate (Hz) and length of the user-loop check
T_BATCH, DT_BATCH = 1.5, 2e-4         # the batch check covers the pulse's onset at 1 s
K_BATCH = (1e4, 7e3, 1.5e4)           # stiffness of the batch members
PULSE = Disturbance(n=2, pulses=(Pulse(0.0041, 0.0077, (3.0, 2.0)),))   # inside the short NUMBA_DISABLE_JIT run
T_NOJIT = 0.02


def spec_of(name):
    """The law's default parameters, or the controller of a packaged scenario named like the law (a law
    whose defaults are not meant for the paper's arm ships its tuned gains there)."""
    law = registry.get(name)
    if name in packaged():
        sc = build(packaged_data(name), f"packaged:{name}")
        if type(sc.controller) is law.spec:
            return sc.controller
    return law.spec()


def velocities(law, x):
    """What a law may be handed: q', theta' for a full-state law, nothing for an output-feedback one."""
    return dict(qdot=x[2 * N:3 * N], thetadot=x[3 * N:4 * N]) if law.full_state else {}


@lru_cache(maxsize=None)
def engine_run(name):
    """The continuous engine's run of the law: T_RUN s of the paper scenario."""
    return simulate(PLANT, spec_of(name), REF, DIST, T=T_RUN, dt=DT)


def user_loop(name, T=T_LOOP, rate=RATE, h=H, dist=None):
    """A user's loop: Controller.reset, then Controller.step every 1/rate s (Euler rule), the torque held
    over plant.step at h.  Returns t, the plant states and the torque applied over each step."""
    law = registry.get(name)
    dist = dist or Disturbance(n=N)
    ctrl = Controller(spec_of(name), PLANT, REF)
    Ts = 1.0 / rate
    m = int(round(Ts / h))
    x = PLANT.rest_state(np.zeros(N))
    ctrl.reset(0.0, x[:N], x[N:2 * N], **velocities(law, x))
    steps = int(round(T / h))
    X = np.empty((steps + 1, 4 * N))
    U = np.empty((steps, N))
    X[0] = x
    for j in range(steps):
        t = j * h
        if j % m == 0:
            u = ctrl.step(t, x[:N], x[N:2 * N], Ts, **velocities(law, x)).copy()
        U[j] = u
        x = PLANT.step(x, u, h, dist(t))
        X[j + 1] = x
    return np.arange(steps + 1) * h, X, U


# ---------------------------------------------------------------------------------------------------------
# checks, one function each, called by the parametrised tests and by the toy law's test
# ---------------------------------------------------------------------------------------------------------
def check_shapes(name):
    law = registry.get(name)
    spec = spec_of(name)
    lp = spec.kernel(PLANT)
    assert lp.ndim == 1 and lp.dtype == np.float64
    assert lp.size == law.packed_size(N, N_PAR, N_MC)
    # the header every packed law starts with: (law id, full_state, model kind, n, n_par, n_mc)
    assert lp[0] == law.id and lp[1] == float(bool(law.full_state)) and lp[2] == PLANT.rigid.kind
    assert (lp[3], lp[4], lp[5]) == (N, N_PAR, N_MC)
    nc = law.state_size(N, N_PAR)
    assert isinstance(nc, int) and nc >= 0
    x0 = PLANT.rest_state(np.zeros(N))
    assert initial_controller_state(PLANT.kernel(), lp, REF.kernel(), x0).shape == (nc,)
    assert len(law.signals) == len(set(law.signals)) and all(isinstance(s, str) and s for s in law.signals)
    assert len(law.state_names(N, N_PAR)) == nc
    assert len(state_names(N, N_PAR, law)) == PLANT.state_size + nc

    r = engine_run(name)
    R = len(r.t)
    assert R == int(round(T_RUN / DT)) + 1
    assert r.x.shape == (R, PLANT.state_size + nc) and r.xc.shape == (R, nc)
    assert r.u.shape == r.q_d.shape == r.tau_d.shape == (R, N)
    assert list(r.signals) == list(law.signals)
    for name_, v in r.signals.items():
        assert v.shape == (R, N), name_
    assert r.law == law.name and r.n_par == N_PAR
    for arr in (r.x, r.u, *r.signals.values()):
        assert np.all(np.isfinite(arr))            # an output-feedback law was handed NaN velocities throughout
    assert np.abs(r.u).max() > 0.0

    ctrl = Controller(spec, PLANT, REF)
    assert ctrl.state.shape == (nc,)
    ctrl.reset(0.0, x0[:N], x0[N:2 * N], **velocities(law, x0))
    assert list(ctrl.signals) == list(law.signals)
    assert all(v.shape == (N,) for v in ctrl.signals.values())


def check_derivative_reproduces_engine(name):
    """Controller.derivative (the pure law) at the engine's recorded states gives the engine's recorded u
    and signals (the engine records stage 1 of each step: the law at (t, x))."""
    law = registry.get(name)
    r = engine_run(name)
    ctrl = Controller(spec_of(name), PLANT, REF)
    rows = np.unique(np.linspace(0, len(r.t) - 1, 17).astype(int))
    for k in rows:
        x = r.x[k]
        u, _, sig = ctrl.derivative(float(r.t[k]), x[4 * N:], x[:N], x[N:2 * N], **velocities(law, x))
        scale = 1.0 + np.abs(r.u).max()
        np.testing.assert_allclose(u, r.u[k], rtol=1e-12, atol=1e-12 * scale, err_msg=f"u at t = {r.t[k]}")
        for s in law.signals:
            np.testing.assert_allclose(sig[s], r.signals[s][k], rtol=1e-12,
                                       atol=1e-12 * (1.0 + np.abs(r.signals[s]).max()), err_msg=f"{s} at {r.t[k]}")


def check_closed_loop_is_the_plant(name):
    """The continuous closed loop's right-hand side (engine.closed_loop_rhs, what simulate and the batch lanes
    integrate) is the plant's own (FlexibleJointPlant.rhs) under the law's torque, and the law's state
    derivative is Controller.derivative's: the law shares the closed loop's work space but must not change
    the plant's physics (a law that left a block of it unwritten once did, silently)."""
    law = registry.get(name)
    r = engine_run(name)
    spec = spec_of(name)
    lp = spec.kernel(PLANT)
    pp, rp = PLANT.kernel(), REF.kernel()
    quiet = Disturbance(n=N)
    levels = np.array([quiet.level(0.5 * T_RUN)])
    dp = np.ascontiguousarray(np.concatenate(quiet.sine_arrays()), dtype=float)
    wl = py(work_layout)(PLANT.rigid.kind, N, N_PAR, N_MC)
    ctrl = Controller(spec, PLANT, REF)
    rng = np.random.default_rng(5)
    for k in np.linspace(0, len(r.t) - 1, 7).astype(int):
        x = r.x[k].copy()
        x[:4 * N] += rng.normal(size=4 * N) * 1e-3            # off the trajectory, too
        t = float(r.t[k])
        w = np.zeros(wl.size)
        dx = np.zeros(x.size)
        sig = np.zeros(len(law.signals) * N)
        closed_loop_rhs(t, x, 0, pp, lp, rp, levels, dp, dx, 0, sig, 0, w, wl)
        u = w[wl.u:wl.u + N].copy()
        want = PLANT.rhs(x[:4 * N], u, np.zeros(N))
        np.testing.assert_allclose(dx[:4 * N], want, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(want).max()),
                                   err_msg=f"plant part at t = {t}")
        u2, dxc, _ = ctrl.derivative(t, x[4 * N:], x[:N], x[N:2 * N], **velocities(law, x))
        np.testing.assert_allclose(u, u2, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(u).max()))
        np.testing.assert_allclose(dx[4 * N:], dxc, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(dxc).max(initial=0.0)))


def check_step_equals_sampled_engine(name):
    """Controller.step in a user's loop (Euler rule) is the Sampled engine's sample: equal to 1e-12."""
    r = simulate(PLANT, spec_of(name), REF, Disturbance(n=N), T=T_LOOP, dt=H, record_every=1,
                 sampled=Sampled(RATE, sensors=Sensors(ideal_velocity=True)))
    t, X, U = user_loop(name)
    np.testing.assert_allclose(r.t, t, rtol=0, atol=1e-12)
    assert np.abs(X - r.x[:, :4 * N]).max() < 1e-12
    assert np.abs(U - r.u[:-1]).max() < 1e-12 * (1.0 + np.abs(U).max())
    assert np.abs(X[-1, :N] - X[0, :N]).max() > 1e-5            # it moved


def scaled(spec, factor):
    """``spec`` with every float parameter (a float default) scaled by ``factor``: members whose packed laws
    differ in every gain, so that a lane reading another lane's entry (a wrong stride) shows."""
    kw = {f.name: getattr(spec, f.name) * factor for f in fields(spec)
          if type(f.default) is float and type(getattr(spec, f.name)) is float}
    return replace(spec, **kw)


def check_batch_equals_single(name):
    """A batch lane's Table I row equals table1_metrics of simulate at the same dt, bit for bit.  The members
    differ in stiffness and (by +-5 %) in every float gain."""
    spec = spec_of(name)
    plants = [PLANT.with_stiffness(k) for k in K_BATCH]
    specs = [spec, scaled(spec, 1.05), scaled(spec, 0.95)]
    runs = [BatchRun(p, c, REF, DIST, params={"K": k}) for p, c, k in zip(plants, specs, K_BATCH)]
    out = run_batch(runs, T=T_BATCH, dt=DT_BATCH)
    assert list(out.table["K"]) == list(K_BATCH)
    assert not out.table["diverged"].any(), out.table[["K", "t_diverged", "diverged_signal"]]
    finite = 0
    for i, (p, c) in enumerate(zip(plants, specs)):
        res = simulate(p, c, REF, DIST, T=T_BATCH, dt=DT_BATCH)
        m = table1_metrics(res, REF.peak_amplitude())
        for key, v in m.items():
            got = out.table.loc[i, key]
            if isinstance(v, float):
                assert got == v, (K_BATCH[i], key, got, v)
                finite += 1
            else:
                assert np.isnan(got), (K_BATCH[i], key, got)
    assert finite > 0


# ---------------------------------------------------------------------------------------------------------
# 1. shapes
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_shapes(name):
    check_shapes(name)


# ---------------------------------------------------------------------------------------------------------
# 2. determinism
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_two_runs_are_bit_identical(name):
    a = engine_run(name)
    b = simulate(PLANT, spec_of(name), REF, DIST, T=T_RUN, dt=DT)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)
    for s in a.signals:
        np.testing.assert_array_equal(a.signals[s], b.signals[s])


# ---------------------------------------------------------------------------------------------------------
# 3. NUMBA_DISABLE_JIT=1 runs the same code as plain Python: one subprocess for every law
# ---------------------------------------------------------------------------------------------------------
_NOJIT = textwrap.dedent("""
    import pickle, sys
    import numpy as np
    import numba
    assert numba.config.DISABLE_JIT, "NUMBA_DISABLE_JIT not honoured"
    from flexjoint import FlexibleJointPlant, simulate, two_link
    from flexjoint.simulation import section6_reference
    with open(sys.argv[1], "rb") as fh:
        job = pickle.load(fh)
    plant = FlexibleJointPlant(two_link(), K=1e4)
    out = {}
    for name, spec in job["specs"].items():
        r = simulate(plant, spec, section6_reference(), job["dist"], T=job["T"], dt=job["dt"])
        out[name] = np.concatenate([r.x[-1], r.u[-1], r.x[len(r.t) // 2], r.u[len(r.t) // 2]])
    np.savez(sys.argv[2], **out)
""")


@pytest.fixture(scope="module")
def nojit_results(tmp_path_factory):
    d = tmp_path_factory.mktemp("nojit")
    job, out = d / "job.pkl", d / "out.npz"
    with open(job, "wb") as fh:
        pickle.dump({"specs": {n: spec_of(n) for n in NAMES}, "dist": PULSE, "T": T_NOJIT, "dt": DT}, fh)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run([sys.executable, "-c", _NOJIT, str(job), str(out)], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(out) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("name", NAMES)
def test_disable_jit_equals_compiled(name, nojit_results):
    r = simulate(PLANT, spec_of(name), REF, PULSE, T=T_NOJIT, dt=DT)
    jit = np.concatenate([r.x[-1], r.u[-1], r.x[len(r.t) // 2], r.u[len(r.t) // 2]])
    py_ = nojit_results[name]
    assert py_.shape == jit.shape
    np.testing.assert_allclose(py_, jit, rtol=1e-12, atol=1e-12)
    assert np.abs(r.x[-1, :N] - r.x[0, :N]).max() > 1e-6           # it moved


# ---------------------------------------------------------------------------------------------------------
# 4. output-feedback laws read no velocity; full-state laws do
# ---------------------------------------------------------------------------------------------------------
def _probe(name, rng):
    """A measurement off the rest state, a reference time and the reset controller state."""
    law = registry.get(name)
    x0 = PLANT.rest_state(np.zeros(N))
    ctrl = Controller(spec_of(name), PLANT, REF)
    ctrl.reset(0.0, x0[:N], x0[N:2 * N], **velocities(law, x0))
    q = x0[:N] + rng.normal(size=N) * 1e-2
    th = x0[N:2 * N] + rng.normal(size=N) * 1e-2
    return law, ctrl, q, th, ctrl.state.copy()


def _kernel_eval(lp, xc, q, th, qd, thd, t):
    """The law's kernel straight from the work space, velocities as given (Controller would NaN them itself)."""
    wl = py(work_layout)(PLANT.rigid.kind, N, N_PAR, N_MC)
    w = np.zeros(wl.size)
    w[wl.meas:wl.meas + 4 * N] = np.concatenate([q, th, qd, thd])
    w[wl.ref:wl.ref + 3 * N] = np.concatenate(REF(t))
    dxc = np.zeros_like(xc)
    sig = np.zeros(len(registry.law_of(lp).signals) * N)
    law_eval(lp, xc.copy(), 0, dxc, 0, sig, 0, w, wl)
    return w[wl.u:wl.u + N].copy(), dxc, sig


@pytest.mark.parametrize("name", NAMES)
def test_output_feedback_reads_no_velocity(name):
    check_output_feedback(name)


def check_output_feedback(name):
    rng = np.random.default_rng(13)
    law, ctrl, q, th, xc = _probe(name, rng)
    t = 0.0137
    garbage = [rng.normal(size=N) * 1e3, np.resize([np.nan, np.inf], N), np.full(N, -1e300)]
    if law.full_state:
        zero = np.zeros(N)
        u0, d0, _ = ctrl.derivative(t, xc, q, th, qdot=zero, thetadot=zero)
        u1, d1, _ = ctrl.derivative(t, xc, q, th, qdot=rng.normal(size=N) * 0.3, thetadot=rng.normal(size=N) * 0.3)
        assert np.abs(u1 - u0).max() > 1e-9, "a full-state law whose torque ignores the velocities"
        with pytest.raises(ValueError, match="^(qdot|thetadot):"):
            ctrl.derivative(t, xc, q, th)
        return
    u0, d0, s0 = ctrl.derivative(t, xc, q, th)
    assert np.all(np.isfinite(u0)) and np.all(np.isfinite(d0))
    for g in garbage:
        u1, d1, s1 = ctrl.derivative(t, xc, q, th, qdot=g, thetadot=g[::-1].copy())
        np.testing.assert_array_equal(u0, u1)
        np.testing.assert_array_equal(d0, d1)
        for s in law.signals:
            np.testing.assert_array_equal(s0[s], s1[s])
    # the kernel itself, bypassing Controller (which hands an output-feedback law NaN on its own)
    lp = ctrl.kernel
    nan = np.full(N, np.nan)
    ua, da, sa = _kernel_eval(lp, xc, q, th, nan, nan, t)
    np.testing.assert_array_equal(ua, u0)
    np.testing.assert_array_equal(da, d0)
    for g in garbage:
        ub, db, sb = _kernel_eval(lp, xc, q, th, g, g[::-1].copy(), t)
        np.testing.assert_array_equal(ua, ub)
        np.testing.assert_array_equal(da, db)
        np.testing.assert_array_equal(sa, sb)


# ---------------------------------------------------------------------------------------------------------
# 5. the standalone Controller equals the engines
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_step_loop_equals_sampled_engine(name):
    check_step_equals_sampled_engine(name)


@pytest.mark.parametrize("name", NAMES)
def test_derivative_reproduces_engine_torque(name):
    check_derivative_reproduces_engine(name)


@pytest.mark.parametrize("name", NAMES)
def test_closed_loop_is_the_plant_under_the_law(name):
    check_closed_loop_is_the_plant(name)


# ---------------------------------------------------------------------------------------------------------
# 6. a batch lane equals the single run
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_batch_lane_equals_single_run(name):
    check_batch_equals_single(name)


# ---------------------------------------------------------------------------------------------------------
# 7. bad parameters give a one-line error naming the scenario key; the law builds from a scenario
# ---------------------------------------------------------------------------------------------------------
def _is_numeric(f):
    d = f.default
    if d is MISSING:
        return False
    if isinstance(d, bool):
        return False
    if isinstance(d, (int, float)):
        return True
    if isinstance(d, (tuple, list)):
        return len(d) > 0 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in d)
    if d is None:
        ann = str(f.type)
        return ("float" in ann or "tuple" in ann) and "str" not in ann
    return False


def scenario_key(f):
    """Where a scenario writes the law's field ``f`` (a dataclass field): controller.<f> for the schema's own
    controller keys and for a law's own options (its str and int fields), controller.gains.<f> for the
    gains (scenarios/schema.py)."""
    if f.name in ControllerModel.model_fields or f.type in ("str", "int", str, int):
        return f"controller.{f.name}"
    return f"controller.gains.{f.name}"


def _field(name, field_name):
    return next(f for f in fields(registry.get(name).spec) if f.name == field_name)


def _field_cases():
    num, opt = [], []
    for name in NAMES:
        for f in fields(registry.get(name).spec):
            if _is_numeric(f):
                num += [(name, f.name, v) for v in (-1.0, math.nan)]
            elif isinstance(f.default, str):
                opt.append((name, f.name))
    return num, opt


NUMERIC_CASES, OPTION_CASES = _field_cases()
#: (law, field) pairs whose NaN is accepted silently: known defects, reported (strict: fixing them shows)
#: (law, field) pairs whose NaN a law still accepts (each an xfail with the defect named); none today
NAN_ACCEPTED: dict = {}


def _numeric_params():
    out = []
    for name, f, v in NUMERIC_CASES:
        marks = ()
        if math.isnan(v) and (name, f) in NAN_ACCEPTED:
            marks = pytest.mark.xfail(strict=True, reason=NAN_ACCEPTED[(name, f)])
        out.append(pytest.param(name, f, v, marks=marks, id=f"{name}-{f}-{v}"))
    return out


def _build(name, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")              # e.g. RA-OFTC warns when A != B, then refuses the value
        return registry.get(name).spec(**kw).kernel(PLANT)


def _assert_one_line(msg, field_name):
    """One line that starts with the field's scenario key: controller.gains.<f> or controller.<f>."""
    assert "\n" not in msg, msg
    assert re.match(rf"controller\.(gains\.)?{re.escape(field_name)}(\[\d+\])?: \S", msg), (field_name, msg)


@pytest.mark.parametrize("name,field,value", _numeric_params())
def test_bad_number_is_refused_in_one_line(name, field, value):
    """A negative number is accepted (if the field allows it) or refused; NaN is always refused; a refusal
    is one ValueError line that starts with the field's scenario key."""
    try:
        _build(name, **{field: value})
    except ValueError as exc:
        _assert_one_line(str(exc), field)
        return
    assert not math.isnan(value), f"{name}: {field} = NaN was accepted"


@pytest.mark.parametrize("name,field", OPTION_CASES)
def test_unknown_option_is_refused_in_one_line(name, field):
    with pytest.raises(ValueError) as exc:
        _build(name, **{field: "no-such-option"})
    _assert_one_line(str(exc.value), field)


@pytest.mark.parametrize("name", NAMES)
def test_builds_and_runs_from_the_paper_scenario(name):
    """The paper scenario with controller.kind = name (the gains that the law does not have dropped, as a
    sweep over controllers does) builds the law and runs."""
    law = registry.get(name)
    sc = build(_for_controller(packaged_data("paper"), name), f"paper:{name}")
    assert type(sc.controller) is law.spec
    kw = sc.simulate_kwargs()
    kw["T"] = 0.05
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
    assert r.law == name and np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u))


@pytest.mark.parametrize("name", NAMES)
def test_every_field_can_be_set_through_a_scenario(name):
    """Every field of the law's parameters has a scenario key: the paper scenario with each one set to the
    law's default builds the same parameters."""
    law = registry.get(name)
    data = _for_controller(packaged_data("paper"), name)
    data["controller"].pop("gains", None)
    data["controller"] = {k: v for k, v in data["controller"].items() if k in ("kind", "nominal")}
    want = {}
    for f in fields(law.spec):
        if f.default is MISSING or f.default is None:
            continue
        v = list(f.default) if isinstance(f.default, tuple) else f.default
        data = set_path(data, scenario_key(f), v)
        want[f.name] = f.default
    try:
        sc = build(data, f"paper:{name}")
    except ScenarioError as exc:
        pytest.fail(f"{name}: {exc.problems}")
    for k, v in want.items():
        assert np.all(np.asarray(getattr(sc.controller, k)) == np.asarray(v)), k


@pytest.mark.parametrize("name", NAMES)
def test_bad_gain_in_a_scenario_is_one_line_naming_it(name):
    """Through a scenario, a NaN in the first numeric gain that refuses it is one problem naming its key."""
    law = registry.get(name)
    for f in fields(law.spec):
        if not _is_numeric(f) or (name, f.name) in NAN_ACCEPTED:
            continue
        key = scenario_key(f)
        data = set_path(_for_controller(packaged_data("paper"), name), key, math.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with pytest.raises(ScenarioError) as exc:
                build(data, f"paper:{name}")
        assert len(exc.value.problems) == 1, exc.value.problems
        _assert_one_line(exc.value.problems[0], f.name)
        return
    pytest.skip(f"{name} has no numeric parameter")


# ---------------------------------------------------------------------------------------------------------
# 8. the registry contract itself
# ---------------------------------------------------------------------------------------------------------
def test_names_and_ids_are_unique():
    laws = [registry.get(n) for n in NAMES]
    assert len(NAMES) == len(set(NAMES)) >= 2
    assert len({law.id for law in laws}) == len(laws)
    for law in laws:
        assert law.name == law.name.strip().lower() and law.title
        assert registry.by_id(law.id) is law
        assert 0 < law.id < 2 ** 30


@pytest.mark.parametrize("name", NAMES)
def test_registry_contract(name):
    law = registry.get(name)
    assert law.name == name and registry.get(name.upper()) is law
    spec = spec_of(name)
    lp = spec.kernel(PLANT)
    assert registry.law_of(lp) is law
    assert registry.law_of_spec(spec) is law
    assert registry.law_of_spec(law.spec()) is law
    nc = law.state_size(N, N_PAR)
    rates = law.rates(lp)
    assert rates.shape == (nc,) and np.all(np.isfinite(rates)) and np.all(rates >= 0)
    if law.state_blocks:
        assert sum(size(N, N_PAR) for _, size in law.state_blocks) == nc
    if law.freeze is not None:
        frozen = law.freeze(spec)
        assert type(frozen) is law.spec
        assert registry.law_of(frozen.kernel(PLANT)) is law
        assert frozen.kernel(PLANT).size == lp.size
    # what `flexjoint tune` searches: scenario keys of the law's fields, inside finite positive bounds
    data = _for_controller(packaged_data("paper"), name)
    want = {}
    for keys, (lo, hi) in law.tuning_space.items():
        assert 0 < lo < hi < math.inf, keys
        v = math.sqrt(lo * hi)
        for key in keys.split("|"):
            assert key.startswith("controller."), key
            data = set_path(data, key, v)
            want[key.rsplit(".", 1)[-1]] = v
    if want:
        tuned = build(data, f"paper:{name}").controller
        for f, v in want.items():
            assert np.all(np.asarray(getattr(tuned, f)) == v), f
    settings = spec.settings()
    assert isinstance(settings, dict)
    assert isinstance(spec.name, str) and spec.name


# ---------------------------------------------------------------------------------------------------------
# 9. other arms: the 3-link planar arm and the 7-DOF Panda from their URDFs (n-DOF kernels, base parameters)
# ---------------------------------------------------------------------------------------------------------
#: gains for the arms where a law's defaults are the paper's two-link tuning: RA-OFTC with K_s = 80 diverges
#: on both (measured: 0.29 s on the 3-link arm, 0.04 s on the Panda); K_s = 20 tracks on both
ARM_GAINS = {"ra-oftc": dict(Ks=20.0)}
#: which laws run on the Panda (its cold compiles are the slowest: about 10 s per engine per law on 2 cores)
PANDA_LAWS = ("ra-oftc", "spong-composite")
_TWO_LINK_CASE = dict(PLANT=PLANT, REF=REF, DIST=DIST, N=N, N_PAR=N_PAR, N_MC=N_MC, PULSE=PULSE,
                      spec_of=spec_of)


def _arm_case(arm_name):
    pytest.importorskip("pinocchio")
    from flexjoint.models import robots
    if arm_name == "panda":
        try:
            arm = robots.panda()
        except ImportError as exc:                       # example-robot-data (flexjoint[robots]) missing
            pytest.skip(str(exc))
        J, K = [0.3] * 4 + [0.1] * 3, [1e4] * 4 + [5e3] * 3
    else:
        arm = robots.three_link_arm()
        J, K = 0.1, 1e4
    plant = FlexibleJointPlant(arm.rigid_model(J=J, base=True), K=K)
    n = plant.n
    rng = np.random.default_rng(n)
    # one sine per joint about q = 0 (the rest state the checks start from), distinct frequencies
    ref = SumOfSines([[0.2]] * n, [[float(w)] for w in rng.uniform(4.0, 8.0, n)], [[0.0]] * n, (0.0,) * n)
    dist = Disturbance(n=n, pulses=(Pulse(0.05, 0.1, tuple(rng.uniform(-3, 3, n))),))
    pulse = Disturbance(n=n, pulses=(Pulse(0.0041, 0.0077, tuple(rng.uniform(-3, 3, n))),))

    def arm_spec_of(name):
        return registry.get(name).spec(**ARM_GAINS.get(name, {}))

    return dict(PLANT=plant, REF=ref, DIST=dist, N=n, N_PAR=plant.rigid.n_par, N_MC=len(plant.rigid.mc),
                PULSE=pulse, spec_of=arm_spec_of)


@pytest.fixture(scope="module")
def arm(request):
    """Swap this module's case (plant, reference, disturbance, dimensions, gains) for an arm's, so that the
    checks above run on it unchanged; the two-link case is restored afterwards."""
    case = _arm_case(request.param)
    g = globals()
    g.update(case)
    engine_run.cache_clear()
    yield request.param
    g.update(_TWO_LINK_CASE)
    engine_run.cache_clear()


ARM_CHECKS = {"shapes": check_shapes, "output_feedback": check_output_feedback,
              "step_equals_sampled": check_step_equals_sampled_engine,
              "derivative": check_derivative_reproduces_engine, "closed_loop_is_plant": check_closed_loop_is_the_plant}


#: (arm, law) cases: the 3-link arm runs every law, the Panda those of PANDA_LAWS (cold compiles)
ARM_CASES = [("three-link", n) for n in NAMES] + [("panda", n) for n in NAMES if n in PANDA_LAWS]


@pytest.mark.parametrize("arm,name", ARM_CASES, indirect=["arm"])
def test_arm_conformance(arm, name):
    """Every check of sections 1, 2, 4 and 5 on the arm; section 6's batch check (at T = 0.3 s) for the laws
    of PANDA_LAWS (the lanes' parallel kernel is the slowest compile: about 20 s per law and arm)."""
    for what, check in ARM_CHECKS.items():
        check(name)
    a = engine_run(name)
    b = simulate(PLANT, spec_of(name), REF, DIST, T=T_RUN, dt=DT)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)
    assert np.abs(a.x[:, :N] - a.x[0, :N]).max() > 1e-3                 # it moved
    if name not in PANDA_LAWS:
        return                                   # the batch lanes' check for two laws per arm (CI time)
    g = globals()
    old = g["T_BATCH"]
    g["T_BATCH"] = 0.3
    try:
        check_batch_equals_single(name)
    finally:
        g["T_BATCH"] = old


_NOJIT_ARM = textwrap.dedent("""
    import pickle, sys
    import numpy as np
    import numba
    assert numba.config.DISABLE_JIT, "NUMBA_DISABLE_JIT not honoured"
    from flexjoint import simulate
    with open(sys.argv[1], "rb") as fh:
        job = pickle.load(fh)
    out = {}
    for name, spec in job["specs"].items():
        r = simulate(job["plant"], spec, job["ref"], job["dist"], T=job["T"], dt=job["dt"])
        out[name] = np.concatenate([r.x[-1], r.u[-1], r.x[len(r.t) // 2], r.u[len(r.t) // 2]])
    np.savez(sys.argv[2], **out)
""")


def test_arm_disable_jit_equals_compiled(tmp_path):
    """NUMBA_DISABLE_JIT=1 equals the compiled run on the 3-link arm, for every law (the n-DOF kernels as
    plain Python; the Panda's would take minutes)."""
    case = _arm_case("three-link")
    specs = {n: case["spec_of"](n) for n in NAMES}
    job, out = tmp_path / "job.pkl", tmp_path / "out.npz"
    with open(job, "wb") as fh:
        pickle.dump({"specs": specs, "plant": case["PLANT"], "ref": case["REF"], "dist": case["PULSE"],
                     "T": T_NOJIT, "dt": DT}, fh)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run([sys.executable, "-c", _NOJIT_ARM, str(job), str(out)], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(out) as f:
        for name, spec in specs.items():
            r = simulate(case["PLANT"], spec, case["REF"], case["PULSE"], T=T_NOJIT, dt=DT)
            jit = np.concatenate([r.x[-1], r.u[-1], r.x[len(r.t) // 2], r.u[len(r.t) // 2]])
            # The laws that differentiate the inverse dynamics numerically on trees (controllers/_baseline.py,
            # five points at h = 2e-3) amplify a rounding difference in tau by about 5 eps / h^2 = 3e-10 of
            # |tau|; Python's libm and the compiled code may round differently (measured on AMD Zen 3: 3e-11).
            rtol = 1e-9 if name in JET_LAWS else 1e-12
            np.testing.assert_allclose(f[name], jit, rtol=rtol, atol=1e-12, err_msg=name)


#: the laws that take tau' and tau'' of the inverse dynamics (the n-DOF jet's finite differences)
JET_LAWS = ("feedback-linearisation", "pd-gravity")


# ---------------------------------------------------------------------------------------------------------
# The worked example of docs/extending.md: a law in one file, registered, runs everywhere
# ---------------------------------------------------------------------------------------------------------
TOY = "conformance-toy-pd"


@dataclass(frozen=True)
class ToyPD:
    """Joint-space PD on the motors: u = Kp (q_d - theta) - Kd theta'.  Full state (reads theta'), no state."""

    Kp: float = 100.0      # Nm/rad
    Kd: float = 5.0        # Nm s/rad

    name = "toy PD"        # display name (class attributes, not fields)
    full_state = 1

    def kernel(self, plant) -> np.ndarray:
        """Packed: (law id, full_state, model kind, n, n_par, n_mc | Kp [n] | Kd [n])."""
        for label, v in (("Kp", self.Kp), ("Kd", self.Kd)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"controller.gains.{label}: must be a number >= 0, got {v}")
        r = plant.rigid
        return np.array([registry.get(TOY).id, 1.0, r.kind, r.n, r.n_par, len(r.mc),
                         *np.full(r.n, float(self.Kp)), *np.full(r.n, float(self.Kd))])

    def settings(self) -> dict:
        return {"controller": self.name, **asdict(self)}


@register_jitable
def toy_state_size(n, n_par):
    return 0


@register_jitable
def toy_packed_size(n, n_par, n_mc):
    return 6 + 2 * n


@njit(nrt=False)
def toy_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """u -> w[wl.u:], signals (u_p, u_d) -> sig[so:]; entry k of every array at l + k S (the lanes)."""
    S = S_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    n = wl.n
    kp = l + 6 * S
    kd = kp + n * S
    sb = l + so * S
    for i in range(n):
        up = lp[kp + i * S] * (w[wl.ref + i * S] - w[wl.meas + (n + i) * S])     # Kp (q_d - theta)
        ud = -lp[kd + i * S] * w[wl.meas + (3 * n + i) * S]                      # -Kd theta'
        sig[sb + i * S] = up
        sig[sb + (n + i) * S] = ud
        w[wl.u + i * S] = up + ud


def toy_initial_state(lp, xc, w, wl):
    """No state to reset."""


@pytest.fixture(scope="module")
def toy_law():
    law = registry.register(registry.Law(
        name=TOY, title="Toy PD", spec=ToyPD, kernel=toy_kernel, state_size=toy_state_size,
        packed_size=toy_packed_size, signals=("u_p", "u_d"), initial_state=toy_initial_state, full_state=True,
        description="tests/test_conformance.py: the worked example of docs/extending.md"))
    yield law
    # registering is global and the registry has no public way back: take the toy out again, so that a
    # test after this module that lists the registered laws at run time does not meet it
    registry._BY_NAME.pop(law.name, None)
    registry._BY_ID.pop(law.id, None)


def test_toy_law_runs_through_every_engine(toy_law):
    assert TOY not in NAMES and TOY in registry.names()
    check_shapes(TOY)
    check_derivative_reproduces_engine(TOY)
    check_closed_loop_is_the_plant(TOY)
    check_step_equals_sampled_engine(TOY)
    check_batch_equals_single(TOY)
    r = engine_run(TOY)
    assert r.signals["u_p"].shape == (len(r.t), N)
    np.testing.assert_allclose(r.u, r.signals["u_p"] + r.signals["u_d"], rtol=1e-15, atol=0)
    with pytest.raises(ValueError, match=r"^controller\.gains\.Kp: "):
        ToyPD(Kp=math.nan).kernel(PLANT)
