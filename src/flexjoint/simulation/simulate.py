"""simulate(): one closed-loop run of a plant, a control law, a reference and a disturbance."""
from __future__ import annotations

import numpy as np

from .._errors import ArgumentTypeError
from ..controllers.registry import law_of, law_of_spec
from .disturbance import Disturbance
from .._jit import call_with_dims
from .engine import (STATUS_DIVERGED, STATUS_OK, allocate_outputs, applied_torque, initial_controller_state,
                     law_dims, n_records, rk4_core, time_grid, work_size)
from .limits import check_run, record_floats
from .result import DivergenceError, SimResult, state_names

#: Any state beyond this magnitude counts as a blow-up (rad, rad/s, Nm estimates).
BLOWUP = 1.0e6


def real_number(name: str, v, unit: str, none_ok: bool = False):
    """``v`` as a float when it is a real number (int, float or a numpy scalar of those), else an
    ArgumentTypeError naming ``name`` (a string, a bool, a complex is not a number)."""
    if v is None and none_ok:
        return None
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ArgumentTypeError(f"{name}: must be a real number{' in ' + unit if unit else ''}, got "
                                f"{type(v).__name__} {v!r}")
    return float(v)


def stage_times(bounds, steps) -> np.ndarray:
    """Every time an RK4 stage of the run reads the law at: each step's start and middle, then the run's end
    (the engine's own arithmetic, t0 + j h and + 0.5 h; a step's end is the next one's start)."""
    out = []
    for seg in range(len(steps)):
        t0 = float(bounds[seg])
        h = (float(bounds[seg + 1]) - t0) / int(steps[seg])
        t = t0 + np.arange(int(steps[seg])) * h
        out.append(np.column_stack([t, t + 0.5 * h]).ravel())
    out.append(np.array([float(bounds[-1])]))
    return np.concatenate(out)


def plant_segments(plant, plant_changes, bounds) -> np.ndarray:
    """The packed plant of each segment [bounds[k], bounds[k+1]): the last change at or before it."""
    changes = sorted(((float(t), p) for t, p in plant_changes), key=lambda c: c[0])
    rows = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        mid = 0.5 * (a + b)
        current = plant
        for t, p in changes:
            if t <= mid:
                current = p
        if current.n != plant.n:
            raise ValueError("plant.changes: a changed plant must have the same joints")
        rows.append(current.kernel())
    return np.ascontiguousarray(np.vstack(rows))


def simulate(plant, controller, reference, disturbance: Disturbance | None = None, *, T: float = 3.0,
             dt: float | None = None, x0=None, record_every: int = 1, blowup: float = BLOWUP,
             settings: dict | None = None, rtol: float | None = None, plant_changes=(), sampled=None,
             nominal=None, physics: str = "ours", control_rate: float | None = None,
             progress: bool = False, method: str = "rk4", atol=None, keep_steps: bool = False) -> SimResult:
    """Run the closed loop from t = 0 to T with RK4 steps no longer than ``dt`` (or error-controlled steps:
    ``method``).

    dt: None chooses it from the closed loop's eigenvalues and ``rtol`` (default 1e-6)
    (simulation/stepsize.py); a dt beyond RK4's stability boundary is refused.
    x0: plant state (q, theta, q', theta'); default the rest state held against
    gravity at q(0) = 0 (docs/fidelity.md, 'Plant and section-6 model').  The controller state is reset from
    the first measurement, unless x0 also holds it (plant then controller
    state, as SimResult.x rows).  plant_changes: (t, plant) pairs; from t on the
    plant is that one (a payload change), stepped onto exactly; the law keeps
    its nominal model.  sampled: a :class:`flexjoint.simulation.sampled.Sampled` runs the
    controller at its own rate with sensors and actuators (simulation/sampled.py).
    nominal: the FlexibleJointPlant the law is built from (its J, K, P); default
    the true plant (model error on the plant side otherwise).
    physics: ``ours`` (this engine) or ``mujoco`` (MuJoCo's plant, the controller sampled at
    ``control_rate`` Hz, default 10 kHz, torque held; dt is MuJoCo's timestep: simulation/mujoco_plant.py).
    progress: a progress bar on stderr for a run on MuJoCo that takes more than 2 s (its loop is Python; our
    compiled engine runs a paper-sized run in milliseconds and shows none).
    method: ``rk4`` (the default: fixed steps, bit-reproducible) or ``dopri5``: the Dormand-Prince 5(4) pair
    with error control (simulation/adaptive.py), for a continuous run (no dt, no sampled); its local error
    per step is held below atol + rtol |x| in each state entry's own unit (atol in rad for q and theta, rad/s
    for their rates, the controller state's own units for its entries: a number for all or one per entry,
    default 1e-6; rtol relative, default 1e-4), and it records on the grid the automatic RK4 step would have
    (so rows keep their times), each row interpolated by the pair's dense output.  keep_steps (dopri5): the
    accepted steps' end times in ``settings["simulation"]["step_ends"]``.
    Raises :class:`DivergenceError` on blow-up; a wrong type raises an ArgumentTypeError (a TypeError and a
    ValueError) naming the argument, before anything runs.
    """
    T = real_number("T", T, "s")
    dt = real_number("dt", dt, "s", none_ok=True)
    control_rate = real_number("control_rate", control_rate, "Hz", none_ok=True)
    blowup = real_number("blowup", blowup, "")
    rtol = real_number("rtol", rtol, "", none_ok=True)
    if isinstance(record_every, (bool, np.bool_)) or not isinstance(record_every, (int, float, np.integer,
                                                                                    np.floating)):
        raise ArgumentTypeError(f"record_every: must be a positive integer, got {type(record_every).__name__} "
                                f"{record_every!r}")
    from ..models.plant import FlexibleJointPlant
    if not isinstance(plant, FlexibleJointPlant):
        raise ArgumentTypeError(f"plant: must be a FlexibleJointPlant, got {type(plant).__name__}")
    law_of_spec(controller)                     # a registered law's parameters, or a one-line ValueError
    if not hasattr(reference, "kernel"):
        raise ArgumentTypeError(f"reference: must be a reference of flexjoint.simulation (section6_reference(), "
                                f"SumOfSines, Quintic, SampledReference), got {type(reference).__name__}")
    if disturbance is not None and not isinstance(disturbance, Disturbance):
        raise ArgumentTypeError(f"disturbance: must be a Disturbance or None, got {type(disturbance).__name__}")
    from .adaptive import check_method
    method = check_method(method)
    if not isinstance(physics, str):
        raise ArgumentTypeError(f"physics: must be 'ours' or 'mujoco', got {type(physics).__name__} {physics!r}")
    from ..controllers.design import resolve, unset
    n = plant.n
    if unset(controller):        # gains left to the law's design rule: at the start pose, along the reference
        xs = None if x0 is None else np.asarray(x0, float)[:plant.state_size]
        if xs is not None and (xs.shape != (plant.state_size,) or not np.all(np.isfinite(xs))):
            xs = None                # refused below, in its own words
        rate, rate_name = control_rate or (None if sampled is None else sampled.rate), "simulation.control_rate"
        if physics == "mujoco":          # the MuJoCo loop samples the controller: the rules see its rate (DR3, DR3a)
            from .mujoco_plant import CONTROL_RATE_DEFAULT
            rate, rate_name = control_rate or CONTROL_RATE_DEFAULT, "control_rate"
        controller = resolve(controller, nominal or plant, x0=plant.rest_state(np.zeros(n)) if xs is None else xs,
                             reference=reference if getattr(reference, "n", n) == n else None, T=T,
                             control_rate=rate, rate_name=rate_name)
    if method == "rk4" and atol is not None:
        raise ValueError("simulation.atol: only method='dopri5' takes atol (RK4's automatic step follows rtol)")
    if method == "rk4" and keep_steps:
        raise ValueError("simulation.keep_steps: only method='dopri5' chooses steps; RK4's are in "
                         "settings['simulation']['segments'] and ['steps']")
    if method == "dopri5":
        from .adaptive import ATOL, RTOL, check_tolerances
        check_tolerances(RTOL if rtol is None else rtol, ATOL if atol is None else atol, None)   # before any run
        if physics != "ours" or control_rate is not None:
            raise ValueError("simulation.method: 'dopri5' runs on our engine only; use method='rk4' with "
                             "physics='mujoco' or a control_rate")
        if sampled is not None:
            raise ValueError("simulation.method: 'dopri5' runs the continuous loop only; use method='rk4' "
                             "with sampled control")
        if dt is not None:
            raise ValueError(f"simulation.dt: method='dopri5' chooses its own steps (rtol, atol); leave dt unset, "
                             f"or use method='rk4' for dt = {dt:g} s")
    if physics != "ours" or control_rate is not None:
        from .mujoco_plant import simulate_physics
        return simulate_physics(physics, control_rate, plant, controller, reference, disturbance, T=T, dt=dt, x0=x0,
                                record_every=record_every, blowup=blowup, settings=settings,
                                plant_changes=plant_changes, sampled=sampled, nominal=nominal, progress=progress)
    from .stepsize import choose_dt
    n = plant.n
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"simulation.T: must be a positive duration in s, got {T}")
    if dt is not None and not (np.isfinite(dt) and 0 < dt <= T):
        raise ValueError(f"simulation.dt: must be in (0, T = {T}] s, got {dt}")
    bind = law_of_spec(controller).on_grid    # a law whose parameters depend on the run's time grid (open loop)
    choice = choose_dt(plant, controller if bind is None else bind(controller, np.zeros(1), sampled is not None),
                       reference, disturbance, T=T, nominal=nominal,
                       x0=None if x0 is None else np.asarray(x0, float)[:plant.state_size],
                       rtol=rtol if method == "rk4" and rtol is not None else 1e-6)   # dopri5: the default grid
    if method == "dopri5" and bind is not None:
        raise ValueError(f"simulation.method: {law_of_spec(controller).name} depends on the run's time grid; "
                         f"use method='rk4'")
    if dt is None:
        dt = choice.dt
    elif dt > choice.dt_stable:
        raise ValueError(f"simulation.dt: {dt:g} s is beyond RK4's stability boundary for this closed loop "
                         f"(fastest eigenvalue {choice.fastest:.4g} rad/s at t = 0); use dt <= "
                         f"{choice.dt_stable:.3g} s, or leave dt unset to choose {choice.dt:.3g} s")
    if int(record_every) != record_every or record_every < 1:
        raise ValueError(f"simulation.record_every: must be a positive integer, got {record_every}")
    check_run(T, dt, floats_per_record=record_floats(n), record_every=int(record_every))   # the size guard
    if reference.n != n:
        raise ValueError(f"reference: has {reference.n} joints, the plant has {n}")
    disturbance = disturbance or Disturbance(n=n)
    if disturbance.n != n:
        raise ValueError(f"disturbance: has {disturbance.n} joints, the plant has {n}")
    pp = plant.kernel()
    if nominal is not None and nominal.n != n:
        raise ValueError("controller.nominal: the nominal model needs the plant's joints")
    bounds, steps = time_grid(T, dt, disturbance.edges(T) + [float(tc) for tc, _ in plant_changes])
    if bind is not None:
        controller = bind(controller, stage_times(bounds, steps), sampled is not None)
    lp = controller.kernel(nominal or plant)
    rp = reference.kernel()
    n_par = int(lp[4])
    xp0 = plant.rest_state(np.zeros(n)) if x0 is None else np.asarray(x0, float)
    law = law_of(lp)
    SIGNALS = law.signals
    nxc = law.state_size(n, n_par)
    npl = plant.state_size
    if xp0.shape == (npl + nxc,):
        x0_full = xp0.copy()       # plant and controller state given together: no reset (Floquet analysis)
    elif xp0.shape != (npl,) or not np.all(np.isfinite(xp0)):
        raise ValueError(f"simulation.x0: needs {npl} finite entries (q, theta, q', theta'), got {xp0.tolist()}")
    else:
        x0_full = np.concatenate([xp0, initial_controller_state(pp, lp, rp, xp0)])
    if not np.all(np.isfinite(x0_full)):
        raise ValueError("simulation.x0: must be finite")

    levels = np.array([disturbance.level(0.5 * (a + b)) for a, b in zip(bounds[:-1], bounds[1:])])
    dp = np.concatenate(disturbance.sine_arrays())
    PPs = plant_segments(plant, plant_changes, bounds)
    N = int(steps.sum())
    R = n_records(N, int(record_every))
    nx = x0_full.size
    # U_out: u, then the applied torque's integral per record interval (RK4 and the sampled engine)
    T_out, X_out, U_out, S_out, TAU_out, QD_out = allocate_outputs(R, nx, n, len(SIGNALS),
                                                                   applied=method != "dopri5")
    if method == "dopri5":
        from .adaptive import STATUS_STEP_TOO_SMALL, integrate, record_times
        from .limits import max_steps
        rtol_p, atol_p = check_tolerances(RTOL if rtol is None else rtol, ATOL if atol is None else atol, nx)
        t_rec = record_times(bounds, steps, int(record_every))
        status, idx, r, _, counts, step_ends = integrate(
            PPs, lp, rp, bounds, levels, dp, x0_full, t_rec, rtol_p, atol_p, dt, T, blowup,
            (T_out, X_out, U_out, S_out, TAU_out, QD_out), len(SIGNALS), law_dims(pp, lp),
            int(min(max_steps(), 2 ** 62)), 4096 if keep_steps else 0)
        if status == STATUS_STEP_TOO_SMALL:
            raise RuntimeError(
                f"simulation: the dopri5 step fell below 1e-14 s at t = {T_out[r]:.6g} s (a stiff loop); "
                f"use method='rk4' or a looser rtol")
        if status not in (STATUS_OK, STATUS_DIVERGED):
            from .limits import SizeError
            raise SizeError(f"simulation: dopri5 took more than FLEXJOINT_MAX_STEPS = {max_steps():.3g} steps; "
                            f"raise it or loosen rtol/atol")
        adaptive_info = {"method": "dopri5", "rtol": rtol_p,
                         "atol": float(atol_p[0]) if np.all(atol_p == atol_p[0]) else atol_p.tolist(),
                         "steps": int(counts[0]), "rejected": int(counts[1]), "rhs_evaluations": int(counts[2]), "row_evaluations": int(counts[3])}
        if keep_steps:
            adaptive_info["step_ends"] = step_ends.tolist()
    elif sampled is None:
        # work arrays from Python: rk4_core runs without the NRT
        status, k, idx, r = call_with_dims(
            rk4_core, PPs, lp, rp, bounds, steps, levels, dp, x0_full.copy(), int(record_every), float(blowup),
            T_out, X_out, U_out, S_out, TAU_out, QD_out, np.zeros(work_size(pp)), np.empty(x0_full.size),
            np.empty(4 * x0_full.size), np.empty(len(SIGNALS) * n), *law_dims(pp, lp), extra=1)
    else:
        from .sampled import noise_samples, sampled_run
        every = sampled.check(float(dt), bounds)
        if np.any(np.abs(np.diff(bounds) / steps - dt) > 1e-9 * dt):
            raise ValueError(f"simulation.dt: {dt:g} s must divide every segment of the run exactly in sampled mode")
        n_samp = N // every + 2
        sens = sampled.sensors.pack(n)
        act = sampled.actuators.pack(n)
        noise = noise_samples(sampled.sensors, n_samp, n)
        prev0 = np.concatenate([xp0[:2 * n] + sens[5:5 + 2 * n], np.zeros(2 * n)])
        status, k, idx, r = call_with_dims(sampled_run, PPs, lp, rp, bounds, steps, levels, dp, x0_full, every,
                                           int(bool(sampled.delay)), sens, act, noise, prev0, int(record_every),
                                           float(blowup), T_out, X_out, U_out, S_out, TAU_out, QD_out,
                                           sampled.method, law.rates(lp), *law_dims(pp, lp), extra=1)
    info = dict(settings or {})
    info.setdefault("controller", controller.settings())
    info.setdefault("simulation", {"T": float(T), "dt": float(dt), "steps": N, "record_every": int(record_every),
                                   "segments": bounds.tolist(), "dt_stable": choice.dt_stable,
                                   "dt_auto": choice.dt})
    if method == "dopri5":
        info["simulation"].update(adaptive_info)      # "dt": the record grid's step (the automatic RK4 one)

    def build(rows):
        sig = {name: S_out[:rows, i * n:(i + 1) * n] for i, name in enumerate(SIGNALS)}
        u, ua = applied_torque(T_out[:rows], U_out[:rows], n) if method != "dopri5" else (U_out[:rows], None)
        return SimResult(T_out[:rows], X_out[:rows], u, TAU_out[:rows], QD_out[:rows], sig,
                         n, n_par, controller.name, info, law.name, u_applied=ua)

    if status != STATUS_OK:
        names = state_names(n, n_par, law)
        partial = build(r)
        raise DivergenceError(float(T_out[r]), names[idx], float(X_out[r, idx]), partial)
    return build(r)
