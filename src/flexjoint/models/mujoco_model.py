"""The MuJoCo model of a FlexibleJointPlant: our robot rebuilt for MuJoCo, a second plant.

MuJoCo computes M(q), C(q, q') q' and G(q) itself, by its own recursive
algorithms, from bodies with masses, centres of mass and inertias: nothing of
our closed form (models/rigid.py) or of our n-DOF kernels (models/ndof.py) goes in,
so agreement is a real cross-check.  Two ways to the links:

- **the paper's two-link arm** (closed form, kind TWO_LINK): :func:`mjcf` writes the
  bodies from P (mapping below);
- **any robot read from a file** (URDF or MJCF: the packaged three-link arm and Panda,
  ``load_urdf``, ``load_mjcf``): MuJoCo reads the same file itself, through its own
  URDF or MJCF importer (:func:`links_spec`), and :func:`flexible_spec` adds the motors
  and the springs.  Where the importer needs help
  (docs/fidelity.md, 'Cross-check against MuJoCo'):
  a URDF's ``<visual>`` and ``<collision>`` are dropped (no meshes
  to find; contacts are off), every body's inertia is its ``<inertial>``
  (``inertiafromgeom`` off, as Pinocchio reads it), fixed joints and locked joints are
  welded (``fusestatic``: the fixed bodies merged into their parents, as Pinocchio
  merges them); the joints' damping and friction (the Panda's URDF has damping 0.003),
  armature, springs and limits are set to 0 / off, because the rigid model has none
  (the plant's J, K, D replace them); gravity is the ArmModel's.

Mapping of the two-link arm (section 6, planar, in MuJoCo's x-y plane):

- link i: a body with hinge ``q<i>`` about z, mass m_i, centre of mass at
  lc_i along the link, rotational inertia I_i about z at the centre of mass;
  link 2 hangs off link 1 at l1.  The section-6 parameters are

      p1 = m1 lc1^2 + m2 l1^2 + I1,  p2 = m2 lc2^2 + I2,  p3 = m2 l1 lc2,
      p4 = m1 lc1 + m2 l1,           p5 = m2 lc2                    (section 6)

  and :func:`link_parameters` inverts them (l1 = p3 / p5; the split of the
  rest is free, the dynamics depend on P only).
- gravity: (0, -g, 0), so G = dU/dq with U = p4 g sin q1 + p5 g sin(q1 + q2)
  (q = 0 is the horizontal arm, as the closed form of G reads it).

For every robot:

- motor i: its own hinge ``theta<i>`` on a body attached to the world, with
  total inertia J_i about its axis (armature J_i - eps plus the rotor body's
  eps: MuJoCo refuses a moving body without mass and inertia).  A world-fixed
  rotor is Spong's assumption behind eq. (2): the rotor's kinetic energy is
  1/2 J theta'^2, with no coupling to the links (a rotor carried by link 1
  would add the gyroscopic terms that the reduced model drops).
- joint spring i: a fixed tendon of length L_i = theta_i - q_i, stiffness K_i,
  rest length 0 and damping D_i (the plant's joint damping): its force
  -K_i L_i - D_i L_i' acts with coefficient +1 on theta_i and -1 on q_i, i.e.
  Z = K (theta - q) + D (theta' - q') of eq. (3) on both sides.  A tendon
  keeps theta and q independent coordinates (an equality constraint would
  couple them rigidly, a joint-level spring would need a second body chain).
- motor friction b_v theta': the motor hinge's damping.  The smooth Coulomb
  term F_c tanh(theta' / v_c) has no MuJoCo counterpart and is refused.
- the input u: one ``motor`` actuator per motor hinge (gear 1, unlimited);
  the disturbance tau_d: ``qfrc_applied`` on the link dofs (eq. (22), w = -tau_d).
- integrator RK4, contacts off, no joint limits, no automatic reset on a bad
  acceleration (a blow-up shows as one, simulation/mujoco_plant.py).

:class:`MujocoArm` maps qpos / qvel to our state (q, theta, q', theta') by joint name.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .rigid import TWO_LINK

#: rotor-body inertia (kg m^2) that MuJoCo needs on a moving body; the armature carries J - ROTOR_EPS
ROTOR_EPS = 1e-9
#: rotor-body mass (kg): on the hinge axis of a world-fixed body, so it meets no gravity torque and no link
ROTOR_MASS = 1.0


@dataclass(frozen=True)
class LinkParameters:
    """The links' masses m, lengths l, centre-of-mass distances lc and inertias I (about z at the CoM)."""

    m: tuple[float, ...]
    l: tuple[float, ...]
    lc: tuple[float, ...]
    I: tuple[float, ...]

    def P(self) -> tuple[float, ...]:
        """The section-6 parameter vector these links give (section 6)."""
        (m1, m2), (l1, _), (lc1, lc2), (I1, I2) = self.m, self.l, self.lc, self.I
        return (m1 * lc1 ** 2 + m2 * l1 ** 2 + I1, m2 * lc2 ** 2 + I2, m2 * l1 * lc2,   # p1, p2, p3 (section 6)
                m1 * lc1 + m2 * l1, m2 * lc2)                                          # p4, p5 (section 6)


def link_parameters(rigid, l2: float = 1.0) -> LinkParameters:
    """Two rigid links whose section-6 parameters are ``rigid.P``.

    l1 = p3 / p5 (1 m for the section-6 P); l2 is not in P (the paper gives
    none, 1 m as scenarios/schema.py assumes).  Each centre of mass sits at
    mid-link, or nearer the joint where mid-link would leave the link less than
    half of its share of p2 (link 2) or p1 - m2 l1^2 (link 1) as its own inertia;
    a P that no two links with positive masses and inertias give is refused.
    """
    if rigid.kind != TWO_LINK:
        raise ValueError(f"plant.robot: link_parameters inverts the two-link arm's P only, got {rigid.name!r}")
    if not (np.isfinite(l2) and l2 > 0):
        raise ValueError(f"l2: must be a positive length in m, got {l2}")
    p1, p2, p3, p4, p5 = (float(v) for v in rigid.P)
    if not (p2 > 0 and p3 > 0 and p5 > 0):
        raise ValueError(f"plant.P: p2, p3, p5 must be positive for two rigid links, got {list(rigid.P)}")
    l1 = p3 / p5                                       # p3 = m2 l1 lc2, p5 = m2 lc2 (section 6)
    lc2 = min(0.5 * l2, 0.5 * p2 / p5)                 # then I2 = p2 - p5 lc2 >= p2 / 2 > 0
    m2 = p5 / lc2                                      # p5 = m2 lc2 (section 6)
    I2 = p2 - m2 * lc2 ** 2                            # p2 = m2 lc2^2 + I2 (section 6)
    A = p4 - m2 * l1                                   # m1 lc1 (p4, section 6)
    B = p1 - m2 * l1 ** 2                              # m1 lc1^2 + I1 (p1, section 6)
    if not (A > 0 and B > 0):
        raise ValueError(f"plant.P: no two rigid links with positive masses and inertias give P = {list(rigid.P)} "
                         f"(p4 - m2 l1 = {A:.4g}, p1 - m2 l1^2 = {B:.4g} must be positive)")
    lc1 = min(0.5 * l1, 0.5 * B / A)                   # then I1 = B - A lc1 >= B / 2 > 0
    m1 = A / lc1
    I1 = B - A * lc1
    return LinkParameters((m1, m2), (l1, float(l2)), (lc1, lc2), (I1, I2))


def _f(x: float) -> str:
    return repr(float(x))


def mjcf(plant, *, timestep: float = 1e-4, l2: float = 1.0) -> str:
    """The MJCF (XML string) of ``plant`` (a FlexibleJointPlant); see the module docstring for the mapping."""
    if not (np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep: must be a positive step in s, got {timestep}")
    if any(float(v) != 0.0 for v in plant.motor_coulomb):
        raise ValueError(f"plant.motor_coulomb: MuJoCo has no smooth Coulomb friction (tanh); got "
                         f"{list(plant.motor_coulomb)}, only 0 can be built")
    lp = link_parameters(plant.rigid, l2)
    g = float(plant.rigid.mc[0])
    n = plant.n
    links = []
    for i in range(n):
        pos = "0 0 0" if i == 0 else f"{_f(lp.l[i - 1])} 0 0"
        I = _f(lp.I[i])
        links.append(
            f'<body name="link{i + 1}" pos="{pos}">\n'
            f'  <joint name="q{i + 1}" type="hinge" axis="0 0 1"/>\n'
            f'  <inertial pos="{_f(lp.lc[i])} 0 0" mass="{_f(lp.m[i])}" diaginertia="{I} {I} {I}"/>\n'
            f'  <geom type="capsule" fromto="0 0 0 {_f(lp.l[i])} 0 0" size="0.03" mass="0" rgba="0.3 0.5 0.8 1"/>\n')
    arm = "".join(links) + "</body>\n" * n
    eps = [min(ROTOR_EPS, 0.5 * J) for J in plant.J]                  # J theta'' of eq. (2): armature + eps = J
    motors = "".join(
        f'<body name="motor{i + 1}" pos="0 0 {-0.2 * (i + 1)!r}">\n'
        f'  <joint name="theta{i + 1}" type="hinge" axis="0 0 1" armature="{_f(plant.J[i] - eps[i])}" '
        f'damping="{_f(plant.motor_viscous[i])}"/>\n'
        f'  <inertial pos="0 0 0" mass="{_f(ROTOR_MASS)}" diaginertia="{_f(eps[i])} {_f(eps[i])} '
        f'{_f(eps[i])}"/>\n'
        f'  <geom type="cylinder" size="0.05 0.02" mass="0" rgba="0.8 0.4 0.2 1"/>\n'
        f'</body>\n' for i in range(n))
    springs = "".join(
        f'<fixed name="spring{i + 1}" stiffness="{_f(plant.K[i])}" damping="{_f(plant.damping[i])}" '
        f'springlength="0">\n'                                                  # Z = K (theta - q), eq. (3)
        f'  <joint joint="theta{i + 1}" coef="1"/>\n  <joint joint="q{i + 1}" coef="-1"/>\n</fixed>\n'
        for i in range(n))
    actuators = "".join(f'<motor name="u{i + 1}" joint="theta{i + 1}" gear="1"/>\n' for i in range(n))
    return (f'<mujoco model="flexjoint: {plant.name}">\n'
            f'<compiler angle="radian" inertiafromgeom="false" autolimits="true"/>\n'
            f'<option timestep="{_f(timestep)}" integrator="RK4" gravity="0 {_f(-g)} 0">\n'   # G(q) of eq. (1)
            f'  <flag contact="disable"/>\n</option>\n'
            f'<default><geom contype="0" conaffinity="0"/></default>\n'
            f'<worldbody>\n{arm}{motors}</worldbody>\n'
            f'<tendon>\n{springs}</tendon>\n'
            f'<actuator>\n{actuators}</actuator>\n'
            f'</mujoco>\n')


# ---- any robot read from a file: MuJoCo's own importer ------------------------------------------------------
#: joint attributes that are not rigid-body dynamics: set to 0 on the links (the plant's J, K, D replace them)
_JOINT_ZERO = ("damping", "stiffness", "frictionloss", "armature", "springref")
#: spec elements of an MJCF file that the links do not need (the plant adds its own actuators and springs)
_MJCF_DROP = ("actuators", "tendons", "sensors", "keys", "excludes", "pairs")


def _zero(obj, attr) -> None:
    """obj.attr = 0, keeping its shape (some attributes are vectors in MuJoCo 4)."""
    v = getattr(obj, attr, None)
    if v is None:
        return
    setattr(obj, attr, np.zeros_like(np.asarray(v, dtype=float)) if np.ndim(v) else 0.0)


def _source(arm):
    """(format, path) of the file ``arm`` was read from, checked to be the same file (one-line ValueError)."""
    from .urdf import file_hash
    if arm is None or not getattr(arm, "source", ()):
        raise ValueError("plant.robot: MuJoCo builds a robot from its URDF or MJCF file, and this rigid model was "
                         "not read from one (or its parameters were changed); load it with load_urdf or load_mjcf "
                         "and build the plant from arm.rigid_model(J)")
    fmt, path, _, sha = arm.source
    if not Path(path).is_file():
        raise ValueError(f"plant.robot.{fmt}: no such file {path!r} (the robot was read from it)")
    if file_hash(path) != sha:
        raise ValueError(f"plant.robot.{fmt}: {Path(path).name} changed since the robot was read from it; load it "
                         "again, so that MuJoCo and the controllers read the same file")
    return fmt, path


def _urdf_links_xml(path, locked) -> str:
    """The URDF at ``path`` as MuJoCo's importer should read it: links and joints only, no visual or collision
    geometry, the ``locked`` joints fixed (welded at q = 0, as pin.buildReducedModel locks them at neutral)."""
    import xml.etree.ElementTree as ET
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"plant.robot.urdf: {Path(path).name} is not readable XML ({exc})") from None
    for e in list(root):
        if e.tag not in ("link", "joint"):
            root.remove(e)                       # transmission, gazebo, a <mujoco> block: not the links
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for j in root.findall("joint"):
        if j.get("name") in locked:
            j.set("type", "fixed")
            for e in j.findall("limit") + j.findall("axis") + j.findall("dynamics"):
                j.remove(e)
    return ET.tostring(root, encoding="unicode")


def links_spec(arm):
    """The ``mujoco.MjSpec`` of ``arm``'s links, read by MuJoCo from the arm's own file (URDF or MJCF), with the
    help the importer needs (module docstring).  ValueError (one line, naming the key) when MuJoCo cannot."""
    import mujoco
    fmt, path = _source(arm)
    locked = tuple(arm.source[2])
    try:
        if fmt == "urdf":
            spec = mujoco.MjSpec.from_string(_urdf_links_xml(path, locked))
            spec.compiler.fusestatic = True           # fixed joints: bodies merged, as Pinocchio merges them
            spec.compiler.discardvisual = True
            spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
            spec.compiler.balanceinertia = False      # the URDF's inertias exactly
        else:
            spec = mujoco.MjSpec.from_file(str(path))
    except ValueError:
        raise
    except Exception as exc:                           # MuJoCo's parser raises its own errors
        raise ValueError(f"plant.robot.{fmt}: MuJoCo cannot read {Path(path).name} "
                         f"({str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__})") from None
    if fmt == "mjcf":
        if len(spec.equalities):
            raise ValueError(f"plant.robot.mjcf: {Path(path).name} has equality constraints; a flexible-joint robot "
                             "is a tree of hinges, remove them")
        for what in _MJCF_DROP:
            for e in list(getattr(spec, what, ())):
                spec.delete(e)
        for j in list(spec.joints):
            if float(getattr(j, "ref", 0.0)) != 0.0:
                raise ValueError(f"plant.robot.mjcf: joint {j.name!r} has ref = {j.ref:g}; q = 0 must be the pose "
                                 "of the file, as Pinocchio reads it (set ref to 0 and turn the body instead)")
            if j.name in locked:
                spec.delete(j)                         # welded at the file's pose (q = 0, as Pinocchio locks it)
    names = set(arm.joint_names)
    for j in spec.joints:
        if j.name not in names:
            raise ValueError(f"plant.robot.{fmt}: MuJoCo reads a joint {j.name!r} in {Path(path).name} that "
                             f"Pinocchio's model has not (it has {list(arm.joint_names)}); lock it or remove it")
        if j.type != mujoco.mjtJoint.mjJNT_HINGE:
            raise ValueError(f"plant.robot.{fmt}: joint {j.name!r} is not a hinge in MuJoCo's reading; only revolute "
                             "joints are supported")
        for attr in _JOINT_ZERO:
            _zero(j, attr)
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        if hasattr(j, "actfrclimited"):
            j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    missing = names - {j.name for j in spec.joints}
    if missing:
        raise ValueError(f"plant.robot.{fmt}: MuJoCo's reading of {Path(path).name} has no joint "
                         f"{sorted(missing)[0]!r} of Pinocchio's model")
    spec.option.gravity = np.asarray(arm.gravity, dtype=float)
    return spec


def _options(spec, timestep: float) -> None:
    """RK4 at ``timestep``, contacts off, no automatic reset (module docstring)."""
    import mujoco
    spec.option.timestep = float(timestep)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    off = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    off |= int(getattr(mujoco.mjtDisableBit, "mjDSBL_AUTORESET", 0))
    spec.option.disableflags = int(spec.option.disableflags) | off


def flexible_spec(plant, *, timestep: float = 1e-4):
    """The MjSpec of ``plant`` (a FlexibleJointPlant read from a file): the links of :func:`links_spec`, then per
    joint a world-fixed rotor hinge of inertia J_i (eq. (2)), a fixed tendon theta_i - q_i of stiffness K_i and
    damping D_i (eq. (3)), and a motor actuator (module docstring)."""
    import mujoco
    _check_plant(plant, timestep)
    arm = plant.rigid.arm
    spec = links_spec(arm)
    _options(spec, timestep)
    for i, name in enumerate(arm.joint_names):
        J = float(plant.J[i])
        eps = min(ROTOR_EPS, 0.5 * J)                                   # J theta'' of eq. (2): armature + eps = J
        b = spec.worldbody.add_body(name=f"flexjoint_rotor{i + 1}", pos=[0.0, 0.0, -0.2 * (i + 1)])
        b.explicitinertial = True
        b.mass = ROTOR_MASS
        b.inertia = [eps, eps, eps]
        jt = b.add_joint(name=f"flexjoint_theta{i + 1}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0])
        for attr in _JOINT_ZERO:
            _zero(jt, attr)
        jt.armature = J - eps
        jt.damping = _first(jt.damping, float(plant.motor_viscous[i]))  # motor friction b_v theta'
        jt.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        t = spec.add_tendon(name=f"flexjoint_spring{i + 1}")
        t.stiffness = _first(t.stiffness, float(plant.K[i]))           # Z = K (theta - q), eq. (3)
        t.damping = _first(t.damping, float(plant.damping[i]))         # + D (theta' - q')
        t.springlength = [0.0, 0.0]
        t.wrap_joint(f"flexjoint_theta{i + 1}", 1.0)
        t.wrap_joint(name, -1.0)
        a = spec.add_actuator(name=f"flexjoint_u{i + 1}", target=f"flexjoint_theta{i + 1}",
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.gainprm = [1.0] + [0.0] * (len(a.gainprm) - 1)               # eq. (2): u on the motor, gear 1
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


def _first(current, value):
    """``value`` in the shape of the spec attribute ``current`` (a scalar, or a vector whose first entry it is)."""
    if np.ndim(current):
        out = np.zeros_like(np.asarray(current, dtype=float))
        out[0] = value
        return out
    return value


def _check_plant(plant, timestep) -> None:
    if not (np.isfinite(timestep) and timestep > 0):
        raise ValueError(f"timestep: must be a positive step in s, got {timestep}")
    if any(float(v) != 0.0 for v in plant.motor_coulomb):
        raise ValueError(f"plant.motor_coulomb: MuJoCo has no smooth Coulomb friction (tanh); got "
                         f"{list(plant.motor_coulomb)}, only 0 can be built")


def check_same_reading(arm, pin_model=None, states: int = 3, rtol: float = 1e-8) -> float:
    """Compare MuJoCo's reading of ``arm``'s file (links only) with Pinocchio's: M(q) and C(q, q') q' + G(q) at
    ``states`` random states (crba, rnea against mj_fullM, qfrc_bias).  Returns the largest relative
    difference; ValueError (one line) above ``rtol``.  ``pin_model``: Pinocchio's model (default: read again)."""
    import mujoco
    from .urdf import pinocchio_model, pinocchio_model_mjcf, _pin
    pin = _pin()
    fmt, path = _source(arm)
    if pin_model is None:
        read = pinocchio_model if fmt == "urdf" else pinocchio_model_mjcf
        pin_model = read(path, arm.source[2], -float(arm.gravity[2]))
    spec = links_spec(arm)
    _options(spec, 1e-3)
    try:
        m = spec.compile()
    except Exception as exc:
        raise ValueError(f"plant.robot.{fmt}: MuJoCo cannot build {Path(path).name} "
                         f"({str(exc).splitlines()[0][:160]})") from None
    d = mujoco.MjData(m)
    pd = pin_model.createData()
    n = arm.n
    qa = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, nm)] for nm in arm.joint_names])
    va = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, nm)] for nm in arm.joint_names])
    rng = np.random.default_rng(20240611)
    Mm = np.zeros((m.nv, m.nv))
    worst = 0.0
    for _ in range(states):
        q, v = rng.uniform(-1.5, 1.5, n), rng.uniform(-2.0, 2.0, n)
        d.qpos[qa], d.qvel[va] = q, v
        mujoco.mj_forward(m, d)
        _full_m(mujoco, m, d, Mm)
        Mp = np.asarray(pin.crba(pin_model, pd, q))
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        bp = np.asarray(pin.rnea(pin_model, pd, q, v, np.zeros(n)))
        worst = max(worst, np.abs(Mm[np.ix_(va, va)] - Mp).max() / np.abs(Mp).max(),
                    np.abs(d.qfrc_bias[va] - bp).max() / max(np.abs(bp).max(), 1e-300))
    if not worst <= rtol:
        raise ValueError(f"plant.robot.{fmt}: MuJoCo and Pinocchio read {Path(path).name} differently (M(q) or "
                         f"C q' + G differ by {worst:.1e} relative at a random state); give every moving body an "
                         "explicit <inertial> (Pinocchio does not compute inertias from geoms as MuJoCo does)")
    return worst


def _full_m(mujoco, m, d, out) -> None:
    if hasattr(d, "qM"):        # MuJoCo 3: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(m, out, d.qM)
    else:                       # MuJoCo 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(m, d, out)


class MujocoArm:
    """An MjModel / MjData pair of ``plant`` with our state layout (q, theta, q', theta').

    The two-link arm (closed form) from :func:`mjcf`, any robot read from a file from
    :func:`flexible_spec`.  ``set_state`` / ``state`` convert between our x and qpos / qvel;
    ``M`` and ``bias`` are MuJoCo's mass matrix (mj_fullM) and qfrc_bias
    (C(q, q') q' + G(q)) at the state last set, in our ordering.
    """

    def __init__(self, plant, *, timestep: float = 1e-4, l2: float = 1.0):
        import mujoco
        self.mujoco = mujoco
        self.plant = plant
        self.n = n = plant.n
        if plant.rigid.kind == TWO_LINK:
            self.xml = mjcf(plant, timestep=timestep, l2=l2)
            self.model = mujoco.MjModel.from_xml_string(self.xml)
            self.model.opt.disableflags |= int(getattr(mujoco.mjtDisableBit, "mjDSBL_AUTORESET", 0))
            names = [f"q{i + 1}" for i in range(n)] + [f"theta{i + 1}" for i in range(n)]
            acts = [f"u{i + 1}" for i in range(n)]
        else:
            spec = flexible_spec(plant, timestep=timestep)
            fmt = plant.rigid.arm.source[0]
            try:
                self.model = spec.compile()
            except Exception as exc:                  # e.g. a moving body without mass, an inertia MuJoCo refuses
                raise ValueError(f"plant.robot.{fmt}: MuJoCo cannot build {Path(plant.rigid.arm.source[1]).name} "
                                 f"({str(exc).splitlines()[0][:160]})") from None
            self.spec = spec
            self.xml = spec.to_xml()                  # for reading (MuJoCo writes 6 digits): the model is compiled
            names = list(plant.rigid.arm.joint_names) + [f"flexjoint_theta{i + 1}" for i in range(n)]
            acts = [f"flexjoint_u{i + 1}" for i in range(n)]
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, nm) for nm in names]
        self.qpos_idx = np.array([m.jnt_qposadr[j] for j in jid])
        self.dof_idx = np.array([m.jnt_dofadr[j] for j in jid])
        self.link_dofs = self.dof_idx[:n]
        self.motor_dofs = self.dof_idx[n:]
        self.actuators = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in acts])
        if m.nq != 2 * n or m.nv != 2 * n or m.nu != n:
            raise ValueError(f"plant.robot: MuJoCo's model has nq = {m.nq}, nv = {m.nv}, nu = {m.nu}; the plant "
                             f"needs {2 * n} joints (n links and n motors) and {n} motors")
        self._M = np.zeros((m.nv, m.nv))

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def set_state(self, x, t: float = 0.0) -> None:
        """qpos, qvel from our x = (q, theta, q', theta'); runs mj_forward."""
        x = np.asarray(x, float)
        n = self.n
        if x.shape != (4 * n,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x: needs {4 * n} finite entries (q, theta, q', theta'), got {x.tolist()}")
        d = self.data
        d.qpos[self.qpos_idx] = x[:2 * n]
        d.qvel[self.dof_idx] = x[2 * n:]
        d.time = float(t)
        self.mujoco.mj_forward(self.model, d)

    def state(self) -> np.ndarray:
        """Our x = (q, theta, q', theta') from qpos, qvel."""
        d = self.data
        return np.concatenate([d.qpos[self.qpos_idx], d.qvel[self.dof_idx]])

    def M(self) -> np.ndarray:
        """MuJoCo's joint-space inertia matrix (mj_fullM), rows/columns ordered (q, theta)."""
        _full_m(self.mujoco, self.model, self.data, self._M)
        return self._M[np.ix_(self.dof_idx, self.dof_idx)].copy()

    def bias(self) -> np.ndarray:
        """qfrc_bias = C(q, q') q' + G(q) (link dofs) and 0 (motor dofs), ordered (q, theta)."""
        return self.data.qfrc_bias[self.dof_idx].copy()

    def passive(self) -> np.ndarray:
        """qfrc_passive: the tendon springs' K (theta - q) on the links, -K (theta - q) on the motors (eqs. (1)-(3))."""
        return self.data.qfrc_passive[self.dof_idx].copy()

    def apply(self, u, tau_d=None) -> None:
        """Hold motor torque u (actuators) and link disturbance tau_d (qfrc_applied) for the next steps."""
        d = self.data
        d.ctrl[self.actuators] = u                                               # eq. (2)
        d.qfrc_applied[self.link_dofs] = 0.0 if tau_d is None else tau_d          # eq. (22)


def mujoco_model(plant, *, timestep: float = 1e-4, l2: float = 1.0):
    """``mujoco.MjModel`` of ``plant`` (the two-link arm's :func:`mjcf`, or :func:`flexible_spec`, compiled)."""
    return MujocoArm(plant, timestep=timestep, l2=l2).model
