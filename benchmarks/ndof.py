"""Cost of the n-DOF kernels (models/ndof.py) and of the n-DOF closed loop against Pinocchio, in one process.

    python benchmarks/ndof.py [--robot panda|three-link|two-link] [--repeat 15] [--K 50000]
    python benchmarks/ndof.py --report [--full] [--repeat 3]

Kernel table (default).  Ours: a compiled loop (n a literal, as the engines
will compile it) that calls ndof_trig and the kernel at a changing q.
Pinocchio: its Python binding called in a Python loop (what a user of pin
writes); its C++ alone is faster by the binding's overhead (about that of the
empty call, pin.neutral).  Both in ns per call, the min and the median of
--repeat loops (on a shared machine the min is the better estimate).

--report: the figures of docs/performance.md, section 'n-DOF robots (URDF)'
(benchmarks/run.py writes them there), for the 7-DOF Panda under RA-OFTC:
  (g) one closed-loop right-hand side, ours (compiled loop) against Pinocchio's
      aba + crba + computeCoriolisMatrix + computeGeneralizedGravity +
      computeJointTorqueRegressor, from Python and (less the binding's overhead) in C++;
  (h) the whole 3-s closed loop, ours (simulate, RK4) against the same loop
      written with Pinocchio in a Python right-hand side (PinocchioRAOFTC) and
      integrated by solve_ivp (RK45, rtol 1e-6), at equal accuracy (reference:
      ours at dt = 1e-5, cached in benchmarks/.cache);
  (i) batch runs per second (run_batch, 16 Panda runs of 1 s);
  (j) cold start: a fresh process with an empty numba cache that loads the
      robot and runs 0.1 s of RA-OFTC (Panda and the 3-link arm).
Needs ``flexjoint[robots]``.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from flexjoint._jit import call_literal, call_with_dims, njit
from flexjoint.models.ndof import (ndof_CvG, ndof_G, ndof_id, ndof_M, ndof_Mv_CvG, ndof_trig, ndof_trig_size,
                                   ndof_work_size, ndof_Y)
from flexjoint.simulation.engine import closed_loop_kernel


@njit(nrt=False)
def _loop(n, what, K, P, mc, q, qd, beta, alpha, tr, out, wk):
    """K evaluations of quantity ``what`` (a literal) at q + k 1e-9; returns a checksum so nothing is dropped."""
    acc = 0.0
    q0 = q[0]
    for k in range(K):
        q[0] = q0 + 1e-9 * k
        ndof_trig(n, mc, 0, q, 0, tr, 0)
        if what == 1:
            ndof_M(n, P, 0, mc, 0, tr, 0, out, 0, wk, 0)
        elif what == 2:
            ndof_CvG(n, P, 0, mc, 0, tr, 0, qd, 0, beta, 0, out, 0, wk, 0)
        elif what == 3:
            ndof_G(n, P, 0, mc, 0, tr, 0, out, 0, wk, 0)
        elif what == 4:
            ndof_id(n, P, 0, mc, 0, tr, 0, qd, 0, alpha, 0, out, 0, wk, 0)
        elif what == 5:
            ndof_Mv_CvG(n, P, 0, mc, 0, tr, 0, qd, 0, beta, 0, alpha, 0, out, 0, wk, 0)
        elif what == 6:
            ndof_Y(n, mc, 0, tr, 0, qd, 0, beta, 0, alpha, 0, out, 0, wk, 0)
        elif what == 7:                      # a law's rigid-body work: M, C beta + G and Y at one q
            ndof_M(n, P, 0, mc, 0, tr, 0, out, 0, wk, 0)
            ndof_CvG(n, P, 0, mc, 0, tr, 0, qd, 0, beta, 0, out, n * n, wk, 0)
            ndof_Y(n, mc, 0, tr, 0, qd, 0, beta, 0, alpha, 0, out, n * n + n, wk, 0)
        acc += out[0] + tr[1]
    q[0] = q0
    return acc


OURS = {0: "trig (sin, cos, R_i)", 1: "M (CRBA)", 2: "C beta + G", 3: "G", 4: "inverse dynamics",
        5: "M alpha + C beta + G", 6: "regressor Y (beta != q')", 7: "M + (C beta + G) + Y"}


def _median_ns(f, K, repeat):
    """(min, median) ns per call over ``repeat`` loops of K calls: on a shared machine the min is the
    better estimate of the uncontended cost."""
    ts = []
    for _ in range(repeat):
        t = time.perf_counter_ns()
        f(K)
        ts.append((time.perf_counter_ns() - t) / K)
    return min(ts), statistics.median(ts)


# ---------------------------------------------------------------------------------------------------------
# The closed loop of the 7-DOF Panda: our engine against the same loop written with Pinocchio + solve_ivp
# ---------------------------------------------------------------------------------------------------------
#: the Panda scenario of the benchmarks (assumed: no source): the fingers locked, motor inertias J and joint
#: stiffnesses K per joint, the reference q0 + 0.2 sin(t) rad on every joint from the rest state at q0
PANDA_Q0 = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
PANDA_J = (0.3,) * 4 + (0.1,) * 3
PANDA_K = (1e4,) * 4 + (5e3,) * 3
#: RA-OFTC's K_s for the Panda: the paper's 80 diverges at t = 0.04 s; 20 tracks (final |e| about 1e-5 rad)
PANDA_KS = 20.0
CACHE = Path(__file__).resolve().parent / ".cache"


def robot_scenario(robot="panda", Ks=None):
    """(pinocchio model, plant, RA-OFTC spec, reference, disturbance, x0) of ``robot``'s benchmark loop."""
    from flexjoint import RAOFTC, FlexibleJointPlant
    from flexjoint.models.robots import PANDA_FINGERS, ROBOTS, THREE_LINK_URDF, panda_urdf
    from flexjoint.models.urdf import pinocchio_model
    from flexjoint.simulation.disturbance import Disturbance
    from flexjoint.simulation.reference import SumOfSines
    arm = ROBOTS[robot]()
    n = arm.n
    if robot == "panda":
        q0, J, K, path, locked = PANDA_Q0, PANDA_J, PANDA_K, panda_urdf(), PANDA_FINGERS
    else:
        q0, J, K, path, locked = (0.0,) * n, (0.3,) * n, (1e4,) * n, THREE_LINK_URDF, ()
    model = pinocchio_model(path, locked, 9.81)
    plant = FlexibleJointPlant(arm.rigid_model(J, base=False), K=K)
    ref = SumOfSines([[0.2]] * n, [[1.0]] * n, [[0.0]] * n, tuple(q0))
    spec = RAOFTC.section6(Ks=PANDA_KS if Ks is None else Ks)
    return model, plant, spec, ref, Disturbance(n=n), plant.rest_state(q0)


class PinocchioRAOFTC:
    """The same closed loop, written as a Pinocchio user would: plant + RA-OFTC (implementable reading,
    improved regressor, constant fast gains, bumpless filters, no disturbance) in a Python right-hand side.

    A transcription of controllers/raoftc.py and controllers/adaptive.py, eqs. (33)-(41), with every
    rigid-body quantity from Pinocchio:
      plant (1)-(3):  q'' = pin.aba(model, q, q', Z),  theta'' = (u - Z) / J,  Z = K (theta - q);
      law:  M_hat = pin.crba, C_hat(q, q'^) = pin.computeCoriolisMatrix, G_hat = pin.computeGeneralizedGravity on
            a second model whose inertias are P_hat (updated from the state at every call); the regressor
            Y(q, q'^, q_r', alpha) (Y P = M alpha + C(q, q'^) q_r' + G) from pin.computeJointTorqueRegressor:
            Pinocchio's regressor has one velocity, Y_pin(q, v, a) P = M a + C(q, v) v + G, and C(q, x) y is
            symmetric in (x, y) (models/ndof.py, (c)), so Y = (Y_pin(q, x + y, 2 alpha) - Y_pin(q, x - y,
            -2 alpha)) / 4 + Y_pin(q, 0, 0): three calls.
    State X = (q, theta, q', theta', y1, y2, P_hat, d_hat), as SimResult.x.
    """

    def __init__(self, model, plant, spec, ref):
        import pinocchio as pin
        self.pin = pin
        self.model, self.data = model, model.createData()
        self.mh = model.copy()
        self.dh = self.mh.createData()
        lp = spec.kernel(plant)
        from flexjoint.controllers.adaptive import unpack_law
        d = unpack_law(lp)
        assert int(d["reading"]) == 1 and int(d["regressor"]) == 0 and int(d["fast_gains"]) == 0
        assert float(d["sigma"]) == 0.0 and int(d["init1"]) == 0 and int(d["init2"]) == 0
        self.n = n = plant.n
        self.npar = int(lp[4])
        self.J, self.K = np.array(plant.J), np.array(plant.K)
        assert not any(plant.damping) and not any(plant.motor_viscous) and not any(plant.motor_coulomb)
        for k in ("Lam", "Ks", "Gamma", "Gamma_d", "a", "A1", "B1", "A2", "B2", "KP", "KD", "P_hat0"):
            setattr(self, k, np.array(d[k], float))
        self.lam_c, self.m1, self.l1 = float(d["lam_c"]), float(d["m1"]), float(d["l1"])
        amp, om, ph, off = (np.asarray(getattr(ref, k), float) for k in ("amplitude", "omega", "phase", "offset"))
        self.amp, self.om, self.ph, self.off = amp, om, ph, off
        self.zero = np.zeros(n)
        self.calls = 0

    def reference(self, t):
        arg = self.om * t + self.ph
        s, c = np.sin(arg), np.cos(arg)
        return (self.off + (self.amp * s).sum(1), (self.amp * self.om * c).sum(1),
                -(self.amp * self.om ** 2 * s).sum(1))

    def law(self, t, q, th, xc):
        """(u, dxc, eta): the torque, the controller state's derivative and eta (for the initial state)."""
        pin, n, npar = self.pin, self.n, self.npar
        y1, y2, Ph, dh = xc[:n], xc[n:2 * n], xc[2 * n:2 * n + npar], xc[2 * n + npar:]
        qd_, qdd_, qddd_ = self.reference(t)
        e = qd_ - q                                                      # (3)
        Z = self.K * (th - q)
        de = y1 + self.B1 * e                                            # (21), (38)
        qdh = qdd_ - de
        qr_d = qdd_ + self.Lam * e                                       # (28)
        qr_dd = qddd_ + self.Lam * de                                    # (29)
        s = de + self.Lam * e                                            # (30)
        f = np.array([1.0, np.linalg.norm(e), np.linalg.norm(de)])       # (23)
        ns = np.linalg.norm(s)
        dTf = dh @ f
        Phi = dTf * np.sign(s) if ns > self.l1 else dTf * s              # (34), (35)
        mh = self.mh                                                     # the estimate P_hat
        for i in range(n):
            mh.inertias[i + 1] = pin.Inertia.FromDynamicParameters(Ph[10 * i:10 * i + 10])
        Mh = pin.crba(mh, self.dh, q)                                    # M_hat (Pinocchio 4: both triangles)
        C = pin.computeCoriolisMatrix(mh, self.dh, q, qdh)               # C_hat(q, q'^)
        Gh = pin.computeGeneralizedGravity(mh, self.dh, q)               # G_hat
        MJ = Mh + np.diag(self.J)
        alpha = qr_dd + self.lam_c * s
        Kg = self.lam_c * MJ - np.diag(self.Ks)                          # (33): K = lc (M_hat + J) - Ks
        u_s = C @ qr_d + Gh + Phi + MJ @ alpha - Kg @ s
        CqG = C @ qdh + Gh
        h0 = Mh @ np.linalg.solve(MJ, u_s) + self.J * np.linalg.solve(MJ, CqG)   # (13), mu = 0
        eta = h0 - Z                                                     # (14)
        deta = y2 + self.B2 * eta                                        # (21), (41)
        u = u_s + self.KP * eta + self.KD * deta                         # (40), (12), (16)
        Y = (0.25 * (pin.computeJointTorqueRegressor(self.model, self.data, q, qdh + qr_d, 2.0 * alpha)
                     - pin.computeJointTorqueRegressor(self.model, self.data, q, qdh - qr_d, -2.0 * alpha))
             + pin.computeJointTorqueRegressor(self.model, self.data, q, self.zero, self.zero))   # Y of (31)
        dxc = np.empty_like(xc)
        dxc[:n] = -self.A1 * y1 - self.A1 * self.B1 * e                  # (20)
        dxc[n:2 * n] = -self.A2 * y2 - self.A2 * self.B2 * eta
        dxc[2 * n:2 * n + npar] = (Y.T @ s) / self.Gamma                 # (36), implementable, sigma = 0
        fns = f * ns if ns > self.l1 else f * ns * ns                    # (37)
        dxc[2 * n + npar:] = (fns - self.a * dh) / self.Gamma_d
        return u, dxc, eta

    def rhs(self, t, X):
        self.calls += 1
        n = self.n
        q, th, qd, thd = X[:n], X[n:2 * n], X[2 * n:3 * n], X[3 * n:4 * n]
        u, dxc, _ = self.law(t, q, th, X[4 * n:])
        Z = self.K * (th - q)
        dX = np.empty_like(X)
        dX[:n] = qd
        dX[n:2 * n] = thd
        dX[2 * n:3 * n] = self.pin.aba(self.model, self.data, q, qd, Z)   # (1), w = 0
        dX[3 * n:4 * n] = (u - Z) / self.J                               # (2)
        dX[4 * n:] = dxc
        return dX

    def initial_state(self, x_plant0):
        """The bumpless start of raoftc_initial_state: y1 = -B1 e(0), P_hat = P_hat0, d_hat = 0, y2 = -B2 eta(0)."""
        n, npar = self.n, self.npar
        q, th = x_plant0[:n], x_plant0[n:2 * n]
        xc = np.zeros(2 * n + npar + 3)
        xc[:n] = -self.B1 * (self.reference(0.0)[0] - q)
        xc[2 * n:2 * n + npar] = self.P_hat0
        _, _, eta = self.law(0.0, q, th, xc)
        xc[n:2 * n] = -self.B2 * eta
        return np.concatenate([x_plant0, xc])

    def solve(self, T=3.0, method="RK45", rtol=1e-6, atol=1e-8, x_plant0=None, t_eval=None):
        from scipy.integrate import solve_ivp
        X0 = self.initial_state(np.asarray(x_plant0, float))
        self.calls = 0
        sol = solve_ivp(self.rhs, (0.0, T), X0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)
        if not sol.success:
            raise RuntimeError(sol.message)
        return sol.t, sol.y.T


@njit(nrt=False)
def _rhs_loop(N, x, pp, lp, rp, levels, dp, dx, sig, w, law_, kind_, n_, n_par_, n_mc_):
    """N closed-loop right-hand sides (plant + law + reference), as the RK4 loop calls them, at a moving state."""
    for k in range(N):
        x[0] += 1e-12                       # defeat loop-invariant hoisting
        closed_loop_kernel(0.1 + 1e-7 * k, x, 0, pp, lp, rp, levels, dp, dx, 0, sig, 0, w, True,
                           0, 1, 0, law_, kind_, n_, n_par_, n_mc_)


def closed_loop_rhs_ns(plant, spec, ref, x0, N=20_000, repeat=5):
    """(min, median) ns per closed-loop right-hand side (RA-OFTC or any law), in a compiled loop with the robot's
    dimensions and the law compiled in, as run.py's rhs_cost_ns times the two-link arm's."""
    from flexjoint.simulation.engine import initial_controller_state, work_size
    pp, lp, rp = plant.kernel(), spec.kernel(plant), ref.kernel()
    n = plant.n
    x = np.concatenate([x0, initial_controller_state(pp, lp, rp, x0)])
    args = (x, pp, lp, rp, np.zeros((1, n)), np.zeros(3 * n), np.zeros_like(x), np.zeros(40 * n),
            np.zeros(work_size(pp)), int(lp[0]), int(pp[0]), int(pp[1]), int(pp[2]), int(pp[3]))
    call_with_dims(_rhs_loop, 10, *args, extra=1)

    def run(K):
        call_with_dims(_rhs_loop, K, *args, extra=1)
    return _median_ns(run, N, repeat)


def rk4_step_ns(plant, spec, ref, dist, x0, T=1.0, dt=1e-4, repeat=5):
    """(min, median) ns per RK4 step of the whole closed loop (rk4_core, nothing recorded), as run.py's rk4_step_ns."""
    from flexjoint.simulation.engine import (allocate_outputs, initial_controller_state, law_dims, n_records,
                                             rk4_core, time_grid, work_size)
    pp, lp, rp = plant.kernel(), spec.kernel(plant), ref.kernel()
    X0 = np.concatenate([x0, initial_controller_state(pp, lp, rp, x0)])
    bounds, steps = time_grid(T, dt, dist.edges(T))
    levels = np.array([dist.level(0.5 * (a + b)) for a, b in zip(bounds[:-1], bounds[1:])])
    dp = np.concatenate(dist.sine_arrays())
    PPs = np.ascontiguousarray(np.vstack([pp] * len(steps)))
    N = int(steps.sum())
    outs = allocate_outputs(n_records(N, 10 ** 9), X0.size, plant.n, 10)
    w, xt, kk, sig = np.zeros(work_size(pp)), np.empty(X0.size), np.empty(4 * X0.size), np.empty(40 * plant.n)

    def run(_):
        call_with_dims(rk4_core, PPs, lp, rp, bounds, steps, levels, dp, X0.copy(), 10 ** 9, 1e6, *outs,
                       w, xt, kk, sig, *law_dims(pp, lp), extra=1)
    run(0)
    ts = []
    for _ in range(repeat):
        t = time.perf_counter_ns()
        run(0)
        ts.append((time.perf_counter_ns() - t) / N)
    return min(ts), statistics.median(ts)


def pinocchio_rhs_work_ns(model, n_calls=5_000, repeat=7, seed=0):
    """Pinocchio doing one RA-OFTC right-hand side's rigid-body work from Python, in this process: pin.aba (the
    plant) and pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity, pin.computeJointTorqueRegressor
    (the law).  Returns {label: (min, median) ns per call}, with the sum of the five and the binding's overhead
    per call (pin.integrate(model, q, v): two vector arguments and a vector result, like the five, and almost
    no work; pin.neutral(model): one argument).  C++ alone ~ sum - 5 overhead."""
    import pinocchio as pin
    data = model.createData()
    n = model.nq
    rng = np.random.default_rng(seed)
    q, v, a, tau = (rng.uniform(-1, 1, n) for _ in range(4))
    calls = {
        "aba (plant)": lambda: pin.aba(model, data, q, v, tau),
        "crba": lambda: pin.crba(model, data, q),
        "computeCoriolisMatrix": lambda: pin.computeCoriolisMatrix(model, data, q, v),
        "computeGeneralizedGravity": lambda: pin.computeGeneralizedGravity(model, data, q),
        "computeJointTorqueRegressor": lambda: pin.computeJointTorqueRegressor(model, data, q, v, a),
    }

    def five():
        pin.aba(model, data, q, v, tau)
        pin.crba(model, data, q)
        pin.computeCoriolisMatrix(model, data, q, v)
        pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointTorqueRegressor(model, data, q, v, a)
    calls["the five, one after the other"] = five
    calls["(overhead: pin.integrate(model, q, v))"] = lambda: pin.integrate(model, q, v)
    calls["(overhead: pin.neutral(model))"] = lambda: pin.neutral(model)
    out = {}
    for label, f in calls.items():
        f()

        def run(K, f=f):
            for _ in range(K):
                f()
        out[label] = _median_ns(run, n_calls, repeat)
    return out


def _reference_run(robot, plant, spec, ref, dist, x0, T, dt_ref=1e-5):
    """q(t) of ours at dt_ref (RK4 error ~1e-14 rad here: 1.3e-11 at 5e-5, fourth order), cached in
    benchmarks/.cache (it takes about 15 s)."""
    import hashlib
    from flexjoint import simulate
    key = hashlib.sha1(repr((robot, plant.J, plant.K, spec, ref, x0.tolist(), T, dt_ref)).encode()).hexdigest()
    path = CACHE / f"ndof_{robot}_reference.npz"
    if path.exists():
        d = np.load(path)
        if str(d["key"]) == key:
            return d["t"], d["q"]
    r = simulate(plant, spec, ref, dist, T=T, dt=dt_ref, x0=x0)
    CACHE.mkdir(exist_ok=True)
    np.savez_compressed(path, t=r.t, q=r.q, key=key)
    return r.t, r.q


def _max_err(t, q, t_ref, q_ref):
    from scipy.interpolate import CubicSpline
    return float(np.max(np.abs(q - CubicSpline(t_ref, q_ref, axis=0)(np.clip(t, t_ref[0], t_ref[-1])))))


def _timed(fn, repeat, warm=True):
    if warm:
        fn()
    ts, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def closed_loop_vs_pinocchio(robot="panda", T=3.0, repeat=3, slow_repeat=1, dts=(2e-4, 1.6e-4, 1.25e-4, 1.1e-4, 1e-4, 5e-5),
                             dop853=True, say=print):
    """The whole T-s closed loop: ours (simulate, RK4) against PinocchioRAOFTC + solve_ivp (RK45, rtol 1e-6,
    atol 1e-8), both against a tight reference; our dt is the largest in ``dts`` whose error is no larger than
    RK45's.  Returns a dict of the figures."""
    from flexjoint import simulate
    model, plant, spec, ref, dist, x0 = robot_scenario(robot)
    pr = PinocchioRAOFTC(model, plant, spec, ref)
    say(f"  {robot}: reference (ours, dt = 1e-5; cached) ...")
    t_ref, q_ref = _reference_run(robot, plant, spec, ref, dist, x0, T)
    out = {"robot": robot, "n": plant.n, "states": 4 * plant.n + 2 * plant.n + plant.rigid.n_par + 3}
    # the two implementations agree: the right-hand sides at the start and at a perturbed state
    from flexjoint._jit import py
    from flexjoint._layout import work_layout
    from flexjoint.simulation.engine import closed_loop_rhs, initial_controller_state
    pp, lp, rp = plant.kernel(), spec.kernel(plant), ref.kernel()
    X = np.concatenate([x0, initial_controller_state(pp, lp, rp, x0)])
    out["x0_diff"] = float(np.max(np.abs(X - pr.initial_state(x0))))
    rel = 0.0
    for d in (0.0, 0.01):
        Xr = X + d * np.random.default_rng(1).normal(size=X.size)
        dx, w = np.zeros_like(X), np.zeros(py(work_layout)(*map(int, pp[:4])).size)
        closed_loop_rhs(0.3, Xr, 0, pp, lp, rp, np.zeros((1, plant.n)), np.zeros(3 * plant.n), dx, 0,
                        np.zeros(40 * plant.n), 0, w, py(work_layout)(*map(int, pp[:4])))
        rel = max(rel, float(np.max(np.abs(dx - pr.rhs(0.3, Xr)) / (1 + np.abs(dx)))))
    out["rhs_rel_diff"] = rel
    say(f"  {robot}: Pinocchio + solve_ivp RK45 ...")
    wb, (tb, Xb) = _timed(lambda: pr.solve(T=T, x_plant0=x0), slow_repeat, warm=False)
    out.update(pin_wall=wb, pin_err=_max_err(tb, Xb[:, :plant.n], t_ref, q_ref), pin_nfev=pr.calls // 1,
               pin_steps=len(tb) - 1, pin_rhs_us=wb / max(pr.calls, 1) * 1e6)
    if dop853:
        say(f"  {robot}: Pinocchio + solve_ivp DOP853, rtol = atol = 1e-10 (cached) ...")
        out["pin_dop853_vs_ref"] = _dop853_agreement(robot, pr, x0, T, t_ref, q_ref)
    say(f"  {robot}: ours ...")
    errs = {}
    for dt in dts:
        r = simulate(plant, spec, ref, dist, T=T, dt=dt, x0=x0)
        errs[dt] = _max_err(r.t, r.q, t_ref, q_ref)
    ok = [dt for dt in dts if errs[dt] <= out["pin_err"]]
    dt = max(ok) if ok else min(dts)
    wa, ra = _timed(lambda: simulate(plant, spec, ref, dist, T=T, dt=dt, x0=x0), repeat)
    wr, _ = _timed(lambda: simulate(plant, spec, ref, dist, T=T, dt=dt, x0=x0, record_every=10), repeat)
    wauto, rauto = _timed(lambda: simulate(plant, spec, ref, dist, T=T, x0=x0), repeat)
    out.update(dt=dt, errs=errs, ours_wall=wa, ours_err=errs[dt], ours_wall_rec10=wr, auto_dt=float(rauto.t[1]),
               auto_wall=wauto, auto_err=_max_err(rauto.t, rauto.q, t_ref, q_ref),
               final_track=float(np.max(np.abs(ra.q[-1] - ref(ra.t[-1])[0]))))
    return out


def _dop853_agreement(robot, pr, x0, T, t_ref, q_ref):
    """max |q_pin - q_ref|: the Pinocchio loop under DOP853, rtol = atol = 1e-10, against our reference run:
    the two implementations' trajectories agree to this (cached in benchmarks/.cache)."""
    import hashlib
    key = hashlib.sha1(repr((robot, x0.tolist(), T, t_ref.size, float(q_ref[-1, 0]))).encode()).hexdigest()
    path = CACHE / f"ndof_{robot}_dop853.npz"
    if path.exists():
        d = np.load(path)
        if str(d["key"]) == key:
            return float(d["err"])
    t, X = pr.solve(T=T, method="DOP853", rtol=1e-10, atol=1e-10, x_plant0=x0)
    err = _max_err(t, X[:, :pr.n], t_ref, q_ref)
    CACHE.mkdir(exist_ok=True)
    np.savez(path, err=err, key=key)
    return err


def batch_rate(robot="panda", runs=16, T=1.0, dt=2e-4, repeat=3, seed=0):
    """run_batch of ``runs`` members of ``robot``'s loop (K within +-20 %, K_s in [15, 25], Lambda in [15, 25]),
    T s each at dt: (median wall s of the whole call, of its compiled part, diverged)."""
    from dataclasses import replace
    from flexjoint.simulation.batch import BatchRun, run_batch
    model, plant, spec, ref, dist, x0 = robot_scenario(robot)
    rng = np.random.default_rng(seed)
    members = []
    for _ in range(runs):
        p = plant.with_stiffness(np.asarray(plant.K) * rng.uniform(0.8, 1.2))
        sp = replace(spec, Ks=float(rng.uniform(15, 25)), Lambda=float(rng.uniform(15, 25)))
        members.append(BatchRun(p, sp, ref, dist, x0=p.rest_state(x0[:plant.n])))
    run_batch(members[:2], T=0.01, dt=dt)            # compile / load
    whole, inner = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        res = run_batch(members, T=T, dt=dt)
        whole.append(time.perf_counter() - t)
        inner.append(res.wall_s)
    return statistics.median(whole), statistics.median(inner), int(res.table["diverged"].sum())


COLD_SNIPPET = (
    "import time\n"
    "t0 = time.perf_counter()\n"
    "import numpy as np\n"
    "from flexjoint import RAOFTC, FlexibleJointPlant, simulate\n"
    "from flexjoint.models.robots import ROBOTS\n"
    "from flexjoint.simulation.disturbance import Disturbance\n"
    "from flexjoint.simulation.reference import SumOfSines\n"
    "from flexjoint.simulation.engine import initial_controller_state\n"
    "t1 = time.perf_counter()\n"
    "arm = ROBOTS[{robot!r}]()\n"
    "n = arm.n\n"
    "q0 = {q0!r}\n"
    "plant = FlexibleJointPlant(arm.rigid_model({J!r}), K={K!r})\n"
    "ref = SumOfSines([[0.2]] * n, [[1.0]] * n, [[0.0]] * n, q0)\n"
    "x0 = plant.rest_state(q0)\n"
    "t2 = time.perf_counter()\n"
    "spec = RAOFTC.section6(Ks={Ks!r})\n"
    "initial_controller_state(plant.kernel(), spec.kernel(plant), ref.kernel(), x0)\n"
    "t3 = time.perf_counter()\n"
    "r = simulate(plant, spec, ref, Disturbance(n=n), T=0.1, dt=1e-4, x0=x0)\n"
    "assert np.all(np.isfinite(r.q))\n"
    "print('PHASES', t1 - t0, t2 - t1, t3 - t2, time.perf_counter() - t3)\n")
#: the phases COLD_SNIPPET prints (s)
COLD_PHASES = ("imports", "URDF and rest state (rigid-body kernels)", "controller reset (the law, for Python)",
               "simulate (the RK4 loop, plant and law inlined)")


def cold_start_s(robot="panda", cold=True, after_paper=False):
    """(wall s, phases) of a fresh ``python -c`` that loads ``robot`` and runs 0.1 s of RA-OFTC (simulate,
    dt = 1e-4), with an empty NUMBA_CACHE_DIR (a temporary folder) when ``cold``; phases: COLD_PHASES (s, as
    the process measured them; the wall time adds the interpreter's start)."""
    import os
    import subprocess
    import sys
    import tempfile
    if robot == "panda":
        q0, J, K = PANDA_Q0, list(PANDA_J), list(PANDA_K)
    else:
        n = {"three-link": 3, "two-link": 2}[robot]
        q0, J, K = (0.0,) * n, [0.3] * n, [1e4] * n
    code = COLD_SNIPPET.format(robot=robot, q0=tuple(q0), J=J, K=K, Ks=PANDA_KS)
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ)
        if cold:
            env["NUMBA_CACHE_DIR"] = d
        paper = None
        if after_paper:                  # a new robot on an installed flexjoint: the cache holds the paper's run
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "flexjoint.cli.main", "paper", "--out", os.path.join(d, "paper")],
                           check=True, env=env, capture_output=True, text=True)
            paper = time.perf_counter() - t          # a cold `flexjoint paper` (the cache was empty): (e)'s figure
        t = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("PHASES")][-1]
    phases = tuple(float(v) for v in line.split()[1:])
    return (wall, phases, paper) if after_paper else (wall, phases)


#: a cold `flexjoint paper` on the machine where the 15-s target for a new robot was set (docs/performance.md of
#: 2026-12-15: 9.7 s); on another machine the target scales with the paper's cold start measured there
PAPER_COLD_AT_TARGET_S = 9.7
NEW_ROBOT_TARGET_S = 15.0


def ndof_report(quick=True, repeat=3, say=print, robot="panda"):
    """Every n-DOF figure of docs/performance.md, measured in this process (cold starts in subprocesses);
    returns (markdown lines, figures)."""
    import os
    import pinocchio as pin
    model, plant, spec, ref, dist, x0 = robot_scenario(robot)
    slow = 1 if quick else repeat
    say(f"(g) {robot}: one closed-loop right-hand side, ours and Pinocchio's calls ...")
    from flexjoint import _jit
    pp = plant.kernel()
    dims = (int(pp[0]), int(pp[1]), int(pp[2]), int(pp[3]))
    _jit.specialise(*dims, on=False)
    generic_rhs = closed_loop_rhs_ns(plant, spec, ref, x0, repeat=max(repeat, 5))   # n read at run time
    generic_step = rk4_step_ns(plant, spec, ref, dist, x0, repeat=max(repeat, 3))
    say(f"(g) {robot}: the same with n literal (the robot's own compilation, on request) ...")
    _jit.specialise(*dims)
    ours_rhs = closed_loop_rhs_ns(plant, spec, ref, x0, repeat=max(repeat, 5))
    step = rk4_step_ns(plant, spec, ref, dist, x0, repeat=max(repeat, 3))
    _jit.specialise(*dims, on=None)
    pin_ns = pinocchio_rhs_work_ns(model, repeat=max(repeat, 5))
    five = [pin_ns[k][1] for k in ("aba (plant)", "crba", "computeCoriolisMatrix", "computeGeneralizedGravity",
                                   "computeJointTorqueRegressor")]
    pin_py = pin_ns["the five, one after the other"][1]
    ovh = pin_ns["(overhead: pin.integrate(model, q, v))"][1]
    pin_cpp = pin_py - 5 * ovh
    pin_cpp_min = pin_ns["the five, one after the other"][0] - 5 * pin_ns["(overhead: pin.integrate(model, q, v))"][0]
    say(f"(h) {robot}: the 3-s closed loop, ours and Pinocchio + solve_ivp ...")
    loop = closed_loop_vs_pinocchio(robot, repeat=repeat, slow_repeat=slow, say=say)
    say(f"(i) {robot}: batches ...")
    nb = 16
    bw, bi, bd = batch_rate(robot, runs=nb, T=1.0, dt=loop["dt"], repeat=repeat)
    bw5, bi5, bd5 = batch_rate(robot, runs=nb, T=1.0, dt=5e-4, repeat=repeat)
    say("(j) cold starts (fresh processes, empty numba cache) ...")
    nc = 1 if quick else min(repeat, 3)
    cold, phases = {}, {}
    for r in (robot, "three-link"):
        runs = sorted((cold_start_s(r) for _ in range(nc)), key=lambda x: x[0])
        cold[r], phases[r] = runs[len(runs) // 2]
    warm = statistics.median([cold_start_s(robot, cold=False)[0] for _ in range(3)])
    after, paper_cold = {}, []
    for r in (robot, "three-link"):
        wall, _, pw = cold_start_s(r, after_paper=True)
        after[r] = wall
        paper_cold.append(pw)
    paper_cold = statistics.median(paper_cold)
    target = NEW_ROBOT_TARGET_S * paper_cold / PAPER_COLD_AT_TARGET_S

    ratio_rhs = ours_rhs[1] / pin_cpp
    speed = loop["pin_wall"] / loop["ours_wall"]
    L = []
    L.append("## n-DOF robots (URDF)\n")
    L.append(f"The 7-DOF Franka Panda (example-robot-data, fingers locked; {loop['n']} joints, full 10 n = "
             f"{plant.rigid.n_par} inertial parameters adapted, {loop['states']} states), J = {list(PANDA_J)} kg m^2, "
             f"K = {list(PANDA_K)} Nm/rad (assumed), RA-OFTC (implementable) with K_s = {spec.Ks:g} (the paper's 80 "
             f"diverges at t = 0.04 s on this arm), reference q0 + 0.2 sin t rad from rest at q0 = {list(PANDA_Q0)}, "
             "no disturbance.  Pinocchio " + pin.__version__ + ", in the same process.  Machine: "
             f"{os.cpu_count()} cores shared with other users: the figures are noisy, about +-20 %.  Medians "
             "unless said.  Reproduce: `python benchmarks/ndof.py --report` (or `python benchmarks/run.py --quick`).\n")
    L.append("| figure | what it measures | measured |")
    L.append("|---|---|---|")
    L.append(f"| (g) ours, one right-hand side, n literal | the compiled closed-loop right-hand side (plant + RA-OFTC "
             "law + reference: `closed_loop_kernel`, robot and law compiled in for n = 7: `flexjoint compile "
             "--literal-n`, or flexjoint._jit.specialise), in a compiled loop at a moving state, as run.py times the "
             f"two-link arm's | {ours_rhs[1] / 1e3:.2f} us (min {ours_rhs[0] / 1e3:.2f}) |")
    L.append(f"| (g) ours, one right-hand side, n at run time | the same in the engines every n-DOF robot shares (the "
             f"default: no compilation for a new robot) | {generic_rhs[1] / 1e3:.2f} us (min "
             f"{generic_rhs[0] / 1e3:.2f}) |")
    L.append(f"| (g) ours, one RK4 step | `rk4_core`, 4 right-hand sides and the update of {loop['states']} states, "
             f"nothing recorded: n literal / n at run time | {step[1] / 1e3:.1f} us / {generic_step[1] / 1e3:.1f} us |")
    for k, v in zip(("aba (plant)", "crba", "computeCoriolisMatrix", "computeGeneralizedGravity",
                     "computeJointTorqueRegressor"), five):
        L.append(f"| (g) Pinocchio `pin.{k.split()[0]}` | one call from Python | {v / 1e3:.2f} us |")
    L.append(f"| (g) Pinocchio, the five from Python | aba (plant); crba, computeCoriolisMatrix, "
             "computeGeneralizedGravity, computeJointTorqueRegressor (the law), one after the other | "
             f"{pin_py / 1e3:.2f} us |")
    L.append(f"| (g) Pinocchio, the five in C++ (estimate) | the above less 5 times the binding's overhead per call, "
             f"measured on `pin.integrate(model, q, v)` ({ovh:.0f} ns; `pin.neutral`: "
             f"{pin_ns['(overhead: pin.neutral(model))'][1]:.0f} ns) | {pin_cpp / 1e3:.2f} us |")
    L.append(f"| (h) Pinocchio + solve_ivp | the same loop as a Python right-hand side (pin.aba for the plant; "
             "crba, computeCoriolisMatrix, computeGeneralizedGravity on a model holding P_hat and 3 "
             "computeJointTorqueRegressor calls for the law; benchmarks/ndof.py `PinocchioRAOFTC`), RK45, rtol 1e-6, "
             f"atol 1e-8, 3 s | {loop['pin_wall']:.2f} s, max error {loop['pin_err']:.1e} rad "
             f"({loop['pin_steps']} steps, {loop['pin_nfev']} right-hand sides at {loop['pin_rhs_us']:.0f} us) |")
    L.append(f"| (h) ours, equal accuracy | `simulate`, RK4 at dt = {loop['dt']:g} (the largest of "
             f"{', '.join(f'{d:g}' for d in sorted(loop['errs'], reverse=True))} whose error is <= RK45's), 3 s, "
             f"every step recorded | {loop['ours_wall']:.3f} s, max error {loop['ours_err']:.1e} rad "
             f"({loop['ours_wall_rec10']:.3f} s recording every 10th step) |")
    L.append(f"| (h) ours, automatic dt | `simulate` without dt (dt = {loop['auto_dt']:.3g}, accuracy target 1e-6) | "
             f"{loop['auto_wall']:.3f} s, max error {loop['auto_err']:.1e} rad |")
    L.append(f"| (i) batch, {nb} runs of 1 s | the whole `run_batch` call (8-lane SIMD engine, both cores), "
             f"K +-20 %, K_s and Lambda in [15, 25], at dt = {loop['dt']:g} / 5e-4 | {nb / bw:.1f} / {nb / bw5:.1f} "
             f"runs/s, i.e. {bw / nb:.3f} / {bw5 / nb:.3f} s of wall time per simulated second "
             f"(compiled part: {nb / bi:.1f} / {nb / bi5:.1f} runs/s; diverged {bd} / {bd5}) |")
    L.append(f"| (j) cold start, Panda | a fresh `python -c` with an empty NUMBA_CACHE_DIR: import, load the URDF, "
             f"0.1 s of RA-OFTC (`simulate`, dt = 1e-4){'' if nc == 1 else f', median of {nc}'} | {cold[robot]:.1f} s "
             f"(warm cache: {warm:.1f} s) |")
    L.append(f"| (j) cold start, 3-link arm | the same for the packaged 3-link planar arm | {cold['three-link']:.1f} s |")
    L.append(f"| (j) new robot, flexjoint installed | the same, the numba cache holding what `flexjoint paper` "
             f"compiled (the robot-independent kernels): Panda / 3-link | {after[robot]:.1f} s / "
             f"{after['three-link']:.1f} s |")
    L.append("")
    L.append(f"Accuracy: max |q - q_ref| over the run's own output times against ours at dt = 1e-5 (cubic spline; "
             "RK4's own error there is about 1e-14 rad).  The two implementations agree: their right-hand sides "
             f"differ by {loop['rhs_rel_diff']:.0e} (relative) at the start and at a perturbed state, the initial "
             f"states by {loop['x0_diff']:.0e}, and the Pinocchio loop under DOP853 (rtol = atol = 1e-10) stays within "
             f"{loop.get('pin_dop853_vs_ref', float('nan')):.1e} rad of the reference.  Ours tracks: final "
             f"|q - q_d| = {loop['final_track']:.1e} rad.\n")
    L.append("### Targets (n-DOF)\n")
    L.append("| target | measured | met |")
    L.append("|---|---|---|")
    L.append(f"| (g) our right-hand side within 2 x Pinocchio's own calls for the same work | "
             f"{ours_rhs[1] / 1e3:.2f} us against {pin_cpp / 1e3:.2f} us (C++ estimate) and {pin_py / 1e3:.2f} us "
             f"(from Python): {ratio_rhs:.2f} x and {ours_rhs[1] / pin_py:.2f} x, i.e. ours is "
             f"{1 / ratio_rhs:.2f} x / {pin_py / ours_rhs[1]:.2f} x faster (on the minima, the uncontended estimate: "
             f"{ours_rhs[0] / 1e3:.2f} us against {pin_cpp_min / 1e3:.2f} us in C++, {pin_cpp_min / ours_rhs[0]:.2f} x "
             f"faster); with n at run time {generic_rhs[1] / 1e3:.2f} us, {pin_cpp / generic_rhs[1]:.2f} x / "
             f"{pin_py / generic_rhs[1]:.2f} x faster | {'yes' if ratio_rhs <= 2 else 'no'} "
             f"({'yes' if generic_rhs[1] / pin_cpp <= 2 else 'no'} with n at run time) |")
    L.append(f"| (h) the 3-s loop >= 5 x faster than Pinocchio + solve_ivp RK45 (rtol 1e-6) at equal accuracy | "
             f"{speed:.1f} x (error {loop['ours_err']:.1e} against {loop['pin_err']:.1e} rad) | "
             f"{'yes' if speed >= 5 and loop['ours_err'] <= loop['pin_err'] else 'no'} |")
    L.append(f"| (i) batch runs per second, 7-DOF | {nb / bw:.1f} runs/s of 1 s at dt = {loop['dt']:g}, "
             f"{nb / bw5:.1f} at dt = 5e-4 | (no number set) |")
    def met(v):
        return f"{'yes' if v < NEW_ROBOT_TARGET_S else 'no'} ({'yes' if v < target else 'no'} scaled)"
    L.append(f"| (j) cold start for a new robot < 15 s, empty cache (scaled to this machine: {target:.1f} s, see "
             f"below) | Panda {cold[robot]:.1f} s, 3-link {cold['three-link']:.1f} s | {met(cold[robot])} / "
             f"{met(cold['three-link'])} |")
    L.append(f"| (j) cold start for a new robot < 15 s, flexjoint installed (scaled: {target:.1f} s) | Panda "
             f"{after[robot]:.1f} s, 3-link {after['three-link']:.1f} s | {met(after[robot])} / "
             f"{met(after['three-link'])} |")
    L.append("")
    L.append(f"The 15-s target was set on a machine where a cold `flexjoint paper` took {PAPER_COLD_AT_TARGET_S} s; "
             f"here it took {paper_cold:.1f} s (median of the two cold runs above), so the target scales to "
             f"15 x {paper_cold:.1f} / {PAPER_COLD_AT_TARGET_S} = {target:.1f} s.  (Both are numba's compilation, so both "
             "scale with the machine's single-core speed; the paper's also runs a helper on a second core.)")
    L.append("")
    pin_step_ms = 3.0 / max(loop["pin_steps"], 1) * 1e3
    L.append("Where the time goes (n-DOF):\n")
    L.append(f"- **(g)** Ours does more than the five Pinocchio calls: the law evaluates M_hat, C_hat q_r' and "
             "C_hat q' (two recursions, no matrix), G_hat and the two-velocity regressor Y(q, q', q_r', alpha) (which "
             "takes three Pinocchio regressor calls), two Cholesky solves for h0 and the filters; the plant M, C q', "
             "G and a Cholesky solve.  It is faster all the same because n = 7 and the law are compiled in "
             "(constant trip counts, no dispatch, no allocation) and one trig block serves plant and law.  "
             f"An RK4 step is {step[1] / 1e3:.1f} us: 4 right-hand sides and the update.")
    L.append(f"- **(h)** RK45 at rtol 1e-6 is held by stability, not accuracy: {loop['pin_steps']} steps "
             f"(mean {pin_step_ms:.3f} ms) and an error of {loop['pin_err']:.0e} rad, far below what rtol asks.  Our "
             f"RK4 must match that error, so it runs at dt = {loop['dt']:g}, "
             f"{int(round(3.0 / loop['dt']))} steps, more steps than RK45 takes, with 4 right-hand sides "
             f"each against RK45's 6.  The Python right-hand side costs {loop['pin_rhs_us']:.0f} us: the five "
             f"calls' {pin_py / 1e3:.1f} us, 2 more regressor calls, the 7 Inertia objects of P_hat and numpy's small-array glue.  At "
             f"the automatic dt (accuracy 1e-6 rad, error {loop['auto_err']:.0e}) the loop takes "
             f"{loop['auto_wall']:.3f} s ({loop['pin_wall'] / loop['auto_wall']:.0f} x).")
    run_steps = nb * int(round(1.0 / loop["dt"]))
    L.append(f"- **(i)** Per member and step, the batch costs {bi / run_steps * 2e6:.0f} us of core time (2 cores, "
             f"compiled part, dt = {loop['dt']:g}) against {step[1] / 1e3:.0f} us for a scalar RK4 step: for the 7-DOF "
             "the 8-lane engine is slower per member than scalar runs would be, unlike the two-link loop's (why is "
             "not investigated here); no runs-per-second target was set.")
    ph = phases[robot]
    L.append(f"- **(j)** The cold start is compilation.  In the Panda's process: imports {ph[0]:.1f} s, URDF, base "
             f"parameters and rest state {ph[1]:.1f} s (the rigid-body kernels, compiled with the engines' own "
             f"signatures, so the run reuses them), the controller's reset {ph[2]:.1f} s (the law kernel, with the "
             f"n-DOF kernels it calls that the helper has not compiled yet), `simulate` {ph[3]:.1f} s (the RK4 loop "
             "with the closed loop and the plant inlined, specialised for this robot's kind and dimensions).  The warm "
             "process loads all of it from the cache.  "
             + f"A new robot on an installed flexjoint (the cache already holding the robot-independent kernels "
               f"that `flexjoint paper` compiled) takes {after[robot]:.1f} s (Panda) and {after['three-link']:.1f} s "
               "(3-link).  "
             + ("The scaled target is met with an empty cache too.  " if max(cold.values()) < target else
                f"With an empty cache the scaled target is missed by {max(cold.values()) / target:.2f} x.  ")
             + "The time is numba's per-function work (typing and lowering, 0.1-0.3 s for each small function) "
               "and LLVM's, which numba pays at every level of compiled functions: each compiled function "
               "generates machine code for everything it calls (flexjoint/_jit.py), so the closed loop is compiled "
               "only twice, as the law and inside the RK4 loop (docs/performance-notes.md, 'Cold start').  Each new "
               "robot size compiles the engine afresh, because the engines take the dimensions as constants (what "
               "makes the right-hand side fast); the n-DOF kernels themselves take n at run time and are compiled "
               "once for every robot, by a helper process on the second core when a URDF robot is loaded on a cold "
               "cache.")
    L.append("")
    figs = dict(ours_rhs=ours_rhs, step=step, generic_rhs=generic_rhs, generic_step=generic_step, pin=pin_ns, pin_py=pin_py, pin_cpp=pin_cpp, pin_cpp_min=pin_cpp_min, loop=loop,
                batch=(bw, bi, bd, bw5, bi5, bd5), cold=cold, phases=phases, warm=warm, after=after,
                paper_cold=paper_cold, target=target)
    return L, figs


def main(argv=None):
    from flexjoint.models.robots import ROBOTS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="panda", choices=sorted(ROBOTS))
    ap.add_argument("--repeat", type=int, default=None, help="loops per figure (kernel table 15, report 3)")
    ap.add_argument("--K", type=int, default=50_000)
    ap.add_argument("--report", action="store_true", help="the n-DOF figures of docs/performance.md (Panda)")
    ap.add_argument("--full", action="store_true", help="with --report: repeat the slow runs too")
    a = ap.parse_args(argv)
    if a.report:
        import sys
        lines, _ = ndof_report(quick=not a.full, repeat=a.repeat or 3,
                               say=lambda m: print(m, file=sys.stderr, flush=True))
        print("\n".join(lines))
        return
    kernel_table(a.robot, a.repeat or 15, a.K)


def kernel_table(robot="panda", repeat=15, K=50_000):
    """Print the kernel-level table: ours (compiled loop) against Pinocchio's calls from Python."""
    import pinocchio as pin
    from flexjoint.models.robots import PANDA_FINGERS, THREE_LINK_URDF, TWO_LINK_URDF, panda_urdf
    from flexjoint.models.urdf import ArmModel, pinocchio_model
    a = argparse.Namespace(robot=robot, repeat=repeat, K=K)
    path, locked = {"panda": (lambda: (panda_urdf(), PANDA_FINGERS)), "two-link": (lambda: (TWO_LINK_URDF, ())),
                    "three-link": (lambda: (THREE_LINK_URDF, ()))}[a.robot]()
    model = pinocchio_model(path, locked)
    data = model.createData()
    arm = ArmModel.from_pinocchio(model, a.robot)
    n = arm.n
    rng = np.random.default_rng(0)
    q, qd, beta, alpha = (rng.uniform(-1, 1, n) for _ in range(4))
    P, mc = arm.P, arm.mc()
    tr = np.zeros(ndof_trig_size(n))
    wk = np.zeros(ndof_work_size(n))
    out = np.zeros(n * n + n + 10 * n * n)
    print(f"{a.robot}: n = {n}; {platform.processor() or platform.machine()}, numba literal n; "
          f"Pinocchio {pin.__version__} from Python")
    print(f"{'ours (compiled loop)':38s} {'min ns':>9s} {'median':>9s}")
    ours = {}
    for what, label in OURS.items():
        args = (n, what, 10, P, mc, q, qd, beta, alpha, tr, out, wk)
        t = time.perf_counter()
        call_literal(_loop, args, (0, 1))                       # compile (or load) and warm up
        tc = time.perf_counter() - t

        def run(K, what=what):
            call_literal(_loop, (n, what, K, P, mc, q, qd, beta, alpha, tr, out, wk), (0, 1))
        ours[what] = _median_ns(run, a.K, a.repeat)
        print(f"{label:38s} {ours[what][0]:9.1f} {ours[what][1]:9.1f}   (first call {tc:.2f} s)")

    def pin_loop(f):
        def run(K):
            for _ in range(K):
                f()
        return run

    pins = {
        "crba": lambda: pin.crba(model, data, q),
        "nonLinearEffects (C q' + G)": lambda: pin.nonLinearEffects(model, data, q, qd),
        "computeCoriolisMatrix": lambda: pin.computeCoriolisMatrix(model, data, q, qd),
        "computeCoriolisMatrix @ beta + G": lambda: (pin.computeCoriolisMatrix(model, data, q, qd) @ beta
                                                     + pin.computeGeneralizedGravity(model, data, q)),
        "computeGeneralizedGravity": lambda: pin.computeGeneralizedGravity(model, data, q),
        "rnea": lambda: pin.rnea(model, data, q, qd, alpha),
        "computeJointTorqueRegressor": lambda: pin.computeJointTorqueRegressor(model, data, q, qd, alpha),
        "crba + Coriolis + gravity + regressor": lambda: (pin.crba(model, data, q),
                                                          pin.computeCoriolisMatrix(model, data, q, qd),
                                                          pin.computeGeneralizedGravity(model, data, q),
                                                          pin.computeJointTorqueRegressor(model, data, q, qd,
                                                                                          alpha)),
        "(empty Python call: pin.neutral)": lambda: pin.neutral(model),
    }
    print(f"{'Pinocchio (Python loop)':38s} {'min ns':>9s} {'median':>9s}")
    for label, f in pins.items():
        f()
        ns = _median_ns(pin_loop(f), max(a.K // 20, 1000), a.repeat)
        print(f"{label:38s} {ns[0]:9.1f} {ns[1]:9.1f}")


if __name__ == "__main__":
    main()
