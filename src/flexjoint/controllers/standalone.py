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

Every input is checked before anything changes: a NaN, a wrong shape, a value
beyond the blow-up limit (1e6 rad, rad/s, rad/s^2), a time that is not the end
of the last sample, a non-positive dt or one beyond the filters' stability
limit, q_d handed to a controller that follows a bound reference, a wrong
``out``, a step before reset: each raises a ValueError (for a wrong type an
ArgumentTypeError, which is also a TypeError) naming the argument, and the
controller is left exactly as it was.
A sample whose torque or new state would not be finite is undone and refused
the same way, so no call ever poisons the state.

The timing rule: ``step(t, ..., dt)`` holds its torque over [t, t + dt) and
advances the state to t + dt, so the next step must come at t + dt (to 1e-6 dt);
the first step after ``reset(t0)`` may come at t0 or later.
"""
from __future__ import annotations

import math
from functools import cached_property
from typing import NamedTuple

import numpy as np

from .._errors import ArgumentTypeError
from .._jit import literal_entry, njit
from .._layout import work_layout
from .._jit import py
from .discrete import (DEFAULT, EULER, RK4_HELD, ST_DT, ST_INPUT, ST_NOT_RESET, ST_T, ST_T_ORDER, controller_step,
                       discretisation_code, scratch_size)
from .laws import law_eval, law_initial_state
from .registry import law_of, law_of_spec

_F64 = np.dtype(float)
_INPUTS = ("q", "theta", "qdot", "thetadot", "q_d", "q_d_dot", "q_d_ddot")
_UNITS = ("rad", "rad", "rad/s", "rad/s", "rad", "rad/s", "rad/s^2")
#: inputs beyond this magnitude are refused (rad, rad/s, rad/s^2): the blow-up limit of simulate()
INPUT_LIMIT = 1.0e6
#: status of :func:`guarded_step`: an input beyond INPUT_LIMIT (+ k, as discrete.ST_INPUT)
ST_BIG = 32
#: status of :func:`guarded_step`: the sample's torque or new state is not finite (the sample was undone)
ST_NONFINITE = 64
#: forward Euler (and RK4) on a filter y' = -A y + ... is stable for A dt below this (the real-axis limit)
_FILTER_LIMIT = {EULER: 2.0, RK4_HELD: 2.785}


@njit(nrt=False)
def guarded_step(bak, method, lp, rp, ref_given, xc, dxc, sig, w, scratch, rates, meta, t, dt, advance,
                 q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot, law_, kind_, n_, n_par_, n_mc_):
    """:func:`controllers.discrete.controller_step` that cannot poison the controller: inputs beyond
    INPUT_LIMIT are refused first (ST_BIG + k), and a sample whose torque or new state is not finite is
    undone (state, torque, signals and time restored from ``bak``) and refused (ST_NONFINITE)."""
    wl = work_layout(kind_, n_, n_par_, n_mc_)
    n = wl.n
    full = meta[2] != 0.0
    for i in range(n):
        if not (abs(q[i]) < INPUT_LIMIT):
            return ST_BIG + 0
        if not (abs(theta[i]) < INPUT_LIMIT):
            return ST_BIG + 1
        if full and not (abs(qdot[i]) < INPUT_LIMIT):
            return ST_BIG + 2
        if full and not (abs(thetadot[i]) < INPUT_LIMIT):
            return ST_BIG + 3
        if ref_given and not (abs(q_d[i]) < INPUT_LIMIT):
            return ST_BIG + 4
        if ref_given and not (abs(q_d_dot[i]) < INPUT_LIMIT):
            return ST_BIG + 5
        if ref_given and not (abs(q_d_ddot[i]) < INPUT_LIMIT):
            return ST_BIG + 6
    nc = xc.shape[0]
    ns = sig.shape[0]
    for i in range(nc):
        bak[i] = xc[i]
    for i in range(ns):
        bak[nc + i] = sig[i]
    for i in range(n):
        bak[nc + ns + i] = w[wl.u + i]
    for i in range(4):
        bak[nc + ns + n + i] = meta[i]
    status = controller_step(method, lp, rp, ref_given, xc, dxc, sig, w, scratch, rates, meta, t, dt, advance,
                             q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot, law_, kind_, n_, n_par_, n_mc_)
    if status != 0:
        return status
    ok = True
    for i in range(n):
        if not (abs(w[wl.u + i]) < math.inf):
            ok = False
    for i in range(nc):
        if not (abs(xc[i]) < math.inf):
            ok = False
    if ok:
        return 0
    for i in range(nc):
        xc[i] = bak[i]
    for i in range(ns):
        sig[i] = bak[nc + i]
    for i in range(n):
        w[wl.u + i] = bak[nc + ns + i]
    for i in range(4):
        meta[i] = bak[nc + ns + n + i]
    return ST_NONFINITE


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

    spec: the parameters of any registered law (RAOFTC(...), RAC(...), ...); plant: the nominal
    FlexibleJointPlant the law knows; reference: bound q_d(t) (a packaged reference, evaluated in the compiled
    step, or any callable t -> (q_d, q_d', q_d''), evaluated in Python), or None to
    hand q_d, q_d_dot, q_d_ddot to every call; discretisation: 'euler' (default), 'zoh',
    'tustin' or 'rk4-held' (controllers/discrete.py, docs/realism.md).
    """

    def __init__(self, spec, plant, reference=None, *, discretisation: str = DEFAULT):
        from ..models.plant import FlexibleJointPlant
        law_of_spec(spec)                             # a registered law's parameters, or a one-line ValueError
        if not isinstance(plant, FlexibleJointPlant):
            raise ArgumentTypeError(f"plant: must be the FlexibleJointPlant the law knows (its nominal model), "
                                    f"got {type(plant).__name__}")
        if reference is not None and not callable(reference):
            raise ArgumentTypeError(f"reference: must be a reference (section6_reference(), SumOfSines, ...), a "
                                    f"callable t -> (q_d, q_d', q_d''), or None to hand q_d to each call; got "
                                    f"{type(reference).__name__}")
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
        self._bak = np.zeros(nc + len(law.signals) * n + n + 4)           # guarded_step's undo buffer
        self._t_next = None                           # the time the next step must come at (t + dt of the last)
        self._dt_last = 0.0
        self._dt_ok = math.nan                        # the last dt checked against the filters' limit
        self._dt_limit = self._filter_dt_limit()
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
        return literal_entry(guarded_step, (
            self._bak, self._method, self.kernel, self._rp, 0, self._xc, self._dxc, self._sig, self._w,
            self._scratch, self._rates, self._meta, 0.0, 1.0, 0, nan, nan, nan, nan, nan, nan, nan, *self._dims),
            tuple(range(22, 27)))

    def _filter_dt_limit(self):
        """(largest dt, A): the sample time beyond which the rule is unstable on the law's fastest filter
        y' = -A y + ... (forward Euler: A dt < 2; RK4: 2.785; zoh and tustin: none), or (inf, 0)."""
        a = float(np.max(self._rates)) if self._rates.size else 0.0
        c = _FILTER_LIMIT.get(self._method)
        if c is None or not a > 0:
            return math.inf, 0.0
        return c / a, a

    def _check_dt(self, dt: float) -> None:
        lim, a = self._dt_limit
        if not dt < lim:
            raise ValueError(f"dt: {dt:g} s is beyond the stability limit of the law's filters under the "
                             f"{self.discretisation} rule ({lim * 1e3:.3g} ms = {_FILTER_LIMIT[self._method]:g} / A, "
                             f"A = {a:g} 1/s); sample faster (docs/realism.md gives the closed loop's largest "
                             "stable period, e.g. 1.51 ms for RA-OFTC on the section-6 arm)")
        self._dt_ok = dt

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
    def signal_array(self) -> np.ndarray:
        """The law's signals at the last sample as one read-only view, n entries per signal in the law's order
        (``law.signals``), overwritten by the next call: what a loop that records every sample copies."""
        v = self._sig.view()
        v.flags.writeable = False
        return v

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
            if k < 2:                                 # q and theta are always measured
                raise ArgumentTypeError(f"{_INPUTS[k]}: must be {self.n} real numbers in {_UNITS[k]}, got None")
            return None
        try:
            a = np.asarray(v)
        except (TypeError, ValueError):
            a = None
        if a is None or a.dtype.kind not in "iuf":
            what = "complex" if a is not None and a.dtype.kind == "c" else type(v).__name__
            raise ArgumentTypeError(f"{_INPUTS[k]}: must be {self.n} real numbers in {_UNITS[k]}, got {what} "
                                    f"{_one_line(v)}")
        a = a.astype(float, copy=False)
        if a.shape != self._shape:
            raise ValueError(f"{_INPUTS[k]}: must have shape ({self.n},), one entry per joint in {_UNITS[k]}, "
                             f"got shape {a.shape}")
        buf = self._bufs[k]
        buf[:] = a
        return buf

    def _args(self, t, dt, advance, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot):
        """Arguments of the compiled guarded_step (inputs already checked for type and shape)."""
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
        return (self._bak, self._method, self.kernel, self._rp, ref_given, self._xc, self._dxc, self._sig,
                self._w, self._scratch, self._rates, self._meta, t, dt, advance, q, theta, qdot, thetadot, q_d,
                q_d_dot, q_d_ddot, *self._dims)

    def _bound_reference(self, q_d, q_d_dot, q_d_ddot):
        if self.reference is not None and not (q_d is None and q_d_dot is None and q_d_ddot is None):
            given = next(k for k, v in (("q_d", q_d), ("q_d_dot", q_d_dot), ("q_d_ddot", q_d_ddot)) if v is not None)
            raise ValueError(f"{given}: this Controller follows its bound reference; build it without one "
                             "(Controller(spec, plant)) to hand q_d, q_d_dot and q_d_ddot to each call")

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
        if status == ST_NONFINITE:
            given = [(k, float(np.max(np.abs(v)))) for k, v in enumerate(inputs)
                     if (k not in (2, 3) or self.full_state) and np.all(np.isfinite(v))]
            k, big = max(given, key=lambda kv: kv[1])
            if big > 1e3:
                raise ValueError(f"{_INPUTS[k]}: the law's torque or state is not finite for |{_INPUTS[k]}| = "
                                 f"{big:.3g} {_UNITS[k]}; the sample was undone, the controller is as it was")
            raise ValueError(f"dt: the law's torque or state is not finite after a sample of {dt!r} s; the sample "
                             "was undone, the controller is as it was (is dt beyond the loop's stable period? "
                             "docs/realism.md)")
        if status >= ST_BIG:
            k = status - ST_BIG
            v = np.asarray(inputs[k])
            if np.all(np.isfinite(v)):
                raise ValueError(f"{_INPUTS[k]}: must be within +-{INPUT_LIMIT:g} {_UNITS[k]} (the blow-up limit), "
                                 f"got {v.tolist()}")
        k = status - ST_INPUT if status < ST_BIG else status - ST_BIG
        raise ValueError(f"{_INPUTS[k]}: must be finite ({_UNITS[k]}), got {np.asarray(inputs[k]).tolist()}")

    def _check_state(self, xc) -> np.ndarray:
        try:
            a = np.asarray(xc)
        except (TypeError, ValueError):
            a = None
        if a is None or a.dtype.kind not in "iuf":
            raise ArgumentTypeError(f"xc: must be {self._xc.size} real numbers (y1, y2, P_hat, d_hat), got "
                                    f"{_one_line(xc)}")
        a = a.astype(float)
        if a.shape != self._xc.shape:
            raise ValueError(f"xc: must have shape {self._xc.shape} (y1 [{self.n}], y2 [{self.n}], "
                             f"P_hat [{self.n_par}], d_hat [3]), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"xc: must be finite, got {a.tolist()}")
        return np.ascontiguousarray(a)

    def _check_out(self, out):
        if not (type(out) is np.ndarray and out.dtype is _F64 and out.shape == self._shape
                and out.flags.writeable):
            what = (f"a {type(out).__name__}" if not isinstance(out, np.ndarray) else
                    f"an array of dtype {out.dtype}, shape {out.shape}"
                    + ("" if out.flags.writeable else ", read-only"))
            raise ValueError(f"out: must be a writable float64 array of shape ({self.n},) (the torque in Nm), "
                             f"got {what}")

    # ---- the law
    def step(self, t, q, theta, dt, qdot=None, thetadot=None, q_d=None, q_d_dot=None, q_d_ddot=None,
             out=None) -> np.ndarray:
        """Torque (Nm) for the sample [t, t + dt) from the measurement at t; advances the state to t + dt.

        q, theta: link and motor angles (rad); qdot, thetadot (rad/s): full-state laws only;
        q_d (rad), q_d_dot (rad/s), q_d_ddot (rad/s^2): the reference at t, only for a Controller built
        without one.  The next step must come at t + dt (the module docstring's timing rule).
        Returns a read-only view of the controller's torque buffer, overwritten by the
        next call (copy it to keep it), or writes into ``out``.  With float64 arrays of
        shape (n,) as inputs a call allocates nothing.
        """
        if out is not None:
            self._check_out(out)
        q = self._vec(0, q)
        theta = self._vec(1, theta)
        if qdot is not None:
            qdot = self._vec(2, qdot)
        if thetadot is not None:
            thetadot = self._vec(3, thetadot)
        if self.reference is not None:
            if q_d is not None or q_d_dot is not None or q_d_ddot is not None:
                self._bound_reference(q_d, q_d_dot, q_d_ddot)
            if self._ref_fn is not None:
                q_d, q_d_dot, q_d_ddot = self._ref_fn(t)
        if q_d is not None:
            q_d = self._vec(4, q_d)
            q_d_dot = None if q_d_dot is None else self._vec(5, q_d_dot)
            q_d_ddot = None if q_d_ddot is None else self._vec(6, q_d_ddot)
        elif q_d_dot is not None or q_d_ddot is not None:
            raise ValueError("q_d: q_d_dot and q_d_ddot were given without q_d; give all three")
        args = self._args(t, dt, 1, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot)
        t, dt = args[12], args[13]
        if dt != self._dt_ok and 0.0 < dt < math.inf:
            self._check_dt(dt)
        if not (t + dt > t) and dt > 0.0 and abs(t) < math.inf:
            raise ValueError(f"dt: {dt!r} s is below the resolution of t = {t!r} s (t + dt rounds to t); count "
                             "time from a nearer origin")
        tn = self._t_next
        if tn is not None and abs(t - tn) > 1e-6 * self._dt_last and abs(t) < math.inf and self._meta[1]:
            raise ValueError(f"t: the last step held its torque over [{float(self._meta[0])!r}, {tn!r}) s and "
                             f"advanced the state to {tn!r} s, so this step must come at t = {tn!r} s, got "
                             f"{t!r}; pass each step the dt until the next one")
        status = self._entry(*args)
        if status:
            self._raise(status, t, dt, args[15:22])
        self._meta[3] = 0.0
        self._t_next = t + dt
        self._dt_last = dt
        if out is not None:
            out[:] = self._u_view
            return out
        return self._u_view

    def _load_checked(self, w, t, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot, copy: bool):
        """Check every input (slow path: reset and derivative), load the measurement and the reference into
        ``w``; returns the compiled step's arguments."""
        self._bound_reference(q_d, q_d_dot, q_d_ddot)
        if q_d is None and q_d_dot is None and q_d_ddot is None and self._ref_fn is not None:
            q_d, q_d_dot, q_d_ddot = self._ref_fn(t)
        vecs = [None if v is None else (np.array(self._vec(k, v)) if copy else self._vec(k, v)) for k, v in
                enumerate((q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot))]
        for k, v in enumerate(vecs):
            if v is not None and (self.full_state or k not in (2, 3)) and not np.all(np.isfinite(v)):
                raise ValueError(f"{_INPUTS[k]}: must be finite ({_UNITS[k]}), got {v.tolist()}")
            if v is not None and (self.full_state or k not in (2, 3)) and not np.all(np.abs(v) < INPUT_LIMIT):
                raise ValueError(f"{_INPUTS[k]}: must be within +-{INPUT_LIMIT:g} {_UNITS[k]} (the blow-up limit), "
                                 f"got {v.tolist()}")
        args = self._args(t, 1.0, 0, *vecs)
        if not math.isfinite(args[12]):
            raise ValueError(f"t: must be a finite time in s, got {t!r}")
        wl, n = self._wl, self.n
        w[wl.meas:wl.meas + 4 * n] = np.concatenate(args[15:19])
        if args[4]:
            w[wl.ref:wl.ref + 3 * n] = np.concatenate(args[19:22])
        else:
            w[wl.ref:wl.ref + 3 * n] = np.concatenate(self.reference(args[12]))
        return args

    def reset(self, t, q, theta, qdot=None, thetadot=None, q_d=None, q_d_dot=None, q_d_ddot=None, *,
              evaluate: bool = True) -> np.ndarray | None:
        """Reset from the first measurement (the filter starts of docs/fidelity.md); returns the torque at t
        (a copy).  The next step may be at this same t.  ``evaluate=False``: the state only, no torque (None),
        for a compiled loop whose first step evaluates the law (:meth:`step_arrays`)."""
        w = self._w.copy()                            # a refused reset leaves the work space as it was
        args = self._load_checked(w, t, q, theta, qdot, thetadot, q_d, q_d_dot, q_d_ddot, copy=False)
        xc = np.zeros_like(self._xc)
        law_initial_state(self.kernel, xc, w, self._wl)
        if not np.all(np.isfinite(xc)):
            raise ValueError("q: the first measurement gives a non-finite controller state")
        keep = self._xc.copy(), self._meta.copy(), self._sig.copy(), self._w.copy()
        self._xc[:] = xc
        if not evaluate:
            self._meta[0] = args[12]                  # t (guarded_step's arguments: the undo buffer first)
            self._meta[1] = 1.0
            self._meta[3] = 1.0
            self._t_next = None
            return None
        status = self._entry(*args)                   # u and the signals at t, no advance
        if status:
            self._xc[:], self._meta[:], self._sig[:], self._w[:] = keep
            self._raise(status, t, 1.0, args[15:22])
        self._meta[1] = 1.0
        self._meta[3] = 1.0                           # the first step may be at t itself
        self._t_next = None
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


def _one_line(v, limit: int = 200) -> str:
    """repr(v) on one line (an array's repr spans several), cut at ``limit`` characters."""
    r = " ".join(repr(v).split())
    return r if len(r) <= limit else r[:limit - 3] + "..."


def _scalar(name: str, v) -> float:
    """A real number (int, float or a numpy scalar of those; never a bool, a string or a complex)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ArgumentTypeError(f"{name}: must be a real number in s, got {type(v).__name__} {v!r}")
    return float(v)
