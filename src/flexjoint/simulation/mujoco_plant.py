"""The closed loop on MuJoCo's physics: our control law sampled at a chosen rate, torque held.

    simulate_mujoco(plant, RAOFTC(), section6_reference(), section6_disturbance(), T=3.0, control_rate=1e4)

The plant is MuJoCo's model of ``plant`` (models/mujoco_model.py: the two-link
arm from its bodies, any robot read from a URDF or MJCF from that same file
through MuJoCo's importer; MuJoCo computes M, C q' + G itself, the joint springs
are fixed tendons); the controller is the sampled-data law of
controllers/discrete.py, the same compiled step as
:class:`flexjoint.controllers.Controller`, evaluated once per sample
Ts = 1 / control_rate from the measured q and theta (and q', theta' for a
full-state law), its torque held (zero-order hold) over [t_k, t_k + Ts)
while MuJoCo integrates eqs. (1)-(3) with RK4 at its own timestep dt, which
divides Ts.  The disturbance tau_d (eq. (22)) goes into qfrc_applied, held
over each MuJoCo step at its mid-step value (exact for the pulses when
their edges fall on steps, as the section-6 ones do).

The loop is compiled (:func:`mujoco_loop`): per sample the law, then MuJoCo's
own ``mj_step`` called through its C entry point, the recording and the
blow-up check, with no Python object made per sample; Python sees the run in
chunks (a progress bar on long runs).  A reference that is a plain Python
callable is evaluated in Python, a chunk at a time.

Returns the same :class:`SimResult` as simulate(): metrics and plots work
unchanged.  The controller state recorded at t is the one the last sample
used; the signals are the law's at that sample.
"""
from __future__ import annotations

import ctypes
import functools
import math
import sys
from pathlib import Path

import numpy as np
from numba import types
from numba.extending import intrinsic, overload

from .._jit import call_with_dims, njit
from .._layout import work_layout  # noqa: F401  (the law's work layout: controller_step reads it)
from ..controllers.discrete import ST_INPUT, controller_step
from .disturbance import Disturbance
from .engine import accumulate_applied, applied_torque
from .limits import check_run
from .reference import reference_eval
from .result import DivergenceError, SimResult, state_names

#: Any plant or controller state beyond this magnitude counts as a blow-up (as simulate()).
BLOWUP = 1.0e6
#: MuJoCo timestep used when dt is not given: the largest step <= this that divides the sample
DT_DEFAULT = 1e-4
#: samples per call of the compiled loop (Python sees the run, the progress bar and Ctrl-C between calls)
CHUNK = 20_000
#: a run of more MuJoCo steps than this shows a progress bar on stderr (progress=None); about 5 s on 2 cores
PROGRESS_STEPS = 300_000

#: status of :func:`mujoco_loop`
LOOP_OK = 0
LOOP_DIVERGED = 1
LOOP_INPUT = 2          # + k: controller_step refused input k (a reference value that is not finite)


# ---- MuJoCo's mj_step from compiled code ------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def mj_step_address() -> int:
    """Address of MuJoCo's C function ``mj_step(const mjModel*, mjData*)`` in the library that the ``mujoco``
    package has loaded (its ``libmujoco`` beside the bindings)."""
    import mujoco
    here = Path(mujoco.__file__).resolve().parent
    libs = sorted(here.glob("libmujoco.so*")) + sorted(here.glob("libmujoco*.dylib")) + sorted(here.glob("mujoco*.dll"))
    if not libs:                                      # pragma: no cover - depends on the wheel's layout
        raise ImportError(f"MuJoCo's C library was not found beside the mujoco package ({here})")
    return int(ctypes.cast(ctypes.CDLL(str(libs[0])).mj_step, ctypes.c_void_p).value)


_MJ_STEP_C = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


def mj_call(fn, m, d):
    """``fn(m, d)`` for the C function at address ``fn`` taking two pointers (mj_step): through ctypes from
    Python (NUMBA_DISABLE_JIT), a direct call from compiled code (the overload below)."""
    _MJ_STEP_C(fn)(m, d)


@intrinsic
def _call_ptr2(typingctx, fn, m, d):
    """Compiled call of the C function at address ``fn`` with two pointer arguments (cacheable: the address is
    an argument, not a constant of the compiled code)."""
    from llvmlite import ir
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()
    return sig, codegen


@overload(mj_call, jit_options={"cache": True})
def _mj_call_compiled(fn, m, d):
    def impl(fn, m, d):
        _call_ptr2(fn, m, d)
    return impl


# ---- the compiled loop ------------------------------------------------------------------------------------
@njit(nrt=False, ir_inline=True)
def _tau_d(pulses, dp, n, i, t):
    """tau_d,i(t), eq. (22)'s disturbance: the pulses of the table (t0, t1, levels) that hold t, plus the
    sinusoid of ``dp`` (amplitude, omega, phase per joint)."""
    v = 0.0
    for p in range(pulses.shape[0]):
        if pulses[p, 0] <= t and t < pulses[p, 1]:
            v += pulses[p, 2 + i]
    return v + dp[i] * math.sin(dp[n + i] * t + dp[2 * n + i])


@njit(nrt=False)
def mujoco_loop(fn, m_ptr, d_ptr, qpos, qvel, ctrl, qfrc, qpos_idx, dof_idx, act_idx, k0, k1, N, sub, dt, Ts,
                record_every, r0, blowup, method, lp, rp, ref_given, refs, qd_rec, xc, dxc, sig, w, scratch, rates,
                meta, u_at, pulses, dp, x, xc0, rbuf, out_i, T_out, X_out, U_out, TAU_out, QD_out, S_out,
                law_, kind_, n_, n_par_, n_mc_):
    """Samples k0 .. k1 - 1 of the closed loop on MuJoCo; with k1 = samples, also the record at T = N dt.

    Per sample k (t_k = k Ts): measure x = (q, theta, q', theta') from qpos / qvel (our order: qpos_idx,
    dof_idx), the law's step (controllers/discrete.py::controller_step, the reference of t_k: compiled from
    ``rp``, or row k - k0 of ``refs`` when ref_given), u into ctrl[act_idx] (eq. (2)), then ``sub`` MuJoCo
    steps, each with tau_d at its mid-step time in qfrc_applied on the link dofs (eq. (22)); every
    ``record_every``-th step records (t, x, the controller state the sample read, u, tau_d, q_d, signals).
    Then the blow-up check on x and the controller state.  Returns the status; out_i = (samples done,
    records, index of the offending state entry).
    """
    n = n_
    nc = xc.shape[0]
    nsig = sig.shape[0]
    nr = 0                                           # records of the callable reference used (qd_rec rows)
    r = r0
    # the end of the run (k = k1 = samples): the law at T, as simulate() records it; one call site of the law's
    # step for both (each call site is a copy of the law in the machine code)
    end = 1 if k1 * sub == N and N % record_every == 0 else 0
    for k in range(k0, k1 + end):
        final = k == k1
        for i in range(2 * n):
            x[i] = qpos[qpos_idx[i]]
            x[2 * n + i] = qvel[dof_idx[i]]
        for i in range(nc):
            xc0[i] = xc[i]                           # the state this sample's law reads (recorded)
        kr = k - k0 if ref_given else 0             # the row of this sample's reference (a callable's)
        tk = N * dt if final else k * Ts
        st = controller_step(method, lp, rp, ref_given, xc, dxc, sig, w, scratch, rates, meta, tk, Ts,
                             0 if final else 1, x[0:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:4 * n],
                             refs[kr, 0:n], refs[kr, n:2 * n], refs[kr, 2 * n:3 * n], law_, kind_, n_, n_par_, n_mc_)
        if st != 0:
            out_i[0] = k
            out_i[1] = r
            return LOOP_INPUT + st
        if final:
            T_out[r] = tk
            for i in range(n):
                TAU_out[r, i] = _tau_d(pulses, dp, n, i, tk)
            for i in range(4 * n):
                X_out[r, i] = x[i]
            for i in range(nc):
                X_out[r, 4 * n + i] = xc0[i]
            for i in range(n):
                U_out[r, i] = w[u_at + i]
            if ref_given:
                for i in range(n):
                    QD_out[r, i] = qd_rec[nr, i]
            else:
                reference_eval(rp, tk, rbuf, 0)
                for i in range(n):
                    QD_out[r, i] = rbuf[i]
            for i in range(nsig):
                S_out[r, i] = sig[i]
            r += 1
            break
        for i in range(n):
            ctrl[act_idx[i]] = w[u_at + i]           # eq. (2): u on the motors, held over the sample
        for s in range(sub):
            j = k * sub + s
            tm = (j + 0.5) * dt                      # tau_d held over the step at its mid-step value
            for i in range(n):
                rbuf[3 * n + i] = _tau_d(pulses, dp, n, i, tm)
            if j % record_every == 0:                # the state at t_j and what acts over [t_j, t_j + dt)
                T_out[r] = j * dt
                for i in range(4 * n):
                    X_out[r, i] = x[i]
                for i in range(nc):
                    X_out[r, 4 * n + i] = xc0[i]
                for i in range(n):
                    U_out[r, i] = w[u_at + i]
                    TAU_out[r, i] = rbuf[3 * n + i]
                if ref_given:
                    for i in range(n):
                        QD_out[r, i] = qd_rec[nr, i]
                    nr += 1
                else:
                    reference_eval(rp, j * dt, rbuf, 0)
                    for i in range(n):
                        QD_out[r, i] = rbuf[i]
                for i in range(nsig):
                    S_out[r, i] = sig[i]
                r += 1
            for i in range(n):
                qfrc[dof_idx[i]] = rbuf[3 * n + i]   # eq. (22): tau_d on the links
            mj_call(fn, m_ptr, d_ptr)                # MuJoCo's own RK4 step (mj_step)
            accumulate_applied(U_out, r - 1, dt, w, u_at, n)   # the held torque, over the record interval
            if s == sub - 1 or (j + 1) % record_every == 0:
                for i in range(2 * n):
                    x[i] = qpos[qpos_idx[i]]
                    x[2 * n + i] = qvel[dof_idx[i]]
        worst = -1.0
        idx = -1
        for i in range(4 * n + nc):
            v = x[i] if i < 4 * n else xc[i - 4 * n]
            a = abs(v) if abs(v) < math.inf else math.inf     # NaN and inf count as infinitely large
            if a > worst:
                worst = a
                idx = i
        if not (worst <= blowup):
            out_i[0] = k + 1
            out_i[1] = r
            out_i[2] = idx
            return LOOP_DIVERGED
    out_i[0] = k1
    out_i[1] = r
    return LOOP_OK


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


def _pulse_table(disturbance: Disturbance) -> np.ndarray:
    """The pulses as rows (t_on, t_off, amplitude[n]) for the compiled loop."""
    n = disturbance.n
    rows = [[p.t_on, p.t_off, *np.asarray(p.amplitude, float)] for p in disturbance.pulses]
    return np.ascontiguousarray(np.array(rows, float).reshape(len(rows), 2 + n))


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


def mujoco_record_floats(n: int, n_controller_state: int, n_signals: int) -> int:
    """Floats of one record of simulate_mujoco: t, the plant state (4n), the controller state, u and its
    integral (u_applied), tau_d, q_d and the law's signals (n each): what the size guard counts (the loop
    allocates nothing else that grows with T)."""
    return 1 + 4 * n + int(n_controller_state) + 4 * n + int(n_signals) * n


#: the cost of the compiled MuJoCo loop (measured, docs/performance.md's MuJoCo section, on the Panda, the dearest
#: robot): one MuJoCo RK4 step, and the controller's step per sample; the size guard counts them as RK4 steps
MJ_STEP_SECONDS = 2.5e-5
SAMPLE_SECONDS = 2e-6


def _duration(s: float) -> str:
    return f"{s:.3g} s" if s < 120 else (f"{s / 60:.3g} min" if s < 7200 else f"{s / 3600:.3g} h")


def check_mujoco_run(T, dt, samples, sub, n, record_every, n_controller_state=0, n_signals=0) -> None:
    """The size guard for the MuJoCo loop (simulation/limits.py): its recorded signals and its real cost, a
    MuJoCo step per substep and the controller's step per sample, as compiled RK4 steps (FLEXJOINT_MAX_STEPS)."""
    from .limits import STEP_SECONDS
    N = samples * sub
    seconds = samples * SAMPLE_SECONDS + N * MJ_STEP_SECONDS
    check_run(T, dt, floats_per_record=mujoco_record_floats(n, n_controller_state, n_signals),
              record_every=record_every, work_steps=seconds / STEP_SECONDS,
              work=f"{samples:.3g} controller samples and {N:.3g} MuJoCo steps, a compiled loop of about "
                   f"{_duration(seconds)} (as {seconds / STEP_SECONDS:.3g} RK4 steps of our engine)")


def simulate_mujoco(plant, controller, reference, disturbance: Disturbance | None = None, *, T: float = 3.0,
                    dt: float | None = None, control_rate: float = 1e4, nominal=None, x0=None,
                    record_every: int = 1, blowup: float = BLOWUP, settings: dict | None = None,
                    l2: float = 1.0, progress: bool | None = None) -> SimResult:
    """Run ``controller`` (a spec: RAOFTC(), RAC()) against MuJoCo's model of ``plant`` from t = 0 to T.

    plant: the paper's two-link arm, or any robot read from a URDF or MJCF file (models/mujoco_model.py).
    control_rate: samples per second of the controller (Hz); its torque is held over each sample.
    dt: MuJoCo's RK4 timestep, dividing 1 / control_rate (default: the largest <= 1e-4 s that does).
    nominal: the FlexibleJointPlant the law is built from (default the plant).
    x0: plant state (q, theta, q', theta'); default the rest state held against gravity at q = 0.
    record_every: record every this many MuJoCo steps.  l2: length of link 2 of the two-link arm (geometry
    only, see models/mujoco_model.py).  progress: a progress bar on stderr (None: for runs of more than
    PROGRESS_STEPS MuJoCo steps).  Raises :class:`DivergenceError` on blow-up (as simulate()).
    """
    import mujoco

    from ..controllers.standalone import Controller
    from ..models.mujoco_model import MujocoArm

    n = plant.n
    Ts, dt, sub, samples = _sample_grid(T, dt, control_rate)
    if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 1:
        raise ValueError(f"simulation.record_every: must be a positive integer, got {record_every}")
    record_every = int(record_every)
    if getattr(reference, "n", n) != n:
        raise ValueError(f"reference: has {reference.n} joints, the plant has {n}")
    disturbance = disturbance or Disturbance(n=n)
    if disturbance.n != n:
        raise ValueError(f"disturbance: has {disturbance.n} joints, the plant has {n}")
    if nominal is not None and nominal.n != n:
        raise ValueError("controller.nominal: the nominal model needs the plant's joints")
    ctrl = Controller(controller, nominal or plant, reference)
    law = ctrl.law
    SIGNALS = law.signals
    nxc = ctrl.state.size
    # the size guard, before anything grows with T: the MuJoCo steps and every recorded float
    check_mujoco_run(T, dt, samples, sub, n, record_every, nxc, len(SIGNALS))
    xp0 = plant.rest_state(np.zeros(n)) if x0 is None else np.asarray(x0, float)
    if xp0.shape != (4 * n,) or not np.all(np.isfinite(xp0)):
        raise ValueError(f"simulation.x0: needs {4 * n} finite entries (q, theta, q', theta'), got "
                         f"{np.asarray(x0).tolist()}")

    arm = MujocoArm(plant, timestep=dt, l2=l2)
    m, d = arm.model, arm.data
    arm.set_state(xp0, 0.0)
    n_par = ctrl.n_par
    names = state_names(n, n_par, law)

    N = samples * sub                                   # MuJoCo steps
    R = N // record_every + 1
    T_out = np.zeros(R)
    X_out = np.zeros((R, 4 * n + nxc))
    U_out = np.zeros((R, 2 * n))                        # u, then its integral per record interval (u_applied)
    TAU_out = np.zeros((R, n))
    QD_out = np.zeros((R, n))
    S_out = np.zeros((R, len(SIGNALS) * n))

    def build(rows):
        sig = {name: S_out[:rows, i * n:(i + 1) * n] for i, name in enumerate(SIGNALS)}
        info = dict(settings or {})
        info.setdefault("controller", controller.settings())
        info.setdefault("simulation", {"T": float(T), "dt": float(dt), "steps": N, "record_every": record_every,
                                       "physics": "mujoco", "mujoco": mujoco.__version__,
                                       "control_rate": float(control_rate), "integrator": "RK4"})
        u, ua = applied_torque(T_out[:rows], U_out[:rows], n)
        return SimResult(T_out[:rows], X_out[:rows], u, TAU_out[:rows], QD_out[:rows], sig,
                         n, n_par, controller.name, info, law.name, u_applied=ua)

    x = arm.state()
    full = ctrl.full_state
    meas = dict(q=x[:n], theta=x[n:2 * n], **(dict(qdot=x[2 * n:3 * n], thetadot=x[3 * n:]) if full else {}))
    ctrl.reset(0.0, **meas, evaluate=False)
    sa = ctrl.step_arrays()
    ref_fn = None if sa.ref_given == 0 else reference      # a plain callable t -> (q_d, q_d', q_d''): in Python
    pulses = _pulse_table(disturbance)
    dp = np.ascontiguousarray(np.concatenate(disturbance.sine_arrays()), dtype=float)
    xbuf, xc0, rbuf = np.zeros(4 * n), np.zeros(nxc), np.zeros(4 * n)
    out_i = np.zeros(3, dtype=np.int64)
    no_ref, no_rec = np.zeros((1, 3 * n)), np.zeros((1, n))     # a bound reference: none read
    qpos_idx = np.ascontiguousarray(arm.qpos_idx, dtype=np.int64)
    dof_idx = np.ascontiguousarray(arm.dof_idx, dtype=np.int64)
    act_idx = np.ascontiguousarray(arm.actuators, dtype=np.int64)
    fn = mj_step_address()
    show = N > PROGRESS_STEPS if progress is None else bool(progress)
    bar = None
    if show:
        from tqdm import tqdm
        bar = tqdm(total=samples, desc=f"MuJoCo {controller.name}", unit="sample", unit_scale=True, file=sys.stderr,
                   leave=False)
    r = 0
    try:
        for k0 in range(0, samples, CHUNK):
            k1 = min(samples, k0 + CHUNK)
            last = k1 == samples
            if ref_fn is None:
                refs, qd_rec = no_ref, no_rec
            else:
                refs, qd_rec = _callable_reference(ref_fn, n, k0, k1, last, Ts, sub, dt, record_every, N)
            status = call_with_dims(
                mujoco_loop, fn, m._address, d._address, d.qpos, d.qvel, d.ctrl, d.qfrc_applied, qpos_idx, dof_idx,
                act_idx, k0, k1, N, sub, dt, Ts, record_every, r, float(blowup), sa.method, sa.lp, sa.rp,
                sa.ref_given, refs, qd_rec, sa.xc, sa.dxc, sa.sig, sa.w, sa.scratch, sa.rates, sa.meta, sa.u, pulses,
                dp, xbuf, xc0, rbuf, out_i, T_out, X_out, U_out, TAU_out, QD_out, S_out, *sa.dims, extra=1)
            r = int(out_i[1])
            if status == LOOP_DIVERGED:
                k, idx = int(out_i[0]), int(out_i[2])
                full_x = np.concatenate([arm.state(), ctrl.state])
                raise DivergenceError(k * Ts, names[idx], float(full_x[idx]), build(r))
            if status != LOOP_OK:
                st = status - LOOP_INPUT - ST_INPUT
                if not 4 <= st <= 6:                     # the loop hands the law finite measurements only
                    raise RuntimeError(f"mujoco_loop: the law's step refused its input (status {status})")
                raise ValueError(f"reference: {('q_d', 'q_d_dot', 'q_d_ddot')[st - 4]} is not finite at "
                                 f"t = {int(out_i[0]) * Ts:g} s")
            if bar is not None:
                bar.update(k1 - k0)
    finally:
        if bar is not None:
            bar.close()
    return build(r)


def _callable_reference(ref_fn, n, k0, k1, last, Ts, sub, dt, record_every, N):
    """A plain Python reference t -> (q_d, q_d', q_d'') at the samples k0 .. k1 - 1 (and T, when ``last``) and q_d
    at the records of those samples' steps, as the compiled loop reads them (ref_given)."""
    ks = np.arange(k0, k1 + (1 if last else 0))
    refs = np.zeros((ks.size, 3 * n))
    for row, k in enumerate(ks):
        refs[row] = np.concatenate([np.asarray(v, float) for v in ref_fn(k * Ts if k < k1 else N * dt)])
    j0, j1 = k0 * sub, k1 * sub
    js = list(range(-(-j0 // record_every) * record_every, j1, record_every))
    if last and N % record_every == 0:
        js.append(N)
    qd_rec = np.zeros((max(1, len(js)), n))
    for row, j in enumerate(js):
        qd_rec[row] = np.asarray(ref_fn(j * dt)[0], float)
    return np.ascontiguousarray(refs), qd_rec


#: control rate of simulate(..., physics="mujoco") when none is given (Hz): the paper's 1e-4 s step
CONTROL_RATE_DEFAULT = 1e4


def simulate_physics(physics, control_rate, plant, controller, reference, disturbance=None, *, T, dt, x0,
                     record_every, blowup, settings, plant_changes, sampled, nominal, progress=None) -> SimResult:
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
