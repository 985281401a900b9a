"""Packaged robots as URDF files, read into ``ArmModel`` (models/urdf.py) for the n-DOF kernels.

- ``two_link.urdf``: the paper's section-6 arm.  Its links are those that
  models/mujoco_model.py::link_parameters gives for the section-6 P
  (docs/fidelity.md, 'Cross-check against MuJoCo', table 'links (section 6)'): masses m = (2.4195, 1.9918) kg, l1 = p3 / p5 = 1 m, l2 = 1 m
  (assumed, as scenarios/schema.py), centres of mass lc = (0.4332, 0.4368) m along
  the links, inertias I = (0.4541, 0.3800) kg m^2 about the CoM (the same value on
  all three axes: only the one about the joint axis enters).  The arm moves in the
  x-z plane of the base frame, about the axes (0, -1, 0), with gravity (0, 0, -g):
  q = 0 is the horizontal arm and q1 > 0 raises it, so M, C and G are exactly
  the closed form of models/two_link.py (U = p4 g sin q1 + p5 g sin(q1 + q2)).
  The joint limits (+-pi rad, 1000 Nm, 100 rad/s) are placeholders the URDF
  format requires: the paper gives none.
- ``three_link.urdf``: a 3-link planar arm in the same convention.  All its
  numbers are **assumed** (no source): uniform solid cylinders of radius 0.03 m,
  lengths l = (1.0, 0.8, 0.6) m, masses m = (2.0, 1.5, 1.0) kg, centres of mass
  at mid-link, inertias about the CoM m r^2 / 2 (link axis) and m (3 r^2 + l^2) / 12
  (the two others); limits +-pi rad, 1000 Nm, 100 rad/s (placeholders).
- the Franka Emika Panda (7 revolute joints) from the ``example-robot-data`` wheel
  (``flexjoint[robots]``), its two prismatic fingers locked at 0 (their bodies
  merged into link 7): :func:`panda`.

Both packaged files are written by :func:`two_link_urdf` and :func:`three_link_urdf`
(tests/test_ndof.py checks that they are the same text).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..urdf import ROBOTS_EXTRA, ArmModel, load_urdf

ROBOTS_DIR = Path(__file__).resolve().parent
TWO_LINK_URDF = ROBOTS_DIR / "two_link.urdf"
THREE_LINK_URDF = ROBOTS_DIR / "three_link.urdf"

#: the Panda's finger joints, locked for the arm
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")

#: the 3-link arm's assumed links (module docstring): lengths (m), masses (kg), cylinder radius (m)
THREE_LINK_LENGTHS = (1.0, 0.8, 0.6)
THREE_LINK_MASSES = (2.0, 1.5, 1.0)
THREE_LINK_RADIUS = 0.03

_LIMIT = '<limit lower="{lo}" upper="{hi}" effort="1000.0" velocity="100.0"/>'


def _f(x: float) -> str:
    return repr(float(x))


def _planar_urdf(name: str, comment: str, l, m, lc, I3) -> str:
    """A planar chain in the x-z plane (axes (0, -1, 0), gravity -z): link i of length l[i], mass m[i],
    centre of mass lc[i] along the link, principal inertias I3[i] = (Ixx, Iyy, Izz) about the CoM."""
    lim = _LIMIT.format(lo=_f(-math.pi), hi=_f(math.pi))
    out = [f'<?xml version="1.0"?>\n<!-- {comment} -->\n<robot name="{name}">\n  <link name="base"/>\n']
    parent = "base"
    for i in range(len(m)):
        x = 0.0 if i == 0 else l[i - 1]
        ixx, iyy, izz = (_f(v) for v in I3[i])
        out.append(
            f'  <joint name="joint{i + 1}" type="revolute">\n'
            f'    <parent link="{parent}"/>\n    <child link="link{i + 1}"/>\n'
            f'    <origin xyz="{_f(x)} 0 0" rpy="0 0 0"/>\n    <axis xyz="0 -1 0"/>\n    {lim}\n'
            f'  </joint>\n'
            f'  <link name="link{i + 1}">\n    <inertial>\n'
            f'      <origin xyz="{_f(lc[i])} 0 0" rpy="0 0 0"/>\n      <mass value="{_f(m[i])}"/>\n'
            f'      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>\n'
            f'    </inertial>\n  </link>\n')
        parent = f"link{i + 1}"
    out.append("</robot>\n")
    return "".join(out)


def two_link_urdf(rigid=None, l2: float = 1.0) -> str:
    """The URDF of the two-link arm whose section-6 parameters are ``rigid.P`` (default: section 6),
    links from models/mujoco_model.py::link_parameters (module docstring)."""
    from ..mujoco_model import link_parameters
    from ..two_link import two_link
    lp = link_parameters(two_link() if rigid is None else rigid, l2)
    return _planar_urdf("two_link_section6",
                        "flexjoint: the two-link arm of the paper's section 6, links from "
                        "models/mujoco_model.py::link_parameters(two_link()); written by "
                        "flexjoint.models.robots.two_link_urdf",
                        lp.l, lp.m, lp.lc, [(I, I, I) for I in lp.I])


def three_link_urdf() -> str:
    """The URDF of the 3-link planar arm (assumed parameters, module docstring)."""
    l, m, r = THREE_LINK_LENGTHS, THREE_LINK_MASSES, THREE_LINK_RADIUS
    I3 = [(mi * r * r / 2.0, mi * (3.0 * r * r + li * li) / 12.0, mi * (3.0 * r * r + li * li) / 12.0)
          for li, mi in zip(l, m)]
    return _planar_urdf("three_link_planar",
                        "flexjoint: a 3-link planar arm, ASSUMED parameters (uniform solid cylinders, "
                        "r = 0.03 m, l = (1.0, 0.8, 0.6) m, m = (2.0, 1.5, 1.0) kg); written by "
                        "flexjoint.models.robots.three_link_urdf",
                        l, m, [li / 2.0 for li in l], I3)


def two_link_arm(gravity: float = 9.81) -> ArmModel:
    """The paper's two-link arm from its packaged URDF (needs Pinocchio to read it)."""
    return load_urdf(TWO_LINK_URDF, gravity=gravity, name="two-link (section 6, URDF)")


def three_link_arm(gravity: float = 9.81) -> ArmModel:
    """The 3-link planar arm from its packaged URDF (needs Pinocchio to read it)."""
    return load_urdf(THREE_LINK_URDF, gravity=gravity, name="three-link planar (URDF)")


def example_robot_urdf(path: str) -> Path:
    """Path of a file of the installed ``example-robot-data`` by its path under ``robots/``, e.g.
    ``"ur_description/urdf/ur5_robot.urdf"`` (ImportError when it is not installed or has no such file)."""
    from importlib import metadata
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise ImportError(f"this robot needs example-robot-data: {ROBOTS_EXTRA}") from None
    for f in dist.files or ():
        if str(f).replace("\\", "/").endswith("robots/" + path):
            return Path(dist.locate_file(f))
    raise ImportError(f"example-robot-data {dist.version} has no {path}")


def panda_urdf() -> Path:
    """Path of the Panda's URDF in the installed ``example-robot-data`` (ImportError when it is not installed)."""
    try:
        return example_robot_urdf("panda_description/urdf/panda.urdf")
    except ImportError as exc:
        if "pip install" in str(exc):
            raise ImportError("the Panda needs example-robot-data: pip install 'flexjoint[robots]'") from None
        raise


def panda(gravity: float = 9.81, locked=PANDA_FINGERS) -> ArmModel:
    """The 7-DOF Franka Emika Panda of example-robot-data, fingers locked (needs ``flexjoint[robots]``)."""
    return load_urdf(panda_urdf(), locked=locked, gravity=gravity, name="panda")


#: packaged robots by name: a function of gravity that returns the ArmModel
ROBOTS = {"two-link": two_link_arm, "three-link": three_link_arm, "panda": panda}


# ---- motor data for the scenarios (plant.robot, scenarios/schema.py) -------------------------------------
@dataclass(frozen=True)
class MotorDefaults:
    """Default motor inertias J (kg m^2, reflected to the link side) and joint stiffnesses K (Nm/rad) of a
    packaged robot, and where they come from (``source``: a citation, or ``ASSUMED ...``)."""

    J: tuple[float, ...]
    K: tuple[float, ...]
    source: str


#: the defaults of plant.J and plant.stiffness for each packaged robot of the scenarios (a URDF carries no
#: motor data); plant.J / plant.stiffness in a scenario replace them
MOTOR_DEFAULTS = {
    "two-link-urdf": MotorDefaults(
        (0.1, 0.1), (1.0e4, 1.0e4),
        "the paper's section 6 (J = 0.1 I kg m^2; K = 1e4 I Nm/rad, docs/fidelity.md), as for 'two-link'"),
    "three-link": MotorDefaults(
        (0.1, 0.1, 0.1), (1.0e4, 1.0e4, 1.0e4),
        "ASSUMED defaults (no source): J = 0.1 kg m^2 and K = 1e4 Nm/rad per joint, the section-6 values"),
    "panda": MotorDefaults(
        (0.3, 0.3, 0.3, 0.3, 0.1, 0.1, 0.1), (1.0e4, 1.0e4, 1.0e4, 1.0e4, 5.0e3, 5.0e3, 5.0e3),
        "ASSUMED defaults: example-robot-data has no rotor data for the Panda.  J = 0.3 kg m^2 on joints 1-4 and "
        "0.1 on 5-7 (reflected harmonic-drive rotor inertia, order of magnitude); K = 1e4 Nm/rad on joints 1-4 "
        "and 5e3 on 5-7 (harmonic-drive joint stiffness, order of magnitude)"),
}

#: packaged robot names of the scenario key plant.robot: the ArmModel of each (a function of gravity)
SCENARIO_ROBOTS = {"two-link-urdf": two_link_arm, "three-link": three_link_arm, "panda": panda}


def srdf_rotor_inertias(urdf, srdf, locked=(), joint_names=None) -> tuple[float, ...]:
    """Reflected rotor inertias J_i = rotorInertia_i * rotorGearRatio_i^2 (kg m^2) from the ``<rotor_params>``
    of an SRDF (``<joint name=".." mass="rotor inertia" gear_ratio=".."/>``), read by
    ``pinocchio.loadRotorParameters`` onto the URDF's model (``locked`` joints removed as load_urdf does).

    ``joint_names``: the order of the result (default the model's joints).  A ValueError naming the joint
    when a joint gets no positive J (missing from the SRDF, or mass / gear_ratio 0).
    """
    from ..urdf import _pin, pinocchio_model
    pin = _pin()
    srdf = Path(srdf)
    if not srdf.is_file():
        raise ValueError(f"srdf: no such file {str(srdf)!r}")
    model = pinocchio_model(urdf, locked)
    try:
        pin.loadRotorParameters(model, str(srdf), False)
    except Exception as exc:                        # pinocchio raises a plain Exception on bad XML
        raise ValueError(f"srdf: {srdf.name} has no readable rotor parameters "
                         f"({str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__})") from None
    names = [str(s) for s in model.names][1:]
    inertia = [float(x) for x in model.rotorInertia]
    ratio = [float(x) for x in model.rotorGearRatio]
    J = {}
    for j, name in enumerate(names):
        jm = model.joints[j + 1]
        J[name] = inertia[jm.idx_v] * ratio[jm.idx_v] ** 2
    order = names if joint_names is None else list(joint_names)
    out = []
    for name in order:
        v = J.get(name, 0.0)
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"srdf: joint {name!r} gets J = rotorInertia * gear_ratio^2 = {v:g} from {srdf.name}; "
                             "give it mass > 0 and gear_ratio > 0 in <rotor_params>, or leave srdf out and set plant.J")
        out.append(float(v))
    return tuple(out)
