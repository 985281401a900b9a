"""Command-line interface: `flexjoint paper`, `run`, `simulate`, `sweep`, `check`, `tune`, `compare`, ..."""
from __future__ import annotations

import argparse
import math

import numpy as np
import sys
import time
from pathlib import Path

EXIT_FAILED = 1      # a check failed (check), or some runs of a sweep were refused
EXIT_USAGE = 2       # bad input: nothing was run or written
EXIT_DIVERGED = 3    # a single run diverged


EXIT_INTERRUPTED = 130   # Ctrl-C (128 + SIGINT, as a shell reports it)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump), a non-zero exit and "did you mean" for a misspelled flag."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        sys.exit(EXIT_USAGE)

    def parse_args(self, args=None, namespace=None):
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            self.error("unrecognized arguments: " + " ".join(extras) + _did_you_mean(self, ns, extras))
        return ns


def _did_you_mean(parser, ns, extras) -> str:
    """' (did you mean --stiffness?)' for the first misspelled flag: a flag of the chosen command, or for a
    command that takes --set, a scenario key (--set plant.stiffness=VALUE)."""
    import difflib
    sub = None
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            sub = action.choices.get(getattr(ns, "command", None))
    flags = [o for a in (sub or parser)._actions for o in a.option_strings if o.startswith("--")]
    for token in extras:
        if not token.startswith("--"):
            continue
        word = token.split("=", 1)[0]
        close = difflib.get_close_matches(word, flags, n=1, cutoff=0.75)
        if close:
            return f" (did you mean {close[0]}?)"
        if "--set" in flags:
            keys = _scenario_keys()
            bare = word.lstrip("-").replace("-", "_")
            hit = difflib.get_close_matches(bare, [k.rsplit(".", 1)[-1] for k in keys], n=1, cutoff=0.75)
            if hit:
                key = next(k for k in keys if k.rsplit(".", 1)[-1] == hit[0])
                return f" (did you mean --set {key}=VALUE?)"
    return ""


def _scenario_keys() -> list[str]:
    """The key paths of the packaged paper scenario (what --set takes), e.g. plant.stiffness."""
    from ..scenarios.schema import packaged_data

    def leaves(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from leaves(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}"
    return sorted(leaves(packaged_data("paper")))


def _positive(kind=float):
    def conv(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"must be positive and finite, got {text!r}")
        return v
    return conv


def _count(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def _finite(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}")
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def _law_names() -> list[str]:
    from ..controllers.registry import names
    return names()


def _plugin_flag(parser) -> None:
    parser.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                        help="import a module (or .py file) that registers a control law, before anything else "
                             "(docs/extending.md, 'Plug-ins'); also $FLEXJOINT_PLUGINS and installed entry points")


def _plugins_named(argv) -> list[str]:
    """The --plugin values of a command line (read before the parser is built: its --controller choices
    include the plug-ins' laws)."""
    out = []
    argv = list(argv)
    for i, a in enumerate(argv):
        if a == "--plugin" and i + 1 < len(argv):
            out.append(argv[i + 1])
        elif a.startswith("--plugin="):
            out.append(a.split("=", 1)[1])
    return out


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__
    p = _Parser(prog="flexjoint", description="Simulate, control and study flexible-joint robot manipulators.")
    p.add_argument("--version", action="version", version=f"flexjoint {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    sub.required = True

    pp = sub.add_parser("paper", help="reproduce the paper's section 6 (Table I and Figs. 3-6)")
    pp.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    pp.add_argument("--stiffness", type=_positive(), default=1e4, help="joint stiffness k, K = k I (default 1e4)")
    pp.add_argument("--dt", type=_positive(), default=1e-4, help="RK4 step in s (default 1e-4)")
    pp.add_argument("--T", type=_positive(), default=3.0, help="duration in s (default 3)")
    pp.add_argument("--p-hat0-scale", type=_positive(), default=1.0, help="P_hat(0) = scale * P (default 1)")
    pp.add_argument("--filter-init", choices=["bumpless", "zero", "rest"], default="bumpless",
                    help="start of the differential filters (default bumpless; docs/fidelity.md)")
    pp.add_argument("--quiet", action="store_true", help="print only the table")

    sub.add_parser("scenarios", help="list the packaged scenarios")

    pr = sub.add_parser("run", help="run a scenario file (or a packaged scenario's name)")
    pr.add_argument("scenario", help="a TOML file, or the name of a packaged scenario (see 'flexjoint scenarios')")
    pr.add_argument("--out", required=True, help="output folder")
    pr.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key, e.g. --set plant.stiffness=3000 (VALUE is TOML)")
    pr.add_argument("--plant", choices=["ours", "mujoco"], default="ours",
                    help="physics: our engine (default) or MuJoCo's model of the same robot")
    pr.add_argument("--control-rate", type=_positive(), default=None, metavar="HZ",
                    help="with --plant mujoco: controller sample rate, torque held (default 10000)")
    pr.add_argument("--method", choices=["rk4", "dopri5"], default=None,
                    help="integrator: rk4 (fixed steps, bit-reproducible) or dopri5 (error-controlled, continuous "
                         "runs, no dt); default the scenario's simulation.method (rk4)")

    pw = sub.add_parser("sweep", help="run a sweep file (grid / random over key paths); one Parquet row per run")
    pw.add_argument("sweep", help="a sweep TOML file (or a scenario file / packaged name, with --grid)")
    pw.add_argument("--out", default=None, help="Parquet file (default: SWEEP.parquet in the current folder)")
    pw.add_argument("--grid", action="append", default=[], metavar="KEY=[V1,V2,...]",
                    help="add a grid axis, e.g. --grid plant.stiffness=[1000,3000,10000]")
    pw.add_argument("--controllers", default=None, help="comma list, e.g. ra-oftc,rac")
    pw.add_argument("--dask", default=None, metavar="ADDRESS", help="run on this Dask scheduler")
    pw.add_argument("--chunk", type=_positive(int), default=16, help="runs per compiled batch call")
    pw.add_argument("--dt", type=_positive(), default=None, help="one RK4 step for every run")
    pw.add_argument("--quiet", action="store_true", help="no progress bar")

    pl = sub.add_parser("plot", help="draw a sweep: stability map or metric against parameter")
    pl.add_argument("parquet", help="the Parquet file a sweep wrote")
    pl.add_argument("--out", default=None, help="PNG (default: next to the Parquet file)")
    pl.add_argument("--metric", default="rms[all]",
                    help="the column that colours the map, e.g. rms[1], max_torque[2] (default rms[all])")
    pl.add_argument("--x", default=None, help="swept key on the x axis")
    pl.add_argument("--y", default=None, help="swept key on the y axis")

    from ..studies.catalogue import study_names
    pt = sub.add_parser("study", help="run a packaged study (sweep + figure + findings)")
    pt.add_argument("name", help=f"{', '.join(study_names())} (or 'list')")
    pt.add_argument("--out", default="results/studies", help="output folder (default results/studies)")
    pt.add_argument("--dask", default=None, metavar="ADDRESS", help="run on this Dask scheduler")

    pm = sub.add_parser("compare", help="every registered controller over a scenario set or over arms: league "
                                        "tables and HTML page")
    pm.add_argument("--controllers", default=None, help="comma list (default: every registered controller)")
    pm.add_argument("--scenarios", default=None,
                    help="comma list of paper, soft-joints, model-error, payload, encoders (default: all)")
    pm.add_argument("--robots", default=None,
                    help="compare across arms instead: comma list of packaged robots (two-link, three-link, panda), "
                         "URDF / MJCF files (each gets the out-of-the-box task) or scenario files / packaged "
                         "robot scenarios (run as they are); every law at its design rule's gains")
    pm.add_argument("--tune-budget", type=_count, default=None,
                    help="with --robots: a second league after tuning each (law, arm) with this many evaluations "
                         "(flexjoint tune; default 40, 0 for none)")
    pm.add_argument("--tune-popsize", type=_positive(int), default=8, help="tuning population (default 8, >= 5)")
    pm.add_argument("--seed", type=int, default=0, help="seed of the tuning (default 0)")
    pm.add_argument("--out", required=True, help="output folder: league.md, league.csv, compare.html, runs.parquet")
    pm.add_argument("--T", type=_positive(), default=None,
                    help="duration of every run in s (default 3; 4 with --robots: two periods of the task)")
    pm.add_argument("--dask", default=None, metavar="ADDRESS", help="run on this Dask scheduler")
    pm.add_argument("--quiet", action="store_true", help="no progress bar, no table")

    pc = sub.add_parser("check", help="the paper's stability conditions and the Floquet test for a scenario's gains")
    pc.add_argument("scenario", help="a TOML file or a packaged scenario's name")
    pc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key, e.g. --set controller.gains.Ks=60 (VALUE is TOML)")
    pc.add_argument("--no-floquet", action="store_true", help="only the paper's conditions")
    pc.add_argument("--controller", choices=_law_names(), default=None,
                    help="switch the scenario's controller (its own gains: another law's are dropped)")

    pu = sub.add_parser("tune", help="search the gains (differential evolution) subject to the Floquet test")
    pu.add_argument("scenario", help="a TOML file or a packaged scenario's name")
    pu.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key before tuning, e.g. --set plant.stiffness=3000 (VALUE is TOML)")
    pu.add_argument("--out", required=True, help="output folder: tuned.toml, before_after.md, history.json")
    pu.add_argument("--budget", type=_positive(int), default=200,
                    help="evaluations (runs) in all, the same for every law (default 200)")
    pu.add_argument("--popsize", type=_positive(int), default=16, help="members per generation (default 16, >= 5)")
    pu.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    pu.add_argument("--weight", type=_finite, default=0.1, help="weight (>= 0) of max|u|/1000 Nm in the cost")
    pu.add_argument("--margin", type=_finite, default=0.1, help="Floquet: largest modulus below 1 - margin")
    pu.add_argument("--controller", choices=_law_names(), default=None,
                    help="switch the scenario's controller (its own gains: another law's are dropped)")
    pu.add_argument("--quiet", action="store_true", help="no progress output")

    pk = sub.add_parser("compile", help="compile the engines of scenarios ahead of their runs, on every core")
    pk.add_argument("scenarios", nargs="*", default=["paper"],
                    help="scenario files or packaged names (default: paper)")
    pk.add_argument("--controllers", default=None,
                    help="comma list, or 'all' (default: each scenario's own controller)")
    pk.add_argument("--engines", default="simulate,metrics",
                    help="comma list of simulate, batch, sampled, step, metrics, mujoco, or 'all' (default simulate,metrics)")
    pk.add_argument("--literal-n", action="store_true",
                    help="n-DOF robots: compile the robot's own engines with n literal (faster runs, one "
                         "compilation per robot; default: the engines every n-DOF robot shares)")
    pk.add_argument("--jobs", type=_positive(int), default=None, help="processes (default: one per core)")
    pk.add_argument("--quiet", action="store_true", help="no line per job")

    ps = sub.add_parser("simulate", help="one closed-loop run of any robot at its law's design-rule gains; "
                                         "writes signals and metrics")
    ps.add_argument("--robot", default="two-link",
                    help="two-link (default: the section-6 setting), three-link, panda, two-link-urdf, or a URDF / "
                         "MJCF file (the out-of-the-box task: 0.2 rad, 0.5 Hz cosines from rest at mid-range)")
    ps.add_argument("--controller", default="ra-oftc", help=f"one of {', '.join(_law_names())} (default ra-oftc)")
    ps.add_argument("--reading", default=None, help="RA-OFTC reading: implementable (default) or paper")
    ps.add_argument("--regressor", default=None, help="improved or standard")
    ps.add_argument("--stiffness", type=_positive(), default=None,
                    help="joint stiffness k in Nm/rad on every joint (default: 1e4 on the two-link arm, the "
                         "robot's own otherwise)")
    ps.add_argument("--dt", type=_positive(), default=None,
                    help="RK4 step in s (default 1e-4 on the two-link arm, automatic otherwise)")
    ps.add_argument("--T", type=_positive(), default=None,
                    help="duration in s (default 3 on the two-link arm, 4 for the task)")
    ps.add_argument("--no-disturbance", action="store_true", help="leave out the section-6 torque pulses")
    ps.add_argument("--out", required=True, help="output folder")

    pf = sub.add_parser("conform", help="check a registered law through every engine and against its own "
                                        "equations (docs/extending.md, 'Conformance')")
    pf.add_argument("law", help="a registered controller's name (a plug-in's too: --plugin)")
    pf.add_argument("--robot", action="append", default=[], metavar="ROBOT",
                    help="two-link, three-link, panda, or a URDF / MJCF file; repeat for several (default: the "
                         "first three)")
    pf.add_argument("--check", default=None, metavar="NAMES",
                    help="comma list of checks (default: all; see docs/extending.md, 'Conformance')")
    for parser in (pr, pw, pt, pm, pc, pu, pk, ps, pf):
        _plugin_flag(parser)
    return p


def _cmd_paper(args) -> int:
    from ..report.paper import run_paper, write_paper_outputs
    from ..report.table1 import table1_markdown, table1_rows
    from ..scenarios.paper import PaperScenario

    from ..report.outputs import check_out_dir
    from ..simulation.limits import check_run, record_floats
    say = (lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    check_out_dir(args.out)
    sc = PaperScenario(stiffness=args.stiffness, T=args.T, dt=args.dt, P_hat0_scale=args.p_hat0_scale,
                       filter_init=args.filter_init)
    sc.scenario()                                   # validated before the banner
    check_run(args.T, args.dt, floats_per_record=record_floats(2), runs=3)
    t0 = time.perf_counter()
    say("flexjoint paper: compiling the engine on first use (cached afterwards) ...")
    run = run_paper(sc, progress=say)
    written = write_paper_outputs(run, Path(args.out))
    print(table1_markdown(table1_rows(run["metrics"])))
    say(f"wrote {len(written)} files to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_conform(args) -> int:
    from ..conformance import ROBOTS, cases, check
    from ..conformance.cases import check_robot
    from ..controllers.registry import get
    law = get(args.law)
    robots = [check_robot(r) for r in args.robot] or list(ROBOTS)
    todo = cases(law.name, robots, args.check.split(",") if args.check else None)
    print(f"flexjoint conform: {law.name} ({law.title}), {len(todo)} checks on {', '.join(robots)}", flush=True)

    def progress(robot, name, outcome, secs):
        print(f"  {robot:12s} {name:16s} {'pass' if outcome == 'pass' else outcome}"
              + (f" ({secs:.1f} s)" if name != "*" else ""), flush=True)
    failures = check(law.name, robots, [c for c in dict.fromkeys(c for _, c in todo)], progress=progress)
    print("result: conforms" if not failures else f"result: {len(failures)} of {len(todo)} checks FAILED")
    return 0 if not failures else EXIT_FAILED


def _cmd_compile(args) -> int:
    from ..controllers.registry import get, names
    from ..scenarios import warm
    from ..scenarios.schema import all_packaged
    engines = list(warm.ENGINES) if args.engines.strip() == "all" else [e.strip() for e in args.engines.split(",")]
    laws = None
    if args.controllers:
        laws = names() if args.controllers.strip() == "all" else [get(c.strip()).name for c in args.controllers.split(",")]
    for s in args.scenarios:
        if s not in all_packaged() and not Path(s).is_file():
            raise ValueError(f"scenario: no packaged scenario or file {s!r}; see 'flexjoint scenarios'")
    jobs = warm.jobs(args.scenarios, laws, engines, specialise=args.literal_n)
    t0 = time.perf_counter()

    def progress(done, total, label, secs):
        if not args.quiet:
            print(f"[{done}/{total}] {label}: {secs:.1f} s", file=sys.stderr, flush=True)
    done = warm.warm(jobs, processes=args.jobs, progress=progress)
    print(f"flexjoint compile: {len(done)} of {len(jobs)} jobs run in {time.perf_counter() - t0:.1f} s "
          f"({len(jobs) - len(done)} cached already); later runs load them from the cache", file=sys.stderr)
    return 0


def simulate_data(args) -> dict:
    """The scenario of `flexjoint simulate`: on the two-link arm the section-6 setting (the paper scenario's
    reference, pulses and start, K = k I), elsewhere the out-of-the-box task of scenarios/task.py (0.2 rad,
    0.5 Hz cosines from rest at mid-range); the law at its design rule's gains (docs/controllers.md)."""
    from dataclasses import fields

    from ..controllers.registry import get
    from ..scenarios.schema import packaged_data, set_path
    from ..scenarios.task import task_data
    law = get(args.controller)
    options = {f.name for f in fields(law.spec)}
    ctrl = {"kind": law.name}
    for flag, key in (("--reading", "reading"), ("--regressor", "regressor")):
        v = getattr(args, key)
        if v is not None and key not in options:
            raise ValueError(f"{flag}: {law.title} has no {key} (an option of the laws that have one); leave "
                             f"{flag} {v} out")
        if v is not None:
            ctrl[key] = v
    if args.robot == "two-link":
        d = packaged_data("paper")
        d = set_path(d, "name", "simulate")
        d = set_path(d, "controller", ctrl)
        d = set_path(d, "plant.stiffness", float(args.stiffness or 1e4))
        if args.no_disturbance:
            d = set_path(d, "disturbance", {})
    else:
        d = task_data(args.robot, controller=law.name, K=args.stiffness)
        d = set_path(d, "controller", ctrl)
    if args.T is not None:
        d = set_path(d, "simulation.T", float(args.T))
    d["simulation"].pop("record_every", None)
    return set_path(d, "simulation.dt", float(args.dt)) if args.dt is not None else d


def _cmd_simulate(args) -> int:
    from ..metrics.kernels import compile_beside
    from ..scenarios.run import warn_effort_excess
    from ..metrics.table1 import format_metrics, table1_metrics, to_jsonable
    from ..report.outputs import NULL_NOTE, check_out_dir, dumps, staged
    from ..scenarios.schema import build
    from ..simulation import simulate
    from ..simulation.limits import check_run, record_floats

    check_out_dir(args.out)
    sc = build(simulate_data(args), "simulate")
    s = sc.model.simulation
    if s.dt is not None:
        check_run(s.T, s.dt, floats_per_record=record_floats(sc.plant.n))
    compile_beside()                   # cold cache: the metrics compile on a second core while the engine does
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
    m = table1_metrics(r, sc.reference.peak_amplitude(), sc.metric_settings())
    warn_effort_excess(sc, r)
    with staged(Path(args.out)) as (tmp, _):
        r.to_csv(tmp / "signals.csv")
        r.to_npz(tmp / "signals.npz")
        (tmp / "metrics.json").write_text(dumps({"settings": r.settings, "scenario": sc.as_dict(),
                                                 "metrics": to_jsonable(m), "null": NULL_NOTE}, indent=2))
    print("\n".join(format_metrics(m)))
    return 0


def _key_value(item: str, flag: str, form: str):
    """KEY=VALUE with VALUE read as TOML; (key, value, parsed?)."""
    import tomllib

    from ..scenarios.schema import ScenarioError
    if "=" not in item:
        raise ScenarioError(f"{flag}: expected {form}, got {item!r}")
    key, val = item.split("=", 1)
    key = key.strip()
    if not key or any(not part.strip() for part in key.replace("|", ".").split(".")):
        raise ScenarioError(f"{flag}: {item!r} has no key path before '='; expected {form}")
    try:
        return key, tomllib.loads(f"v = {val}")["v"], True
    except tomllib.TOMLDecodeError:
        return key, val, False


def _overrides(data: dict, sets, say=None) -> dict:
    """``data`` with the --set items applied in order; a controller.kind that changes the law switches it first
    (scenarios/schema.py::switch_law: the other law's gains are dropped) and says so in one line on stderr."""
    from ..scenarios.schema import set_path
    items = [_key_value(item, "--set", "KEY=VALUE") for item in sets]
    kinds = [v for k, v, _ in items if k == "controller.kind"]
    if kinds:
        data = _switch(data, kinds[-1], say)
    for key, v, _ in items:
        if key != "controller.kind":
            data = set_path(data, key, v)
    return data


def _switch(data: dict, kind, say=None) -> dict:
    """``data`` run by the law ``kind``, its own gains only; one line on stderr naming what was dropped."""
    from ..scenarios.schema import ScenarioError, set_path, switch_law, switch_note
    from ..controllers.registry import names
    if not isinstance(kind, str) or kind not in names():
        return set_path(data, "controller.kind", kind)         # refused by the scenario's checks, in one line
    old = data.get("controller", {}).get("kind", "ra-oftc") if isinstance(data.get("controller"), dict) else None
    if old is None:
        raise ScenarioError("controller: must be a table")
    out, kept, dropped = switch_law(data, kind)
    if old != kind:
        (say or _note)(switch_note(old, kind, kept, dropped))
    return out


def _note(line: str) -> None:
    print(f"flexjoint: note: {line}", file=sys.stderr, flush=True)


def _cmd_scenarios(args) -> int:
    import warnings
    from ..scenarios.schema import ScenarioError, load_packaged, packaged, packaged_data, robot_scenarios
    with warnings.catch_warnings():          # a listing runs nothing: a scenario's design warnings are for its run
        warnings.simplefilter("ignore")
        for name in packaged():
            sc = load_packaged(name)
            print(f"{name:19s} {sc.controller.name:8s} {sc.model.description}")
        for name in robot_scenarios():          # URDF robots: need Pinocchio (flexjoint[robots])
            try:
                sc = load_packaged(name)
                print(f"{name:19s} {sc.controller.name:8s} {sc.model.description}")
            except ScenarioError as exc:
                data = packaged_data(name)
                print(f"{name:19s} {'-':8s} {data.get('description', '')} (not available here: {exc.problems[0]})")
    return 0


def _cmd_run(args) -> int:
    from ..metrics.kernels import compile_beside
    from ..scenarios.run import warn_effort_excess
    from ..metrics.table1 import format_metrics, table1_metrics
    from ..report.run import write_run_outputs
    from ..simulation import simulate

    from ..report.outputs import check_out_dir
    from ..simulation.limits import check_run, record_floats
    if args.control_rate is not None and args.plant != "mujoco":
        raise ValueError(f"--control-rate: only with --plant mujoco; for sampled-data control on our engine set "
                         f"the scenario key simulation.control_rate (--set simulation.control_rate="
                         f"{args.control_rate:g})")
    check_out_dir(args.out)
    rate = None
    if args.plant == "mujoco":              # the rules design for the rate the MuJoCo loop samples at (DR3, DR3a)
        from ..simulation.mujoco_plant import CONTROL_RATE_DEFAULT
        rate = args.control_rate or CONTROL_RATE_DEFAULT
    sc = _load_for_run(args.scenario, args.set, args.method, control_rate=rate)
    s = sc.model.simulation
    if args.plant == "mujoco" and s.method == "dopri5":
        what = "--method dopri5" if args.method else 'simulation.method = "dopri5"'
        raise ValueError(f"--plant mujoco: MuJoCo steps with its own RK4 at a fixed timestep; drop {what}, or "
                         f"run on our engine (--plant ours)")
    if args.plant == "mujoco":                  # the guard counts the MuJoCo loop's real cost, before the banner
        from ..simulation.mujoco_plant import CONTROL_RATE_DEFAULT, _sample_grid, check_mujoco_run
        _, step, sub, samples = _sample_grid(s.T, s.dt, args.control_rate or CONTROL_RATE_DEFAULT)
        check_mujoco_run(s.T, step, samples, sub, sc.plant.n, s.record_every)
    elif s.dt is not None:
        check_run(s.T, s.dt, floats_per_record=record_floats(sc.plant.n), record_every=s.record_every)
    print(f"flexjoint run: {sc.name} ({sc.controller.name}), T = {s.T:g} s ...", file=sys.stderr, flush=True)
    compile_beside()                   # cold cache: the metrics compile on a second core while the engine does
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs(),
                 physics=args.plant, control_rate=args.control_rate, progress=args.plant == "mujoco",
                 settings={"scenario": sc.as_dict(), "controller": sc.controller.settings()})
    m = table1_metrics(r, sc.reference.peak_amplitude(), sc.metric_settings())
    warn_effort_excess(sc, r)
    written = write_run_outputs(sc, r, m, Path(args.out))
    print("\n".join(format_metrics(m)))
    print(f"wrote {len(written)} files to {args.out}", file=sys.stderr)
    return 0


def _cmd_sweep(args) -> int:
    from ..report.outputs import check_out_file
    from ..scenarios.schema import ScenarioError
    from ..studies.sweep import CONTROLLERS, check_axes, load_sweep, run_sweep, summary, warn
    out = check_out_file(args.out if args.out is not None else f"{Path(args.sweep).stem}.parquet")
    spec = load_sweep(args.sweep)
    for g in args.grid:
        k, vals, parsed = _key_value(g, "--grid", "KEY=[V1,V2,...]")
        if not parsed or not isinstance(vals, list) or not vals:
            raise ScenarioError(f"--grid {k}: values must be a non-empty TOML list like [1, 2, 3], got {vals!r}")
        if k in spec.grid:
            warn(f"--grid {k}: replaces the sweep file's axis {spec.grid[k]!r}")
        spec.grid[k] = vals
    check_axes(spec.grid, spec.ranges, spec.samples, where="sweep")
    if args.controllers:
        spec.controllers = [c.strip() for c in args.controllers.split(",")]
        for c in spec.controllers:
            if c not in CONTROLLERS:
                raise ScenarioError(f"--controllers: unknown controller {c!r}; choose from "
                                    f"{', '.join(CONTROLLERS)}")
        if len(set(spec.controllers)) != len(spec.controllers):
            raise ScenarioError("--controllers: a controller is listed twice; list each once")
    df = run_sweep(spec, out, chunk=args.chunk, dask_address=args.dask, progress=not args.quiet, dt=args.dt)
    runs, nd, ne = summary(df)
    print(f"{runs} runs in {out} ({nd} diverged, {ne} refused)")
    if ne:
        first = next(e for e in df["error"].fillna("").astype(str) if e)
        print(f"flexjoint: error: sweep: {ne} of {runs} runs were refused (first: {first}); see the 'error' column "
              f"of {out}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def _cmd_plot(args) -> int:
    import pandas as pd

    from ..studies.plot import plot_sweep
    p = Path(args.parquet)
    if not p.exists():
        raise FileNotFoundError(f"plot: no such file {str(p)!r}")
    from ..report.outputs import check_out_file
    out = check_out_file(args.out if args.out is not None else p.with_suffix(".png"), suffix=".png")
    try:
        df = pd.read_parquet(p)
    except Exception as exc:
        raise ValueError(f"plot: {p.name} is not a readable Parquet file ({str(exc).splitlines()[0][:80]})") from None
    plot_sweep(df, out, metric=args.metric, x=args.x, y=args.y)
    print(f"wrote {out}")
    return 0


def _scenario_data(name):
    """(data, source, folder) of a scenario file or a packaged scenario's name; the folder resolves the
    scenario's relative paths (a URDF, a CSV reference)."""
    from ..scenarios.schema import ScenarioError, all_packaged, packaged_data, read_toml
    p = Path(name)
    if p.is_file():
        return read_toml(p), str(p), p.parent.resolve()
    if name in all_packaged():
        return packaged_data(name), f"packaged:{name}", None
    raise ScenarioError(f"scenario: no such file {name!r} (packaged: {', '.join(all_packaged())})")


def _load_for_run(name, sets, method=None, control_rate=None):
    """The scenario of ``flexjoint run``: --set applied, then --method; --method dopri5 drops the scenario's
    fixed simulation.dt (the pair chooses its own steps) and says so in one line on stderr."""
    from ..scenarios.schema import build, set_path
    data, source, base = _scenario_data(name)
    data = _overrides(data, sets)
    if method:
        data = set_path(data, "simulation.method", method)
        sim = data.get("simulation") or {}
        if method == "dopri5" and sim.get("dt") is not None and sim.get("control_rate") is None:
            print(f"flexjoint run: --method dopri5 chooses its own steps: the scenario's simulation.dt = "
                  f"{sim['dt']:g} s is not used", file=sys.stderr)
            data = dict(data, simulation={k: v for k, v in sim.items() if k != "dt"})
    return build(data, source, base, control_rate=control_rate)


def _load_with_overrides(name, sets, controller=None):
    from ..scenarios.schema import build
    data, source, base = _scenario_data(name)
    if controller:
        data = _switch(data, controller)
    return build(_overrides(data, sets), source, base)


def _cmd_check(args) -> int:
    from ..controllers.registry import law_of_spec
    from ..simulation import DivergenceError, simulate
    from ..stability import ASSUMPTIONS, closed_loop_floquet, frozen_time_eigenvalues, paper_conditions
    from ..stability.floquet import reference_period
    sc = _load_with_overrides(args.scenario, args.set, args.controller)
    law = law_of_spec(sc.controller)
    n = sc.plant.n
    ok = True
    if law.conditions is not None:
        conds = paper_conditions(sc.nominal or sc.plant, sc.controller, sc.x0[:n])
        print(f"{sc.name} ({sc.controller.name}): the paper's sufficient conditions (section 5)")
        print(f"  {'eq.':15s} {'joint':5s} {'value':>12s} {'bound':>12s} {'margin':>12s}  result  condition")
        for c in conds:
            print(f"  {c.eq:15s} {c.joint!s:5s} {c.value:12.5g} {c.bound:12.5g} {c.margin:12.5g}  "
                  f"{'pass' if c.passed else 'FAIL':6s}  {c.text}")
        ok = all(c.passed for c in conds)
        print("  not checked (assumed by the proof):")
        for a in ASSUMPTIONS:
            print(f"    - {a}")
    else:
        print(f"{sc.name} ({sc.controller.name}): the paper states sufficient conditions for RA-OFTC and RAC only; "
              f"{law.title} has none, so the Floquet test decides")
    x0 = sc.x0
    where = "from the scenario's initial state"
    if not args.no_floquet:
        if reference_period(sc.reference) is not None:
            fr = closed_loop_floquet(sc.plant, sc.controller, sc.reference, x0=x0, nominal=sc.nominal,
                                     dt=sc.model.simulation.dt, progress=True)
            if fr.diverged_at is not None:
                print(f"Floquet test: UNSTABLE, the closed loop {where} diverges at t = {fr.diverged_at:.4g} s before "
                      "reaching a periodic steady state")
            else:
                print(f"Floquet test (period {fr.period:.4g} s, settled {where}, estimates frozen): largest "
                      f"multiplier modulus {fr.max_modulus:.4g} -> {'stable' if fr.stable else 'UNSTABLE'} "
                      f"(orbit residual {fr.orbit_residual:.2g})")
            ok = ok and fr.stable
        else:
            T = sc.model.simulation.T
            try:
                ev = frozen_time_eigenvalues(sc.plant, sc.controller, sc.reference, sc.disturbance, T=T, x0=x0,
                                             nominal=sc.nominal, dt=sc.model.simulation.dt)
            except DivergenceError as exc:
                print(f"frozen-time eigenvalues: none, the run {where} diverges at t = {exc.t:.4g} s")
                ok = False
            else:
                worst = max(float(np.max(e.real)) for _, e in ev)
                print(f"frozen-time eigenvalues (a heuristic, the reference is not periodic; {where}): largest real "
                      f"part {worst:.4g} rad/s over {len(ev)} instants")
                try:
                    simulate(sc.plant, sc.controller, sc.reference, sc.disturbance,
                             **dict(sc.simulate_kwargs(), record_every=10 ** 9))
                    print(f"simulation {where} over [0, {T:g}] s: bounded")
                except DivergenceError as exc:
                    print(f"simulation {where}: DIVERGES at t = {exc.t:.4g} s")
                    ok = False
    print("result:", "all checks pass" if ok else "a check FAILED")
    return 0 if ok else 1


def _cmd_tune(args) -> int:
    from ..metrics.table1 import table1_metrics
    from ..report.outputs import check_out_dir, dumps, staged
    from ..scenarios.schema import build
    from ..simulation import DivergenceError, simulate
    from ..stability.tuning import absolute_paths, check_tune_options, dump_toml, tune
    check_tune_options(weight=args.weight, margin=args.margin, budget=args.budget, popsize=args.popsize)
    check_out_dir(args.out)
    data, source, base = _scenario_data(args.scenario)
    if args.controller:
        data = _switch(data, args.controller)
    data = _overrides(data, args.set)
    sc = build(data, source, base)                     # validated, in the scenario's own folder
    res = tune(data, weight=args.weight, margin=args.margin, budget=args.budget, popsize=args.popsize,
               seed=args.seed, progress=not args.quiet, base_dir=base)
    tuned = build(res.data, "tuned")
    rows = []
    for label, s_ in (("before", sc), ("after", tuned)):
        try:
            r = simulate(s_.plant, s_.controller, s_.reference, s_.disturbance, **s_.simulate_kwargs())
            rows.append((label, table1_metrics(r, s_.reference.peak_amplitude(), s_.metric_settings())))
        except DivergenceError as exc:          # divergence is a result here, not an error
            rows.append((label, {"diverged": f"at t = {exc.t:.4g} s ({exc.signal})"}))
    keys = list(dict.fromkeys(k for _, m in rows for k in m))
    md = ["| criterion | before | after |", "|---|---|---|"]
    for k in keys:
        md.append(f"| {k} | {rows[0][1].get(k, '-')} | {rows[1][1].get(k, '-')} |")
    where = "factors on the design rule's gains" if res.relative else "the gains"
    with staged(Path(args.out)) as (tmp, _):
        (tmp / "tuned.toml").write_text(f"# tuned by flexjoint tune (seed {args.seed}, budget {args.budget} "
                                        f"evaluations, population {args.popsize}, weight {args.weight}, margin "
                                        f"{args.margin}; searched {where}); cost {res.cost:.6g}, Floquet "
                                        f"{res.floquet:.4g}\n" + dump_toml(absolute_paths(res.data, base)) + "\n")
        (tmp / "before_after.md").write_text("\n".join(md) + "\n")
        (tmp / "history.json").write_text(dumps({"gains": res.gains, "cost": res.cost, "start_cost": res.start_cost,
                                                 "floquet": res.floquet, "evaluations": res.evaluations,
                                                 "floquet_tests": res.floquet_tests, "history": res.history},
                                                indent=2))
    print(f"tuned {sc.controller.name}: cost {res.cost:.6g} (start {res.start_cost:.6g}; Floquet {res.floquet:.3g}) "
          f"after {res.evaluations} evaluations")
    for k, v in res.gains.items():
        shown = f"{v:.5g}" if isinstance(v, float) else "[" + ", ".join(f"{x:.5g}" for x in v) + "]"
        print(f"  {k} = {shown}")
    print("\n".join(md))
    return 0


def _cmd_study(args) -> int:
    from ..report.outputs import check_out_dir
    from ..studies.catalogue import run_study
    if args.name != "list":
        check_out_dir(args.out)
    return run_study(args.name, Path(args.out), dask_address=args.dask)


def _cmd_compare(args) -> int:
    from ..studies.compare import overall_markdown, run_compare
    split = (lambda v: None if v is None else v.split(","))
    robots = split(args.robots)
    if args.tune_budget is not None and not robots:
        raise ValueError("--tune-budget: only with --robots (the tuned league compares arms)")
    budget = (40 if args.tune_budget is None else args.tune_budget) if robots else 0
    r = run_compare(args.out, controllers=split(args.controllers), scenarios=split(args.scenarios), T=args.T,
                    dask_address=args.dask, progress=not args.quiet, robots=robots, tune_budget=budget,
                    tune_popsize=args.tune_popsize, tune_seed=args.seed)
    if not args.quiet:
        print(overall_markdown(r.overall, r.scenarios))
        if r.tuned is not None:
            print(f"\nafter tuning ({r.tuning['budget']} evaluations per law and arm):")
            print(overall_markdown(r.tuned[2], r.scenarios))
    total = len(r.runs) + (len(r.tuned[0]) if r.tuned is not None else 0)
    print(f"wrote {', '.join(str(f) for f in r.files)} ({r.new_runs} runs done now, "
          f"{total - r.new_runs} read back, {r.wall_s:.1f} s)", file=sys.stderr)
    return 0


def _one_line_warning(message, category, filename, lineno, line=None):
    return f"flexjoint: warning: {str(message).splitlines()[0]}\n"


def main(argv=None) -> int:
    import warnings
    shown = warnings.formatwarning
    warnings.formatwarning = _one_line_warning       # for this call only (main() may run inside a program)
    try:
        return _main(argv)
    except KeyboardInterrupt:                        # Ctrl-C, while parsing, loading or running: one line
        words = [str(a) for a in (sys.argv[1:] if argv is None else argv) if not str(a).startswith("-")]
        resumes = bool(words) and words[0] in ("sweep", "compare", "study")
        print("flexjoint: interrupted; " + ("rerun the same command to resume (finished runs are kept)" if resumes
              else "nothing was written"), file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        warnings.formatwarning = shown


def _main(argv) -> int:
    from ..controllers.plugins import PluginError, add_to_env, load_plugins
    named = _plugins_named(sys.argv[1:] if argv is None else argv)
    try:
        load_plugins(named)                   # --plugin, $FLEXJOINT_PLUGINS, entry points: before the parser
    except PluginError as exc:
        print(f"flexjoint: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    add_to_env(named)                         # the processes this command starts import them too
    args = build_parser().parse_args(argv)
    from ..simulation.result import DivergenceError
    try:
        commands = {"paper": _cmd_paper, "simulate": _cmd_simulate, "scenarios": _cmd_scenarios, "run": _cmd_run,
                    "sweep": _cmd_sweep, "plot": _cmd_plot, "study": _cmd_study, "check": _cmd_check,
                    "tune": _cmd_tune, "compare": _cmd_compare, "compile": _cmd_compile, "conform": _cmd_conform}
        return commands[args.command](args)
    except DivergenceError as exc:
        print(f"flexjoint: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except (ValueError, OSError) as exc:       # bad input, or a path the OS refused: one line per problem
        lines = getattr(exc, "problems", None) or str(exc).splitlines() or [type(exc).__name__]
        for line in lines:
            print(f"flexjoint: error: {line}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
