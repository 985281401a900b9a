"""The conformance checker: any registered law, through every engine and against its own equations
(docs/extending.md, 'Conformance').

    flexjoint conform LAW [--robot two-link --robot my_arm.urdf] [--check reference,shapes] [--plugin my_pkg]

and from Python, in a plug-in's own tests::

    from flexjoint import conformance

    def test_my_law_conforms():
        conformance.assert_conforms("my-law")                 # every check on the three robots

    @conformance.parametrize("my-law")                        # or one pytest test per robot and check
    def test_my_law(robot, check):
        conformance.run_case("my-law", robot, check)

The checks (:data:`CHECKS`, conformance/checks.py and conformance/oracle.py) run on the paper's two-link
arm, the 3-link arm and the Panda (:data:`ROBOTS`; the last two need Pinocchio, the Panda
example-robot-data: without them they are skipped), or on any robot given (a URDF or MJCF path).  The
checks of the law's parameters and registration (:data:`ONCE`) do not depend on the robot and run on the
first robot only.  This package sits with studies/ (it imports simulation, scenarios and below).
"""
from __future__ import annotations

import time

from ..controllers import registry
from . import checks as _c
from .cases import RATE, ROBOTS, Case, robot_case
from .model import RigidReference
from .oracle import Oracle, Point

#: the checks, in the order they run: name -> (function(name, case), what it checks)
CHECKS = {
    "reference": (_c.check_reference, "the kernel against the law's numpy reference: u, d xc/dt, signals, "
                                      "initial state, lanes, filter rates (1e-10)"),
    "shapes": (_c.check_shapes, "packed sizes and header, state and signal sizes, simulate's result"),
    "output-feedback": (_c.check_output_feedback, "an output-feedback law reads no velocity; a full-state law does"),
    "derivative": (_c.check_derivative_reproduces_engine, "Controller.derivative gives the engine's u and signals"),
    "closed-loop": (_c.check_closed_loop_is_the_plant, "the closed loop's plant part is plant.rhs under the law"),
    "determinism": (_c.check_determinism, "two runs are bit-identical"),
    "step-sampled": (_c.check_step_equals_sampled_engine, "Controller.step in a user loop is the Sampled engine"),
    "batch": (_c.check_batch_equals_single, "a batch lane's Table I row is the single run's, bit for bit"),
    "disable-jit": (_c.check_disable_jit, "NUMBA_DISABLE_JIT=1 runs the same arithmetic as the compiled code"),
    "parameters": (_c.check_parameters, "bad values refused in one line naming the key; scenarios build the law"),
    "registry": (_c.check_registry, "lookups, filter rates, state blocks, freeze, tuning space, settings"),
}
#: the checks that do not depend on the robot (run on the first robot of a call only)
ONCE = ("parameters", "registry")

_CASES: dict = {}


def case(robot: str) -> Case:
    """The case of ``robot`` (a packaged robot's name or a URDF / MJCF path), built once per process."""
    if robot not in _CASES:
        _CASES[robot] = robot_case(robot)
    return _CASES[robot]


def _check_names(checks) -> list[str]:
    if checks is None:
        return list(CHECKS)
    out = []
    for c in checks:
        c = c.strip()
        if c not in CHECKS:
            raise ValueError(f"--check: unknown check {c!r}; choose from {', '.join(CHECKS)}")
        out.append(c)
    return out


def cases(law: str, robots=None, checks=None) -> list[tuple[str, str]]:
    """The (robot, check) pairs that :func:`check` runs for ``law``."""
    robots = list(ROBOTS if robots is None else robots)
    names = _check_names(checks)
    return [(r, c) for i, r in enumerate(robots) for c in names if i == 0 or c not in ONCE]


def run_case(law: str, robot: str, check: str) -> None:
    """Run one check of ``law`` on ``robot``; AssertionError (one line) when it fails.  Under pytest, a robot that
    needs what is not installed is skipped."""
    registry.get(law)
    fn = CHECKS[_check_names([check])[0]][0]
    try:
        c = case(robot)
    except ImportError as exc:
        _skip(f"{robot}: {exc}")
        raise
    fn(registry.get(law).name, c)


def _skip(why):
    try:
        import pytest
    except ImportError:
        return
    pytest.skip(why)


def check(law: str, robots=None, checks=None, progress=None) -> list[str]:
    """Every check of ``law`` on ``robots`` (default :data:`ROBOTS`); the failures, one line each.
    ``progress(robot, check, outcome, seconds)`` is called after each (outcome: 'pass', 'skip: why', or the
    failure's line)."""
    name = registry.get(law).name
    failures = []
    unavailable = {}
    for robot, c in cases(name, robots, checks):
        t0 = time.perf_counter()
        if robot in unavailable:
            continue
        try:
            cs = case(robot)
        except ImportError as exc:
            unavailable[robot] = str(exc)
            if progress:
                progress(robot, "*", f"skip: {exc}", 0.0)
            continue
        try:
            CHECKS[c][0](name, cs)
            outcome = "pass"
        except AssertionError as exc:
            outcome = (str(exc).strip().splitlines() or ["failed"])[0]
            failures.append(f"{robot}: {c}: {outcome}")
        except Exception as exc:                                   # noqa: BLE001 (a law that raises fails)
            outcome = f"raised {type(exc).__name__}: {(str(exc).strip().splitlines() or [''])[0]}"
            failures.append(f"{robot}: {c}: {outcome}")
        if progress:
            progress(robot, c, outcome, time.perf_counter() - t0)
    return failures


def assert_conforms(law: str, robots=None, checks=None) -> None:
    """:func:`check`, raising AssertionError with every failure (one line each) if there is one."""
    failures = check(law, robots, checks)
    if failures:
        raise AssertionError(f"{law} does not conform ({len(failures)} failed):\n" + "\n".join(failures))


def parametrize(law: str, robots=None, checks=None):
    """``pytest.mark.parametrize("robot,check", ...)`` over :func:`cases`, ids 'robot-check'."""
    import pytest
    pairs = cases(law, robots, checks)
    return pytest.mark.parametrize("robot,check", pairs, ids=[f"{r}-{c}" for r, c in pairs])


__all__ = ["CHECKS", "ONCE", "ROBOTS", "Case", "Oracle", "Point", "RigidReference", "assert_conforms",
           "case", "cases", "check", "parametrize", "robot_case", "run_case"]
