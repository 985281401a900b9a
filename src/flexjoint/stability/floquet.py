"""A numerical stability test that is not conservative: Floquet multipliers along the periodic steady state.

The section-6 reference is periodic (0.2 s).  We run the closed loop to its
steady state, freeze the adaptive estimates (P_hat, d_hat: infinite adaptation
gains, so their derivatives vanish), and linearise the period map
x(t0) -> x(t0 + period) of the remaining states (plant q, theta, q', theta' and
the filter states y1, y2) by forward differences (one period map per state).  Its eigenvalues are the
Floquet multipliers; the periodic orbit is locally exponentially stable when
all lie inside the unit circle.

For a reference that is not periodic, :func:`frozen_time_eigenvalues` gives
the eigenvalues of the Jacobian at instants along a run: a heuristic (a
time-varying system can be unstable with all frozen eigenvalues stable).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def monodromy(period_map, x_star, idx=None, eps: float = 1e-6, scheme: str = "central", f0=None,
              tick=None, workers: int = 1) -> np.ndarray:
    """Jacobian of ``period_map`` at ``x_star`` on the coordinates ``idx``, by central differences (2 maps per
    coordinate) or forward ones (``scheme = "forward"``: 1 map per coordinate, and ``f0`` = period_map(x_star)
    when it is known).  With eps = 1e-6 the two agree to about 1e-6 relative on the closed loops here (the
    paper scenario's largest multiplier: 0.0794782 forward, 0.0794781 central).  ``tick()``, when given, is
    called after each coordinate (a progress bar's update).  ``workers`` > 1 evaluates the columns in that many
    threads (``period_map`` must be thread-safe: the engine's RK4 loop releases the GIL); the matrix is the
    same, column for column."""
    x_star = np.asarray(x_star, float)
    idx = np.arange(x_star.size) if idx is None else np.asarray(idx)
    M = np.zeros((idx.size, idx.size))
    if scheme == "forward" and f0 is None:
        f0 = np.asarray(period_map(x_star))

    def column(j):
        h = eps * max(1.0, abs(x_star[j]))
        xp = x_star.copy()
        xp[j] += h
        if scheme == "forward":
            return (np.asarray(period_map(xp))[idx] - np.asarray(f0)[idx]) / h
        xm = x_star.copy()
        xm[j] -= h
        return (np.asarray(period_map(xp))[idx] - np.asarray(period_map(xm))[idx]) / (2 * h)

    if workers > 1:
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(workers) as ex:
            cols = ex.map(column, idx)
            for c, col in enumerate(cols):
                M[:, c] = col
                if tick is not None:
                    tick()
        return M
    for c, j in enumerate(idx):
        M[:, c] = column(j)
        if tick is not None:
            tick()
    return M


def floquet_multipliers(period_map, x_star, idx=None, eps: float = 1e-6, scheme: str = "central",
                        f0=None, tick=None, workers: int = 1) -> np.ndarray:
    """Eigenvalues of the monodromy matrix, largest modulus first."""
    mu = np.linalg.eigvals(monodromy(period_map, x_star, idx, eps, scheme, f0, tick, workers))
    return mu[np.argsort(-np.abs(mu))]


@dataclass(frozen=True)
class FloquetResult:
    multipliers: np.ndarray
    period: float
    x_star: np.ndarray
    orbit_residual: float     # |x(t0 + period) - x(t0)| on the analysed states: how periodic the orbit was
    diverged_at: float | None = None   # the loop diverged while settling (then no multipliers)

    @property
    def max_modulus(self) -> float:
        if self.diverged_at is not None:
            return float("inf")
        return float(np.max(np.abs(self.multipliers)))

    @property
    def stable(self) -> bool:
        return self.max_modulus < 1.0


def reference_period(reference) -> float | None:
    """The common period of a sum-of-sines reference (None if it is not periodic with one frequency)."""
    from ..simulation.reference import SumOfSines
    if not isinstance(reference, SumOfSines):
        return None
    w = np.atleast_2d(np.asarray(reference.omega, float))
    amp = np.atleast_2d(np.asarray(reference.amplitude, float))
    w = w[amp != 0]
    if w.size == 0 or np.any(w <= 0):
        return None
    w0 = w.min()
    ratios = w / w0
    if not np.allclose(ratios, np.round(ratios), rtol=0, atol=1e-9):
        return None
    return float(2 * np.pi / w0)


def closed_loop_floquet(plant, controller, reference, *, settle: float = 3.0, dt: float | None = 1e-4,
                        eps: float = 1e-6, x_star=None, x0=None, nominal=None, progress: bool = False,
                        workers: int | None = None) -> FloquetResult:
    """Floquet multipliers of the closed loop along the steady periodic response (no disturbance).

    ``x0``: the plant state the loop settles from (q, theta, q', theta'; a scenario's initial state, so that
    the test sees the orbit the run reaches), default simulate's (at rest, q = 0).  ``nominal``: the model the
    law is built from, as in simulate.  ``dt``: the RK4 step (None: the run's automatic one).
    ``x_star``: linearise about this full state (plant + controller) instead of
    settling first, e.g. the steady state of other gains, to examine a loop
    that would not settle.  ``progress``: a bar on stderr over the settling and the period maps, which
    on a 7-DOF arm at a small automatic step take minutes (the xArm7's 43 maps of 2 s at 1.4e-5 s: 6 min on
    one core).  ``workers``: threads for the period maps (default: the machine's cores; the result is the
    same for any number).
    """
    import os
    import sys

    from tqdm import tqdm
    from ..simulation.disturbance import Disturbance
    from ..simulation.simulate import simulate
    period = reference_period(reference)
    if period is None:
        raise ValueError("floquet: the reference is not periodic; use frozen_time_eigenvalues (a heuristic)")
    n = plant.n
    T_settle = max(1, round(settle / period)) * period
    quiet = Disturbance(n=n)
    from ..simulation.result import DivergenceError
    from ..controllers.design import resolve
    controller = resolve(controller, nominal or plant, x0=plant.rest_state(np.zeros(n)) if x0 is None else x0,
                         reference=reference, T=T_settle)
    if dt is None:                # one automatic step for every period map: central differences need one grid
        from ..simulation.stepsize import choose_dt
        dt = choose_dt(plant, controller, reference, quiet, T=T_settle, nominal=nominal,
                       x0=None if x0 is None else np.asarray(x0, float)[:plant.state_size]).dt
    from ..controllers.registry import law_of_spec
    law = law_of_spec(controller)
    if law.freeze is None:
        raise ValueError(f"controller: {law.title} registers no frozen form (its adaptation held constant), "
                         "which the Floquet test needs")
    rates = law.rates(controller.kernel(nominal or plant))
    npl = plant.state_size
    idx = np.r_[np.arange(npl), npl + np.flatnonzero(rates > 0)]     # the plant and the law's filter states
    maps = idx.size + 1
    steps = (0 if x_star is not None else T_settle) / dt + maps * period / dt
    bar = tqdm(total=maps + (x_star is None), unit="run", file=sys.stderr, disable=not progress,
               desc=f"Floquet test: {'' if x_star is not None else f'{T_settle:g} s to settle, then '}{maps} period "
                    f"maps of {period:g} s at dt = {dt:.3g} s ({steps:.3g} RK4 steps)")
    if x_star is None:
        try:
            r = simulate(plant, controller, reference, quiet, T=T_settle, dt=dt, record_every=10 ** 9, x0=x0,
                         nominal=nominal)
        except DivergenceError as exc:
            bar.close()
            return FloquetResult(np.array([]), period, np.array([]), float("nan"), diverged_at=exc.t)
        x_star = r.x[-1].copy()
        bar.update()
    x_star = np.asarray(x_star, float)
    frozen = law.freeze(controller)       # the adaptive estimates frozen: the periodic part of the state is idx

    def period_map(x):
        try:
            return simulate(plant, frozen, reference, quiet, T=period, dt=dt, x0=x, record_every=10 ** 9,
                            nominal=nominal).x[-1]
        except DivergenceError:
            return np.full(x.size, np.inf)

    f0 = period_map(x_star)
    bar.update()
    residual = float(np.max(np.abs(f0[idx] - x_star[idx])))
    if not np.isfinite(residual):
        bar.close()
        return FloquetResult(np.array([]), period, x_star, residual, diverged_at=period)
    try:
        mu = floquet_multipliers(period_map, x_star, idx, eps, "forward", f0, tick=bar.update,   # a map per state
                                 workers=(os.cpu_count() or 1) if workers is None else workers)
    finally:
        bar.close()
    return FloquetResult(mu, period, x_star, residual)


def frozen_time_eigenvalues(plant, controller, reference, disturbance=None, *, T: float = 3.0, dt=None,
                            times=None, x0=None, nominal=None) -> list[tuple[float, np.ndarray]]:
    """Eigenvalues of the closed-loop Jacobian at instants of a run from ``x0`` (a heuristic, not a proof)."""
    from .._jit import py
    from .._layout import work_layout
    from ..simulation.engine import rhs_evaluator
    from ..simulation.simulate import simulate
    from ..simulation.stepsize import central_jacobian
    from ..controllers.design import resolve
    controller = resolve(controller, nominal or plant, x0=plant.rest_state(np.zeros(plant.n)) if x0 is None else x0,
                         reference=reference, T=T)
    r = simulate(plant, controller, reference, disturbance, T=T, dt=dt, x0=x0, nominal=nominal)
    times = np.linspace(0.0, T, 7) if times is None else np.asarray(times, float)
    pp, lp, rp = plant.kernel(), controller.kernel(nominal or plant), reference.kernel()
    from ..simulation.disturbance import Disturbance
    _, levels, dp = (disturbance or Disturbance(n=plant.n)).kernel(T)
    wl = py(work_layout)(plant.rigid.kind, plant.n, int(lp[4]), int(lp[5]))
    w = np.zeros(wl.size)
    rhs = rhs_evaluator(pp, lp, rp, levels, dp, 0, w, wl, r.x.shape[1])
    out = []
    for t in times:
        k = int(np.argmin(np.abs(r.t - t)))
        J = central_jacobian(rhs, r.t[k], r.x[k].copy())
        out.append((float(r.t[k]), np.linalg.eigvals(J)))
    return out
