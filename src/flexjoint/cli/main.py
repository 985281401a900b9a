"""Command-line interface: `flexjoint paper`, `flexjoint simulate`."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

EXIT_USAGE = 2
EXIT_DIVERGED = 3


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and a non-zero exit."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        sys.exit(EXIT_USAGE)


def _positive(kind=float):
    def conv(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
        return v
    return conv


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="flexjoint", description="Simulate, control and study flexible-joint robot manipulators.")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    sub.required = True

    pp = sub.add_parser("paper", help="reproduce the paper's section 6 (Table I and Figs. 3-6)")
    pp.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    pp.add_argument("--stiffness", type=_positive(), default=1e4, help="joint stiffness k, K = k I (default 1e4)")
    pp.add_argument("--dt", type=_positive(), default=1e-4, help="RK4 step in s (default 1e-4)")
    pp.add_argument("--T", type=_positive(), default=3.0, help="duration in s (default 3)")
    pp.add_argument("--p-hat0-scale", type=_positive(), default=1.0, help="P_hat(0) = scale * P (default 1)")
    pp.add_argument("--filter-init", choices=["bumpless", "zero"], default="bumpless")
    pp.add_argument("--quiet", action="store_true", help="print only the table")

    sub.add_parser("scenarios", help="list the packaged scenarios")

    pr = sub.add_parser("run", help="run a scenario file (or a packaged scenario's name)")
    pr.add_argument("scenario", help="a TOML file, or the name of a packaged scenario (see 'flexjoint scenarios')")
    pr.add_argument("--out", required=True, help="output folder")
    pr.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key, e.g. --set plant.stiffness=3000 (VALUE is TOML)")

    ps = sub.add_parser("simulate", help="one closed-loop run on the section-6 arm; writes signals and metrics")
    ps.add_argument("--controller", default="ra-oftc", help="ra-oftc or rac (default ra-oftc)")
    ps.add_argument("--reading", default="implementable", help="RA-OFTC reading: implementable or paper")
    ps.add_argument("--regressor", default=None, help="improved or standard")
    ps.add_argument("--stiffness", type=_positive(), default=1e4)
    ps.add_argument("--dt", type=_positive(), default=1e-4)
    ps.add_argument("--T", type=_positive(), default=3.0)
    ps.add_argument("--no-disturbance", action="store_true")
    ps.add_argument("--out", required=True, help="output folder")
    return p


def _cmd_paper(args) -> int:
    from ..report.paper import run_paper, write_paper_outputs
    from ..report.table1 import table1_markdown, table1_rows
    from ..scenarios.paper import PaperScenario

    say = (lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    sc = PaperScenario(stiffness=args.stiffness, T=args.T, dt=args.dt, P_hat0_scale=args.p_hat0_scale,
                       filter_init=args.filter_init)
    t0 = time.perf_counter()
    say("flexjoint paper: compiling the engine on first use (cached afterwards) ...")
    run = run_paper(sc, progress=say)
    written = write_paper_outputs(run, Path(args.out))
    print(table1_markdown(table1_rows(run["metrics"])))
    say(f"wrote {len(written)} files to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_simulate(args) -> int:
    from ..controllers.specs import controller_from_name
    from ..metrics.table1 import table1_metrics, to_jsonable
    from ..models import FlexibleJointPlant, two_link
    from ..simulation import Disturbance, section6_disturbance, section6_reference, simulate

    kw = {}
    if args.controller.lower() == "ra-oftc":
        kw["reading"] = args.reading
    if args.regressor:
        kw["regressor"] = args.regressor
    spec = controller_from_name(args.controller, **kw)
    plant = FlexibleJointPlant(two_link(), K=args.stiffness)
    ref = section6_reference()
    dist = Disturbance(n=2) if args.no_disturbance else section6_disturbance()
    r = simulate(plant, spec, ref, dist, T=args.T, dt=args.dt)
    m = table1_metrics(r, ref.peak_amplitude())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    r.to_csv(out / "signals.csv")
    r.to_npz(out / "signals.npz")
    (out / "metrics.json").write_text(json.dumps({"settings": r.settings, "metrics": to_jsonable(m)}, indent=2,
                                                 default=str))
    for k, v in m.items():
        print(f"{k:26s} {v}")
    return 0


def _overrides(data: dict, sets) -> dict:
    import tomllib

    from ..scenarios.schema import ScenarioError, set_path
    for item in sets:
        if "=" not in item:
            raise ScenarioError(f"--set: expected KEY=VALUE, got {item!r}")
        key, val = item.split("=", 1)
        try:
            v = tomllib.loads(f"v = {val}")["v"]
        except tomllib.TOMLDecodeError:
            v = val
        data = set_path(data, key.strip(), v)
    return data


def _cmd_scenarios(args) -> int:
    from ..scenarios.schema import load_packaged, packaged
    for name in packaged():
        sc = load_packaged(name)
        print(f"{name:16s} {sc.controller.name:8s} {sc.model.description}")
    return 0


def _cmd_run(args) -> int:
    import tomllib

    from ..metrics.table1 import table1_metrics
    from ..report.run import write_run_outputs
    from ..scenarios.schema import ScenarioError, build, packaged, packaged_data
    from ..simulation import simulate

    p = Path(args.scenario)
    if p.is_file():
        try:
            data = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"scenario: {p.name} is not valid TOML ({str(exc).splitlines()[0]})") from None
        source, base = str(p), p.parent
    elif args.scenario in packaged():
        data, source, base = packaged_data(args.scenario), f"packaged:{args.scenario}", None
    else:
        raise ScenarioError(f"scenario: no such file {args.scenario!r} (packaged: {', '.join(packaged())})")
    sc = build(_overrides(data, args.set), source, base)
    s = sc.model.simulation
    print(f"flexjoint run: {sc.name} ({sc.controller.name}), T = {s.T:g} s ...", file=sys.stderr, flush=True)
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=s.T, dt=s.dt, x0=sc.x0,
                 record_every=s.record_every, rtol=s.rtol, settings={"scenario": sc.as_dict(),
                                                                      "controller": sc.controller.settings()})
    m = table1_metrics(r, sc.reference.peak_amplitude(), sc.metric_settings())
    written = write_run_outputs(sc, r, m, Path(args.out))
    for k, v in m.items():
        print(f"{k:26s} {v}")
    print(f"wrote {len(written)} files to {args.out}", file=sys.stderr)
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from ..simulation.result import DivergenceError
    try:
        if args.command == "paper":
            return _cmd_paper(args)
        if args.command == "simulate":
            return _cmd_simulate(args)
        if args.command == "scenarios":
            return _cmd_scenarios(args)
        if args.command == "run":
            return _cmd_run(args)
    except DivergenceError as exc:
        print(f"flexjoint: error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except (ValueError, FileNotFoundError) as exc:
        print(f"flexjoint: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
