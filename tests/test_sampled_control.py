"""The controller in a user's own loop: Controller.step and the Sampled engine.

- The promise of the README, measured on the paper scenario (3 s, rest start,
  section-6 disturbance): a plain Python loop of Controller.step over our plant
  (FlexibleJointPlant.step at 1e-4 s, the torque held over the sample, the
  disturbance held over each plant step) gives RMS(e) (eq. (71)) within 1 % of
  simulate() at 10 kHz and within 5 % at 2 and 1 kHz, for RA-OFTC (both
  readings) and RAC.  Measured with the default (Euler) rule: +0.04 %, +0.20 %,
  +0.42 % (RA-OFTC), +0.05 %, +0.21 %, +0.34 % (RAC).  The old rule (RK4 with
  the reference moving inside the sample) gave +24 % at 10 kHz.
- One implementation: the Sampled engine equals that Python loop to 1e-12.
- Each discretisation's state update against its formula, written here.
- Bad input is refused with a ValueError naming the argument, and the
  controller is left exactly as it was.
"""
from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from flexjoint import RAC, RAOFTC, Controller, FlexibleJointPlant, simulate, two_link
from flexjoint.controllers.discrete import DISCRETISATIONS
from flexjoint.metrics import rms
from flexjoint.simulation import section6_disturbance, section6_reference
from flexjoint.simulation.sampled import Sampled, Sensors

SPECS = {"ra-oftc-paper": RAOFTC.section6(reading="paper"), "ra-oftc-implementable": RAOFTC.section6(reading="implementable"),
         "rac": RAC.section6()}
H = 1e-4                 # the plant's step in the user loop


def _velocities(spec, x):
    return dict(qdot=x[4:6], thetadot=x[6:8]) if spec.full_state else {}


def user_loop(plant, spec, ref, dist, T, rate, method="euler", h=H):
    """A user's loop: reset, then Controller.step every 1/rate s, the torque held, plant.step at h."""
    ctrl = Controller(spec, plant, ref, discretisation=method)
    Ts = 1.0 / rate
    m = int(round(Ts / h))
    x = plant.rest_state(np.zeros(2))
    ctrl.reset(0.0, x[:2], x[2:4], **_velocities(spec, x))
    N = int(round(T / h))
    X = np.empty((N + 1, 8))
    X[0] = x
    for j in range(N):
        t = j * h
        if j % m == 0:
            u = ctrl.step(t, x[:2], x[2:4], Ts, **_velocities(spec, x)).copy()
        x = plant.step(x, u, h, dist(t))
        X[j + 1] = x
    return np.arange(N + 1) * h, X


@pytest.fixture(scope="module")
def setup():
    return FlexibleJointPlant(two_link(), K=1e4), section6_reference(), section6_disturbance()


@pytest.mark.parametrize("name", SPECS)
def test_user_loop_tracks_simulate(setup, name):
    plant, ref, dist = setup
    spec = SPECS[name]
    T = 3.0
    r = simulate(plant, spec, ref, dist, T=T, dt=H)
    base = rms(r.t, r.e)
    qd = np.array([ref(t)[0] for t in r.t])
    for rate, bound in ((10000, 0.01), (2000, 0.05), (1000, 0.05)):
        t, X = user_loop(plant, spec, ref, dist, T, rate)
        assert np.all(np.isfinite(X)) and np.abs(X).max() < 1e3, rate
        np.testing.assert_allclose(t, r.t, rtol=0, atol=1e-12)
        gap = rms(t, qd - X[:, :2]) / base - 1.0
        assert abs(gap) < bound, (rate, gap)


@pytest.mark.parametrize("method", DISCRETISATIONS)
@pytest.mark.parametrize("name", ["ra-oftc-implementable", "rac"])
def test_sampled_engine_is_the_user_loop(setup, name, method):
    """simulate(sampled=...) runs the same compiled sample as Controller.step: equal to 1e-12 rad."""
    plant, ref, _ = setup
    from flexjoint.simulation import Disturbance
    dist = Disturbance(n=2)                  # the engine evaluates tau_d at the RK4 stages, the loop holds it
    spec = SPECS[name]
    T, rate = 0.2, 2000
    r = simulate(plant, spec, ref, dist, T=T, dt=H, record_every=1,
                 sampled=Sampled(rate, sensors=Sensors(ideal_velocity=True), discretisation=method))
    _, X = user_loop(plant, spec, ref, dist, T, rate, method)
    assert np.abs(X - r.x[:, :8]).max() < 1e-12


def _fresh(setup, spec=None, method="euler"):
    plant, ref, _ = setup
    spec = spec or RAOFTC.section6()
    c = Controller(spec, plant, ref, discretisation=method)
    x = plant.rest_state(np.zeros(2))
    c.reset(0.0, x[:2], x[2:4], **_velocities(spec, x))
    return c, x


@pytest.mark.parametrize("method", DISCRETISATIONS)
@pytest.mark.parametrize("name", [*SPECS, "rac-h0-filter"])
def test_each_discretisation_is_its_formula(setup, name, method):
    """One step from a perturbed state: xc_(k+1) from the continuous derivative, by the rule's formula."""
    spec = SPECS.get(name) or RAC.section6(h0dot="filter")
    c, x = _fresh(setup, spec, method)
    rng = np.random.default_rng(7)
    q, th = x[:2] + rng.normal(size=2) * 1e-3, x[2:4] + rng.normal(size=2) * 1e-3
    vel = dict(qdot=rng.normal(size=2) * 0.1, thetadot=rng.normal(size=2) * 0.1) if spec.full_state else {}
    t, Ts = 0.013, 1e-3
    xc0 = c.state.copy() + rng.normal(size=c.state.size) * 1e-3
    c.set_state(xc0)
    u0, f0, _ = c.derivative(t, xc0, q, th, **vel)
    u = c.step(t, q, th, Ts, **vel).copy()
    np.testing.assert_allclose(u, u0, rtol=1e-13, atol=1e-12)
    n = 2
    if spec.full_state:           # RAC: y1 unused (rate 1, zero derivative), y2 the h0 filter
        A = np.concatenate([np.ones(n), np.full(n, spec.h0_filter)])
    else:
        A = np.concatenate([np.full(n, spec.A1), np.full(n, spec.A2)])
    z = A * Ts
    g = {"euler": np.ones(2 * n), "zoh": (1 - np.exp(-z)) / z, "tustin": 1 / (1 + z / 2)}
    if method == "rk4-held":
        def f(xc):
            return c.derivative(t, xc, q, th, **vel)[1]
        k1 = f(xc0)
        k2 = f(xc0 + Ts / 2 * k1)
        k3 = f(xc0 + Ts / 2 * k2)
        k4 = f(xc0 + Ts * k3)
        expect = xc0 + Ts / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    else:
        expect = xc0 + Ts * f0
        expect[:2 * n] = xc0[:2 * n] + g[method] * Ts * f0[:2 * n]
    np.testing.assert_allclose(c.state, expect, rtol=1e-12, atol=1e-12)
    if method != "euler" and (not spec.full_state or spec.h0dot == "filter"):
        assert np.abs(c.state[:2 * n] - (xc0 + Ts * f0)[:2 * n]).max() > 1e-6     # the rules differ


def test_zoh_filter_is_the_exact_solution(setup):
    """The zoh rule on (20) equals the matrix exponential of the filter with its input held."""
    from scipy.linalg import expm
    c, x = _fresh(setup, RAOFTC.section6(), "zoh")
    q, th = x[:2] + 1e-3, x[2:4]
    Ts = 5e-4
    xc0 = c.state.copy()
    _, _, sig = c.derivative(0.0, xc0, q, th)
    c.step(0.0, q, th, Ts)
    A, B, e = 1000.0, 1000.0, sig["e"]
    # augmented system (y, xbar): y' = -A y - A B xbar, xbar' = 0
    for i in range(2):
        Phi = expm(np.array([[-A, -A * B], [0.0, 0.0]]) * Ts)
        y1 = Phi @ np.array([xc0[i], e[i]])
        assert abs(c.state[i] - y1[0]) < 1e-12 * max(1.0, abs(y1[0]))


def test_online_reference_equals_bound_reference(setup):
    plant, ref, _ = setup
    bound, _ = _fresh(setup)
    online = Controller(RAOFTC.section6(), plant)                    # no reference bound
    x = plant.rest_state(np.zeros(2))
    qd, qdd, qddd = ref(0.0)
    online.reset(0.0, x[:2], x[2:4], q_d=qd, q_d_dot=qdd, q_d_ddot=qddd)
    q, th = x[:2].copy(), x[2:4].copy()
    for k in range(50):
        t = k * 1e-4
        q += 1e-5
        a = bound.step(t, q, th, 1e-4).copy()
        qd, qdd, qddd = ref(t)
        b = online.step(t, q, th, 1e-4, q_d=qd, q_d_dot=qdd, q_d_ddot=qddd).copy()
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(bound.state, online.state)
    with pytest.raises(ValueError, match="^q_d: this Controller has no bound reference"):
        online.step(1.0, q, th, 1e-4)
    with pytest.raises(ValueError, match="^q_d_ddot:"):
        online.step(1.0, q, th, 1e-4, q_d=qd, q_d_dot=qdd)
    # a reference fed online moves the torque: the law reads it
    twin = Controller(RAOFTC.section6(), plant)
    twin.reset(0.0, x[:2], x[2:4], q_d=ref(0.0)[0], q_d_dot=ref(0.0)[1], q_d_ddot=ref(0.0)[2])
    twin.set_state(online.state)
    a = online.step(0.005, q, th, 1e-4, q_d=qd, q_d_dot=qdd, q_d_ddot=qddd).copy()   # the next sample: t + dt
    b = twin.step(0.005, q, th, 1e-4, q_d=qd + 0.01, q_d_dot=qdd, q_d_ddot=qddd).copy()
    assert np.abs(a - b).max() > 1.0                        # the law reads the reference it is handed


# --------------------------------------------------------------------------
# Bad input: a ValueError naming the argument; nothing changes
# --------------------------------------------------------------------------
T1 = 0.0501            # the next sample after the step at 0.05 with dt = 1e-4 (Controller's timing rule)


def _bad_calls(x, full):
    q, th = x[:2], x[2:4]
    v = dict(qdot=np.zeros(2), thetadot=np.zeros(2)) if full else {}
    nan2 = np.array([0.0, np.nan])
    inf2 = np.array([np.inf, 0.0])
    calls = [
        ("q", dict(t=T1, q=nan2, theta=th, dt=1e-4, **v)),
        ("q", dict(t=T1, q=inf2, theta=th, dt=1e-4, **v)),
        ("theta", dict(t=T1, q=q, theta=nan2, dt=1e-4, **v)),
        ("q", dict(t=T1, q=np.zeros(1), theta=th, dt=1e-4, **v)),
        ("q", dict(t=T1, q=np.zeros((2, 1)), theta=th, dt=1e-4, **v)),
        ("theta", dict(t=T1, q=q, theta=[0.0, 0.0, 0.0], dt=1e-4, **v)),
        ("q", dict(t=T1, q="ab", theta=th, dt=1e-4, **v)),
        ("t", dict(t=0.0, q=q, theta=th, dt=1e-4, **v)),            # not after the last sample (0.05)
        ("t", dict(t=0.04, q=q, theta=th, dt=1e-4, **v)),
        ("t", dict(t=np.nan, q=q, theta=th, dt=1e-4, **v)),
        ("dt", dict(t=T1, q=q, theta=th, dt=0.0, **v)),
        ("dt", dict(t=T1, q=q, theta=th, dt=-1e-4, **v)),
        ("dt", dict(t=T1, q=q, theta=th, dt=np.inf, **v)),
        ("q_d", dict(t=T1, q=q, theta=th, dt=1e-4, q_d=np.zeros(2), **v)),     # a bound reference: no q_d
        ("q_d", dict(t=T1, q=q, theta=th, dt=1e-4, q_d=nan2, q_d_dot=np.zeros(2), q_d_ddot=np.zeros(2), **v)),
    ]
    if full:
        calls += [("qdot", dict(t=T1, q=q, theta=th, dt=1e-4, qdot=nan2, thetadot=np.zeros(2))),
                  ("thetadot", dict(t=T1, q=q, theta=th, dt=1e-4, qdot=np.zeros(2), thetadot=inf2)),
                  ("qdot", dict(t=T1, q=q, theta=th, dt=1e-4))]
    return calls


@pytest.mark.parametrize("name", ["ra-oftc-implementable", "rac"])
def test_bad_measurements_raise_and_change_nothing(setup, name):
    spec = SPECS[name]
    c, x = _fresh(setup, spec)
    twin, _ = _fresh(setup, spec)
    v = _velocities(spec, x)
    c.step(0.05, x[:2], x[2:4], 1e-4, **v)
    twin.step(0.05, x[:2], x[2:4], 1e-4, **v)
    for arg, kw in _bad_calls(x, spec.full_state):
        before = c.state.copy(), c.u, c.signals, c.t
        with pytest.raises(ValueError, match=f"^{arg}: "):
            c.step(**kw)
        np.testing.assert_array_equal(c.state, before[0])
        np.testing.assert_array_equal(c.u, before[1])
        assert c.t == before[3]
        for k in before[2]:
            np.testing.assert_array_equal(c.signals[k], before[2][k])
    # the next valid call returns what it would have returned
    q = x[:2] + 1e-3
    a = c.step(T1, q, x[2:4], 1e-4, **v).copy()
    b = twin.step(T1, q, x[2:4], 1e-4, **v).copy()
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(c.state, twin.state)


def test_step_before_reset_and_bad_reset(setup):
    plant, ref, _ = setup
    c = Controller(RAOFTC.section6(), plant, ref)
    x = plant.rest_state(np.zeros(2))
    with pytest.raises(ValueError, match="^step: call reset"):
        c.step(0.0, x[:2], x[2:4], 1e-4)
    assert c.t is None and np.all(c.state == 0)
    with pytest.raises(ValueError, match="^theta: "):
        c.reset(0.0, x[:2], [np.nan, 0.0])
    with pytest.raises(ValueError, match="^t: "):
        c.reset(np.inf, x[:2], x[2:4])
    with pytest.raises(ValueError, match="^step: call reset"):
        c.step(0.0, x[:2], x[2:4], 1e-4)
    u = c.reset(0.0, x[:2], x[2:4])
    np.testing.assert_array_equal(c.step(0.0, x[:2], x[2:4], 1e-4), u)   # the first step may be at reset's t
    with pytest.raises(ValueError, match="^discretisation: must be one of"):
        Controller(RAOFTC.section6(), plant, ref, discretisation="trapezoid")
    with pytest.raises(ValueError, match="^qdot: RAC is full-state"):
        Controller(RAC.section6(), plant, ref).reset(0.0, x[:2], x[2:4])


def test_derivative_refuses_bad_state(setup):
    c, x = _fresh(setup)
    for bad in (np.zeros(3), np.zeros((c.state.size, 1)), np.full(c.state.size, np.nan)):
        with pytest.raises(ValueError, match="^xc: "):
            c.derivative(0.0, bad, x[:2], x[2:4])
    with pytest.raises(ValueError, match="^q: "):
        c.derivative(0.0, c.state, [0.0], x[2:4])
    with pytest.raises(ValueError, match="^xc: "):
        c.set_state(np.zeros(4))


def test_step_reuses_its_buffers(setup):
    """The fast path allocates no array: the same torque buffer each call, no memory growth."""
    c, x = _fresh(setup)
    q, th = x[:2].copy(), x[2:4].copy()
    first = c.step(1e-4, q, th, 1e-4)
    assert c.step(2e-4, q, th, 1e-4) is first
    assert not first.flags.writeable
    out = np.empty(2)
    assert c.step(3e-4, q, th, 1e-4, out=out) is out
    np.testing.assert_array_equal(out, first)
    tracemalloc.start()
    try:
        for k in range(100):
            c.step(4e-4 + k * 1e-4, q, th, 1e-4)      # the timing rule: each step at the last t + dt
        base = tracemalloc.get_traced_memory()[0]
        for k in range(100, 5100):
            c.step(4e-4 + k * 1e-4, q, th, 1e-4)      # the timing rule: each step at the last t + dt
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert grown < 1000, grown


def test_readme_loop_runs_and_tracks():
    """The README's 'Drive your own loop' example, as printed, runs and tracks (|e(3 s)| < 1e-3 rad)."""
    from pathlib import Path
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    i = text.index("## Drive your own loop")
    j = text.index("```python", i) + len("```python")
    code = text[j:text.index("```", j)]
    ns: dict = {}
    exec(compile(code.replace("print(", "(lambda *a: None)("), "README", "exec"), ns)
    e = ns["ref"](3.0)[0] - ns["x"][:2]
    assert np.abs(e).max() < 1e-3


_NOJIT = """
import sys, numpy as np, numba
assert numba.config.DISABLE_JIT
from flexjoint import RAOFTC, RAC, Controller, FlexibleJointPlant, two_link, section6_reference
plant = FlexibleJointPlant(two_link(), K=1e4)
out = []
for spec, method in ((RAOFTC.section6(), "euler"), (RAOFTC.section6(), "rk4-held"), (RAC.section6(h0dot="filter"), "zoh")):
    c = Controller(spec, plant, section6_reference(), discretisation=method)
    x = plant.rest_state(np.zeros(2))
    v = dict(qdot=x[4:6] + 0.01, thetadot=x[6:8]) if spec.full_state else {}
    c.reset(0.0, x[:2], x[2:4], **v)
    for k in range(20):
        out.append(c.step(k * 1e-4, x[:2] + 1e-4 * k, x[2:4], 1e-4, **v).copy())
    out.append(c.state.copy())
np.save(sys.argv[1], np.concatenate(out))
"""


def test_step_without_the_jit_equals_compiled(tmp_path):
    import os
    import subprocess
    import sys
    f = tmp_path / "nojit.npy"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    p = subprocess.run([sys.executable, "-c", _NOJIT, str(f)], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    g = tmp_path / "jit.npy"
    env.pop("NUMBA_DISABLE_JIT")
    p = subprocess.run([sys.executable, "-c", _NOJIT.replace("assert numba.config.DISABLE_JIT", ""), str(g)],
                       env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    a, b = np.load(f), np.load(g)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_a_plain_callable_reference_equals_the_packaged_one(setup):
    plant, ref, _ = setup
    a, x = _fresh(setup)
    b = Controller(RAOFTC.section6(), plant, lambda t: ref(t))
    np.testing.assert_array_equal(b.reset(0.0, x[:2], x[2:4]), a.u)
    for k in range(20):
        np.testing.assert_array_equal(a.step(k * 1e-4, x[:2] + 1e-5 * k, x[2:4], 1e-4).copy(),
                                      b.step(k * 1e-4, x[:2] + 1e-5 * k, x[2:4], 1e-4).copy())
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.derivative(0.1, a.state, x[:2], x[2:4])[0],
                                  b.derivative(0.1, b.state, x[:2], x[2:4])[0])
