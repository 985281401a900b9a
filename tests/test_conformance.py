"""Conformance suite: every registered controller, through every engine and against its own equations.

The checks live in the package (flexjoint/conformance: ``flexjoint conform LAW`` and
``conformance.assert_conforms`` run them on a plug-in's law); here they run on every law registered when
this module is imported (``registry.names()``), so that a law gets the whole suite by being registered.
Every law runs with its default parameters on the paper's two-link arm (FlexibleJointPlant(two_link(),
K=1e4), section6_reference(), section6_disturbance()), or with the controller of a packaged scenario named
like the law (conformance/cases.py); every gain left unset is set by the law's design rule for the case.

History of what these checks caught: a stride dropped from one gain read of pd-gravity (the batch check;
its members differ by +-5 % in every float gain, with equal gains it would not have been); a velocity
read added to RA-OFTC's kernel (the output-feedback, shape and NUMBA_DISABLE_JIT checks); the engine before
Law.writes_trig, where the plant of a law that wrote no trig block computed with a stale one (the
closed-loop check).  A bug that keeps the loop stable (the sign of a gravity term, a wrong initial state,
two signals swapped) passed all of those: the reference check (conformance/oracle.py) compares the kernel
with the law's own equations and catches them (tests/test_oracle.py plants seven such bugs).

The end of the file registers a toy law (a motor-side PD, zero state) defined here and shows that it runs
through every check with no other code changed.  It is registered by a module fixture after the names were
collected (so the parametrised tests never see it) and unregistered afterwards.

Cost (2 shared cores): about 10 s with numba's cache warm; a cold cache adds about 20 s of compilation per
law and robot kind (most of it the batch lanes' kernel).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pytest
from numba.extending import register_jitable

import flexjoint  # noqa: F401  (registers the packaged laws)
from flexjoint import conformance
from flexjoint._jit import njit
from flexjoint._layout import work_layout
from flexjoint.conformance import checks as C
from flexjoint.controllers import registry

#: every registered law, collected at import (the toy law below is registered later, by a fixture)
NAMES = registry.names()
TWO = conformance.case("two-link")

#: which laws run on the Panda's engines (its batch compile is the slowest: about 20 s per law on 2 cores)
PANDA_LAWS = ("ra-oftc", "spong-composite")


def arm(robot):
    pytest.importorskip("pinocchio")
    try:
        return conformance.case(robot)
    except ImportError as exc:                       # example-robot-data (flexjoint[robots]) missing
        pytest.skip(str(exc))


# ---------------------------------------------------------------------------------------------------------
# 1-6: shapes, determinism, output feedback, the standalone Controller, the batch, on the two-link arm
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_shapes(name):
    C.check_shapes(name, TWO)


@pytest.mark.parametrize("name", NAMES)
def test_two_runs_are_bit_identical(name):
    C.check_determinism(name, TWO)


@pytest.fixture(scope="module")
def nojit_runs():
    return C.disable_jit_runs(NAMES, TWO)


@pytest.mark.parametrize("name", NAMES)
def test_disable_jit_equals_compiled(name, nojit_runs):
    C.check_disable_jit(name, TWO, nojit_runs)


@pytest.mark.parametrize("name", NAMES)
def test_output_feedback_reads_no_velocity(name):
    C.check_output_feedback(name, TWO)


@pytest.mark.parametrize("name", NAMES)
def test_step_loop_equals_sampled_engine(name):
    C.check_step_equals_sampled_engine(name, TWO)


@pytest.mark.parametrize("name", NAMES)
def test_derivative_reproduces_engine_torque(name):
    C.check_derivative_reproduces_engine(name, TWO)


@pytest.mark.parametrize("name", NAMES)
def test_closed_loop_is_the_plant_under_the_law(name):
    C.check_closed_loop_is_the_plant(name, TWO)


@pytest.mark.parametrize("name", NAMES)
def test_batch_lane_equals_single_run(name):
    C.check_batch_equals_single(name, TWO)


# ---------------------------------------------------------------------------------------------------------
# 7-8: parameters (bad values, scenarios) and the registry contract
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_parameters_refused_in_one_line_and_built_from_scenarios(name):
    C.check_parameters(name, TWO)


def test_names_and_ids_are_unique():
    laws = [registry.get(n) for n in NAMES]
    assert len(NAMES) == len(set(NAMES)) >= 2
    assert len({law.id for law in laws}) == len(laws)
    for law in laws:
        assert law.name == law.name.strip().lower() and law.title
        assert registry.by_id(law.id) is law
        assert 0 < law.id < 2 ** 30


@pytest.mark.parametrize("name", NAMES)
def test_registry_contract(name):
    C.check_registry(name, TWO)


# ---------------------------------------------------------------------------------------------------------
# 9. the law against its own equations, on every robot (one compilation of the kernel per law and robot kind,
#    the engines' reset's)
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("robot", conformance.ROBOTS)
@pytest.mark.parametrize("name", NAMES)
def test_kernel_is_the_laws_equations(name, robot):
    case = TWO if robot == "two-link" else arm(robot)
    problems = conformance.Oracle(name, case).run()
    assert not problems, problems[0]


# ---------------------------------------------------------------------------------------------------------
# 10. other arms: the 3-link planar arm and the 7-DOF Panda from their URDFs (n-DOF kernels, base parameters)
# ---------------------------------------------------------------------------------------------------------
ARM_CHECKS = ("shapes", "output-feedback", "step-sampled", "derivative", "closed-loop", "determinism")
#: (arm, law) cases: the 3-link arm runs every law, the Panda those of PANDA_LAWS
ARM_CASES = [("three-link", n) for n in NAMES] + [("panda", n) for n in NAMES if n in PANDA_LAWS]


@pytest.mark.parametrize("robot,name", ARM_CASES)
def test_arm_conformance(robot, name):
    """The engine checks on the arm; the batch check (T = 0.3 s) for the laws of PANDA_LAWS."""
    case = arm(robot)
    for c in ARM_CHECKS:
        conformance.CHECKS[c][0](name, case)
    if name in PANDA_LAWS:
        C.check_batch_equals_single(name, case)


def test_arm_disable_jit_equals_compiled():
    """NUMBA_DISABLE_JIT=1 equals the compiled run on the 3-link arm, for every law (the n-DOF kernels as plain
    Python; the Panda's would take minutes)."""
    case = arm("three-link")
    runs = C.disable_jit_runs(NAMES, case)
    for name in NAMES:
        C.check_disable_jit(name, case, runs)


# ---------------------------------------------------------------------------------------------------------
# A law of this file, registered: it gets every check with no other code changed
# ---------------------------------------------------------------------------------------------------------
TOY = "conformance-toy-pd"


@dataclass(frozen=True)
class ToyPD:
    """Joint-space PD on the motors: u = Kp (q_d - theta) - Kd theta'.  Full state (reads theta'), no state."""

    Kp: float = 100.0      # Nm/rad
    Kd: float = 5.0        # Nm s/rad

    name = "toy PD"        # display name (class attributes, not fields)
    full_state = 1

    def kernel(self, plant) -> np.ndarray:
        """Packed: (law id, full_state, model kind, n, n_par, n_mc | Kp [n] | Kd [n])."""
        for label, v in (("Kp", self.Kp), ("Kd", self.Kd)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"controller.gains.{label}: must be a number >= 0, got {v}")
        r = plant.rigid
        return np.array([registry.get(TOY).id, 1.0, r.kind, r.n, r.n_par, len(r.mc),
                         *np.full(r.n, float(self.Kp)), *np.full(r.n, float(self.Kd))])

    def settings(self) -> dict:
        return {"controller": self.name, **asdict(self)}


@register_jitable
def toy_state_size(n, n_par):
    return 0


@register_jitable
def toy_packed_size(n, n_par, n_mc):
    return 6 + 2 * n


@njit(nrt=False)
def toy_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """u -> w[wl.u:], signals (u_p, u_d) -> sig[so:]; entry k of every array at l + k S (the lanes)."""
    S = S_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    n = wl.n
    kp = l + 6 * S
    kd = kp + n * S
    sb = l + so * S
    for i in range(n):
        up = lp[kp + i * S] * (w[wl.ref + i * S] - w[wl.meas + (n + i) * S])     # Kp (q_d - theta)
        ud = -lp[kd + i * S] * w[wl.meas + (3 * n + i) * S]                      # -Kd theta'
        sig[sb + i * S] = up
        sig[sb + (n + i) * S] = ud
        w[wl.u + i * S] = up + ud


def toy_initial_state(lp, xc, w, wl):
    """No state to reset."""


def toy_reference(spec, plant, xc, x, model):
    up = spec.Kp * (x.q_d - x.theta)
    ud = -spec.Kd * x.thetadot
    return up + ud, np.zeros(0), {"u_p": up, "u_d": ud}


@pytest.fixture(scope="module")
def toy_law():
    law = registry.register(registry.Law(
        name=TOY, title="Toy PD", spec=ToyPD, kernel=toy_kernel, state_size=toy_state_size,
        packed_size=toy_packed_size, signals=("u_p", "u_d"), initial_state=toy_initial_state, full_state=True,
        reference=registry.Reference(toy_reference, lambda spec, plant, x, model: np.zeros(0)),
        description="tests/test_conformance.py: a law of the test's own"))
    yield law
    registry.unregister(law.name)            # registering is global: take the toy out again


def test_toy_law_runs_through_every_check(toy_law):
    assert TOY not in NAMES and TOY in registry.names()
    failures = conformance.check(TOY, ["two-link"], [c for c in conformance.CHECKS if c != "disable-jit"])
    assert not failures, failures
    r = C.engine_run(TOY, TWO)
    np.testing.assert_allclose(r.u, r.signals["u_p"] + r.signals["u_d"], rtol=1e-15, atol=0)
    with pytest.raises(ValueError, match=r"^controller\.gains\.Kp: "):
        ToyPD(Kp=math.nan).kernel(TWO.plant)


# ---------------------------------------------------------------------------------------------------------
# The pytest entry that a plug-in's own tests use (here on a packaged law, whose compilations the suite has)
# ---------------------------------------------------------------------------------------------------------
@conformance.parametrize("spong-composite", robots=["two-link", "three-link"], checks=["reference", "registry"])
def test_the_pytest_entry_of_a_plugins_tests(robot, check):
    conformance.run_case("spong-composite", robot, check)
