"""Drive a control law outside our simulator: another simulator, or a real robot.

    ctrl = Controller(RAOFTC(), plant_nominal, reference)
    u = ctrl.reset(0.0, q, theta)          # first measurement
    while running:
        u = ctrl.step(t, q, theta, dt)     # torque to hold over [t, t + dt)

``step`` evaluates the law once at the measurement and the reference of t
(eq. numbers in laws.py) and advances the controller's own state (filters,
P_hat, d_hat) over the sample by the sampled-data rule of controllers/discrete.py,
the same compiled code as the ``Sampled`` engine.  The reference is the bound
one, or q_d, q_d', q_d'' handed to each call.  ``derivative`` is the pure,
state-in/state-out form of the continuous law.

Every input is checked before anything changes: a NaN, a wrong shape, a time
that does not increase, a non-positive dt, a step before reset raise a
ValueError naming the argument, and the controller is left exactly as it was.
"""
from __future__ import annotations

import math
from functools import cached_property
from typing import NamedTuple

import numpy as np

from .._jit import literal_entry
from .._layout import work_layout
from .._jit import py
from .discrete import (DEFAULT, ST_DT, ST_INPUT, ST_NOT_RESET, ST_T, ST_T_ORDER, controller_step,
                       discretisation_code, scratch_size)
from .laws import law_eval, law_initial_state
from .registry import law_of

_F64 = np.dtype(float)
_INPUTS = ("q", "theta", "qdot", "thetadot", "q_d", "q_d_dot", "q_d_ddot")
_UNITS = ("rad", "rad", "rad/s", "rad/s", "rad", "rad/s", "rad/s^2")


class StepArrays(NamedTuple):
    """What controllers/discrete.py::controller_step reads and writes besides the time and the measurement
    (:meth:`Controller.step_arrays`): its leading arguments in order, then where u lies in ``w`` and the last
    arguments, ``dims`` = (law id, kind, n, n_par, n_mc)."""

    method: int
    lp: np.ndarray
    rp: np.ndarray
    ref_given: int
    xc: np.ndarray
    dxc: np.ndarray
    sig: np.ndarray
    w: np.ndarray
    scratch: np.ndarray
    rates: np.ndarray
    meta: np.ndarray
    u: int
    dims: tuple


class Controller:
    """One control law with its own state, advanced one sample at a time.

    spec: the parameters of any registered law (RAOFTC(...), RAC(...), ...); plant: the nominal FlexibleJointPlant the law
    knows; reference: bound q_d(t) (a packaged reference, evaluated in the compiled
    step, or any callable t -> (q_d, q_d', q_d''), evaluated in Python), or None to
    hand q_d, q_d_dot, q_d_ddot to every call; discretisation: 'euler' (default), 'zoh',
    'tustin' or 'rk4-held' (controllers/discrete.py, docs/realism.md).
    """

    def __init__(self, spec, plant, reference=None, *, discretisation: str = DEFAULT):
        self.spec = spec
        self.kernel = spec.kernel(plant)          # packed parameters (flexjoint/_layout.py)
        self.reference = reference
        self.discretisation = discretisation
        self._method = discretisation_code(discretisation, "discretisation")
        self.n = n = plant.n
        if reference is not None and getattr(reference, "n", n) != n:
            raise ValueError(f"reference: has {reference.n} joints, the plant has {n}")
        self.law = law = law_of(self.kernel)
        self.n_par = int(self.kernel[4])
        self.full_state = bool(self.kernel[1])
        self._dims = (law.id, int(plant.kernel()[0]), n, self.n_par, int(self.kernel[5]))
        self._wl = py(work_layout)(int(plant.kernel()[0]), n, self.n_par, int(self.kernel[5]))
        nc = law.state_size(n, self.n_par)
        self._names = law.signals
        # a packaged reference runs compiled inside the step; any other callable t -> (q_d, q_d', q_d'') in Python
        self._ref_fn = reference if reference is not None and not hasattr(reference, "kernel") else None
        self._rp = (np.ascontiguousarray(reference.kernel(), dtype=float) if reference is not None
                    and self._ref_fn is None else np.zeros(1))
        self._w = np.zeros(self._wl.size)             # work space of step / reset (scratch, no state)
        self._w_pure = np.zeros(self._wl.size)        # work space of derivative
        self._xc = np.zeros(nc)                       # the controller state
        self._dxc = np.zeros(nc)
        self._sig = np.zeros(len(law.signals) * n)
        self._scratch = np.zeros(scratch_size(law, n, self.n_par))
        self._rates = law.rates(self.kernel)
        self._meta = np.array([0.0, 0.0, float(self.full_state), 0.0])    # t_last, reset?, full?, equal t ok?
        self._bufs = [np.zeros(n) for _ in _INPUTS]   # inputs that arrive as lists or other dtypes
        self._nan = np.full(n, math.nan)
        self._shape = (n,)
        u = self._w[self._wl.u:self._wl.u + n]
        u.flags.writeable = False
        self._u_view = u

    @cached_property
    def _entry(self):
        """The compiled controller_step for this law and robot, compiled (or loaded from the cache) on the first
        step or reset: a compiled loop that calls controller_step itself (:meth:`step_arrays`) never needs it."""
        nan = self._nan
        return literal_entry(controller_step, (
            self._method, self.kernel, self._rp, 0, self._xc, self._dxc, self._sig, self._w, self._scratch,
            self._rates, self._meta, 0.0, 1.0, 0, nan, nan, nan, nan, nan, nan, nan, *self._dims),
            tuple(range(21, 26)))

    def step_arrays(self) -> StepArrays:
        """The arrays of this controller's compiled step, for a compiled loop that calls
        controllers/discrete.py::controller_step itself (simulation/mujoco_plant.py): they ARE this controller's
        state and work space, so what the loop does, the controller shows (state, u, signals, t).  Call
        :meth:`reset` (``evaluate=False`` is enough) first."""
        return StepArrays(self._method, self.kernel, self._rp, 0 if self._ref_fn is None and self.reference is not
                          None else 1, self._xc, self._dxc, self._sig, self._w, self._scratch, self._rates,
                          self._meta, self._wl.u, self._dims)

    # ---- named views of the state
    @property
    def state(self) -> np.ndarray:
        """The controller state (y1, y2, P_hat, d_hat): a read-only view; see :meth:`set_state`."""
        v = self._xc.view()
        v.flags.writeable = False
        return v

    def set_state(self, xc) -> None:
        """Replace the controller state (checked: its size and finite entries)."""
        self._xc[:] = self._check_state(xc)

    def block(self, name: str) -> np.ndarray:
        """A named block of the controller state (the law's state_blocks, e.g. 'P_hat'): a read-only view."""
        o = 0
        for b, size in self.law.state_blocks:
            m = size(self.n, self.n_par)
            if b == name:
                return self.state[o:o + m]
            o += m
        raise AttributeError(f"{self.law.title} has no state block {name!r}; it has "
                             f"{[b for b, _ in self.law.state_blocks]}")

    def __getattr__(self, name):
        if name.startswith("_") or name in ("law", "n", "n_par", "spec", "kernel"):
            raise AttributeError(name)
        return self.block(name)                       # ctrl.P_hat, ctrl.d_hat, ctrl.y1, ... as the law names them

    @property
    def u(self) -> np.ndarray:
        """The last torque (a copy)."""
        return self._u_view.copy()

    @property
    def signals(self) -> dict:
        """The law's signals at the last sample (copies), by the law's names (RA-OFTC: s, eta, h0, u_s, ...)."""
        n = self.n
        return {name: self._sig[i * n:(i + 1) * n].copy() for i, name in enumerate(self._names)}

    @property
    def t(self) -> float | None:
        """Time of the last sample (None before reset)."""
        return float(self._meta[0]) if self._meta[1] else None

    # ---- input checks
    def _vec(self, k: int, v):
        """Input k as a float64 C-contiguous (n,) array: the caller's own when it already is one (no copy)."""
        if type(v) is np.ndarray and v.dtype is _F64 and v.shape == self._shape and v.strides == (8,):
            return v
        if v is None:
            return None
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{_INPUTS[k]}: must be {self.n} numbers in {_UNITS[k]}, got {v!r}") from None
        if a.shape != self._shape:
            raise ValueError(f"{_INPUTS[k]}: must have shape ({self.n},), one entry per joint in {_UNITS[k]}, "
                             f"got shape {a.shape}")
        buf = self._bufs[k]
        buf[:] = a
        return buf

    def _args(self, t, dt, advance, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot):
        """Arguments of the compiled controller_step (inputs already checked for type and shape)."""
        if self.full_state:
            if qdot is None or thetadot is None:
                raise ValueError(f"{'qdot' if qdot is None else 'thetadot'}: {self.spec.name} is full-state: "
                                 "it needs qdot and thetadot (rad/s)")
        else:
            qdot = thetadot = self._nan                # output feedback: velocities are never read
        if q_d is None:
            if q_d_dot is not None or q_d_ddot is not None:
                raise ValueError("q_d: q_d_dot and q_d_ddot were given without q_d; give all three")
            if self.reference is None:
                raise ValueError("q_d: this Controller has no bound reference: pass q_d (rad), q_d_dot (rad/s) "
                                 "and q_d_ddot (rad/s^2) to each call")
            ref_given, q_d = 0, self._nan
            q_d_dot = q_d_ddot = self._nan
        else:
            if q_d_dot is None or q_d_ddot is None:
                raise ValueError(f"{'q_d_dot' if q_d_dot is None else 'q_d_ddot'}: q_d was given: give "
                                 "q_d_dot (rad/s) and q_d_ddot (rad/s^2) too (zeros for a set point)")
            ref_given = 1
        if type(t) is not float:
            t = _scalar("t", t)
        if type(dt) is not float:
            dt = _scalar("dt", dt)
        return (self._method, self.kernel, self._rp, ref_given, self._xc, self._dxc, self._sig, self._w,
                self._scratch, self._rates, self._meta, t, dt, advance, q, theta, qdot, thetadot, q_d, q_d_dot,
                q_d_ddot, *self._dims)

    def _raise(self, status: int, t, dt, inputs):
        if status == ST_NOT_RESET:
            raise ValueError("step: call reset(t, q, theta) with the first measurement before the first step")
        if status == ST_T:
            raise ValueError(f"t: must be a finite time in s, got {t!r}")
        if status == ST_T_ORDER:
            raise ValueError(f"t: must increase from one call to the next: got t = {t!r} s after "
                             f"t = {float(self._meta[0])!r} s")
        if status == ST_DT:
            raise ValueError(f"dt: must be a positive, finite sample time in s, got {dt!r}")
        k = status - ST_INPUT
        raise ValueError(f"{_INPUTS[k]}: must be finite ({_UNITS[k]}), got {np.asarray(inputs[k]).tolist()}")

    def _check_state(self, xc) -> np.ndarray:
        try:
            a = np.asarray(xc, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"xc: must be {self._xc.size} numbers (y1, y2, P_hat, d_hat), got {xc!r}") from None
        if a.shape != self._xc.shape:
            raise ValueError(f"xc: must have shape {self._xc.shape} (y1 [{self.n}], y2 [{self.n}], "
                             f"P_hat [{self.n_par}], d_hat [3]), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"xc: must be finite, got {a.tolist()}")
        return np.ascontiguousarray(a)

    # ---- the law
    def step(self, t, q, theta, dt, qdot=None, thetadot=None, q_d=None, q_d_dot=None, q_d_ddot=None,
             out=None) -> np.ndarray:
        """Torque (Nm) for the sample [t, t + dt) from the measurement at t; advances the state to t + dt.

        q, theta: link and motor angles (rad); qdot, thetadot (rad/s): full-state laws only;
        q_d (rad), q_d_dot (rad/s), q_d_ddot (rad/s^2): the reference at t, if not bound.
        Returns a read-only view of the controller's torque buffer, overwritten by the
        next call (copy it to keep it), or writes into ``out``.  With float64 arrays of
        shape (n,) as inputs a call allocates nothing.
        """
        q = self._vec(0, q)
        theta = self._vec(1, theta)
        if qdot is not None:
            qdot = self._vec(2, qdot)
        if thetadot is not None:
            thetadot = self._vec(3, thetadot)
        if q_d is None and q_d_dot is None and q_d_ddot is None and self._ref_fn is not None:
            q_d, q_d_dot, q_d_ddot = self._ref_fn(t)
        if q_d is not None:
            q_d = self._vec(4, q_d)
            q_d_dot = None if q_d_dot is None else self._vec(5, q_d_dot)
            q_d_ddot = None if q_d_ddot is None else self._vec(6, q_d_ddot)
        elif q_d_dot is not None or q_d_ddot is not None:
            raise ValueError("q_d: q_d_dot and q_d_ddot were given without q_d; give all three")
        args = self._args(t, dt, 1, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot)
        status = self._entry(*args)
        if status:
            self._raise(status, t, dt, args[14:21])
        self._meta[3] = 0.0
        if out is not None:
            out[:] = self._u_view
            return out
        return self._u_view

    def _load_checked(self, w, t, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot, copy: bool):
        """Check every input (slow path: reset and derivative), load the measurement and the reference into
        ``w``; returns the compiled step's arguments."""
        if q_d is None and q_d_dot is None and q_d_ddot is None and self._ref_fn is not None:
            q_d, q_d_dot, q_d_ddot = self._ref_fn(t)
        vecs = [None if v is None else (np.array(self._vec(k, v)) if copy else self._vec(k, v)) for k, v in
                enumerate((q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot))]
        for k, v in enumerate(vecs):
            if v is not None and (self.full_state or k not in (2, 3)) and not np.all(np.isfinite(v)):
                raise ValueError(f"{_INPUTS[k]}: must be finite ({_UNITS[k]}), got {v.tolist()}")
        args = self._args(t, 1.0, 0, *vecs)
        if not math.isfinite(args[11]):
            raise ValueError(f"t: must be a finite time in s, got {t!r}")
        wl, n = self._wl, self.n
        w[wl.meas:wl.meas + 4 * n] = np.concatenate(args[14:18])
        if args[3]:
            w[wl.ref:wl.ref + 3 * n] = np.concatenate(args[18:21])
        else:
            w[wl.ref:wl.ref + 3 * n] = np.concatenate(self.reference(args[11]))
        return args

    def reset(self, t, q, theta, qdot=None, thetadot=None, q_d=None, q_d_dot=None, q_d_ddot=None, *,
              evaluate: bool = True) -> np.ndarray | None:
        """Reset from the first measurement (the filter starts of docs/fidelity.md); returns the torque at t
        (a copy).  The next step may be at this same t.  ``evaluate=False``: the state only, no torque (None),
        for a compiled loop whose first step evaluates the law (:meth:`step_arrays`)."""
        args = self._load_checked(self._w, t, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot, copy=False)
        xc = np.zeros_like(self._xc)
        law_initial_state(self.kernel, xc, self._w, self._wl)
        if not np.all(np.isfinite(xc)):
            raise ValueError("q: the first measurement gives a non-finite controller state")
        self._xc[:] = xc
        if not evaluate:
            self._meta[0] = args[11]
            self._meta[1] = 1.0
            self._meta[3] = 1.0
            return None
        status = self._entry(*args)                   # u and the signals at t, no advance
        assert status == 0, status
        self._meta[1] = 1.0
        self._meta[3] = 1.0                           # the first step may be at t itself
        return self._u_view.copy()

    def derivative(self, t, xc, q, theta, qdot=None, thetadot=None, q_d=None, q_d_dot=None, q_d_ddot=None):
        """Pure form of the continuous law: (u, d xc/dt, signals) at time t for controller state ``xc``.

        Changes nothing in the controller (its own work space)."""
        xc = self._check_state(xc)
        w, wl, n = self._w_pure, self._wl, self.n
        self._load_checked(w, t, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot, copy=True)
        dxc = np.zeros_like(xc)
        sig = np.zeros(len(self._names) * n)
        law_eval(self.kernel, xc.copy(), 0, dxc, 0, sig, 0, w, wl)
        u = w[wl.u:wl.u + n].copy()
        return u, dxc, {name: sig[i * n:(i + 1) * n].copy() for i, name in enumerate(self._names)}


def _scalar(name: str, v) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a number in s, got {v!r}") from None
    if isinstance(v, (bool, np.bool_)):
        raise ValueError(f"{name}: must be a number in s, got {v!r}")
    return f
