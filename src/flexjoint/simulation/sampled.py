"""Sampled-data control: the controller runs at its own rate with a zero-order hold on u, the
plant is integrated by RK4 at its finer step, and sensors and actuators sit in between.

Discretisation of the law over one sample Ts (measurement and reference of t_k held): the
standalone Controller's, controllers/discrete.py (forward Euler by default; docs/realism.md
compares it with exact-ZOH filters, Tustin and RK4 with the reference held).
Options: a one-sample computation delay (u_k is applied during [t_{k+1}, t_{k+2})).

Sensors (per sample, on link and motor angles): y = Q(x + bias) + noise, Q the encoder
quantisation to 2 pi / counts, noise Gaussian with a seed.  A full-state law gets velocities
the way a drive does: the backward difference of the measured angles, optionally low-pass
filtered (first order, time constant tau); never the simulator's velocity.
Actuators: |u| <= torque_limit; |u_k - u_{k-1}| <= rate_limit Ts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from .._layout import work_layout
from ..controllers.discrete import DEFAULT, discretisation_code, sample_kernel
from ..models.plant import plant_kernel
from ..models.plant import plant_state_size
from .disturbance import disturbance_eval
from .._rk4 import rk4_stage_state, rk4_update
from .engine import STATUS_DIVERGED, STATUS_OK, _record, accumulate_applied
from .reference import reference_eval


@dataclass(frozen=True)
class Sensors:
    """Encoders and noise; ``None`` / 0 means ideal."""

    counts_link: float | None = None      # counts per revolution of the link encoders
    counts_motor: float | None = None
    noise_link: float = 0.0               # rad, standard deviation
    noise_motor: float = 0.0
    bias_link: float | tuple = 0.0        # rad
    bias_motor: float | tuple = 0.0
    velocity_filter: float = 0.0          # s, time constant of the low-pass on differentiated angles
    seed: int = 0
    ideal_velocity: bool = False          # comparison only: hand a full-state law the TRUE velocities

    def pack(self, n: int) -> np.ndarray:
        for label, v in (("sensors.counts_link", self.counts_link), ("sensors.counts_motor", self.counts_motor)):
            if v is not None and not (v >= 2):
                raise ValueError(f"{label}: must be at least 2 counts per revolution, got {v}")
        for label, v in (("sensors.noise_link", self.noise_link), ("sensors.noise_motor", self.noise_motor),
                         ("sensors.velocity_filter", self.velocity_filter)):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{label}: must be >= 0, got {v}")
        ql = 0.0 if self.counts_link is None else 2 * math.pi / self.counts_link
        qm = 0.0 if self.counts_motor is None else 2 * math.pi / self.counts_motor
        bl = np.broadcast_to(np.asarray(self.bias_link, float), (n,))
        bm = np.broadcast_to(np.asarray(self.bias_motor, float), (n,))
        return np.concatenate([[ql, qm, self.noise_link, self.noise_motor, self.velocity_filter], bl, bm,
                               [1.0 if self.ideal_velocity else 0.0]])


@dataclass(frozen=True)
class Actuators:
    torque_limit: float | tuple = math.inf     # Nm
    rate_limit: float | tuple = math.inf       # Nm/s

    def pack(self, n: int) -> np.ndarray:
        tl = np.broadcast_to(np.asarray(self.torque_limit, float), (n,))
        rl = np.broadcast_to(np.asarray(self.rate_limit, float), (n,))
        if np.any(~(tl > 0)) or np.any(~(rl > 0)):
            raise ValueError(f"actuators: torque_limit and rate_limit must be positive, got {tl.tolist()}, "
                             f"{rl.tolist()}")
        return np.concatenate([tl, rl])


@njit(nrt=False)
def quantize(x, step):
    """Encoder quantisation to ``step`` (0: none)."""
    if step <= 0.0:
        return x
    return step * math.floor(x / step + 0.5)


@njit(nrt=False)
def measure(full_state, n, x, sens, noise_row, Ts, prev, w, wl):
    """Sensor model -> w[wl.meas:]; ``prev`` (4n) holds the previous measured angles and velocities.

    Reads only the angles of the true state x (q = x[0:n], theta = x[n:2n]); the velocities
    handed to a full-state law are differences of measured angles (low-pass filtered when
    sens[4] > 0), unless ``ideal_velocity`` is set for a comparison.  Output-feedback laws
    get NaN velocities.
    """
    ql, qm, nl, nm, tau = sens[0], sens[1], sens[2], sens[3], sens[4]
    for i in range(n):
        w[wl.meas + i] = quantize(x[i] + sens[5 + i], ql) + nl * noise_row[i]
        w[wl.meas + n + i] = quantize(x[n + i] + sens[5 + n + i], qm) + nm * noise_row[n + i]
    alpha = Ts / (tau + Ts)
    ideal = sens[5 + 2 * n] == 1.0
    for i in range(2 * n):
        raw = (w[wl.meas + i] - prev[i]) / Ts
        v = prev[2 * n + i] + alpha * (raw - prev[2 * n + i])
        if ideal:
            v = x[2 * n + i]                       # the comparison case of the output-feedback study only
        w[wl.meas + 2 * n + i] = v if full_state == 1 else math.nan
        prev[i] = w[wl.meas + i]
        prev[2 * n + i] = v


@njit(inline=False)
def sampled_run(PPs, lp, rp, bounds, steps, levels, dp, x0, every, delay, sens, act, noise, prev0,
                record_every, blowup, T_out, X_out, U_out, S_out, TAU_out, QD_out, method, rates, law_, kind_, n_,
                n_par_, n_mc_):
    """Plant RK4 at step h (uniform), controller every ``every`` plant steps; see the module docstring.

    method: the law's discretisation (controllers/discrete.py), the same compiled
    sample_kernel as the standalone Controller's step.

    (law_, kind_, n_, n_par_, n_mc_): the law's id and the robot's dimensions, compiled in as constants (call
    through flexjoint._jit.call_with_dims with extra=1, as engine.rk4_core).
    """
    wl = work_layout(kind_, n_, n_par_, n_mc_)
    n = wl.n
    z = int(0)                        # an int64 zero offset: a literal 0 would compile the law a second time
    w = np.zeros(wl.size)
    nx = x0.shape[0]
    np_ = plant_state_size(n)
    nc = nx - np_
    x = x0.copy()
    xc = x[np_:].copy()
    xt = np.empty(np_)
    kk = np.empty(4 * np_)
    sig = np.zeros(S_out.shape[1])
    dxc = np.zeros(nc)
    prev = prev0.copy()
    u_hold = np.zeros(n)
    u_next = np.zeros(n)
    u_last = np.zeros(n)
    scratch = np.zeros(5 * nc + n + sig.shape[0])
    Ts = 0.0
    k = 0
    r = 0
    s = 0
    nseg = steps.shape[0]
    for seg in range(nseg):
        t0 = bounds[seg]
        h = (bounds[seg + 1] - t0) / steps[seg]
        Ts = every * h
        pp = PPs[seg]
        last = seg == nseg - 1
        for j in range(steps[seg] + (1 if last else 0)):
            final = last and j == steps[seg]
            t = bounds[nseg] if final else t0 + j * h
            if k % every == 0 or final:
                reference_eval(rp, t, w, wl.ref)
                measure(int(lp[1]), n, x, sens, noise[min(s, noise.shape[0] - 1)], Ts, prev, w, wl)
                sample_kernel(method, lp, xc, dxc, sig, w, Ts, not final, scratch, rates, law_, kind_, n_, n_par_,
                              n_mc_)
                for i in range(n):
                    ucmd = w[wl.u + i]
                    lim = act[i]
                    ucmd = min(max(ucmd, -lim), lim)                              # saturation
                    du = act[n + i] * Ts
                    ucmd = min(max(ucmd, u_last[i] - du), u_last[i] + du)        # rate limit
                    u_last[i] = ucmd
                    if delay == 1:
                        u_hold[i] = u_next[i]
                        u_next[i] = ucmd
                    else:
                        u_hold[i] = ucmd
                s += 1
            disturbance_eval(levels, seg, dp, t, w, wl.tau_d)
            if final or k % record_every == 0:
                for i in range(n):
                    w[wl.u + i] = u_hold[i]
                for i in range(nc):
                    x[np_ + i] = xc[i]
                _record(r, t, x, sig, w, wl, T_out, X_out, U_out, S_out, TAU_out, QD_out)
                r += 1
            if final:
                break
            # plant RK4 with u held (zero-order hold) and tau_d on this segment
            for st in range(4):
                c = 0.0 if st == 0 else (1.0 if st == 3 else 0.5)
                rk4_stage_state(x, xt, kk, st, h, np_)
                for i in range(n):
                    w[wl.u + i] = u_hold[i]
                disturbance_eval(levels, seg, dp, t + c * h, w, wl.tau_d)
                plant_kernel(pp, xt, kk, st * np_, w, z, 1, 0, kind_, n_, n_par_, n_mc_)
            accumulate_applied(U_out, r - 1, h, w, wl.u, n)   # u_hold, applied over the whole step
            k += 1
            bad = rk4_update(x, kk, h, np_, np_, blowup)
            if bad >= 0:
                T_out[r] = t + h
                for ii in range(np_):
                    X_out[r, ii] = x[ii]
                return STATUS_DIVERGED, k, bad, r
            for i in range(nc):
                if not (abs(xc[i]) < math.inf):
                    T_out[r] = t + h
                    return STATUS_DIVERGED, k, np_ + i, r
    return STATUS_OK, k, -1, r


@dataclass(frozen=True)
class Sampled:
    """Sampled-data loop: controller at ``rate`` Hz (ZOH on u), optional one-sample delay, sensors, actuators,
    and the law's discretisation ('euler', 'zoh', 'tustin', 'rk4-held')."""

    rate: float
    delay: bool = False
    sensors: Sensors = Sensors()
    actuators: Actuators = Actuators()
    discretisation: str = DEFAULT         # the law's sampled-data rule (controllers/discrete.py)

    def __post_init__(self):
        discretisation_code(self.discretisation, "simulation.discretisation")

    @property
    def method(self) -> int:
        return discretisation_code(self.discretisation, "simulation.discretisation")

    def check(self, dt: float, bounds) -> int:
        """Plant steps per controller sample; refuses rates and edges that the plant grid cannot hit."""
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"simulation.control_rate: must be a positive rate in Hz, got {self.rate}")
        Ts = 1.0 / self.rate
        every = Ts / dt
        if abs(every - round(every)) > 1e-6 or round(every) < 1:
            raise ValueError(f"simulation.control_rate: the sample time {Ts:g} s must be a whole number of plant "
                             f"steps (dt = {dt:g} s); choose dt = Ts / m")
        for e in bounds:
            if abs(e / dt - round(e / dt)) > 1e-6:
                raise ValueError(f"simulation.dt: the switching time {e:g} s is not on the plant grid of "
                                 f"dt = {dt:g} s; choose a dt that divides it")
        return int(round(every))


def noise_samples(sensors: Sensors, n_samples: int, n: int) -> np.ndarray:
    """Standard normal draws, one row per controller sample (seeded)."""
    rng = np.random.default_rng(sensors.seed)
    if sensors.noise_link == 0 and sensors.noise_motor == 0:
        return np.zeros((1, 2 * n))
    return rng.standard_normal((n_samples, 2 * n))
