"""The conformance checker's oracle (conformance/oracle.py): bugs planted in docs/extending.md's worked example
(the motor PD), each caught with a message that names what differs: the seven a contributor planted (a sign
flip of the K_D term, a torque written to the wrong joint, a stride error, an output-feedback law reading
theta', a wrong sign of the gravity term, z(0) = 0, two signals swapped) and a wrong sign of z'.

Before the oracle, the engine checks caught four of them only because the loop diverged or the lanes
disagreed (`assert np.False_`), and passed the other three (the sign of the gravity term, z(0) = 0, two
signals swapped): a bug that keeps the loop stable.  Each planted law is the worked example's text with one
edit, registered under a name of its own, checked on the two-link arm: one small compilation of the kernel
each (the stride bug also runs the kernel in lanes, as plain Python in a subprocess).
"""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

from flexjoint import conformance
from flexjoint.conformance.oracle import first_difference
from flexjoint.controllers import registry

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"

#: bug: (the worked example's text, the planted text, what the message must name)
BUGS = {
    "kd-sign": ("- lp[KD + i * S] * sig[v + i * S] + G_i)", "+ lp[KD + i * S] * sig[v + i * S] + G_i)",
                "sample 0: u[1]: kernel "),
    "wrong-joint": ("w[wl.u + i * S] = (", "w[wl.u + ((i + 1) % n) * S] = (", "sample 0: u[1]: kernel "),
    "stride": ("lp[KP + i * S]", "lp[KP + i]", "in the batch's lanes (stride S = 4, lane 0): u[2]: kernel"),
    "reads-thetadot": ("sig[v + i * S] = lp[A + i * S] * (w[theta + i * S] - xc[z + i * S])",
                       "sig[v + i * S] = w[theta + 2 * n * S + i * S]",
                       "sample 0: u[1]: kernel nan, reference "),
    "gravity-sign": ("- lp[KD + i * S] * sig[v + i * S] + G_i)", "- lp[KD + i * S] * sig[v + i * S] - G_i)",
                     "sample 0: u[1]: kernel "),
    "z0": ("xc[:n] = w[wl.meas + n:wl.meas + 2 * n]", "xc[:n] = 0.0", "sample 0: initial state z[1]: kernel 0, "),
    "dz": ("dxc[dz + i * S] = sig[v + i * S]", "dxc[dz + i * S] = -sig[v + i * S]", "sample 0: dxc.z[1]: kernel "),
    "swapped": ("th_d = l + so * S                # the signals: theta_d, then v\n    v = th_d + n * S",
                "v = l + so * S\n    th_d = v + n * S", "sample 0: signal theta_d[1]: kernel"),
}


def worked_example() -> str:
    text = DOC.read_text()
    i = text.index("# motor_pd.py:")
    return text[i:text.index("```", i)]


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    """Every planted law, imported (registered as motor-pd-<bug>); the worked example itself as motor-pd-ok."""
    d = tmp_path_factory.mktemp("planted")
    src = worked_example()
    sys.path.insert(0, str(d))
    names = {}
    for bug, (old, new, _) in {**BUGS, "ok": ("", "", "")}.items():
        if bug != "ok":
            assert src.count(old) == 1, f"the worked example changed: {old!r} is not in it once"
        text = (src.replace(old, new) if old else src).replace('"motor-pd"', f'"motor-pd-{bug}"')
        mod = f"planted_motor_pd_{bug.replace('-', '_')}"
        (d / f"{mod}.py").write_text(text)
        importlib.import_module(mod)
        names[bug] = f"motor-pd-{bug}"
    yield names
    for name in names.values():
        registry.unregister(name)
    sys.path.remove(str(d))


def test_the_worked_example_agrees_with_its_reference(planted):
    assert conformance.Oracle(planted["ok"], conformance.case("two-link")).run() == []


@pytest.mark.parametrize("bug", sorted(BUGS))
def test_a_planted_bug_is_named(bug, planted):
    problems = conformance.Oracle(planted[bug], conformance.case("two-link")).run()
    assert len(problems) == 1, problems
    msg = problems[0]
    assert msg.startswith(f"{planted[bug]} on two-link (defaults)"), msg
    assert BUGS[bug][2] in msg, msg
    assert "\n" not in msg
    if bug == "reads-thetadot":
        assert "output feedback, full_state = False, and was handed NaN velocities" in msg


def test_conform_runs_the_reference_check_by_name(planted):
    """The public entry, as a plug-in's own test calls it: the failure, one line naming robot, check and entry."""
    with pytest.raises(AssertionError) as exc:
        conformance.assert_conforms(planted["gravity-sign"], robots=["two-link"], checks=["reference"])
    lines = str(exc.value).splitlines()
    assert lines[0] == "motor-pd-gravity-sign does not conform (1 failed):"
    assert lines[1].startswith("two-link: reference: motor-pd-gravity-sign on two-link (defaults), sample 0: u[1]: ")
    assert conformance.cases(planted["ok"], ["two-link", "three-link"], ["reference", "registry"]) == [
        ("two-link", "reference"), ("two-link", "registry"), ("three-link", "reference")]


def test_a_wrong_filter_rate_and_a_missing_reference_are_named(planted):
    case = conformance.case("two-link")
    law = registry.get(planted["ok"])
    try:
        object.__setattr__(law, "filter_rates", lambda lp: 2.0 * lp[-2:])       # twice A (the last block)
        problems = conformance.Oracle(law.name, case).run()
        assert len(problems) == 1 and "filter_rates gives z[1] the rate" in problems[0], problems
        assert "(a filter of rate A has -A there)" in problems[0]
        object.__setattr__(law, "reference", None)
        assert conformance.Oracle(law.name, case).run() == [
            "motor-pd-ok on two-link: the law has no reference (Law.reference: its equations in plain numpy, "
            "docs/extending.md, 'Its reference')"]
    finally:
        registry.unregister(law.name)
        importlib.reload(sys.modules["planted_motor_pd_ok"])


def test_first_difference_names_the_entry_and_the_others():
    names = ["u[1]", "u[2]", "u[3]"]
    assert first_difference(names, [1.0, 2.0, 3.0], [1.0, 2.0, 3.0 + 1e-14]) == ""
    msg = first_difference(names, [1.0, 5.0, 7.0], [1.0, 2.0, 3.0])
    assert msg == "u[2]: kernel 5, reference 2 (relative difference 1, tolerance 1e-10) (also u[3])"
    # an entry is compared at the scale of its block: 1e-12 off a zero entry of a block of size 3 passes
    assert first_difference(names, [1e-12, 2.0, 3.0], [0.0, 2.0, 3.0]) == ""
    assert "kernel nan" in first_difference(names, [np.nan, 2.0, 3.0], [1.0, 2.0, 3.0])
