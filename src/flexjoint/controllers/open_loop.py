"""An open-loop torque u(t): a table or a callable in place of a control law, for simulate() and Controller.

    simulate(plant, OpenLoop((t, u), hold="linear"), reference, disturbance, T=1.0, dt=1e-4)
    simulate(plant, OpenLoop(lambda t: [5 * np.sin(t), 0.0]), reference, T=1.0, dt=1e-4)
    simulate(plant, OpenLoop((r.t, r.u), hold="zoh"), ..., sampled=Sampled(rate=1e4))   # a replay

It is a registered law (controllers/registry.py) that reads no measurement: its
state is one clock, d clock / dt = 1 (so that the compiled kernels, which are
handed no time, know it: the time since the run's start), and its kernel
looks the torque up in the table packed into its parameters:

- ``hold="linear"``: u interpolated linearly between the table's samples (held at
  the first and last beyond them);
- ``hold="zoh"``: u_j held over [t_j, t_j+1), as a sampled-data controller holds it.
  Only the sampled engine holds a torque over a whole step, so the continuous
  engine refuses it: run it with ``sampled=Sampled(rate)``;
- ``hold="mean"``: row j is the mean torque over [t_j, t_j+1), as ``SimResult.u_applied``
  records it.  Where a torque is held (the sampled engine, the Controller, the
  MuJoCo plant) it is held as with "zoh".  The continuous engine applies the
  smooth torque whose mean over every interval is the table's: u(t) = Z'(t), Z
  the cubic spline (not-a-knot) through the cumulative integral Z(t_j) =
  sum_(i<j) (t_(i+1) - t_i) u_i, read at the stages' times (the last row, with no
  interval after it, is not read).  It replays a continuous run to the order of
  its RK4 steps (tests/test_hostile_inputs.py);
- a callable t -> u (n torques, Nm): simulate() tabulates it at every time an
  RK4 stage reads it (each step's start and middle, and the run's end), so each
  stage applies u(t) of its own time (linear between those nodes, exact at them).

What is recorded: ``SimResult.u`` holds the torque of each recorded step's start,
u(t_k); with ``hold="zoh"`` in the sampled engine that is the torque held over
the step, i.e. exactly what was applied; ``SimResult.u_applied`` the mean torque
applied over each recorded interval (for ``hold="mean"``).  Replaying the torque recorded by a
sampled-data run (``sampled=Sampled(rate=1/dt)``) through this law and the same
sampled engine reproduces the run's q to rounding (tests/test_hostile_inputs.py:
< 1e-9 rad).  It is not listed among the controllers (``registry.names()``):
sweeps, ``flexjoint compare`` and scenarios do not offer it, and the batch
engine (run_batch) does not take it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba.extending import register_jitable

from .._jit import njit
from .._layout import work_layout
from .registry import Law, get, register

HOLDS = {"linear": 0, "zoh": 1, "mean": 1}     # "mean" is held as "zoh" wherever a torque is held
_HEAD = 8                          # (law id, full_state, kind, n, n_par, n_mc, hold, rows), then t, then u


@dataclass(frozen=True, eq=False)
class OpenLoop:
    """An open-loop torque: ``torque`` is a table (t, u) (times in s, increasing; u in Nm, one row per time,
    n columns) or a callable t -> n torques; ``hold`` 'linear', 'zoh' or 'mean' (the module docstring)."""

    torque: object = None
    hold: str = "linear"
    key = "open-loop"
    name = "open loop"
    full_state = 0

    def __post_init__(self):
        if self.hold not in HOLDS:
            raise ValueError(f"controller.hold: must be one of {', '.join(HOLDS)}, got {self.hold!r}")
        if self.torque is None or callable(self.torque):
            object.__setattr__(self, "_table", None)
            return
        try:
            t, u = self.torque
            t = np.asarray(t)
            u = np.asarray(u)
        except (TypeError, ValueError):
            raise ValueError("controller.torque: must be a table (t, u) or a callable t -> u, got "
                             f"{type(self.torque).__name__}") from None
        if t.dtype.kind not in "iuf" or u.dtype.kind not in "iuf":
            raise ValueError(f"controller.torque: t and u must be real numbers, got {t.dtype} and {u.dtype}")
        t = t.astype(float)
        u = u.astype(float)
        if u.ndim == 1:
            u = u[:, None]
        if t.ndim != 1 or t.size < 1 or u.ndim != 2 or u.shape[0] != t.size:
            raise ValueError(f"controller.torque: needs t of m times and u of m rows (one per time), got t "
                             f"{t.shape} and u {np.shape(self.torque[1])}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u))):
            raise ValueError("controller.torque: t and u must be finite")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0)) + 1
            raise ValueError(f"controller.torque: t must increase; t[{k}] = {t[k]:g} s is not after "
                             f"t[{k - 1}] = {t[k - 1]:g} s")
        object.__setattr__(self, "_table", (t, u))

    def at_times(self, times) -> "OpenLoop":
        """This torque as a table at ``times`` (a callable is called once per time; a table is kept)."""
        if self._table is not None:
            return self
        if self.torque is None:
            raise ValueError("controller.torque: OpenLoop needs a table (t, u) or a callable t -> u")
        times = np.asarray(times, float)
        rows = []
        for t in times:
            v = np.asarray(self.torque(float(t)))
            if v.dtype.kind not in "iuf" or v.ndim > 1 or not np.all(np.isfinite(v)):
                raise ValueError(f"controller.torque: u(t) at t = {t:g} s must be finite real torques in Nm, "
                                 f"got {v.tolist() if v.dtype.kind in 'iufc' else v!r}")
            rows.append(np.atleast_1d(v.astype(float)))
        widths = {r.size for r in rows}
        if len(widths) != 1:
            raise ValueError(f"controller.torque: u(t) must return the same number of torques at every t, got "
                             f"{sorted(widths)}")
        return OpenLoop((times, np.vstack(rows)), self.hold)

    def kernel(self, plant) -> np.ndarray:
        if self._table is None:
            raise ValueError("controller.torque: a callable u(t) is tabulated on simulate()'s time grid; "
                             "elsewhere (Controller, the MuJoCo plant) give a table: OpenLoop((t, u))")
        t, u = self._table
        r = plant.rigid
        if u.shape[1] != r.n:
            raise ValueError(f"controller.torque: u has {u.shape[1]} columns, the plant has {r.n} joints")
        return np.concatenate([[get(self.key).id, 0.0, r.kind, r.n, r.n_par, len(r.mc), HOLDS[self.hold],
                                t.size], t, u.ravel()])

    def settings(self):
        rows = None if self._table is None else int(self._table[0].size)
        return {"controller": self.name, "hold": self.hold,
                "torque": "callable" if rows is None else f"table of {rows} samples"}


def bind_to_run(spec: OpenLoop, times, sampled: bool) -> OpenLoop:
    """Registry hook (Law.on_grid): the spec for one run of simulate(), whose RK4 stages read u at ``times``."""
    if spec.hold == "zoh" and not sampled:
        raise ValueError("controller.hold: 'zoh' holds each torque over its sample, which only the sampled "
                         "engine does: pass sampled=Sampled(rate=1 / the sample period), or hold='linear' "
                         "(or 'mean' for a table of means, as SimResult.u_applied)")
    if spec.hold == "mean" and not sampled:
        if spec._table is None:
            raise ValueError("controller.hold: 'mean' needs a table (t, u) of means over its intervals")
        return OpenLoop((np.asarray(times, float), mean_torque(*spec._table, times)), "linear")
    return spec.at_times(times)


def mean_torque(t, u, times) -> np.ndarray:
    """The smooth torque at ``times`` whose mean over [t_j, t_j+1) is u_j (the module docstring, "mean"):
    the derivative of the not-a-knot cubic spline through Z(t_j) = sum_(i<j) (t_(i+1) - t_i) u_i."""
    from scipy.interpolate import CubicSpline
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    if t.size == 1:
        return np.repeat(u[:1], np.size(times), axis=0)
    Z = np.concatenate([np.zeros((1, u.shape[1])), np.cumsum(np.diff(t)[:, None] * u[:-1], axis=0)])
    return CubicSpline(t, Z, axis=0).derivative()(np.clip(np.asarray(times, float), t[0], t[-1]))


@register_jitable
def state_size(n, n_par):
    return 1                       # the clock


@register_jitable
def packed_size(n, n_par, n_mc):
    return _HEAD                   # the header; the table follows it (its rows at entry 7)


@njit(nrt=False)
def open_loop_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """u(clock) from the packed table -> w[wl.u:]; d clock / dt = 1.  Reads no measurement and no reference."""
    S = S_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    zoh = lp[l + 6 * S] != 0.0
    m = int(lp[l + 7 * S])
    ot = _HEAD
    ou = _HEAD + m
    clock = xc[l + xco * S]
    dxc[l + dxo * S] = 1.0
    lo = 0                                             # the last sample at or before the clock (a clock a
    hi = m - 1                                         # rounding error short of a sample time counts as at it)
    tol = 1e-6 * (lp[l + (ot + 1) * S] - lp[l + ot * S]) if m > 1 else 0.0
    if clock + tol < lp[l + ot * S]:
        hi = 0
    else:
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if lp[l + (ot + mid) * S] <= clock + tol:
                lo = mid
            else:
                hi = mid - 1
    j = lo
    a = 0.0
    if not zoh and j < m - 1 and clock > lp[l + (ot + j) * S]:
        t0 = lp[l + (ot + j) * S]
        a = min(1.0, (clock - t0) / (lp[l + (ot + j + 1) * S] - t0))
    for i in range(n_):
        u0 = lp[l + (ou + j * n_ + i) * S]
        if a > 0.0:
            u0 = u0 + a * (lp[l + (ou + (j + 1) * n_ + i) * S] - u0)
        w[wl.u + i * S] = u0


def initial_state(lp, xc, w, wl):
    xc[0] = 0.0                    # the clock starts with the run (Controller: at reset)


LAW = register(Law(name="open-loop", title="open loop", spec=OpenLoop, kernel=open_loop_kernel,
                   state_size=state_size, packed_size=packed_size, signals=(), initial_state=initial_state,
                   full_state=False, state_blocks=(("clock", lambda n, n_par: 1),), freeze=lambda spec: spec,
                   listed=False, on_grid=bind_to_run,
                   description="an open-loop torque u(t), from a table or a callable (not a feedback law)"))
