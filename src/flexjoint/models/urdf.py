"""Robots from URDF files: Pinocchio reads the file, ``ArmModel`` packs it for the n-DOF kernels (models/ndof.py).

Pinocchio (``pin``, the optional extra ``flexjoint[robots]``) is needed only to
read a URDF (``pin.buildModelFromUrdf``; fixed joints are merged into their
parent body, as Pinocchio does); the packed ``ArmModel`` and the kernels need
nothing but numpy and numba.

Per joint i (0-based; Pinocchio's joint i + 1) the model keeps:

- ``parents[i]``: the parent joint (-1: the base), parents first;
- ``rotations[i]``, ``translations[i]``: joint i's frame in its parent's at
  q_i = 0 (Pinocchio's ``model.jointPlacements[i + 1]``: x_parent = R x + p);
- ``axes[i]``: the unit rotation axis in joint i's frame (RX, RY, RZ or
  Pinocchio's RevoluteUnaligned ``axis``);
- ``pi[10 i : 10 i + 10]``: body i's inertial parameters in joint i's frame,
  (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz), exactly
  Pinocchio's ``model.inertias[i + 1].toDynamicParameters()`` (I about the
  frame's origin);
- ``gravity``: the gravity vector in the base frame, (0, 0, -g) for a URDF
  (z up).

Revolute joints are accepted, and continuous (unbounded revolute) ones as revolute joints without position
limits: Pinocchio's (cos q, sin q) configuration of a continuous joint is mapped to its angle q (its limits
become -inf, inf), so every joint has one coordinate, its angle, in the kernels and the engines.  A
prismatic, planar, floating or other joint is refused with a one-line ValueError that names it; joints named
in ``locked`` are first removed by ``pin.buildReducedModel`` at the neutral configuration (their bodies merged
into their parents).  :func:`pinocchio_configuration` maps angles back to Pinocchio's configuration.

An MJCF file (MuJoCo's format) is read the same way, by ``pin.buildModelFromMJCF``
(:func:`load_mjcf`); its joints' armature, damping, friction, springs and limits are
not part of the rigid model (the flexible-joint plant's J, K, D replace them).
The ``ArmModel`` keeps where it was read from (``source``: the format, the file's
absolute path, the locked joints and a hash of the file), so that MuJoCo can build
the same robot from the same file (models/mujoco_model.py).
"""
from __future__ import annotations

import contextlib
import hashlib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .._jit import call_literal
from .ndof import (ndof_C, ndof_Cv, ndof_CvG, ndof_G, ndof_id, ndof_M, ndof_mc_size, ndof_Mv_CvG, ndof_trig,
                   ndof_trig_size, ndof_work_size, ndof_Y)

#: Pinocchio joint models accepted (revolute about a fixed axis of the joint frame)
_REVOLUTE = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0),
             "JointModelRevoluteUnaligned": None,
             # continuous (unbounded) revolute joints: configuration (cos q, sin q), one velocity
             "JointModelRUBX": (1.0, 0.0, 0.0), "JointModelRUBY": (0.0, 1.0, 0.0), "JointModelRUBZ": (0.0, 0.0, 1.0),
             "JointModelRevoluteUnboundedUnaligned": None}
#: the continuous ones among them
_UNBOUNDED = ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned")


#: Pinocchio joint families by name prefix, for a model that did not come from a URDF
_PIN_KINDS = {"PlanarUnaligned": "planar", "Planar": "planar",
              "P": "prismatic", "FreeFlyer": "floating", "Spherical": "spherical", "Translation": "translation",
              "Composite": "composite", "Mimic": "mimic"}


def _pin_family(kind: str) -> str:
    k = kind.removeprefix("JointModel")
    for prefix in sorted(_PIN_KINDS, key=len, reverse=True):
        if k.startswith(prefix):
            return prefix
    return k


#: how to install the robots extra, in a checkout (the README's way) or from a package index
ROBOTS_EXTRA = ("install the robots extra: .venv/bin/pip install -e '.[robots]' in the flexjoint checkout "
                "(pip install 'flexjoint[robots]' where flexjoint comes from a package index)")


def _pin():
    try:
        import pinocchio as pin
    except ImportError as exc:                      # pragma: no cover - depends on the environment
        raise ImportError(f"reading a URDF needs Pinocchio: {ROBOTS_EXTRA}") from exc
    return pin


@dataclass(frozen=True)
class ArmModel:
    """A revolute-joint tree, packed for the compiled kernels of models/ndof.py (see the module docstring)."""

    name: str
    n: int
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    rotations: tuple[tuple[float, ...], ...]       # n x 9, row-major
    translations: tuple[tuple[float, float, float], ...]
    axes: tuple[tuple[float, float, float], ...]
    pi: tuple[float, ...]                          # 10 n, Pinocchio's toDynamicParameters order
    gravity: tuple[float, float, float]
    lower: tuple[float, ...] = ()                  # position limits (rad), from the URDF
    upper: tuple[float, ...] = ()
    velocity_limit: tuple[float, ...] = ()
    effort_limit: tuple[float, ...] = ()
    #: where the arm was read from: (format "urdf" or "mjcf", absolute path, locked joints, sha1 of the file);
    #: () for an arm built otherwise, or whose parameters were changed (with_pi)
    source: tuple = ()

    def __post_init__(self):
        n = self.n
        if n < 1:
            raise ValueError("ArmModel: needs at least one joint")
        for what, v, k in (("parents", self.parents, 1), ("rotations", self.rotations, 9),
                           ("translations", self.translations, 3), ("axes", self.axes, 3)):
            if len(v) != n or any(len(np.atleast_1d(x)) != k for x in v):
                raise ValueError(f"ArmModel.{what}: needs {n} entries of {k}")
        if len(self.pi) != 10 * n:
            raise ValueError(f"ArmModel.pi: needs {10 * n} entries (10 per body), got {len(self.pi)}")
        for i, p in enumerate(self.parents):
            if not -1 <= p < i:
                raise ValueError(f"ArmModel.parents: joint {i} has parent {p}; parents must come first")
        for i, a in enumerate(self.axes):
            if abs(float(np.linalg.norm(a)) - 1.0) > 1e-12:
                raise ValueError(f"ArmModel.axes: joint {self.joint_names[i]!r} has a non-unit axis {a}")

    # ---- packing -------------------------------------------------------------------------------
    @property
    def n_par(self) -> int:
        return 10 * self.n

    @property
    def P(self) -> np.ndarray:
        """The 10 n inertial parameters as the kernels read them."""
        return np.array(self.pi, dtype=float)

    def mc(self) -> np.ndarray:
        """The packed model constants (models/ndof.py): gravity, then per joint parent, R0, p, axis."""
        out = np.zeros(ndof_mc_size(self.n))
        out[:3] = self.gravity
        for i in range(self.n):
            b = 3 + 16 * i
            out[b] = float(self.parents[i])
            out[b + 1:b + 10] = self.rotations[i]
            out[b + 10:b + 13] = self.translations[i]
            out[b + 13:b + 16] = self.axes[i]
        return out

    def with_pi(self, pi) -> "ArmModel":
        pi = tuple(float(v) for v in np.asarray(pi, dtype=float).ravel())
        if len(pi) != self.n_par:
            raise ValueError(f"ArmModel.pi: needs {self.n_par} entries, got {len(pi)}")
        return ArmModel(self.name, self.n, self.joint_names, self.parents, self.rotations, self.translations,
                        self.axes, pi, self.gravity, self.lower, self.upper, self.velocity_limit,
                        self.effort_limit, self.source if pi == self.pi else ())

    @cached_property
    def base_parameters(self):
        """The base-parameter reduction of this arm (models/base_params.py), computed once per ArmModel."""
        from .base_params import base_parameters
        return base_parameters(self)

    def rigid_model(self, J, base: bool = True, name: str | None = None):
        """The RigidModel of this arm that the plant, the laws and the engines take (models/rigid.py).

        ``J``: the motor inertias (1 or n entries, kg m^2): a URDF has none.  ``base`` (default, as in scenarios:
        docs/fidelity.md, 'Robots from URDF'): adapt and simulate with the r base parameters pi_b = K pi
        (models/base_params.py; kind NDOF_BASE); False: the full 10 n (kind NDOF).  Both give the same M, C, G.
        """
        from .rigid import NDOF, NDOF_BASE
        from .two_link import RigidModel
        n = self.n
        Jv = np.atleast_1d(np.asarray(J, dtype=float))
        if Jv.size == 1:
            Jv = np.full(n, Jv[0])
        if Jv.shape != (n,) or not np.all(np.isfinite(Jv) & (Jv > 0)):
            raise ValueError(f"plant.J: needs 1 or {n} positive entries (motor inertias, kg m^2), got {Jv.tolist()}")
        mc = self.mc()
        if not base:
            return RigidModel(NDOF, n, tuple(self.pi), tuple(mc), tuple(Jv), name or self.name, self)
        bp = self.base_parameters
        mcb = np.concatenate([mc, [bp.rank], np.asarray(bp.columns, float)])
        return RigidModel(NDOF_BASE, n, tuple(float(v) for v in bp.reduce(self.pi)), tuple(mcb), tuple(Jv),
                          name or f"{self.name} (base parameters)", self)

    # ---- Python-side evaluation (tests, docs, users) ---------------------------------------------
    # The kernels do the work, called with n as an ordinary int: one compilation serves every robot.
    # The engines will compile them for a literal n (``_jit.call_literal``), as benchmarks/ndof.py does.
    def _setup(self, q):
        n = self.n
        mc = self.mc()
        tr = np.zeros(ndof_trig_size(n))
        wk = np.zeros(ndof_work_size(n))
        _call(ndof_trig, n, mc, 0, _v(q, n), 0, tr, 0)
        return mc, tr, wk

    def _P(self, P):
        P = self.P if P is None else np.ascontiguousarray(P, dtype=float)
        if P.shape != (self.n_par,):
            raise ValueError(f"P: needs {self.n_par} entries")
        return P

    def M(self, q, P=None) -> np.ndarray:
        n = self.n
        mc, tr, wk = self._setup(q)
        out = np.zeros(n * n)
        _call(ndof_M, n, self._P(P), 0, mc, 0, tr, 0, out, 0, wk, 0)
        return out.reshape(n, n)

    def Cv(self, q, qd, v, P=None) -> np.ndarray:
        """C(q, q') v (Christoffel-consistent C)."""
        n = self.n
        mc, tr, wk = self._setup(q)
        out = np.zeros(n)
        _call(ndof_Cv, n, self._P(P), 0, mc, 0, tr, 0, _v(qd, n), 0, _v(v, n), 0, out, 0, wk, 0)
        return out

    def CvG(self, q, qd, v, P=None) -> np.ndarray:
        """C(q, q') v + G(q)."""
        n = self.n
        mc, tr, wk = self._setup(q)
        out = np.zeros(n)
        _call(ndof_CvG, n, self._P(P), 0, mc, 0, tr, 0, _v(qd, n), 0, _v(v, n), 0, out, 0, wk, 0)
        return out

    def C(self, q, qd, P=None) -> np.ndarray:
        n = self.n
        mc, tr, wk = self._setup(q)
        out = np.zeros(n * n)
        _call(ndof_C, n, self._P(P), 0, mc, 0, tr, 0, _v(qd, n), 0, out, 0, wk, 0)
        return out.reshape(n, n)

    def G(self, q, P=None) -> np.ndarray:
        n = self.n
        mc, tr, wk = self._setup(q)
        out = np.zeros(n)
        _call(ndof_G, n, self._P(P), 0, mc, 0, tr, 0, out, 0, wk, 0)
        return out

    def inverse_dynamics(self, q, qd, qdd, P=None) -> np.ndarray:
        """tau = M q'' + C(q, q') q' + G (recursive Newton-Euler)."""
        n = self.n
        mc, tr, wk = self._setup(q)
        out = np.zeros(n)
        _call(ndof_id, n, self._P(P), 0, mc, 0, tr, 0, _v(qd, n), 0, _v(qdd, n), 0, out, 0, wk, 0)
        return out

    def slotine_li(self, q, qd, beta, alpha, P=None) -> np.ndarray:
        """M(q) alpha + C(q, q') beta + G(q) by the two-velocity Newton-Euler recursion."""
        n = self.n
        mc, tr, wk = self._setup(q)
        out = np.zeros(n)
        _call(ndof_Mv_CvG, n, self._P(P), 0, mc, 0, tr, 0, _v(qd, n), 0, _v(beta, n), 0, _v(alpha, n), 0,
                    out, 0, wk, 0)
        return out

    def Y(self, q, qd, beta, alpha) -> np.ndarray:
        """Slotine-Li regressor: Y pi = M(q) alpha + C(q, q') beta + G(q), n x 10 n."""
        n = self.n
        mc, tr, wk = self._setup(q)
        out = np.zeros(n * 10 * n)
        _call(ndof_Y, n, mc, 0, tr, 0, _v(qd, n), 0, _v(beta, n), 0, _v(alpha, n), 0, out, 0, wk, 0)
        return out.reshape(n, 10 * n)

    # ---- construction -------------------------------------------------------------------------
    @classmethod
    def from_pinocchio(cls, model, name: str | None = None, urdf_types: dict | None = None,
                       source: tuple = ()) -> "ArmModel":
        """Pack a ``pinocchio.Model`` whose joints are all revolute (else a one-line ValueError naming the joint
        and its type: the URDF's own, from ``urdf_types`` {joint name: URDF type}, when the model came from one);
        ``source``: where it was read from (the ``source`` field)."""
        names = [str(s) for s in model.names]
        n = model.njoints - 1
        if n < 1:
            raise ValueError(f"{name or model.name}: the model has no joints")
        parents, rots, trans, axes, pi, lower, upper = [], [], [], [], [], [], []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            kind = jm.shortname()
            if kind not in _REVOLUTE:
                utype = (urdf_types or {}).get(names[j])
                what = (f'a {utype} joint (URDF type="{utype}")' if utype else
                        f"a {_PIN_KINDS.get(_pin_family(kind), kind)} joint (Pinocchio's {kind})")
                raise ValueError(f"joint {names[j]!r} is {what}: only revolute and continuous joints are supported; "
                                 f"lock it (locked=) or change the URDF")
            axis = _REVOLUTE[kind]
            if axis is None:
                axis = _unaligned_axis(model, j, jm)
                axis = tuple(float(x) for x in np.asarray(axis) / np.linalg.norm(axis))
            if jm.idx_v != j - 1:
                raise ValueError(f"joint {names[j]!r}: unexpected velocity index {jm.idx_v}")
            if kind in _UNBOUNDED:                     # (cos q, sin q): the angle is unbounded
                lower.append(-np.inf)
                upper.append(np.inf)
            else:
                lower.append(float(model.lowerPositionLimit[jm.idx_q]))
                upper.append(float(model.upperPositionLimit[jm.idx_q]))
            M = model.jointPlacements[j]
            parents.append(int(model.parents[j]) - 1)
            rots.append(tuple(float(x) for x in np.asarray(M.rotation).ravel()))
            trans.append(tuple(float(x) for x in np.asarray(M.translation).ravel()))
            axes.append(axis)
            pi.extend(float(x) for x in np.asarray(model.inertias[j].toDynamicParameters()).ravel())
        g = tuple(float(x) for x in np.asarray(model.gravity.linear).ravel())
        if np.any(np.asarray(model.gravity.angular) != 0):
            raise ValueError("model.gravity: an angular gravity component is not supported")

        def lim(x):
            return tuple(float(v) for v in np.asarray(x).ravel())

        arm = cls(name or str(model.name), n, tuple(names[1:]), tuple(parents), tuple(rots), tuple(trans),
                  tuple(axes), tuple(pi), g, tuple(lower), tuple(upper),
                  lim(model.velocityLimit), lim(model.effortLimit), tuple(source))
        _compile_beside()
        return arm


_HELPER = []       # [the helper's Popen or None] once this process has looked at the cache (once is enough)


def _unaligned_axis(model, j: int, jm) -> tuple:
    """The axis of an unaligned revolute joint: its model's ``axis``, or (the unbounded one, whose binding has
    none) the angular part of its constant motion subspace S = (0, axis)."""
    try:
        return tuple(float(x) for x in np.asarray(jm.extract().axis).ravel())
    except AttributeError:
        pin = _pin()
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        return tuple(float(x) for x in np.asarray(data.joints[j].S).ravel()[3:6])


def pinocchio_configuration(model, q) -> np.ndarray:
    """Pinocchio's configuration vector of ``model`` at the joint angles ``q`` (one per joint, as ArmModel
    holds them): q_i for a revolute joint, (cos q_i, sin q_i) for a continuous one."""
    q = np.asarray(q, float)
    out = np.zeros(model.nq)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.shortname() in _UNBOUNDED:
            out[jm.idx_q] = np.cos(q[jm.idx_v])
            out[jm.idx_q + 1] = np.sin(q[jm.idx_v])
        else:
            out[jm.idx_q] = q[jm.idx_v]
    return out


def _compile_beside():
    """On a cold numba cache, compile the n-DOF kernels that every run needs in a helper process, on a second
    core, while this one goes on (models/plant.py::compile_ndof_kernels; docs/performance-notes.md, 'Cold
    start').  Once per process; none with FLEXJOINT_COMPILE_HELPER=0, on one core, or without the JIT."""
    import os
    from .._jit import HELPER_ENV, compile_in_background, is_cached
    if _HELPER or os.environ.get(HELPER_ENV) == "0":
        return
    _HELPER.append(None if is_cached(ndof_M) else compile_in_background("flexjoint.models.plant:compile_ndof_kernels"))


def _call(fn, *args):
    """A kernel from Python with the stride S = 1 compiled in, as the engines compile it (one specialisation
    serves both, so a new robot's kernels compile once)."""
    return call_literal(fn, args, ())


def _v(x, n) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape != (n,):
        raise ValueError(f"needs a vector of {n} entries, got shape {x.shape}")
    return x


def file_hash(path) -> str:
    """sha1 of the file at ``path`` (ArmModel.source: MuJoCo checks that it reads the file Pinocchio read)."""
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()


def _check_inputs(path, gravity, what):
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what}: no such file {str(path)!r}")
    if not (np.isfinite(gravity) and gravity >= 0):
        raise ValueError(f"gravity: must be a finite magnitude >= 0 in m/s^2, got {gravity}")
    return path


# ---- the URDF checked before Pinocchio reads it ------------------------------------------------------------
#: URDF joint types (the URDF specification's)
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
#: the numeric attributes of each URDF element: (attribute, entries); every one must be finite
_NUMERIC = {"origin": (("xyz", 3), ("rpy", 3)), "mass": (("value", 1),),
            "inertia": tuple((k, 1) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")),
            "axis": (("xyz", 3),), "limit": (("lower", 1), ("upper", 1), ("effort", 1), ("velocity", 1)),
            "dynamics": (("damping", 1), ("friction", 1)), "calibration": (("rising", 1), ("falling", 1)),
            "safety_controller": (("soft_lower_limit", 1), ("soft_upper_limit", 1), ("k_position", 1),
                                  ("k_velocity", 1)),
            "mimic": (("multiplier", 1), ("offset", 1)), "box": (("size", 3),), "cylinder": (("radius", 1),
                                                                                          ("length", 1)),
            "sphere": (("radius", 1),), "mesh": (("scale", 3),)}


def _numbers(text, k: int, where: str, attr: str) -> np.ndarray:
    parts = str(text).split()
    try:
        v = np.array([float(x) for x in parts])
    except ValueError:
        raise ValueError(f"{where}: {attr}=\"{text}\" is not {k} number{'s' if k > 1 else ''}") from None
    if v.size != k:
        raise ValueError(f"{where}: {attr}=\"{text}\" needs {k} number{'s' if k > 1 else ''}, has {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{where}: {attr}=\"{text}\" is not finite")
    return v


def check_urdf(path) -> dict:
    """Read and check the URDF at ``path`` before Pinocchio does (whose parser writes C++ diagnostics and
    accepts impossible bodies); returns {joint name: URDF joint type}.

    Refused with one line naming the file and the link or joint: a file that is not well-formed XML (empty,
    binary, truncated), a root that is not <robot>, a duplicate or unknown link, an unknown joint type, any
    numeric attribute that is not finite (NaN in an origin, mass="nan"), a negative mass, a zero mass with a
    non-zero inertia, an inertia tensor that is not positive semi-definite or whose principal moments break
    the triangle inequality (I1 + I2 >= I3), a zero joint axis, a limit with lower > upper or a negative
    effort or velocity."""
    import xml.etree.ElementTree as ET
    path = Path(path)
    name = path.name
    raw = path.read_bytes()
    if not raw.strip():
        raise ValueError(f"urdf: {name} is empty")
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise ValueError(f"urdf: {name} is not well-formed XML ({exc}); is it a URDF file?") from None
    if root.tag != "robot":
        raise ValueError(f"urdf: {name}: the root element is <{root.tag}>, a URDF's is <robot>")
    links: dict = {}
    for el in root.findall("link"):
        ln = el.get("name")
        if not ln:
            raise ValueError(f"urdf: {name}: a <link> has no name")
        if ln in links:
            raise ValueError(f"urdf: {name}: link {ln!r} is defined twice")
        links[ln] = el
    for kind in ("link", "joint"):
        for el in root.findall(kind):
            where = f"urdf: {name}: {kind} {el.get('name')!r}"
            for sub in el.iter():
                for attr, k in _NUMERIC.get(sub.tag, ()):
                    if sub.get(attr) is not None:
                        _numbers(sub.get(attr), k, f"{where}, <{sub.tag}>", attr)
    for ln, el in links.items():
        inertial = el.find("inertial")
        if inertial is None:
            continue
        where = f"urdf: {name}: link {ln!r}"
        mass_el = inertial.find("mass")
        m = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
        ie = inertial.find("inertia")
        vals = {k: float(ie.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")} if ie is not None else {}
        inertia = np.array([[vals.get("ixx", 0.0), vals.get("ixy", 0.0), vals.get("ixz", 0.0)],
                            [vals.get("ixy", 0.0), vals.get("iyy", 0.0), vals.get("iyz", 0.0)],
                            [vals.get("ixz", 0.0), vals.get("iyz", 0.0), vals.get("izz", 0.0)]])
        if m < 0:
            raise ValueError(f"{where}: mass {m:g} kg is negative; a mass is >= 0")
        if m == 0 and np.any(inertia != 0):
            raise ValueError(f"{where}: mass 0 with a non-zero inertia; give the link its mass or a zero inertia")
        pm = np.linalg.eigvalsh(inertia)                                   # principal moments, ascending
        tol = 1e-9 * max(float(np.abs(pm).sum()), 1e-300)
        if pm[0] < -tol:
            raise ValueError(f"{where}: the inertia tensor is not positive definite (principal moments "
                             f"{', '.join(f'{v:.4g}' for v in pm)} kg m^2)")
        if pm[0] + pm[1] < pm[2] - tol:
            raise ValueError(f"{where}: the inertia tensor breaks the triangle inequality I1 + I2 >= I3 "
                             f"(principal moments {', '.join(f'{v:.4g}' for v in pm)} kg m^2): no body has it")
    types = {}
    for el in root.findall("joint"):
        jn, jt = el.get("name"), el.get("type")
        where = f"urdf: {name}: joint {jn!r}"
        if not jn:
            raise ValueError(f"urdf: {name}: a <joint> has no name")
        if jt not in URDF_JOINT_TYPES:
            raise ValueError(f"{where}: type={jt!r} is not a URDF joint type ({', '.join(URDF_JOINT_TYPES)})")
        for end in ("parent", "child"):
            e = el.find(end)
            if e is None or e.get("link") not in links:
                raise ValueError(f"{where}: its <{end}> link {None if e is None else e.get('link')!r} is not a "
                                 f"link of the file")
        ax = el.find("axis")
        if ax is not None and jt in ("revolute", "continuous", "prismatic", "planar"):
            a = _numbers(ax.get("xyz", "1 0 0"), 3, f"{where}, <axis>", "xyz")
            if not np.linalg.norm(a) > 1e-12:
                raise ValueError(f"{where}: the axis xyz=\"{ax.get('xyz')}\" is zero; give its direction")
        lim = el.find("limit")
        if lim is not None:
            lo, hi = float(lim.get("lower", "0")), float(lim.get("upper", "0"))
            if jt in ("revolute", "prismatic") and lo > hi:
                raise ValueError(f"{where}: limit lower = {lo:g} is above upper = {hi:g}")
            for attr in ("effort", "velocity"):
                if float(lim.get(attr, "0")) < 0:
                    raise ValueError(f"{where}: limit {attr} = {float(lim.get(attr)):g} is negative")
        types[jn] = jt
    return types


@contextlib.contextmanager
def _quiet_stderr():
    """Pinocchio's URDF parser (C++) writes to file descriptor 2; its words are ours to say, in one line."""
    import os
    import sys
    try:
        sys.stderr.flush()
        fd = os.dup(2)
    except (OSError, ValueError):               # no real stderr (an embedding program): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(fd, 2)
        os.close(fd)


def pinocchio_model(path, locked=(), gravity: float = 9.81, types: dict | None = None):
    """The ``pinocchio.Model`` of the URDF at ``path`` (checked first: :func:`check_urdf`), the joints named in
    ``locked`` removed (``pin.buildReducedModel`` at the neutral configuration), gravity (0, 0, -gravity).
    ``types``: filled with the URDF's joint types by name."""
    pin = _pin()
    path = _check_inputs(path, gravity, "urdf")
    found = check_urdf(path)
    if types is not None:
        types.update(found)
    try:
        with _quiet_stderr():
            model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:                    # Pinocchio raises plain exceptions (RuntimeError, ValueError)
        why = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"urdf: {path.name} is not a URDF that Pinocchio reads ({why})") from None
    model = _lock(model, locked, path)
    model.gravity.linear = np.array([0.0, 0.0, -float(gravity)])
    return model


def _lock(model, locked, path):
    """``model`` with the joints named in ``locked`` removed (``pin.buildReducedModel`` at the neutral
    configuration); a one-line ValueError for a name that is not a joint of the file."""
    locked = tuple(locked)
    if locked:
        missing = [j for j in locked if not model.existJointName(j)]
        if missing:
            raise ValueError(f"locked: no joint named {missing[0]!r} in {Path(path).name}")
        ids = [model.getJointId(j) for j in locked]
        pin = _pin()
        with _quiet_stderr():
            model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model


def _check_moving_inertia(model, path_name: str) -> None:
    """M(q) at the neutral configuration must be positive definite: every joint moves some inertia."""
    pin = _pin()
    data = model.createData()
    M = np.asarray(pin.crba(model, data, pin.neutral(model)))
    M = 0.5 * (M + M.T)
    d = np.diag(M)
    scale = max(float(np.abs(d).max()), 1e-300)
    names = [str(s) for s in model.names]
    for i, v in enumerate(d):
        if not v > 1e-12 * scale:
            raise ValueError(f"urdf: {path_name}: joint {names[i + 1]!r} moves no inertia (its child link and "
                             "everything beyond it are massless): M(q) is singular; give that link a mass and an "
                             "inertia, or lock the joint")
    ev = np.linalg.eigvalsh(M)
    if not ev[0] > 1e-12 * ev[-1]:
        raise ValueError(f"urdf: {path_name}: the arm's inertia matrix M(q) is singular at q = 0 (smallest "
                         f"eigenvalue {ev[0]:.3g}): two joints move the same massless body")


def load_urdf(path, locked=(), gravity: float = 9.81, name: str | None = None) -> ArmModel:
    """The ``ArmModel`` of the URDF at ``path`` (revolute joints; ``locked`` joints removed, e.g. a
    gripper's fingers), with gravity (0, 0, -gravity) in the base frame (URDF: z up).  The file is checked
    first (:func:`check_urdf`): an impossible body, a NaN, a zero axis, a malformed file are refused with
    one line naming the link or the joint, and Pinocchio's own diagnostics are silenced."""
    types: dict = {}
    model = pinocchio_model(path, locked, gravity, types)
    if model.njoints < 2:
        raise ValueError(f"urdf: {Path(path).name}: the robot has no joint that moves (every joint is fixed"
                         f"{' or locked' if locked else ''}); an arm needs a revolute joint")
    if all(model.joints[j].shortname() in _REVOLUTE for j in range(1, model.njoints)):
        _check_moving_inertia(model, Path(path).name)       # (a joint of another type is named just below)
    p = Path(path).resolve()
    return ArmModel.from_pinocchio(model, name or Path(path).stem, urdf_types=types,
                                   source=("urdf", str(p), tuple(locked), file_hash(p)))


def pinocchio_model_mjcf(path, locked=(), gravity: float = 9.81):
    """The ``pinocchio.Model`` of the MJCF at ``path`` (``pin.buildModelFromMJCF``), ``locked`` joints removed as
    :func:`pinocchio_model` does, gravity (0, 0, -gravity) (the file's own ``<option gravity>`` is not read).
    The joints' armature, damping and friction that Pinocchio reads are set to 0: they are not rigid-body
    dynamics, and the plant's J, D replace them (crba would add the armature to M)."""
    pin = _pin()
    path = _check_inputs(path, gravity, "mjcf")
    with _quiet_stderr():
        model = pin.buildModelFromMJCF(str(path))
    model = _lock(model, locked, path)
    for attr in ("armature", "damping", "friction"):
        v = getattr(model, attr, None)
        if v is not None:
            setattr(model, attr, np.zeros_like(np.asarray(v)))
    model.gravity.linear = np.array([0.0, 0.0, -float(gravity)])
    return model


def load_mjcf(path, locked=(), gravity: float = 9.81, name: str | None = None) -> ArmModel:
    """The ``ArmModel`` of the MJCF (MuJoCo XML) at ``path``, read by Pinocchio (``buildModelFromMJCF``): revolute
    (hinge) joints only, ``locked`` joints removed, gravity (0, 0, -gravity).

    When MuJoCo is installed, its own reading of the file is compared with Pinocchio's (M(q) and C(q, q') q' + G
    at random states, models/mujoco_model.py::check_same_reading): a file that the two read differently (a body
    whose inertia comes from its geoms, which Pinocchio's reader may not compute as MuJoCo does) is refused in
    one line instead of giving the controllers another robot than MuJoCo's."""
    model = pinocchio_model_mjcf(path, locked, gravity)
    p = Path(path).resolve()
    arm = ArmModel.from_pinocchio(model, name or Path(path).stem, source=("mjcf", str(p), tuple(locked), file_hash(p)))
    try:
        import mujoco  # noqa: F401
    except ImportError:                             # pragma: no cover - mujoco is a dependency
        return arm
    from .mujoco_model import check_same_reading
    check_same_reading(arm)
    return arm
