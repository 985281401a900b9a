"""The closed loop on MuJoCo (simulation/mujoco_plant.py): its cost per sample against MuJoCo's own mj_step,
and the cross-check figures of docs/fidelity.md, in one process.

    python benchmarks/mujoco_loop.py [--repeat 5] [--T 1.0]          # the speed table (Markdown) on stdout
    python benchmarks/mujoco_loop.py --report [--out docs/performance.md]
    python benchmarks/mujoco_loop.py --fidelity                      # the figures of docs/fidelity.md, section 6

Speed, per robot (the two-link arm of the paper scenario, the 3-link arm and the Panda of their packaged
scenarios, RA-OFTC), the controller at 10 kHz, MuJoCo's RK4 at 1e-4 s (one step per sample):

  (m1) ``mujoco.mj_step(m, d, N)``: MuJoCo alone on the same model, N steps in one call (its floor);
  (m2) ``simulate(..., physics="mujoco", control_rate=1e4)``: the whole run (model built, law, recording at
       record_every = 10, as the Panda scenario records), wall time per sample;
  (m3) the lean loop a user writes in Python: ``Controller.step`` + ``mj_step`` per sample, q and u kept
       (leaner than this project's former Python loop, which also recorded the signals and q_d), per sample;
  (m4) ``Controller.step`` alone from Python, per call.

Wall times are the median of --repeat runs after a warm-up; ratios are taken in the same process.  The
machine's load average is printed with the table: on a shared machine compare ratios, not times.
``--report`` replaces the section between the markers below in docs/performance.md (benchmarks/run.py writes
the rest of that page and calls :func:`mujoco_report` for this section).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from _timing import median_time as _median   # benchmarks/_timing.py: the benchmarks' one timer

HERE = Path(__file__).resolve().parent
BEGIN = "<!-- mujoco benchmark: begin (benchmarks/mujoco_loop.py --report writes this section) -->"
END = "<!-- mujoco benchmark: end -->"
ROBOTS = {"two-link": "paper", "three-link": "three-link-tracking", "panda": "panda-flexible"}
#: the gains these figures were measured with (docs/fidelity.md, section 6): RA-OFTC with section 6's gains but
#: K_s = 20 on the URDF arms, the composite law with its textbook gains (docs/controllers.md), written out
MEASURED_GAINS = {"ra-oftc": dict(Lambda=20.0, Ks=20.0, Gamma=1000.0, Gamma_d=20.0, KP=1.0, KD=0.01, A1=1000.0,
                                  B1=1000.0, A2=1000.0, B2=1000.0),
                  "spong-composite": dict(KP_slow=400.0, KD_slow=40.0, Kv_fast=0.45)}


def _pinned(d, law):
    """Scenario data ``d`` run by ``law`` with the gains the figures were measured with (MEASURED_GAINS); the
    paper scenario's RA-OFTC keeps its own (section 6's)."""
    from flexjoint.scenarios.schema import set_path
    if law == "ra-oftc" and d["plant"].get("robot", "two-link") == "two-link":
        return d
    return set_path(d, "controller", {"kind": law, "gains": dict(MEASURED_GAINS.get(law, {}))})


def _scenario(name, law=None, T=None, record_every=None, J=None, K=None):
    from flexjoint.scenarios.schema import build, packaged_data, set_path
    d = packaged_data(ROBOTS[name])
    d = _pinned(d, law or d["controller"]["kind"])
    for key, v in (("simulation.T", T), ("simulation.record_every", record_every), ("plant.J", J),
                   ("plant.stiffness", K)):
        if v is not None:
            d = set_path(d, key, v)
    return build(d)


#: the UR5 of example-robot-data in the Panda scenario's setting (docs/fidelity.md's closed-loop table): at rest
#: at UR5_Q0 on the reference q_d = q0 - 0.2 + 0.2 cos(pi t), ASSUMED motor data
UR5_Q0 = [0.3, -1.2, 1.3, -1.6, -1.4, 0.2]
UR5_J = [0.3, 0.3, 0.25, 0.1, 0.1, 0.08]
UR5_K = [1.2e4, 1.1e4, 1e4, 6e3, 5e3, 4e3]


def _ur5_scenario(law, T):
    from flexjoint.models.robots import example_robot_urdf
    from flexjoint.scenarios.schema import build, packaged_data, set_path
    d = packaged_data("panda-flexible")
    d = set_path(d, "plant.robot", {"urdf": str(example_robot_urdf("ur_description/urdf/ur5_robot.urdf"))})
    for key, v in (("initial.q", UR5_Q0), ("reference.offset", [v - 0.2 for v in UR5_Q0]), ("plant.J", UR5_J),
                   ("plant.stiffness", UR5_K), ("simulation.T", T), ("simulation.record_every", 1)):
        d = set_path(d, key, v)
    return build(_pinned(d, law))


def speed(name: str, T: float = 1.0, repeat: int = 5, say=print) -> dict:
    """(m1)-(m4) for robot ``name`` (see the module docstring): us per sample / step / call."""
    import mujoco

    from flexjoint import Controller, simulate
    from flexjoint.models.mujoco_model import MujocoArm
    sc = _scenario(name, T=T, record_every=10)
    samples = int(round(T * 1e4))
    say(f"  {name}: mj_step alone ...")
    arm = MujocoArm(sc.plant, timestep=1e-4)
    m, d = arm.model, arm.data

    def alone():
        arm.set_state(sc.x0, 0.0)
        mujoco.mj_step(m, d, samples)
    m1 = _median(alone, repeat) / samples * 1e6
    say(f"  {name}: simulate(physics='mujoco') ...")
    kw = sc.simulate_kwargs()
    m2 = _median(lambda: simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, physics="mujoco",
                                  control_rate=1e4, T=T, x0=kw["x0"], record_every=10), repeat) / samples * 1e6
    say(f"  {name}: the Python loop ...")
    n = sc.plant.n
    ctrl = Controller(sc.controller, sc.plant, sc.reference)
    Ts = 1e-4
    py_samples = min(samples, 5000)
    rec = np.zeros((py_samples, 4 * n + 2 * n))

    def python_loop():
        arm.set_state(sc.x0, 0.0)
        x = arm.state()
        ctrl.reset(0.0, x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:])
        for k in range(py_samples):
            x = arm.state()
            u = ctrl.step(k * Ts, x[:n], x[n:2 * n], Ts, qdot=x[2 * n:3 * n], thetadot=x[3 * n:])
            d.ctrl[arm.actuators] = u
            mujoco.mj_step(m, d)
            rec[k, :4 * n] = x                              # what the run records
            rec[k, 4 * n:5 * n] = u
    m3 = _median(python_loop, max(1, repeat // 2)) / py_samples * 1e6
    x = sc.x0
    q, th, qd, thd = x[:n].copy(), x[n:2 * n].copy(), x[2 * n:3 * n].copy(), x[3 * n:].copy()
    ctrl.reset(0.0, q, th, qd, thd)
    calls = 20000
    t_ = [0.0]

    def steps():
        # each repeat from a fresh reset: under a frozen measurement the adaptation integrates, and three
        # repeats of 2 s in a row diverge (RA-OFTC on the 3-link arm)
        ctrl.reset(0.0, q, th, qd, thd)
        t_[0] = 0.0
        for k in range(calls):
            t_[0] += Ts
            ctrl.step(t_[0], q, th, Ts, qdot=qd, thetadot=thd)
    m4 = _median(steps, repeat) / calls * 1e6
    return dict(robot=name, n=n, law=sc.controller.name, mj_step=m1, loop=m2, python=m3, controller=m4)


def speed_lines(rows, T, repeat) -> list[str]:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    import mujoco
    lines = [BEGIN, "## The closed loop on MuJoCo\n",
             f"Made by `python benchmarks/mujoco_loop.py --report` on {time.strftime('%Y-%m-%d')} (MuJoCo "
             f"{mujoco.__version__}). Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
             f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1 / 5 / 15 min) when the table was made. "
             f"Controller at 10 kHz, MuJoCo's RK4 at 1e-4 s (one step per sample), {T:g} s runs, median of "
             f"{repeat} after a warm-up. Per sample: (m1) `mujoco.mj_step(m, d, N)` alone on the same model, N steps "
             "in one call; (m2) the whole `simulate(..., physics=\"mujoco\")` run (model built, law, recording "
             "every 10 steps); (m3) the lean loop a user writes in Python, `Controller.step` + `mj_step` per sample, "
             "q and u kept (leaner than this project's former Python loop, which also recorded the signals and "
             "q_d); (m4) `Controller.step` alone from Python. Real time is 100 us per sample.\n",
             "| robot | law | (m1) mj_step alone (us) | (m2) our loop (us) | (m2) / (m1) | (m2): x real time | "
             "(m3) Python loop (us) | (m3) / (m2) | (m4) Controller.step (us) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['robot']} (n = {r['n']}) | {r['law']} | {r['mj_step']:.2f} | {r['loop']:.2f} | "
                     f"{r['loop'] / r['mj_step']:.2f} | {100.0 / r['loop']:.1f} | {r['python']:.1f} | "
                     f"{r['python'] / r['loop']:.1f} | {r['controller']:.2f} |")
    panda = [r for r in rows if r["robot"] == "panda"]
    if panda:
        p = panda[0]
        floor = 100.0 / p["mj_step"]
        lines.append("")
        lines.append(f"Target: the Panda at 10 kHz >= 20 x faster than real time (<= 5 us per sample). Measured "
                     f"{100.0 / p['loop']:.1f} x ({p['loop']:.1f} us per sample): "
                     f"{'met' if 100.0 / p['loop'] >= 20 else 'not met'}. MuJoCo's own RK4 step of this model "
                     f"costs {p['mj_step']:.1f} us here, so no loop around it can pass {floor:.1f} x real time on "
                     f"this machine; the compiled loop runs at {p['mj_step'] / p['loop']:.2f} of mj_step's own speed "
                     f"and {p['python'] / p['loop']:.1f} x faster than the Python loop.")
    lines.append(END)
    return lines


def mujoco_report(quick: bool = False, repeat: int = 5, say=print, T: float | None = None) -> list[str]:
    """The section of docs/performance.md (benchmarks/run.py calls this)."""
    T = T or (0.5 if quick else 1.0)
    rows = [speed(name, T=T, repeat=repeat, say=say) for name in ROBOTS]
    return speed_lines(rows, T, repeat)


def write_section(lines, out: Path) -> None:
    """Replace the section between BEGIN and END in ``out`` (or append it)."""
    text = out.read_text() if out.exists() else ""
    block = "\n".join(lines) + "\n"
    if BEGIN in text and END in text:
        a, b = text.index(BEGIN), text.index(END) + len(END)
        text = text[:a] + block.rstrip("\n") + text[b:]
    else:
        text = text.rstrip("\n") + "\n\n" + block
    out.write_text(text)


# ---- the cross-check figures of docs/fidelity.md ------------------------------------------------------------
def fidelity(say=print, states: int = 1000, T: float = 1.0) -> list[str]:
    """M, C q' + G over ``states`` random states, the replay, and the closed loops (docs/fidelity.md)."""
    from flexjoint import FlexibleJointPlant, simulate
    from flexjoint.metrics import rms
    from flexjoint.models import robots
    from flexjoint.models.mujoco_model import MujocoArm
    from flexjoint.models.urdf import load_urdf
    from flexjoint.simulation.mujoco_plant import mujoco_open_loop
    from flexjoint.simulation.sampled import Sampled, Sensors
    out = ["| robot | n | M(q): max rel. difference | C q' + G | replay: max abs(q_MuJoCo - q_ours) (rad), 1 s |",
           "|---|---|---|---|---|"]
    arms = {"three-link": robots.three_link_arm(), "panda": robots.panda(),
            "ur5": load_urdf(robots.example_robot_urdf("ur_description/urdf/ur5_robot.urdf"))}
    for name, arm in arms.items():
        n = arm.n
        i = np.arange(n)
        plant = FlexibleJointPlant(arm.rigid_model(0.04 + 0.03 * i), K=9e3 - 6e2 * i, damping=0.2 + 0.05 * i,
                                   motor_viscous=0.1 + 0.02 * i)
        mj = MujocoArm(plant)
        rng = np.random.default_rng(1)
        wm = wb = 0.0
        for _ in range(states):
            x = np.concatenate([rng.uniform(-np.pi, np.pi, 2 * n), rng.uniform(-5, 5, 2 * n)])
            mj.set_state(x)
            q, qd = x[:n], x[2 * n:3 * n]
            Mo, bo = plant.rigid.M(q), plant.rigid.Cv(q, qd, qd) + plant.rigid.G(q)
            wm = max(wm, np.abs(mj.M()[:n, :n] - Mo).max() / np.abs(Mo).max())
            wb = max(wb, np.abs(mj.bias()[:n] - bo).max() / np.abs(bo).max())
        rng = np.random.default_rng(n)                     # the replay of tests/test_mujoco_arms.py
        q0 = rng.uniform(-0.6, 0.6, n)
        x = plant.rest_state(q0)
        x0 = x.copy()
        G = plant.rigid.G(q0)
        amp, w = 1.0 + 0.2 * np.abs(G), rng.uniform(3.0, 9.0, n)
        t = np.arange(10001) * 1e-4
        u = G[None, :] + amp[None, :] * np.sin(w[None, :] * t[:, None])
        X = np.zeros((t.size, 4 * n))
        X[0] = x
        for k in range(t.size - 1):
            x = plant.step(x, u[k], 1e-4)
            X[k + 1] = x
        Xm = mujoco_open_loop(plant, t, u, x0=x0, hold="zoh")
        out.append(f"| {name} | {n} | {wm:.1e} | {wb:.1e} | {np.abs(Xm[:, :n] - X[:, :n]).max():.1e} |")
        say(out[-1])
    out += ["", "| robot | law | RMS(e), ours (continuous) | MuJoCo 10 kHz | MuJoCo 1 kHz | MuJoCo - ours "
            "sampled (Sampled engine), 10 / 1 kHz: max abs q (rad), RMS(e) |", "|---|---|---|---|---|---|"]
    for name in ("three-link", "panda", "ur5"):
        for law in ("ra-oftc", "spong-composite"):
            n = 3 if name == "three-link" else 7
            i = np.arange(n)
            J = [float(v) for v in (0.04 + 0.03 * i) * (3.0 if name == "panda" else 2.0)]
            sc = (_ur5_scenario(law, T) if name == "ur5" else
                  _scenario(name, law, T=T, record_every=1, J=J, K=[float(v) for v in 1.1e4 - 6e2 * i]))
            kw = sc.simulate_kwargs()
            r0 = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
            a = rms(r0.t, r0.e)
            cells, diffs = [], []
            for rate in (1e4, 1e3):
                rm = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, physics="mujoco",
                              control_rate=rate, T=T, x0=kw["x0"], record_every=1)
                rs = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance,
                              **dict(kw, sampled=Sampled(rate=rate, sensors=Sensors(ideal_velocity=True))))
                e_s = np.array([sc.reference(tt)[0] for tt in rs.t]) - rs.q
                b = rms(rm.t, rm.e)
                cells.append(f"{b:.6g} ({b / a - 1:+.2%})")
                diffs.append(f"{np.abs(rm.q - rs.q).max():.1e}, {abs(b / rms(rs.t, e_s) - 1):.1e}")
            out.append(f"| {name} | {sc.controller.name} | {a:.6g} | {cells[0]} | {cells[1]} | "
                       f"{diffs[0]} / {diffs[1]} |")
            say(out[-1])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--T", type=float, default=1.0, help="simulated seconds per timed run")
    ap.add_argument("--report", action="store_true", help="write the section into --out")
    ap.add_argument("--out", default=str(HERE.parent / "docs" / "performance.md"))
    ap.add_argument("--fidelity", action="store_true", help="the cross-check figures of docs/fidelity.md")
    args = ap.parse_args(argv)
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    if args.fidelity:
        print("\n".join(fidelity(say=say, T=args.T)))
        return
    lines = mujoco_report(repeat=args.repeat, say=say, T=args.T)
    if args.report:
        write_section(lines, Path(args.out))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
