"""Drive a control law outside our simulator: another simulator, or a real robot.

    ctrl = Controller(RAOFTC(), plant_nominal, reference)
    u = ctrl.reset(0.0, q, theta)          # first measurement
    while running:
        u = ctrl.step(t, q, theta, dt)     # torque to hold over [t, t + dt)

``step`` evaluates the law at the measurement (eq. numbers in laws.py), then
advances the controller's own state (filters, P_hat, d_hat) over one sample by
RK4 with the measurement held.  ``derivative`` is the pure, state-in/state-out
form that the engine integrates.
"""
from __future__ import annotations

import numpy as np

from .._jit import py
from .._layout import work_layout
from .laws import N_SIGNALS, SIGNALS, law_eval, law_initial_state, state_size


class Controller:
    """One control law with its own state, advanced one sample at a time."""

    def __init__(self, spec, plant, reference):
        self.spec = spec
        self.kernel = spec.kernel(plant)          # packed parameters (flexjoint/_layout.py)
        self.reference = reference
        self.n = plant.n
        self.n_par = int(self.kernel[4])
        self.full_state = bool(self.kernel[1])
        self._wl = py(work_layout)(self.n, self.n_par, int(self.kernel[5]))
        self._w = np.zeros(self._wl.size)
        self.state = np.zeros(state_size(self.n, self.n_par))
        self.signals: dict = {}
        self.u = np.zeros(self.n)

    # ---- named views of the state
    @property
    def y1(self):
        return self.state[0:self.n]

    @property
    def y2(self):
        return self.state[self.n:2 * self.n]

    @property
    def P_hat(self):
        return self.state[2 * self.n:2 * self.n + self.n_par]

    @property
    def d_hat(self):
        return self.state[2 * self.n + self.n_par:]

    def _load(self, t, q, theta, qdot, thetadot):
        """Measurement and reference into the work space (velocities NaN for output feedback)."""
        n, w, wl = self.n, self._w, self._wl
        w[wl.meas:wl.meas + n] = q
        w[wl.meas + n:wl.meas + 2 * n] = theta
        if self.full_state:
            if qdot is None or thetadot is None:
                raise ValueError(f"{self.spec.name} is full-state: it needs qdot and thetadot")
            w[wl.meas + 2 * n:wl.meas + 3 * n] = qdot
            w[wl.meas + 3 * n:wl.meas + 4 * n] = thetadot
        else:
            w[wl.meas + 2 * n:wl.meas + 4 * n] = np.nan    # output feedback: velocities are never read
        qd, qd_d, qd_dd = self.reference(t)
        w[wl.ref:wl.ref + n] = qd
        w[wl.ref + n:wl.ref + 2 * n] = qd_d
        w[wl.ref + 2 * n:wl.ref + 3 * n] = qd_dd

    def derivative(self, t, xc, q, theta, qdot=None, thetadot=None):
        """Pure form: (u, d xc/dt, signals) at time t for controller state ``xc``."""
        self._load(t, q, theta, qdot, thetadot)
        dxc = np.zeros_like(self.state)
        sig = np.zeros(N_SIGNALS * self.n)
        law_eval(self.kernel, np.ascontiguousarray(xc, dtype=float), 0, dxc, 0, sig, 0, self._w, self._wl)
        u = self._w[self._wl.u:self._wl.u + self.n].copy()
        return u, dxc, {name: sig[i * self.n:(i + 1) * self.n].copy() for i, name in enumerate(SIGNALS)}

    def reset(self, t, q, theta, qdot=None, thetadot=None) -> np.ndarray:
        """Reset from the first measurement; returns the torque at t."""
        self._load(t, q, theta, qdot, thetadot)
        self.state = np.zeros_like(self.state)
        law_initial_state(self.kernel, self.state, np.zeros_like(self.state), np.zeros(N_SIGNALS * self.n),
                          self._w, self._wl)
        self.u, _, self.signals = self.derivative(t, self.state, q, theta, qdot, thetadot)
        return self.u.copy()

    def step(self, t, q, theta, dt, qdot=None, thetadot=None) -> np.ndarray:
        """Torque for the sample [t, t + dt) from the measurement at t; advances the state to t + dt."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a positive sample time, got {dt}")
        x = self.state
        u, k1, self.signals = self.derivative(t, x, q, theta, qdot, thetadot)
        k2 = self.derivative(t + dt / 2, x + dt / 2 * k1, q, theta, qdot, thetadot)[1]
        k3 = self.derivative(t + dt / 2, x + dt / 2 * k2, q, theta, qdot, thetadot)[1]
        k4 = self.derivative(t + dt, x + dt * k3, q, theta, qdot, thetadot)[1]
        self.state = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.u = u
        return u.copy()
