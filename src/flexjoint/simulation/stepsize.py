"""Automatic RK4 step size from the closed loop's eigenvalues.

1. Linearise the closed loop (plant + controller states) at the start by a
   central-difference Jacobian of the compiled right-hand side.
2. For each eigenvalue lambda (Re lambda < 0, |lambda| > 1e-9), the largest
   stable step is rho(arg lambda) / |lambda|, where rho(phi) is the radius of
   RK4's stability region |R(z)| <= 1, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24,
   along the ray of angle phi.  dt_stable is the smallest over all lambda.
3. Accuracy: RK4's error scales with (h |lambda_max|)^4.  We cap
   z = h |lambda_max| at z_acc(rtol) = 0.5 (rtol / 1e-6)^(1/4), clipped to
   [0.02, 1].  Calibrated on the section-6 loop (docs/performance.md), with
   the error measured at the run's own output times against a run at
   dt = 1e-5: at K = 1e4, RA-OFTC (|lambda_max| = 1003 rad/s) errs by
   2.9e-9 rad at z = 0.2, 1.2e-7 at z = 0.5 and 2.0e-6 at z = 1.0; RAC by
   2.7e-8 at z = 0.4 and 3.2e-7 at z = 0.8; at K = 1e5, RA-OFTC by 8.5e-7
   at z = 1.7.
4. dt = min(safety * dt_stable, z_acc / |lambda_max|, dt_max).

The Jacobian at the start is a heuristic: the loop's eigenvalues move with the
state.  A user-set dt beyond dt_stable is refused (simulate), with the largest
stable dt in the message.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import py
from .._layout import work_layout
from ..controllers.registry import law_of
from .engine import initial_controller_state, rhs_evaluator


def rk4_amplification(z):
    """|R(z)| of classical RK4."""
    z = np.asarray(z, complex)
    return np.abs(1 + z * (1 + z / 2 * (1 + z / 3 * (1 + z / 4))))      # Horner form of the Taylor polynomial


def rk4_stability_radius(phi):
    """Radius of RK4's stability region along the rays z = r exp(i phi), pi/2 <= |phi| <= pi.

    The first exit from |R| <= 1 when walking out from the origin, found by a
    scan then bisection (2.785 on the negative real axis, 2.828 on the imaginary
    one).  Vectorised over ``phi``: a scalar gives a float, an array an array.
    """
    phi = np.asarray(phi, float)
    d = np.exp(1j * phi.reshape(-1, 1))
    rs = np.linspace(1e-6, 4.0, 801)
    outside = rk4_amplification(rs * d) > 1.0 + 1e-12            # (rays, radii)
    first = np.where(outside.any(axis=1), outside.argmax(axis=1), -1)
    hi = np.where(first >= 0, rs[np.maximum(first, 0)], 4.0)
    lo = np.where(first >= 0, rs[np.maximum(first - 1, 0)], 4.0)
    d = d[:, 0]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        out = rk4_amplification(mid * d) > 1.0 + 1e-12
        hi = np.where(out, mid, hi)
        lo = np.where(out, lo, mid)
    lo = np.where(first >= 0, lo, 4.0)
    return float(lo[0]) if phi.ndim == 0 else lo.reshape(phi.shape)


@dataclass(frozen=True)
class StepChoice:
    dt: float
    dt_stable: float
    dt_accuracy: float
    fastest: complex            # the eigenvalue that limits stability
    eigenvalues: np.ndarray


def closed_loop_jacobian(plant, controller, reference, disturbance=None, x0=None, t: float = 0.0, nominal=None):
    """Central-difference Jacobian of the closed loop at (t, x0); returns (J, x)."""
    from .disturbance import Disturbance
    n = plant.n
    pp, lp, rp = plant.kernel(), controller.kernel(nominal or plant), reference.kernel()
    dist = disturbance or Disturbance(n=n)
    _, levels, dp = dist.kernel(max(t, 1e-9) * 2 + 1.0)
    xp0 = plant.rest_state(np.zeros(n)) if x0 is None else np.asarray(x0, float)
    wl = py(work_layout)(int(pp[0]), n, int(lp[4]), int(lp[5]))
    w = np.zeros(wl.size)
    # the engine first: compiling it compiles the law's kernel that the reset calls (on a cold cache the other
    # order compiled the law twice over: 16.3 s against 11.7 s for RA-OFTC, docs/performance-notes.md)
    rhs = rhs_evaluator(pp, lp, rp, levels, dp, 0, w, wl, xp0.size + law_of(lp).state_size(n, int(lp[4])))
    x = np.concatenate([xp0, initial_controller_state(pp, lp, rp, xp0, t)])
    return central_jacobian(rhs, t, x), x


def central_jacobian(rhs, t: float, x) -> np.ndarray:
    """Central-difference Jacobian of the right-hand side ``rhs(t, x, dx)`` (engine.rhs_evaluator) at (t, x),
    with the step 1e-6 max(1, |x_j|) in column j."""
    nx = x.size
    J = np.zeros((nx, nx))
    f_p = np.zeros(nx)
    f_m = np.zeros(nx)
    xt = x.copy()
    for j in range(nx):
        h = 1e-6 * max(1.0, abs(x[j]))
        xt[:] = x
        xt[j] += h
        rhs(t, xt, f_p)
        xt[j] = x[j] - h
        rhs(t, xt, f_m)
        J[:, j] = (f_p - f_m) / (2 * h)
    return J


#: the smallest radius of RK4's stability region over the left half-plane's rays (at phi = 2.142 rad)
RK4_MIN_RADIUS = 2.6155


def dt_stable_or_none(plant, controller, reference, disturbance=None, *, dt: float, x0=None, nominal=None,
                      dt_max: float = 1e-2, safety: float = 0.5):
    """None when ``dt`` is within RK4's stability boundary of the closed loop at t = 0, else that boundary
    (choose_dt's dt_stable).  A cheap test first: every stable eigenvalue with dt |lambda| below the
    region's smallest radius is inside; only otherwise are the rays' radii computed."""
    J, _ = closed_loop_jacobian(plant, controller, reference, disturbance, x0, nominal=nominal)
    lam = np.linalg.eigvals(J)
    stable_dirs = lam[(lam.real < 0) & (np.abs(lam) > 1e-9)]
    if dt <= dt_max / safety and (stable_dirs.size == 0 or dt * np.max(np.abs(stable_dirs)) < RK4_MIN_RADIUS):
        return None
    dt_stab = dt_max / safety
    if stable_dirs.size:
        dt_stab = min(dt_stab, float(np.min(rk4_stability_radius(np.angle(stable_dirs)) / np.abs(stable_dirs))))
    return None if dt <= dt_stab else dt_stab


def choose_dt(plant, controller, reference, disturbance=None, *, T: float = 3.0, x0=None, safety: float = 0.5,
              rtol: float = 1e-6, dt_max: float = 1e-2, nominal=None) -> StepChoice:
    """The engine's automatic step (see the module docstring)."""
    J, _ = closed_loop_jacobian(plant, controller, reference, disturbance, x0, nominal=nominal)
    lam = np.linalg.eigvals(J)
    stable_dirs = lam[(lam.real < 0) & (np.abs(lam) > 1e-9)]
    dt_stab = dt_max / safety
    fastest = 0j
    if stable_dirs.size:
        h = rk4_stability_radius(np.angle(stable_dirs)) / np.abs(stable_dirs)   # every ray at once
        i = int(np.argmin(h))
        if h[i] < dt_stab:
            dt_stab, fastest = float(h[i]), complex(stable_dirs[i])
    dt_acc = dt_max
    if stable_dirs.size:
        z_acc = float(np.clip(0.5 * (rtol / 1e-6) ** 0.25, 0.02, 1.0))
        dt_acc = min(dt_max, z_acc / float(np.max(np.abs(stable_dirs))))
    dt = min(safety * dt_stab, dt_acc, dt_max)
    return StepChoice(dt=float(dt), dt_stable=float(dt_stab), dt_accuracy=float(dt_acc), fastest=fastest,
                      eigenvalues=lam)
