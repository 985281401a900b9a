"""(k) Where a user waits for numba: cold compilation per engine and robot size, a robot never seen, and the
commands cold and warm.

    python benchmarks/compile_times.py          # prints the section of docs/performance.md
    python benchmarks/compile_times.py --numba-flags        # flexjoint/_numba_flags.py on and off
    python benchmarks/compile_times.py --versions OLD/src   # cold compare and paper: another tree against this

Every figure is a fresh process (an interpreter as a user starts it) with a NUMBA_CACHE_DIR of its own:
empty ("cold") or filled by the steps named.  CPU seconds are the process's own (user + system; what the
compilation costs, whatever else the machine does), wall seconds what the user waits.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

#: the engines of a law, in the order a user meets them (each row counts what it adds to the ones above)
ENGINES = ("simulate", "sampled", "step", "batch")

_JOBS = textwrap.dedent("""
    import json, resource, sys, time
    def cpu():
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime
    t0, c0 = time.perf_counter(), cpu()
    import numpy as np
    from flexjoint.controllers.standalone import Controller
    from flexjoint.scenarios import schema
    from flexjoint.simulation.batch import BatchRun, run_batch
    from flexjoint.simulation.sampled import Sampled
    from flexjoint.simulation.simulate import simulate
    print(json.dumps({"what": "import", "cpu": cpu() - c0, "wall": time.perf_counter() - t0}), flush=True)

    def job(name, law, engine):            # the public API only: the same script measures older versions too
        data = dict(schema.packaged_data(name))
        data["controller"] = {"kind": law, **({"gains": {"Ks": 20.0}} if law in ("ra-oftc", "rac")
                                              and name != "paper" else {})}
        sc = schema.build(data)
        p, spec, ref, dist, x0 = sc.plant, sc.controller, sc.reference, sc.disturbance, sc.x0
        dt = 1e-4
        if engine == "simulate":
            simulate(p, spec, ref, dist, T=20 * dt, dt=dt, x0=x0)
        elif engine == "sampled":
            simulate(p, spec, ref, dist, T=20 * dt, dt=dt, x0=x0, sampled=Sampled(rate=2500.0))
        elif engine == "step":
            c = Controller(spec, p, ref)
            n = p.n
            x = np.asarray(x0, float)
            v = dict(qdot=x[2 * n:3 * n], thetadot=x[3 * n:]) if c.full_state else {}
            c.reset(0.0, q=x[:n], theta=x[n:2 * n], **v)
            c.step(dt, q=x[:n], theta=x[n:2 * n], dt=dt, **v)
        else:
            run_batch([BatchRun(p, spec, ref, dist, x0=x0)], T=20 * dt, dt=dt, threads=1)

    for name, law, engine in json.loads(sys.argv[1]):
        t0, c0 = time.perf_counter(), cpu()
        job(name, law, engine)
        print(json.dumps({"what": [name, law, engine], "cpu": cpu() - c0, "wall": time.perf_counter() - t0}),
              flush=True)
""")

#: a 4-DOF arm that no test and no packaged scenario uses: a yaw joint, then three pitch joints; masses,
#: lengths and inertias differ per link (a plausible light arm)
ARM4_URDF = """<?xml version="1.0"?>
<robot name="arm4">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.10"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="120" velocity="3"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 0.05"/><mass value="3.1"/>
    <inertia ixx="0.021" ixy="0" ixz="0" iyy="0.019" iyz="0" izz="0.012"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.12"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="120" velocity="3"/></joint>
  <link name="l2"><inertial><origin xyz="0.18 0 0"/><mass value="2.3"/>
    <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.031" iyz="0" izz="0.030"/></inertial></link>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.36 0 0"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="60" velocity="4"/></joint>
  <link name="l3"><inertial><origin xyz="0.14 0 0"/><mass value="1.4"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.011" iyz="0" izz="0.010"/></inertial></link>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.28 0 0"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="20" velocity="5"/></joint>
  <link name="l4"><inertial><origin xyz="0.05 0 0"/><mass value="0.6"/>
    <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0011"/></inertial></link>
</robot>
"""

ARM4_TOML = """name = "arm4"
description = "A 4-DOF arm never seen before (benchmarks/compile_times.py)"
[plant]
robot = { urdf = "arm4.urdf" }
J = [0.2, 0.15, 0.1, 0.05]
stiffness = [12000.0, 9000.0, 6000.0, 3000.0]
[initial]
q = [0.1, 0.4, -0.6, 0.3]
theta = "rest"
[reference]
kind = "sines"
amplitude = 0.1
omega = 3.141592653589793
phase = 1.5707963267948966
offset = [0.0, 0.3, -0.7, 0.2]
[controller]
kind = "spong-composite"
[simulation]
T = 0.2
dt = 1e-4
"""


def _env(cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, MPLBACKEND="Agg")
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def _jobs(jobs, cache: str, env: dict | None = None) -> list[dict]:
    p = subprocess.run([sys.executable, "-c", _JOBS, json.dumps(jobs)], env={**_env(cache), **(env or {})},
                       capture_output=True, text=True, check=True)
    return [json.loads(ln) for ln in p.stdout.splitlines() if ln.startswith("{")]


def _process(args, cache: str, cwd: str | None = None, env: dict | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flexjoint", *args], env={**_env(cache), **(env or {})}, cwd=cwd,
                   capture_output=True, text=True, check=True)
    return time.perf_counter() - t0


def engine_costs(law: str = "ra-oftc", say=print, env: dict | None = None) -> list[dict]:
    """Cold compilation of each engine of ``law``: the paper's two-link arm (n literal), the 3-link arm (the
    n-DOF engines, n read at run time), then the Panda with the 3-link arm's compilations in the cache.
    ``env``: more environment for the processes (FLEXJOINT_COMPILE_HELPER=0, PYTHONPATH of another version)."""
    rows = []
    with tempfile.TemporaryDirectory() as d:
        say("(k) cold compilation per engine: the two-link arm ...")
        rows += [dict(r, robot="two-link") for r in _jobs([["paper", law, e] for e in ENGINES], d, env)]
    with tempfile.TemporaryDirectory() as d:
        say("(k) cold compilation per engine: the 3-link arm, then the Panda ...")
        rows += [dict(r, robot="3-link") for r in _jobs([["three-link-tracking", law, e] for e in ENGINES], d, env)]
        rows += [dict(r, robot="Panda (after the 3-link arm)")
                 for r in _jobs([["panda-flexible", law, e] for e in ENGINES], d, env)]
    return rows


def new_robot(say=print) -> dict:
    """A 4-DOF arm never seen (0.2 s of Spong's composite law, `flexjoint run`): fully cold, and with the n-DOF engines in
    the cache (after `flexjoint run three-link-tracking`)."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        Path(d, "arm4.urdf").write_text(ARM4_URDF)
        Path(d, "arm4.toml").write_text(ARM4_TOML)
        cache = str(Path(d) / "cache")
        say("(k) a robot never seen, fully cold ...")
        out["cold"] = _process(["run", "arm4.toml", "--out", "o1"], cache, cwd=d)
        out["warm"] = _process(["run", "arm4.toml", "--out", "o2"], cache, cwd=d)
    with tempfile.TemporaryDirectory() as d:
        Path(d, "arm4.urdf").write_text(ARM4_URDF)
        Path(d, "arm4.toml").write_text(ARM4_TOML)
        cache = str(Path(d) / "cache")
        say("(k) a robot never seen, the n-DOF engines cached ...")
        out["after_3link_s"] = _process(["run", "three-link-tracking", "--set", "simulation.T=0.2", "--set",
                                         'controller={kind="spong-composite"}', "--out", "o0"], cache, cwd=d)
        out["cached"] = _process(["run", "arm4.toml", "--out", "o1"], cache, cwd=d)
    return out


def commands(say=print) -> dict:
    """`flexjoint paper` and `flexjoint compare` as processes: cold (empty cache), then warm."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        say("(k) flexjoint paper, cold and warm ...")
        cache = str(Path(d) / "cache")
        out["paper_cold"] = _process(["paper", "--out", str(Path(d) / "p1"), "--quiet"], cache)
        out["paper_warm"] = min(_process(["paper", "--out", str(Path(d) / f"p{i}"), "--quiet"], cache)
                                for i in range(2, 4))
    with tempfile.TemporaryDirectory() as d:
        say("(k) flexjoint compare, cold and warm ...")
        cache = str(Path(d) / "cache")
        out["compare_cold"] = _process(["compare", "--out", str(Path(d) / "c1"), "--quiet"], cache)
        out["compare_warm"] = _process(["compare", "--out", str(Path(d) / "c2"), "--quiet"], cache)
    return out


def numba_flags(say=print, rounds: int = 2) -> list[str]:
    """flexjoint/_numba_flags.py measured: each engine of RA-OFTC on the two-link and the 3-link arm, and a cold
    `flexjoint paper`, with numba's own flag comparisons (FLEXJOINT_NUMBA_FLAGS=0) and with ours, alternating
    in rounds so that both see the same machine.  Returns the lines of a markdown table (CPU s, medians)."""
    import statistics
    cpu: dict = {}
    for k in range(rounds):
        for flags in ("0", "1") if k % 2 == 0 else ("1", "0"):
            env = {"FLEXJOINT_NUMBA_FLAGS": flags, "FLEXJOINT_COMPILE_HELPER": "0"}
            for robot, name in (("two-link", "paper"), ("3-link", "three-link-tracking")):
                say(f"(k) numba flags {flags}, round {k + 1}: {robot} ...")
                with tempfile.TemporaryDirectory() as d:
                    for r in _jobs([[name, "ra-oftc", e] for e in ENGINES], d, env):
                        what = r["what"] if isinstance(r["what"], str) else r["what"][2]
                        cpu.setdefault((robot, what, flags), []).append(r["cpu"])
            with tempfile.TemporaryDirectory() as d:
                say(f"(k) numba flags {flags}, round {k + 1}: flexjoint paper cold ...")
                cpu.setdefault(("`flexjoint paper` cold (wall s, helper on)", "", flags), []).append(
                    _process(["paper", "--out", str(Path(d) / "p"), "--quiet"], str(Path(d) / "c"),
                             env={"FLEXJOINT_NUMBA_FLAGS": flags}))
    L = ["| robot | engine | numba's own (CPU s) | faster flags (CPU s) | ratio |", "|---|---|---|---|---|"]
    for (robot, what, flags) in cpu:
        if flags != "0":
            continue
        a, b = statistics.median(cpu[robot, what, "0"]), statistics.median(cpu[robot, what, "1"])
        L.append(f"| {robot} | {what} | {a:.1f} | {b:.1f} | {b / a:.2f} |")
    return L


def versions(old_src: str, say=print, rounds: int = 1) -> list[str]:
    """Cold `flexjoint compare` and `flexjoint paper` (wall s, an empty cache each), the source tree at
    ``old_src`` (on PYTHONPATH) against this one, alternating so that both see the same machine.  Returns the
    lines of a markdown table (medians over ``rounds``)."""
    import statistics
    walls: dict = {}
    for k in range(rounds):
        for which in ("old", "new") if k % 2 == 0 else ("new", "old"):
            env = {"PYTHONPATH": old_src} if which == "old" else {}
            for what, args in (("`flexjoint compare`", ["compare", "--quiet"]), ("`flexjoint paper`",
                                                                                  ["paper", "--quiet"])):
                with tempfile.TemporaryDirectory() as d:
                    say(f"(k) {which}: {what} cold, round {k + 1} ...")
                    walls.setdefault((what, which), []).append(
                        _process([*args, "--out", str(Path(d) / "o")], str(Path(d) / "c"), env=env))
    L = ["| command, empty cache | before (wall s) | after (wall s) | ratio |", "|---|---|---|---|"]
    for what in ("`flexjoint compare`", "`flexjoint paper`"):
        a, b = statistics.median(walls[what, "old"]), statistics.median(walls[what, "new"])
        L.append(f"| {what} | {a:.1f} | {b:.1f} | {b / a:.2f} |")
    return L


def report(say=print) -> tuple[list[str], dict]:
    """The (k) section of docs/performance.md and its figures."""
    rows = engine_costs(say=say)
    robot = new_robot(say=say)
    cmd = commands(say=say)
    L = ["## Compile time: what a user waits for (k)\n",
         "Each figure is a fresh process with a numba cache of its own (benchmarks/compile_times.py). CPU is the "
         "process's own time (the compilation's cost whatever else the machine does); wall is what a user waits. "
         "The engines of one law (RA-OFTC), each row adding to the rows above it in one process: the single run "
         "(`simulate`: the RK4 loop and the law; its first row holds the imports and the shared kernels), the "
         "sampled-data loop, the standalone `Controller.step`, the batch lanes. The 3-link arm compiles the "
         "engines that every n-DOF robot shares (n read at run time); the Panda then finds them in the cache.\n",
         "| robot | engine | CPU (s) | wall (s) |", "|---|---|---|---|"]
    for r in rows:
        what = r["what"] if isinstance(r["what"], str) else r["what"][2]
        L.append(f"| {r['robot']} | {what} | {r['cpu']:.1f} | {r['wall']:.1f} |")
    L.append("")
    L += ["| what | wall (s) | target |", "|---|---|---|",
          f"| a 4-DOF arm never seen, 0.2 s of Spong's composite law (`flexjoint run`), the n-DOF engines cached (after "
          f"`flexjoint run three-link-tracking`, {robot['after_3link_s']:.1f} s cold) | {robot['cached']:.1f} | <= 5 s |",
          f"| the same, fully cold (empty cache) | {robot['cold']:.1f} | <= 15 s |",
          f"| the same, run again | {robot['warm']:.1f} | |",
          f"| `flexjoint paper`, cold (empty cache) | {cmd['paper_cold']:.1f} | <= 10 s |",
          f"| `flexjoint paper`, warm | {cmd['paper_warm']:.1f} | |",
          f"| `flexjoint compare`, cold (empty cache) | {cmd['compare_cold']:.1f} | <= 45 s |",
          f"| `flexjoint compare`, warm | {cmd['compare_warm']:.1f} | |", ""]
    return L, {"engines": rows, "robot": robot, "commands": cmd}


if __name__ == "__main__":
    if "--versions" in sys.argv:            # --versions OLD_SRC: the commands cold, that tree against this one
        print("\n".join(versions(sys.argv[sys.argv.index("--versions") + 1],
                                  say=lambda m: print(m, file=sys.stderr, flush=True))))
        sys.exit(0)
    if "--numba-flags" in sys.argv:
        print("\n".join(numba_flags(say=lambda m: print(m, file=sys.stderr, flush=True))))
        sys.exit(0)
    lines, _ = report(say=lambda m: print(m, file=sys.stderr, flush=True))
    print("\n".join(lines))
