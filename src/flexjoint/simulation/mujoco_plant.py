"""The closed loop on MuJoCo's physics: our standalone Controller sampled at a chosen rate, torque held.

    simulate_mujoco(plant, RAOFTC(), section6_reference(), section6_disturbance(), T=3.0, control_rate=1e4)

The plant is the MJCF of models/mujoco_model.py (MuJoCo computes M, C q' + G
from bodies, the joint springs are fixed tendons); the controller is
:class:`flexjoint.controllers.Controller`, stepped once per sample
Ts = 1 / control_rate from the measured q and theta (and q', theta' for a
full-state law), its torque held (zero-order hold) over [t_k, t_k + Ts)
while MuJoCo integrates eqs. (1)-(3) with RK4 at its own timestep dt, which
divides Ts.  The disturbance tau_d (eq. (22)) goes into qfrc_applied, held
over each MuJoCo step at its mid-step value (exact for the pulses when
their edges fall on steps, as the section-6 ones do).

Returns the same :class:`SimResult` as simulate(): metrics and plots work
unchanged.  The controller state recorded at t is the one the last sample
used; the signals are the law's at that sample.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from .disturbance import Disturbance
from .limits import check_run, record_floats
from .reference import reference_eval
from .result import DivergenceError, SimResult, state_names

#: Any plant or controller state beyond this magnitude counts as a blow-up (as simulate()).
BLOWUP = 1.0e6
#: MuJoCo timestep used when dt is not given: the largest step <= this that divides the sample
DT_DEFAULT = 1e-4
#: the loop's cost, for the size guard (measured on the paper's arm, 2 shared cores): one controller sample in
#: Python (Controller.step, the measurement, a record) and one mj_step call, in s
SAMPLE_SECONDS = 6e-5
MJ_STEP_SECONDS = 2e-5
#: MuJoCo steps whose disturbance is tabulated at once (the table is built in blocks, not for the whole run)
TAU_BLOCK = 4096


def disturbance_at(disturbance: Disturbance, t) -> np.ndarray:
    """tau_d at the times t (array), shape (len(t), n): pulses plus the sine (simulation/disturbance.py)."""
    t = np.asarray(t, float)
    out = np.zeros((t.size, disturbance.n))
    for p in disturbance.pulses:
        on = (t >= p.t_on) & (t < p.t_off)
        out += on[:, None] * np.asarray(p.amplitude, float)[None, :]
    a, w, ph = disturbance.sine_arrays()
    out += a[None, :] * np.sin(w[None, :] * t[:, None] + ph[None, :])
    return out


def _sample_grid(T, dt, control_rate):
    """(Ts, dt, substeps per sample, samples) with dt dividing Ts and Ts dividing T."""
    if not (np.isfinite(control_rate) and control_rate > 0):
        raise ValueError(f"control_rate: must be a positive sample rate in Hz, got {control_rate}")
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"simulation.T: must be a positive duration in s, got {T}")
    Ts = 1.0 / float(control_rate)
    if dt is None:
        sub = max(1, math.ceil(Ts / DT_DEFAULT - 1e-9))
        dt = Ts / sub
    else:
        if not (np.isfinite(dt) and 0 < dt <= Ts):
            raise ValueError(f"simulation.dt: the MuJoCo timestep must be in (0, 1 / control_rate = {Ts:g}] s, "
                             f"got {dt}")
        sub = round(Ts / dt)
        if abs(sub * dt - Ts) > 1e-9 * Ts:
            raise ValueError(f"simulation.dt: the MuJoCo timestep must divide the sample 1 / control_rate = {Ts:g} s, "
                             f"got {dt:g}")
        dt = Ts / sub
    samples = round(T / Ts)
    if samples < 1 or abs(samples * Ts - T) > 1e-9 * T:
        raise ValueError(f"simulation.T: must be a whole number of samples of 1 / control_rate = {Ts:g} s, got {T:g}")
    return Ts, float(dt), int(sub), int(samples)


def check_mujoco_run(T, dt, samples, sub, n, record_every) -> None:
    """The size guard for the MuJoCo loop (simulation/limits.py): its recorded signals, its disturbance block,
    and its real cost, a loop in Python per controller sample, as compiled RK4 steps (FLEXJOINT_MAX_STEPS)."""
    from .limits import STEP_SECONDS
    N = samples * sub
    seconds = samples * SAMPLE_SECONDS + N * MJ_STEP_SECONDS
    check_run(T, dt, floats_per_record=record_floats(n), record_every=record_every,
              extra_floats=min(N, TAU_BLOCK) * n, work_steps=seconds / STEP_SECONDS,
              work=f"{samples:.3g} controller samples and {N:.3g} MuJoCo steps, a loop in Python of about "
                   f"{_duration(seconds)} (as {seconds / STEP_SECONDS:.3g} compiled RK4 steps)")


def _duration(s: float) -> str:
    return f"{s:.3g} s" if s < 120 else (f"{s / 60:.3g} min" if s < 7200 else f"{s / 3600:.3g} h")


def simulate_mujoco(plant, controller, reference, disturbance: Disturbance | None = None, *, T: float = 3.0,
                    dt: float | None = None, control_rate: float = 1e4, nominal=None, x0=None,
                    record_every: int = 1, blowup: float = BLOWUP, settings: dict | None = None,
                    l2: float = 1.0, progress: bool = False) -> SimResult:
    """Run ``controller`` (a spec: RAOFTC(), RAC()) against MuJoCo's model of ``plant`` from t = 0 to T.

    control_rate: samples per second of the controller (Hz); its torque is held over each sample.
    dt: MuJoCo's RK4 timestep, dividing 1 / control_rate (default: the largest <= 1e-4 s that does).
    nominal: the FlexibleJointPlant the law is built from (default the plant).
    x0: plant state (q, theta, q', theta'); default the rest state held against gravity at q = 0.
    record_every: record every this many MuJoCo steps.  l2: length of link 2 (geometry only, see
    models/mujoco_model.py).  progress: a progress bar on stderr (shown after 2 s).  Raises
    :class:`DivergenceError` on blow-up (as simulate()).  The size guard counts the loop's real cost
    (:func:`check_mujoco_run`).
    """
    import mujoco

    from ..controllers.standalone import Controller
    from ..models.mujoco_model import MujocoArm

    n = plant.n
    Ts, dt, sub, samples = _sample_grid(T, dt, control_rate)
    if int(record_every) != record_every or record_every < 1:
        raise ValueError(f"simulation.record_every: must be a positive integer, got {record_every}")
    record_every = int(record_every)
    check_mujoco_run(T, dt, samples, sub, n, record_every)                             # the size guard
    if getattr(reference, "n", n) != n:
        raise ValueError(f"reference: has {reference.n} joints, the plant has {n}")
    disturbance = disturbance or Disturbance(n=n)
    if disturbance.n != n:
        raise ValueError(f"disturbance: has {disturbance.n} joints, the plant has {n}")
    if nominal is not None and nominal.n != n:
        raise ValueError("controller.nominal: the nominal model needs the plant's joints")
    xp0 = plant.rest_state(np.zeros(n)) if x0 is None else np.asarray(x0, float)
    if xp0.shape != (4 * n,) or not np.all(np.isfinite(xp0)):
        raise ValueError(f"simulation.x0: needs {4 * n} finite entries (q, theta, q', theta'), got "
                         f"{np.asarray(x0).tolist()}")

    arm = MujocoArm(plant, timestep=dt, l2=l2)
    m, d = arm.model, arm.data
    arm.set_state(xp0, 0.0)
    ctrl = Controller(controller, nominal or plant, reference)
    full = ctrl.full_state
    nxc = ctrl.state.size
    n_par = ctrl.n_par
    SIGNALS = ctrl.law.signals

    N = samples * sub                                   # MuJoCo steps
    R = N // record_every + 1
    T_out = np.zeros(R)
    X_out = np.zeros((R, 4 * n + nxc))
    U_out = np.zeros((R, n))
    TAU_out = np.zeros((R, n))
    QD_out = np.zeros((R, n))
    S_out = np.zeros((R, len(SIGNALS) * n))
    rp = np.ascontiguousarray(reference.kernel(), dtype=float) if hasattr(reference, "kernel") else None
    ref = np.zeros(3 * n)
    bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
    names = state_names(n, n_par, ctrl.law)

    def measure(x):
        kw = dict(q=x[:n], theta=x[n:2 * n])
        if full:
            kw.update(qdot=x[2 * n:3 * n], thetadot=x[3 * n:])
        return kw

    def tau_block(j0):                                  # tau_d held over steps j0, j0 + 1, ... at their middles
        return disturbance_at(disturbance, (np.arange(j0, min(N, j0 + TAU_BLOCK)) + 0.5) * dt)

    def record(r, t, x, xc, u, tau, sig):
        T_out[r] = t
        X_out[r, :4 * n] = x
        X_out[r, 4 * n:] = xc
        U_out[r] = u
        TAU_out[r] = tau
        if rp is None:                                  # a plain callable t -> (q_d, q_d', q_d'')
            QD_out[r] = np.asarray(reference(t)[0], float)
        else:
            reference_eval(rp, t, ref, 0)
            QD_out[r] = ref[:n]
        S_out[r] = sig

    def build(rows):
        sig = {name: S_out[:rows, i * n:(i + 1) * n] for i, name in enumerate(SIGNALS)}
        info = dict(settings or {})
        info.setdefault("controller", controller.settings())
        info.setdefault("simulation", {"T": float(T), "dt": float(dt), "steps": N, "record_every": record_every,
                                       "physics": "mujoco", "mujoco": mujoco.__version__,
                                       "control_rate": float(control_rate), "integrator": "RK4"})
        return SimResult(T_out[:rows], X_out[:rows], U_out[:rows], TAU_out[:rows], QD_out[:rows], sig,
                         n, n_par, controller.name, info, ctrl.law.name)

    x = arm.state()
    ctrl.reset(0.0, **measure(x))
    r = 0
    j = 0                                               # MuJoCo steps taken
    u = np.zeros(n)
    xc = np.zeros(nxc)
    sig = ctrl.signal_array                             # a view of the law's signals, refreshed by each step
    state = ctrl.state                                  # a view of the controller state
    tau = tau_block(0)
    from tqdm import tqdm
    bar = tqdm(total=samples, desc="mujoco", unit="sample", disable=not progress, delay=2.0, file=sys.stderr,
               miniters=1000)

    def diverged(k, partial):
        full_x = np.concatenate([x, state])
        idx = int(np.argmax(np.where(np.isfinite(full_x), np.abs(full_x), np.inf)))
        return DivergenceError(k * Ts, names[idx], float(full_x[idx]), partial)

    try:
        for k in range(samples):
            xc[:] = state                               # the state this sample's law reads
            try:
                ctrl.step(k * Ts, dt=Ts, out=u, **measure(x))   # torque held over [t_k, t_k + Ts)
            except ValueError:                          # a measurement or a torque beyond the finite: diverged
                raise diverged(k, build(r)) from None
            d.ctrl[arm.actuators] = u                   # eq. (2): u on the motors, held
            for s in range(sub):
                if j % TAU_BLOCK == 0 and j:
                    tau = tau_block(j)
                tj = tau[j % TAU_BLOCK]
                if j % record_every == 0:               # the state at t_j and what acts over [t_j, t_j + dt)
                    record(r, j * dt, x, xc, u, tj, sig)
                    r += 1
                d.qfrc_applied[arm.link_dofs] = tj      # eq. (22): tau_d on the links
                mujoco.mj_step(m, d)
                j += 1
                if s == sub - 1 or j % record_every == 0:
                    x = arm.state()
            if d.warning[bad_qacc].number > 0 or not (np.abs(x).max() <= blowup and np.abs(state).max() <= blowup):
                raise diverged(k + 1, build(r))
            if progress and k % 1000 == 999:
                bar.update(1000)
    finally:
        bar.close()
    if N % record_every == 0:                           # the end of the run: the law at T, as simulate() records it
        xc = ctrl.state
        u, _, sd = ctrl.derivative(N * dt, xc, **measure(x))
        record(r, N * dt, x, xc, u, disturbance_at(disturbance, [N * dt])[0],
               np.concatenate([sd[nm] for nm in SIGNALS]))
        r += 1
    return build(r)


#: control rate of simulate(..., physics="mujoco") when none is given (Hz): the paper's 1e-4 s step
CONTROL_RATE_DEFAULT = 1e4


def simulate_physics(physics, control_rate, plant, controller, reference, disturbance=None, *, T, dt, x0,
                     record_every, blowup, settings, plant_changes, sampled, nominal, progress=False) -> SimResult:
    """simulate(..., physics=, control_rate=) for a physics other than ours: checks, then :func:`simulate_mujoco`."""
    if physics not in ("ours", "mujoco"):
        raise ValueError(f"physics: must be 'ours' or 'mujoco', got {physics!r}")
    if physics == "ours":
        raise ValueError("control_rate: only for physics='mujoco'; our engine samples the controller through "
                         "sampled=Sampled(...)")
    if len(tuple(plant_changes)):
        raise ValueError("plant.changes: a plant change during the run is not built on MuJoCo's physics")
    if sampled is not None:
        raise ValueError("sampled: sensors and actuators are our engine's (simulation/sampled.py); with "
                         "physics='mujoco' the controller is sampled at control_rate, torque held")
    if x0 is not None and np.shape(x0) != (4 * plant.n,):
        raise ValueError(f"simulation.x0: needs {4 * plant.n} entries (q, theta, q', theta') on MuJoCo's physics, "
                         f"got {np.size(x0)}")
    return simulate_mujoco(plant, controller, reference, disturbance, T=T, dt=dt,
                           control_rate=CONTROL_RATE_DEFAULT if control_rate is None else control_rate,
                           nominal=nominal, x0=x0, record_every=record_every, blowup=blowup, settings=settings,
                           progress=progress)


def mujoco_open_loop(plant, t, u, tau_d=None, *, x0=None, hold: str = "average", l2: float = 1.0) -> np.ndarray:
    """Feed a recorded torque open loop to MuJoCo's model of ``plant``; returns the states at t, shape (len(t), 4n).

    t: uniform times t_k = k dt from 0 (MuJoCo's timestep is dt); u: the torque at t (len(t), n), e.g.
    SimResult.u of simulate(..., record_every=1); tau_d: the disturbance held over [t_k, t_k+1) (len(t)
    or len(t) - 1 rows).  hold: ``average`` holds over each step the mean of the cubic spline through
    the samples (the impulse of a torque that varies within the step, as a continuous law's does);
    ``zoh`` holds u[k] (first order in dt).  x0: default the rest state at q = 0.
    """
    import mujoco
    from scipy.interpolate import CubicSpline

    from ..models.mujoco_model import MujocoArm

    n = plant.n
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    if t.ndim != 1 or t.size < 2 or t[0] != 0.0:
        raise ValueError(f"t: needs at least 2 times from 0, got {t[:3].tolist()}")
    dt = float(t[1] - t[0])
    if not (dt > 0 and np.all(np.abs(np.diff(t) - dt) <= 1e-9 * max(1.0, t[-1]))):
        raise ValueError("t: must be a uniform grid k dt with dt > 0")
    if u.shape != (t.size, n) or not np.all(np.isfinite(u)):
        raise ValueError(f"u: needs shape ({t.size}, {n}) of finite torques, got {u.shape}")
    K = t.size - 1
    tau_d = np.zeros((K, n)) if tau_d is None else np.asarray(tau_d, float)[:K]
    if tau_d.shape != (K, n) or not np.all(np.isfinite(tau_d)):
        raise ValueError(f"tau_d: needs {K} or {K + 1} rows of {n} finite torques, got {np.shape(tau_d)}")
    if hold == "average":
        A = CubicSpline(t, u, axis=0).antiderivative()(t)
        held = np.diff(A, axis=0) / np.diff(t)[:, None]       # mean of the spline over [t_k, t_k+1)
    elif hold == "zoh":
        held = u[:-1]
    else:
        raise ValueError(f"hold: must be 'average' or 'zoh', got {hold!r}")
    arm = MujocoArm(plant, timestep=dt, l2=l2)
    arm.set_state(plant.rest_state(np.zeros(n)) if x0 is None else x0, 0.0)
    m, d = arm.model, arm.data
    out = np.zeros((K + 1, 4 * n))
    out[0] = arm.state()
    for k in range(K):
        d.qfrc_applied[arm.link_dofs] = tau_d[k]                # eq. (22): tau_d on the links
        d.ctrl[arm.actuators] = held[k]                         # eq. (2): u on the motors
        mujoco.mj_step(m, d)
        out[k + 1] = arm.state()
    return out
