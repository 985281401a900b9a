"""The conformance checks: one registered law through every engine, by the registry's contract alone.

Each check is a function ``check_x(name, case)`` that raises AssertionError with one line naming what
differs (flexjoint/conformance/__init__.py runs them and collects the lines).  Nothing here reads a law's
internals: only the ``Law`` fields (packed_size, state_size, signals, full_state, initial_state, rates,
freeze, tuning_space, reference), its parameter dataclass (fields and defaults, ``spec.kernel(plant)``) and
the public engines.

Tolerances: bit for bit where the same compiled code runs twice (determinism, a batch lane against the
single run); 1e-12 where two compilations of the same arithmetic meet (NUMBA_DISABLE_JIT, Controller.step
against the Sampled engine, Controller.derivative against the engine); the oracle's 1e-10 where the kernel
meets the law's numpy reference (conformance/oracle.py).  The batch members differ in stiffness and, by
+-5 %, in every float gain, so that a lane that reads another lane's entry shows.
"""
from __future__ import annotations

import math
import os
import pickle
import re
import subprocess
import sys
import tempfile
import textwrap
import warnings
from dataclasses import MISSING, fields, replace

import numpy as np

from .._jit import py
from .._layout import work_layout
from ..controllers import registry
from ..controllers.laws import law_eval
from ..controllers.standalone import Controller
from ..metrics import table1_metrics
from ..simulation import Disturbance, simulate
from ..simulation.batch import BatchRun, run_batch
from ..simulation.engine import closed_loop_rhs, initial_controller_state
from ..simulation.result import state_names
from ..simulation.sampled import Sampled, Sensors
from .cases import RATE

T_RUN, DT = 0.2, 1e-4                 # the engine run of the shape / determinism / derivative checks
H = 1e-4                              # plant step of the user loop and of the Sampled engine
T_LOOP = 0.05                         # length of the user-loop check (its controller rate: cases.RATE)
DT_BATCH = 2e-4
K_BATCH = (1e4, 7e3, 1.5e4)           # stiffness of the batch members (scaled by the case's own)
T_NOJIT = 0.02


def close(got, want, what: str, rtol: float = 1e-12, atol: float = 0.0) -> None:
    """One-line AssertionError naming ``what`` and the first entry of ``got`` outside rtol / atol of ``want``."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    if got.shape != want.shape:
        raise AssertionError(f"{what}: shape {got.shape}, expected {want.shape}")
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(got - want) <= atol + rtol * np.abs(want))
    bad &= ~(np.isnan(got) & np.isnan(want))
    if bad.any():
        i = np.unravel_index(int(np.flatnonzero(bad)[0]), got.shape)
        raise AssertionError(f"{what}: entry {tuple(int(k) for k in i)} is {got[i]!r}, expected {want[i]!r} "
                             f"({int(bad.sum())} of {got.size} differ; rtol {rtol:g}, atol {atol:g})")


def require(ok, what: str) -> None:
    if not ok:
        raise AssertionError(what)


def velocities(law, x, n):
    """What a law may be handed: q', theta' for a full-state law, nothing for an output-feedback one."""
    return dict(qdot=x[2 * n:3 * n], thetadot=x[3 * n:4 * n]) if law.full_state else {}


def engine_run(name, case):
    """The continuous engine's run of the law: T_RUN s of the case (memoised on the case)."""
    runs = case.__dict__.setdefault("_runs", {})
    if name not in runs:
        runs[name] = simulate(case.plant, case.spec_of(name), case.ref, case.dist, T=T_RUN, dt=DT)
    return runs[name]


def user_loop(name, case, T=T_LOOP, rate=RATE, h=H):
    """A user's loop: Controller.reset, then Controller.step every 1/rate s (Euler rule), the torque held over
    plant.step at h.  Returns t, the plant states and the torque applied over each step."""
    law = registry.get(name)
    plant, n = case.plant, case.n
    ctrl = Controller(case.spec_of(name), plant, case.ref)
    Ts = 1.0 / rate
    m = int(round(Ts / h))
    x = plant.rest_state(np.zeros(n))
    ctrl.reset(0.0, x[:n], x[n:2 * n], **velocities(law, x, n))
    steps = int(round(T / h))
    X = np.empty((steps + 1, 4 * n))
    U = np.empty((steps, n))
    X[0] = x
    tau = np.zeros(n)
    for j in range(steps):
        t = j * h
        if j % m == 0:
            u = ctrl.step(t, x[:n], x[n:2 * n], Ts, **velocities(law, x, n)).copy()
        U[j] = u
        x = plant.step(x, u, h, tau)
        X[j + 1] = x
    return np.arange(steps + 1) * h, X, U


# ---------------------------------------------------------------------------------------------------------
def check_shapes(name, case):
    """Packed sizes and header, state and signal sizes, the engine's result and the Controller's views."""
    law = registry.get(name)
    plant, n, n_par, n_mc = case.plant, case.n, case.n_par, case.n_mc
    spec = case.spec_of(name)
    lp = spec.kernel(plant)
    require(lp.ndim == 1 and lp.dtype == np.float64, f"spec.kernel(plant): a 1-D float64 array, got {lp.dtype} "
            f"of shape {lp.shape}")
    require(lp.size == law.packed_size(n, n_par, n_mc), f"spec.kernel(plant) has {lp.size} entries, "
            f"packed_size({n}, {n_par}, {n_mc}) says {law.packed_size(n, n_par, n_mc)}")
    head = (lp[0], lp[1], lp[2], lp[3], lp[4], lp[5])
    want = (law.id, float(bool(law.full_state)), plant.rigid.kind, n, n_par, n_mc)
    require(head == want, f"the packed header (law id, full_state, kind, n, n_par, n_mc) is {head}, expected {want}")
    nc = law.state_size(n, n_par)
    require(isinstance(nc, int) and nc >= 0, f"state_size({n}, {n_par}): an int >= 0, got {nc!r}")
    x0 = plant.rest_state(np.zeros(n))
    got = initial_controller_state(plant.kernel(), lp, case.ref.kernel(), x0).shape
    require(got == (nc,), f"the initial state has shape {got}, state_size says ({nc},)")
    require(len(law.state_names(n, n_par)) == nc, "state_names: not one name per state entry")
    require(len(state_names(n, n_par, law)) == plant.state_size + nc, "result state names: wrong count")

    r = engine_run(name, case)
    R = len(r.t)
    require(R == int(round(T_RUN / DT)) + 1, f"simulate recorded {R} rows, expected {int(round(T_RUN / DT)) + 1}")
    require(r.x.shape == (R, plant.state_size + nc) and r.xc.shape == (R, nc), f"result x {r.x.shape}, xc "
            f"{r.xc.shape}")
    require(r.u.shape == r.q_d.shape == r.tau_d.shape == (R, n), f"result u {r.u.shape}")
    require(list(r.signals) == list(law.signals), f"result signals {list(r.signals)}, law.signals "
            f"{list(law.signals)}")
    for s, v in r.signals.items():
        require(v.shape == (R, n), f"signal {s}: shape {v.shape}, expected {(R, n)}")
    require(r.law == law.name and r.n_par == n_par, f"result law {r.law!r}, n_par {r.n_par}")
    for label, arr in (("x", r.x), ("u", r.u), *((f"signal {s}", v) for s, v in r.signals.items())):
        k = np.flatnonzero(~np.isfinite(arr).all(axis=1))
        require(not k.size, f"simulate: {label} is not finite from t = {r.t[k[0]] if k.size else 0:g} s (an "
                "output-feedback law reads a velocity, or the loop diverged)")
    require(np.abs(r.u).max() > 0.0, "simulate: the torque is zero throughout")

    ctrl = Controller(spec, plant, case.ref)
    require(ctrl.state.shape == (nc,), f"Controller.state: shape {ctrl.state.shape}")
    ctrl.reset(0.0, x0[:n], x0[n:2 * n], **velocities(law, x0, n))
    require(list(ctrl.signals) == list(law.signals), "Controller.signals: not the law's signals")
    require(all(v.shape == (n,) for v in ctrl.signals.values()), "Controller.signals: not n entries each")


def check_determinism(name, case):
    """Two runs of the same law are bit-identical."""
    a = engine_run(name, case)
    b = simulate(case.plant, case.spec_of(name), case.ref, case.dist, T=T_RUN, dt=DT)
    for label, x, y in (("x", a.x, b.x), ("u", a.u, b.u), *((f"signal {s}", a.signals[s], b.signals[s])
                                                           for s in a.signals)):
        close(x, y, f"two runs differ in {label}", rtol=0.0)
    require(np.abs(a.x[:, :case.n] - a.x[0, :case.n]).max() > 1e-3, "simulate: the arm does not move")


def check_derivative_reproduces_engine(name, case):
    """Controller.derivative (the pure law) at the engine's recorded states gives the engine's recorded u and
    signals (the engine records stage 1 of each step: the law at (t, x))."""
    law = registry.get(name)
    n = case.n
    r = engine_run(name, case)
    ctrl = Controller(case.spec_of(name), case.plant, case.ref)
    for k in np.unique(np.linspace(0, len(r.t) - 1, 17).astype(int)):
        x = r.x[k]
        u, _, sig = ctrl.derivative(float(r.t[k]), x[4 * n:], x[:n], x[n:2 * n], **velocities(law, x, n))
        close(u, r.u[k], f"Controller.derivative's u against the engine's at t = {r.t[k]:g}", 1e-12,
              1e-12 * (1.0 + np.abs(r.u).max()))
        for s in law.signals:
            close(sig[s], r.signals[s][k], f"Controller.derivative's signal {s} against the engine's at t = "
                  f"{r.t[k]:g}", 1e-12, 1e-12 * (1.0 + np.abs(r.signals[s]).max()))


def check_closed_loop_is_the_plant(name, case):
    """The continuous closed loop's right-hand side (engine.closed_loop_rhs) is the plant's own
    (FlexibleJointPlant.rhs) under the law's torque, and the law's state derivative is Controller.derivative's:
    the law shares the closed loop's work space but must not change the plant's physics."""
    law = registry.get(name)
    plant, n = case.plant, case.n
    r = engine_run(name, case)
    spec = case.spec_of(name)
    lp = spec.kernel(plant)
    pp, rp = plant.kernel(), case.ref.kernel()
    quiet = Disturbance(n=n)
    levels = np.array([quiet.level(0.5 * T_RUN)])
    dp = np.ascontiguousarray(np.concatenate(quiet.sine_arrays()), dtype=float)
    wl = py(work_layout)(plant.rigid.kind, n, case.n_par, case.n_mc)
    ctrl = Controller(spec, plant, case.ref)
    rng = np.random.default_rng(5)
    for k in np.linspace(0, len(r.t) - 1, 7).astype(int):
        x = r.x[k].copy()
        x[:4 * n] += rng.normal(size=4 * n) * 1e-3            # off the trajectory, too
        t = float(r.t[k])
        w = np.zeros(wl.size)
        dx = np.zeros(x.size)
        sig = np.zeros(len(law.signals) * n)
        closed_loop_rhs(t, x, 0, pp, lp, rp, levels, dp, dx, 0, sig, 0, w, wl)
        u = w[wl.u:wl.u + n].copy()
        want = plant.rhs(x[:4 * n], u, np.zeros(n))
        close(dx[:4 * n], want, f"the closed loop's plant part against plant.rhs at t = {t:g} (the law changed the "
              "plant's part of the work space; Law.writes_trig?)", 1e-12, 1e-12 * (1.0 + np.abs(want).max()))
        u2, dxc, _ = ctrl.derivative(t, x[4 * n:], x[:n], x[n:2 * n], **velocities(law, x, n))
        close(u, u2, f"the closed loop's u against Controller.derivative at t = {t:g}", 1e-12,
              1e-12 * (1.0 + np.abs(u).max()))
        close(dx[4 * n:], dxc, f"the closed loop's d xc/dt against Controller.derivative at t = {t:g}", 1e-12,
              1e-12 * (1.0 + np.abs(dxc).max(initial=0.0)))


def check_step_equals_sampled_engine(name, case):
    """Controller.step in a user's loop (Euler rule) is the Sampled engine's sample: equal to 1e-12."""
    n = case.n
    r = simulate(case.plant, case.spec_of(name), case.ref, Disturbance(n=n), T=T_LOOP, dt=H, record_every=1,
                 sampled=Sampled(RATE, sensors=Sensors(ideal_velocity=True)))
    t, X, U = user_loop(name, case)
    close(r.t, t, "the Sampled engine's times against the user loop's", 0.0, 1e-12)
    close(X, r.x[:, :4 * n], "Controller.step in a user loop against the Sampled engine: the plant state", 0.0,
          1e-12)
    close(U, r.u[:-1], "Controller.step in a user loop against the Sampled engine: the torque", 0.0,
          1e-12 * (1.0 + np.abs(U).max()))
    require(np.abs(X[-1, :n] - X[0, :n]).max() > 1e-5, "the user loop's arm does not move")


def scaled(spec, factor):
    """``spec`` with every float parameter (a float default) scaled by ``factor``."""
    kw = {f.name: getattr(spec, f.name) * factor for f in fields(spec)
          if type(f.default) is float and type(getattr(spec, f.name)) is float}
    return replace(spec, **kw)


def check_batch_equals_single(name, case, T: float | None = None):
    """A batch lane's Table I row equals table1_metrics of simulate at the same dt, bit for bit.  The members
    differ in stiffness and (by +-5 %) in every float gain."""
    T = (1.5 if case.robot == "two-link" else 0.3) if T is None else T
    spec = case.spec_of(name)
    k0 = np.asarray(case.plant.K, float) / 1e4
    plants = [case.plant.with_stiffness(k * k0) for k in K_BATCH]
    specs = [spec, scaled(spec, 1.05), scaled(spec, 0.95)]
    runs = [BatchRun(p, c, case.ref, case.dist, params={"K": k}) for p, c, k in zip(plants, specs, K_BATCH)]
    out = run_batch(runs, T=T, dt=DT_BATCH)
    require(list(out.table["K"]) == list(K_BATCH), "run_batch: the rows are not in the order of the runs")
    if out.table["diverged"].any():
        i = int(np.flatnonzero(out.table["diverged"].to_numpy())[0])
        raise AssertionError(f"run_batch: member {i} diverged at t = {out.table.loc[i, 't_diverged']} s "
                             f"({out.table.loc[i, 'diverged_signal']})")
    finite = 0
    for i, (p, c) in enumerate(zip(plants, specs)):
        res = simulate(p, c, case.ref, case.dist, T=T, dt=DT_BATCH)
        m = table1_metrics(res, case.ref.peak_amplitude())
        for key, v in m.items():
            got = out.table.loc[i, key]
            if isinstance(v, float):
                require(got == v, f"batch lane {i} (K x {K_BATCH[i]:g}): {key} = {got!r}, the single run gives "
                        f"{v!r} (a lane reads another lane's entry: a stride error?)")
                finite += 1
            else:
                require(np.isnan(got), f"batch lane {i}: {key} = {got!r}, the single run gives none")
    require(finite > 0, "run_batch: no finite metric to compare")


def check_output_feedback(name, case):
    """An output-feedback law reads no velocity (its u, d xc/dt and signals are the same for any q', theta');
    a full-state law's torque depends on them, and Controller refuses it none."""
    law = registry.get(name)
    plant, n = case.plant, case.n
    rng = np.random.default_rng(13)
    x0 = plant.rest_state(np.zeros(n))
    ctrl = Controller(case.spec_of(name), plant, case.ref)
    ctrl.reset(0.0, x0[:n], x0[n:2 * n], **velocities(law, x0, n))
    q = x0[:n] + rng.normal(size=n) * 1e-2
    th = x0[n:2 * n] + rng.normal(size=n) * 1e-2
    xc = ctrl.state.copy()
    t = 0.0137
    garbage = [rng.normal(size=n) * 1e3, np.resize([np.nan, np.inf], n), np.full(n, -1e300)]
    if law.full_state:
        zero = np.zeros(n)
        u0, _, _ = ctrl.derivative(t, xc, q, th, qdot=zero, thetadot=zero)
        u1, _, _ = ctrl.derivative(t, xc, q, th, qdot=rng.normal(size=n) * 0.3, thetadot=rng.normal(size=n) * 0.3)
        require(np.abs(u1 - u0).max() > 1e-9, "a full-state law (full_state = True) whose torque ignores the "
                "velocities: declare it output feedback")
        try:
            ctrl.derivative(t, xc, q, th)
        except ValueError as exc:
            require(re.match("^(qdot|thetadot):", str(exc)), f"Controller without velocities: {exc}")
        else:
            raise AssertionError("Controller.derivative accepted a full-state law without velocities")
        return
    u0, d0, s0 = ctrl.derivative(t, xc, q, th)
    require(np.all(np.isfinite(u0)) and np.all(np.isfinite(d0)), "an output-feedback law gives a non-finite u or "
            "d xc/dt when handed no velocities: it reads q' or theta'")
    wl = py(work_layout)(plant.rigid.kind, n, case.n_par, case.n_mc)
    lp = ctrl.kernel
    ref = np.concatenate(case.ref(t))

    def kernel(qd, thd):
        w = np.zeros(wl.size)
        w[wl.meas:wl.meas + 4 * n] = np.concatenate([q, th, qd, thd])
        w[wl.ref:wl.ref + 3 * n] = ref
        dxc = np.zeros_like(xc)
        sig = np.zeros(len(law.signals) * n)
        law_eval(lp, xc.copy(), 0, dxc, 0, sig, 0, w, wl)
        return w[wl.u:wl.u + n].copy(), dxc, sig
    ua, da, sa = kernel(np.full(n, np.nan), np.full(n, np.nan))
    close(ua, u0, "the kernel at NaN velocities against Controller.derivative", 0.0)
    for g in garbage:
        ub, db, sb = kernel(g, g[::-1].copy())
        for label, a, b in (("u", ua, ub), ("d xc/dt", da, db), ("the signals", sa, sb)):
            close(b, a, f"an output-feedback law's {label} changes with the velocities it is handed: it reads q' "
                  "or theta'", 0.0)


def check_reference(name, case):
    """The kernel against the law's own equations (conformance/oracle.py)."""
    from .oracle import Oracle
    problems = Oracle(name, case).run()
    if problems:
        raise AssertionError(problems[0])


# ---------------------------------------------------------------------------------------------------------
# NUMBA_DISABLE_JIT=1 runs the same code as plain Python: one subprocess for every law of a case
_NOJIT = textwrap.dedent("""
    import pickle, sys
    import numpy as np
    import numba
    assert numba.config.DISABLE_JIT, "NUMBA_DISABLE_JIT not honoured"
    from flexjoint import simulate
    from flexjoint.conformance.cases import robot_case
    with open(sys.argv[1], "rb") as fh:
        job = pickle.load(fh)
    case = robot_case(job["robot"])
    out = {}
    for name, spec in job["specs"].items():
        r = simulate(case.plant, spec, case.ref, case.pulse, T=job["T"], dt=job["dt"])
        out[name] = np.concatenate([r.x[-1], r.u[-1], r.x[len(r.t) // 2], r.u[len(r.t) // 2]])
    np.savez(sys.argv[2], **out)
""")

#: the laws that take tau' and tau'' of the inverse dynamics by the n-DOF jet's finite differences
JET_LAWS = ("feedback-linearisation", "pd-gravity")


def disable_jit_runs(names, case) -> dict:
    """The runs of ``names`` on the case under NUMBA_DISABLE_JIT=1 (one subprocess, which builds the case again
    from its robot's name): {name: final and middle x and u}.  The subprocess imports what pickling the specs
    names and the plug-ins of $FLEXJOINT_PLUGINS."""
    specs = {n: case.spec_of(n) for n in names}
    with tempfile.TemporaryDirectory() as d:
        job, out = os.path.join(d, "job.pkl"), os.path.join(d, "out.npz")
        with open(job, "wb") as fh:
            pickle.dump({"specs": specs, "robot": case.robot, "T": T_NOJIT, "dt": DT}, fh)
        env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        proc = subprocess.run([sys.executable, "-c", _NOJIT, job, out], env=env, capture_output=True, text=True,
                              timeout=900)
        if proc.returncode != 0:
            last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise AssertionError(f"the NUMBA_DISABLE_JIT run failed: {last}")
        with np.load(out) as f:
            return {k: f[k] for k in f.files}


def check_disable_jit(name, case, runs: dict | None = None):
    """NUMBA_DISABLE_JIT=1 runs the same arithmetic as the compiled run (1e-12; the laws that differentiate the
    inverse dynamics numerically on trees amplify a rounding difference by about 5 eps / h^2: 1e-9)."""
    runs = disable_jit_runs([name], case) if runs is None else runs
    r = simulate(case.plant, case.spec_of(name), case.ref, case.pulse, T=T_NOJIT, dt=DT)
    jit = np.concatenate([r.x[-1], r.u[-1], r.x[len(r.t) // 2], r.u[len(r.t) // 2]])
    rtol = 1e-9 if name in JET_LAWS and case.robot != "two-link" else 1e-12
    close(runs[name], jit, "NUMBA_DISABLE_JIT=1 against the compiled run (final and middle x, u)", rtol, 1e-12)
    require(np.abs(r.x[-1, :case.n] - r.x[0, :case.n]).max() > 1e-6, "the NUMBA_DISABLE_JIT run does not move")


# ---------------------------------------------------------------------------------------------------------
# the law's parameters: bad values, scenarios, the registry contract (robot-independent: the two-link arm)
def is_numeric(f) -> bool:
    d = f.default
    if d is MISSING or isinstance(d, bool):
        return False
    if isinstance(d, (int, float)):
        return True
    if isinstance(d, (tuple, list)):
        return len(d) > 0 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in d)
    if d is None:
        ann = str(f.type)
        return ("float" in ann or "tuple" in ann) and "str" not in ann
    return False


def scenario_key(f) -> str:
    """Where a scenario writes the law's field ``f``: controller.<f> for the schema's own controller keys and for
    a law's options (its str and int fields), controller.gains.<f> for the gains (scenarios/schema.py)."""
    from ..scenarios.schema import ControllerModel
    if f.name in ControllerModel.model_fields or f.type in ("str", "int", str, int):
        return f"controller.{f.name}"
    return f"controller.gains.{f.name}"


def assert_one_line(msg: str, field_name: str) -> None:
    """One line that starts with the field's scenario key: controller.gains.<f> or controller.<f>."""
    require("\n" not in msg and re.match(rf"controller\.(gains\.)?{re.escape(field_name)}(\[\d+\])?: \S", msg),
            f"the refusal of {field_name} is not one line starting with its scenario key: {msg!r}")


def _build(name, plant, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return registry.get(name).spec(**kw).kernel(plant)


def check_parameters(name, case):
    """A negative number is accepted or refused, NaN always refused, an unknown option refused: in one line that
    starts with the field's scenario key; the paper scenario builds the law (controller.kind = name), runs it,
    sets every field, and refuses a NaN gain in one problem naming its key."""
    from ..scenarios.schema import ScenarioError, build, packaged_data, set_path
    from ..studies.sweep import _for_controller
    law = registry.get(name)
    for f in fields(law.spec):
        if is_numeric(f):
            for v in (-1.0, math.nan):
                try:
                    _build(name, case.plant, **{f.name: v})
                except ValueError as exc:
                    assert_one_line(str(exc), f.name)
                    continue
                require(not math.isnan(v), f"controller.gains.{f.name} = NaN was accepted")
        elif isinstance(f.default, str):
            try:
                _build(name, case.plant, **{f.name: "no-such-option"})
            except ValueError as exc:
                assert_one_line(str(exc), f.name)
            else:
                raise AssertionError(f"controller.{f.name} = 'no-such-option' was accepted")
    sc = build(_for_controller(packaged_data("paper"), name), f"paper:{name}")
    require(type(sc.controller) is law.spec, f"controller.kind = {name!r} builds {type(sc.controller).__name__}")
    kw = sc.simulate_kwargs()
    kw["T"] = 0.05
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
    require(r.law == name and np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u)),
            "the paper scenario with this law does not run to a finite result")
    # every field through a scenario
    data = _for_controller(packaged_data("paper"), name)
    data["controller"] = {k: v for k, v in data["controller"].items() if k in ("kind", "nominal")}
    want = {}
    for f in fields(law.spec):
        if f.default is MISSING or f.default is None:
            continue
        data = set_path(data, scenario_key(f), list(f.default) if isinstance(f.default, tuple) else f.default)
        want[f.name] = f.default
    try:
        sc = build(data, f"paper:{name}")
    except ScenarioError as exc:
        raise AssertionError(f"setting every field through a scenario: {exc.problems[0]}") from None
    for k, v in want.items():
        require(np.all(np.asarray(getattr(sc.controller, k)) == np.asarray(v)), f"{scenario_key(k_field(law, k))} "
                "set through a scenario is not the law's value")
    # a NaN gain through a scenario: one problem naming its key
    for f in fields(law.spec):
        if not is_numeric(f):
            continue
        data = set_path(_for_controller(packaged_data("paper"), name), scenario_key(f), math.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                build(data, f"paper:{name}")
            except ScenarioError as exc:
                require(len(exc.problems) == 1, f"a NaN {f.name} in a scenario gives {len(exc.problems)} problems")
                assert_one_line(exc.problems[0], f.name)
            else:
                raise AssertionError(f"a NaN {scenario_key(f)} in a scenario was accepted")
        break


def k_field(law, name):
    return next(f for f in fields(law.spec) if f.name == name)


def check_registry(name, case):
    """The registry's view of the law: lookups, rates, state blocks, freeze, tuning space, settings."""
    from ..scenarios.schema import build, packaged_data, set_path
    from ..studies.sweep import _for_controller
    from ..controllers.plugins import check_law
    law = registry.get(name)
    problem = check_law(law)
    require(not problem, f"the law's registration: {problem}")
    require(law.name == name and registry.get(name.upper()) is law, "registry.get is not case-insensitive")
    spec = case.spec_of(name)
    lp = spec.kernel(case.plant)
    require(registry.law_of(lp) is law and registry.law_of_spec(spec) is law and registry.law_of_spec(law.spec())
            is law, "registry.law_of / law_of_spec do not find the law")
    n, n_par = case.n, case.n_par
    nc = law.state_size(n, n_par)
    rates = law.rates(lp)
    require(rates.shape == (nc,) and np.all(np.isfinite(rates)) and np.all(rates >= 0),
            f"filter_rates: {nc} finite rates >= 0, got {rates!r}")
    if law.state_blocks:
        total = sum(size(n, n_par) for _, size in law.state_blocks)
        require(total == nc, f"state_blocks: sizes add up to {total}, state_size is {nc}")
    if law.freeze is not None:
        frozen = law.freeze(spec)
        require(type(frozen) is law.spec and registry.law_of(frozen.kernel(case.plant)) is law
                and frozen.kernel(case.plant).size == lp.size, "freeze(spec) is not the law's parameters")
    data = _for_controller(packaged_data("paper"), name)
    want = {}
    for keys, (lo, hi) in law.tuning_space.items():
        require(0 < lo < hi < math.inf, f"tuning_space[{keys!r}]: bounds must be 0 < low < high < inf")
        v = math.sqrt(lo * hi)
        for key in keys.split("|"):
            require(key.startswith("controller."), f"tuning_space: {key!r} is not a controller key")
            data = set_path(data, key, v)
            want[key.rsplit(".", 1)[-1]] = v
    if want:
        tuned = build(data, f"paper:{name}").controller
        for f, v in want.items():
            require(np.all(np.asarray(getattr(tuned, f)) == v), f"tuning_space: {f} set by its key is not read")
    require(isinstance(spec.settings(), dict), "spec.settings(): must return a dict")
    require(isinstance(spec.name, str) and spec.name, "spec.name: a display name")
