"""Spong's flexible-joint robot, eqs. (1)-(3) and (22).

    M(q) q'' + C(q, q') q' + G(q) + w = K (theta - q)      (1), (22)
    J theta'' + K (theta - q) = u                          (2)
    Z = K (theta - q)                                      (3)

The external disturbance torque tau_d acts on the links, w = -tau_d (docs/fidelity.md,
R2).  State x = (q, theta, q', theta'), 4n entries.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
import math

import numpy as np
from numba.extending import register_jitable

from .._jit import call_kernel, call_with_kind, literal_entry, njit, py
from .._layout import CODE_COULOMB, CODE_GIVEN, plant_layout, plant_layout_dims, work_layout
from .._linalg import solve_spd
from .._rk4 import rk4_stage_state, rk4_update
from .rigid import rigid_Cv, rigid_G, rigid_M, rigid_potential, rigid_trig, trig_size
from .two_link import RigidModel


#: a rest state whose springs are wound beyond this (rad) is refused: the engines' blow-up limit
REST_LIMIT = 1.0e6


@register_jitable
def plant_state_size(n: int) -> int:
    """Entries of the plant state x = (q, theta, q', theta'): the plant owns this number (4 n)."""
    return 4 * n


@dataclass(frozen=True)
class FlexibleJointPlant:
    """A rigid link model plus motor inertias J and joint stiffnesses K (both diagonal).

    ``K`` is the diagonal of the stiffness matrix (eq. (4): K = k K~ with K~ = I
    when all entries are equal).
    """

    rigid: RigidModel
    K: tuple[float, ...]
    J: tuple[float, ...] | None = None
    name: str = field(default="flexible-joint robot")
    damping: float | tuple = 0.0          # joint damping D: spring torque K (theta - q) + D (theta' - q')
    motor_viscous: float | tuple = 0.0    # motor friction b_v theta' ...
    motor_coulomb: float | tuple = 0.0    # ... + F_c tanh(theta' / v_c)  (smooth Coulomb)
    coulomb_velocity: float | tuple = 0.01

    def __post_init__(self):
        n = self.rigid.n
        J = self.rigid.J if self.J is None else self.J
        for label, attr, vals in (("plant.stiffness", "K", self.K), ("plant.J", "J", J)):
            arr = np.atleast_1d(np.asarray(vals, dtype=float))
            if arr.size == 1:
                arr = np.full(n, arr[0])
            if arr.shape != (n,):
                raise ValueError(f"{label}: needs 1 or {n} entries (one per joint), got {arr.size}")
            if not np.all(np.isfinite(arr) & (arr > 0)):
                raise ValueError(f"{label}: must be positive and finite, got {arr.tolist()}")
            object.__setattr__(self, attr, tuple(float(v) for v in arr))
        for label, attr, positive in (("plant.damping", "damping", False), ("plant.motor_viscous", "motor_viscous", False),
                                      ("plant.motor_coulomb", "motor_coulomb", False),
                                      ("plant.coulomb_velocity", "coulomb_velocity", True)):
            arr = np.atleast_1d(np.asarray(getattr(self, attr), dtype=float))
            if arr.size == 1:
                arr = np.full(n, arr[0])
            if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0) or (positive and np.any(arr <= 0)):
                raise ValueError(f"{label}: needs 1 or {n} finite entries {'> 0' if positive else '>= 0'}, "
                                 f"got {arr.tolist()}")
            object.__setattr__(self, attr, tuple(float(v) for v in arr))

    @property
    def n(self) -> int:
        return self.rigid.n

    @property
    def state_size(self) -> int:
        """Entries of the plant state (q, theta, q', theta')."""
        return plant_state_size(self.n)

    @property
    def mu(self) -> float:
        """Perturbation parameter mu = 1/k of eq. (8), k the smallest stiffness."""
        return 1.0 / min(self.K)

    def kernel(self) -> np.ndarray:
        """The packed parameters the kernels read: [kind, n, n_par, n_mc | P | mc | J | K]."""
        r = self.rigid
        return np.array([r.kind, r.n, r.n_par, len(r.mc), *r.P, *r.mc, *self.J, *self.K, *self.damping,
                         *self.motor_viscous, *self.motor_coulomb, *self.coulomb_velocity], dtype=float)

    def with_stiffness(self, k) -> "FlexibleJointPlant":
        from dataclasses import replace
        return replace(self, K=tuple(np.broadcast_to(np.asarray(k, float), (self.n,))))

    def rest_state(self, q0) -> np.ndarray:
        """State at rest held against gravity: theta = q + K^-1 G(q) (docs/fidelity.md, 'Plant and section-6 model').

        Joints too soft to hold the arm (a spring wound beyond REST_LIMIT rad, e.g. stiffness 1e-300) are
        refused with a ValueError naming plant.stiffness."""
        q0 = np.asarray(q0, float)
        G = self.rigid.G(q0)
        x = np.zeros(4 * self.n)
        x[: self.n] = q0
        wound = G / np.asarray(self.K)                                   # eq. (1) at rest: K (theta - q) = G
        if not np.all(np.abs(wound) < REST_LIMIT):
            i = int(np.argmax(np.where(np.isfinite(wound), np.abs(wound), np.inf)))
            raise ValueError(f"plant.stiffness: {self.K[i]:g} Nm/rad cannot hold the arm against gravity: at rest "
                             f"joint {i + 1}'s spring is wound by theta - q = G / K = {wound[i]:.3g} rad (beyond "
                             f"{REST_LIMIT:g} rad, the blow-up limit); raise plant.stiffness")
        x[self.n: 2 * self.n] = q0 + wound
        return x

    def rhs(self, x, u, tau_d=None) -> np.ndarray:
        """dx/dt for one state (Python convenience around :func:`plant_rhs`)."""
        n = self.n
        wl = py(work_layout)(self.rigid.kind, n, self.rigid.n_par, len(self.rigid.mc))
        w = np.zeros(wl.size)
        w[wl.u:wl.u + n] = u
        if tau_d is not None:
            w[wl.tau_d:wl.tau_d + n] = tau_d
        dx = np.zeros(4 * n)
        plant_rhs(self.kernel(), np.ascontiguousarray(x, dtype=float), dx, 0, w, wl)
        return dx

    def step(self, x, u, dt: float, tau_d=None) -> np.ndarray:
        """The state after ``dt`` s with u (and tau_d) held: one RK4 step of the plant alone.

        A stand-in robot for sampled-data loops (README); the closed-loop
        engine integrates plant and controller together instead.
        """
        n = self.n
        pp, w, kk, entry = self._stepper
        x = np.array(x, dtype=float)
        if x.shape != (4 * n,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x: needs {4 * n} finite entries (q, theta, q', theta'), got {x.tolist()}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a positive step in s, got {dt}")
        w[:] = 0.0
        w[self._wl.u:self._wl.u + n] = u
        if tau_d is not None:
            w[self._wl.tau_d:self._wl.tau_d + n] = tau_d
        entry(pp, x, float(dt), w, kk, *_dims(pp))
        return x

    @cached_property
    def _wl(self):
        return py(work_layout)(self.rigid.kind, self.n, self.rigid.n_par, len(self.rigid.mc))

    @cached_property
    def _stepper(self):
        """Packed plant, work arrays and the compiled RK4 step (made once per plant)."""
        pp = self.kernel()
        w = np.zeros(self._wl.size)
        kk = np.zeros(5 * 4 * self.n)
        args = (pp, np.zeros(4 * self.n), 1.0, w, kk, *_dims(pp))
        return pp, w, kk, literal_entry(plant_step_kernel, args, (5, 6, 7, 8))

    def energy(self, x) -> float:
        """Kinetic + spring + gravity energy (conserved when u = 0 and w = 0)."""
        return plant_energy(self.kernel(), x)


def compile_ndof_kernels() -> None:
    """Compile (into numba's cache) the kernels that every n-DOF robot's run needs before its own engine.

    Run in a helper process (flexjoint._jit.compile_in_background) when a URDF robot is loaded on a cold
    cache; the main process loads what is ready and compiles the rest itself, with the same result either
    way.  The n-DOF kernels take n at run time, so the packaged 3-link arm's compilation serves every robot.
    The order is that of the main process's needs, read from the end: the main process computes the base
    parameters (the regressor) and then calls G, M and C q' from Python (rest state, design rules), so the
    helper compiles the reference and the disturbance first, then C q', M and G for the kind that scenarios
    build (base parameters: the regressor is in the cache by then), then the plant's right-hand side, last
    the metrics kernels (metrics/kernels.py::compile_kernels), which a command reaches after its run."""
    from ..metrics.kernels import compile_kernels
    from ..simulation.disturbance import Disturbance, disturbance_eval
    from ..simulation.reference import SumOfSines, reference_eval
    from .robots import three_link_arm
    n = 3
    ref = SumOfSines([[0.1]] * n, [[1.0]] * n, [[0.0]] * n, [0.0] * n)
    w = np.zeros(64)
    reference_eval(ref.kernel(), 0.0, w, 0)
    _, levels, dp = Disturbance(n=n).kernel(1.0)
    disturbance_eval(levels, 0, dp, 0.0, w, 0)
    model = three_link_arm().rigid_model((0.1,) * n)         # kind NDOF_BASE, as a scenario builds it
    q = np.full(n, 0.1)
    model.Cv(q, q, q)
    model.M(q)
    model.G(q)
    plant = FlexibleJointPlant(model, K=1e4)
    x = np.zeros(plant.state_size)
    plant_rhs(plant.kernel(), x, np.zeros_like(x), 0, np.zeros(plant._wl.size), plant._wl)
    compile_kernels()


def plant_rhs(pp, x, dx, do, w, wl):
    """Right-hand side of eqs. (1)-(3) and (22) -> dx[do:do + 4n], from Python (see :func:`plant_kernel`)."""
    call_kernel(plant_kernel, pp, x, dx, do, w, 0, 1, 0, int(pp[0]), wl.n, wl.n_par, wl.n_mc)


@njit(nrt=False, ir_inline=True)   # one call site per engine: inlined (flexjoint/_jit.py)
def plant_kernel(pp, x, dx, do, w, l, S_, code_, kind_, n_, n_par_, n_mc_, trig_in_law=False):
    """Right-hand side of eqs. (1)-(3) with w = -tau_d (22); writes dx[do:do + 4n].

    q'' = M^-1 (Z + tau_d - C q' - G),  theta'' = J^-1 (u - Z - f),  Z = K (theta - q).
    Realism options (0 by default, so the printed model is unchanged): joint
    damping adds D (theta' - q') to Z; motor friction f = b_v theta' + F_c tanh(theta' / v_c).
    x = (q, theta, q', theta') at row 0; u and tau_d are read from the work space w.
    Compiled for the dimensions given (literal ints from the engine, or :func:`plant_rhs`).
    Lanes (flexjoint/_layout.py): entry k at l + k S_, ``do`` in rows; code_ as
    law_kernel's (its CODE_COULOMB bit says whether any F_c != 0).  ``trig_in_law``: the law's trig block
    (w at wl.tl) already holds cos, sin of this q (engine.closed_loop_kernel: the law measures q exactly), so
    it is read there instead of computed again (three sin/cos pairs fewer per right-hand side).
    """
    S = S_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    pl = plant_layout_dims(pp, n_, n_par_, n_mc_, S, l)
    n = pl.n
    db = l + do * S
    coulomb = (code_ & CODE_COULOMB) != 0 or (code_ & CODE_GIVEN) == 0
    tp = wl.tl if trig_in_law else wl.tp
    if not trig_in_law:
        rigid_trig(kind_, n, pp, pl.mc, x, l, w, tp, S)                                         # cos, sin of q
    rigid_M(kind_, n, pp, pl.P, pp, pl.mc, w, tp, w, wl.M, S)                                 # M(q)
    rigid_Cv(kind_, n, pp, pl.P, pp, pl.mc, w, tp, x, l + 2 * n * S, x, l + 2 * n * S, w, wl.pa, S)  # C(q, q') q'
    rigid_G(kind_, n, pp, pl.P, pp, pl.mc, w, tp, w, wl.pb, S)                     # G(q)
    for i in range(n):
        q_i = x[l + i * S]
        thd = x[l + (3 * n + i) * S]
        Z = pp[pl.K + i * S] * (x[l + (n + i) * S] - q_i)                         # eq. (3)
        Z += pp[pl.D + i * S] * (thd - x[l + (2 * n + i) * S])                    # joint damping (option)
        fric = pp[pl.bv + i * S] * thd                                            # motor friction (option)
        if coulomb and pp[pl.Fc + i * S] != 0.0:
            fric += pp[pl.Fc + i * S] * math.tanh(thd / pp[pl.vc + i * S])
        w[wl.pc + i * S] = Z + w[wl.tau_d + i * S] - w[wl.pa + i * S] - w[wl.pb + i * S]   # eq. (22), w = -tau_d
        dx[db + i * S] = x[l + (2 * n + i) * S]
        dx[db + (n + i) * S] = thd
        dx[db + (3 * n + i) * S] = (w[wl.u + i * S] - Z - fric) / pp[pl.J + i * S]          # eq. (2)
    solve_spd(n, w, wl.M, w, wl.pc, dx, db + 2 * n * S, w, wl.L, S)                      # eq. (1)


def _dims(pp):
    return int(pp[0]), int(pp[1]), int(pp[2]), int(pp[3])


@njit(nrt=False)
def plant_step_kernel(pp, x, h, w, kk, kind_, n_, n_par_, n_mc_):
    """x <- x after one classical RK4 step of h with u and tau_d (in w) held; kk: 5 x 4n scratch."""
    nx = 4 * n_
    z = int(0)
    xt = kk[4 * nx:]
    for st in range(4):
        rk4_stage_state(x, xt, kk, st, h, nx)
        plant_kernel(pp, xt, kk, st * nx, w, z, 1, 0, kind_, n_, n_par_, n_mc_)
    rk4_update(x, kk, h, nx, 0, math.inf)


def plant_energy(pp, x) -> float:
    """1/2 q'^T M q' + 1/2 theta'^T J theta' + 1/2 (theta-q)^T K (theta-q) + U(q)."""
    pl = plant_layout(pp)
    n = pl.n
    x = np.ascontiguousarray(x, dtype=float)
    M = np.zeros(n * n)
    tr = np.zeros(trig_size(pl.kind, n))
    call_with_kind(rigid_trig, pl.kind, n, pp, pl.mc, x, 0, tr, 0)
    call_with_kind(rigid_M, pl.kind, n, pp, pl.P, pp, pl.mc, tr, 0, M, 0)
    M = M.reshape(n, n)
    q, th, qd, thd = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:4 * n]
    J = pp[pl.J:pl.J + n]
    K = pp[pl.K:pl.K + n]
    U = call_with_kind(rigid_potential, pl.kind, n, pp, pl.P, pp, pl.mc, x, 0, tr, 0)
    return float(0.5 * qd @ M @ qd + 0.5 * np.sum(J * thd ** 2) + 0.5 * np.sum(K * (th - q) ** 2) + U)
