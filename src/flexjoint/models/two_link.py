"""The two-link arm of the paper's section 6 and the RigidModel it is an instance of.

Where each number comes from:

- M, C, G structure and the parameter vector P = (p1..p5): paper section 6;
  G as docs/fidelity.md, 'Plant and section-6 model', reads it (the printed G is garbled).
- P = (2.90, 0.76, 0.87, 3.04, 0.87): not given by the paper; the standard
  values of this parameterisation (Jinkun Liu's robot-control texts), as
  docs/fidelity.md, 'Plant and section-6 model', fixes them.
- J = diag(0.1, 0.1), g = 9.81: paper section 6.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._jit import call_with_kind
from .rigid import KINDS, TWO_LINK, rigid_C, rigid_Cv, rigid_G, rigid_M, rigid_potential, rigid_trig, rigid_Y, trig_size

#: Section-6 parameter vector (docs/fidelity.md, 'Plant and section-6 model'; Jinkun Liu's texts).
P_SECTION6 = (2.90, 0.76, 0.87, 3.04, 0.87)
#: Motor inertias of section 6 (kg m^2).
J_SECTION6 = (0.1, 0.1)
#: Gravity of section 6 (m/s^2).
G_SECTION6 = 9.81


@dataclass(frozen=True)
class RigidModel:
    """Rigid link dynamics M(q) q'' + C(q, q') q' + G(q), linear in P (Property 3).

    ``kind`` selects the compiled kernels (models/rigid.py); ``P`` are the
    identifiable parameters, ``mc`` the constants that are not estimated.
    ``J`` is the default motor inertia of this robot.  ``arm``: the ArmModel (models/urdf.py) whose file this
    model was read from, when it was (MuJoCo builds its bodies from that file, models/mujoco_model.py); not
    part of the model's identity, and dropped by :meth:`with_P` for another P.
    """

    kind: int
    n: int
    P: tuple[float, ...]
    mc: tuple[float, ...]
    J: tuple[float, ...]
    name: str
    arm: object = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"plant.robot: unknown rigid model kind {self.kind}; known: {sorted(KINDS.values())}")

    @property
    def n_par(self) -> int:
        return len(self.P)

    def with_P(self, P) -> "RigidModel":
        P = tuple(float(v) for v in P)
        if len(P) != self.n_par:
            raise ValueError(f"plant.P: needs {self.n_par} entries, got {len(P)}")
        return RigidModel(self.kind, self.n, P, self.mc, self.J, self.name, self.arm if P == self.P else None)

    # Python-side evaluation (tests, docs, users); the kernels do the work, with the kind compiled in
    # as the engine's kernels have it (one compilation serves both).
    def trig(self, q) -> np.ndarray:
        """The configuration's transcendental terms that M, C, G, Y read, with the kind's scratch after them
        (models/rigid.py)."""
        out = np.zeros(trig_size(self.kind, self.n))
        call_with_kind(rigid_trig, self.kind, self.n, self._mc, 0, _v(q), 0, out, 0)
        return out

    def M(self, q, P=None) -> np.ndarray:
        out = np.zeros(self.n * self.n)
        call_with_kind(rigid_M, self.kind, self.n, self._P(P), 0, self._mc, 0, self.trig(q), 0, out, 0)
        return out.reshape(self.n, self.n)

    def C(self, q, qd, P=None) -> np.ndarray:
        out = np.zeros(self.n * self.n)
        call_with_kind(rigid_C, self.kind, self.n, self._P(P), 0, self._mc, 0, self.trig(q), 0, _v(qd), 0, out, 0)
        return out.reshape(self.n, self.n)

    def Cv(self, q, qd, v, P=None) -> np.ndarray:
        out = np.zeros(self.n)
        call_with_kind(rigid_Cv, self.kind, self.n, self._P(P), 0, self._mc, 0, self.trig(q), 0, _v(qd), 0, _v(v),
                       0, out, 0)
        return out

    def G(self, q, P=None) -> np.ndarray:
        out = np.zeros(self.n)
        call_with_kind(rigid_G, self.kind, self.n, self._P(P), 0, self._mc, 0, self.trig(q), 0, out, 0)
        return out

    def Y(self, q, qd, beta, alpha) -> np.ndarray:
        """Regressor of eq. (31): Y P = M alpha + C(q, q') beta + G."""
        out = np.zeros(self.n * self.n_par)
        call_with_kind(rigid_Y, self.kind, self.n, self._mc, 0, self.trig(q), 0, _v(qd), 0, _v(beta), 0,
                       _v(alpha), 0, out, 0)
        return out.reshape(self.n, self.n_par)

    def potential(self, q, P=None) -> float:
        tr = np.zeros(trig_size(self.kind, self.n))
        return float(call_with_kind(rigid_potential, self.kind, self.n, self._P(P), 0, self._mc, 0, _v(q), 0, tr, 0))

    @property
    def _mc(self) -> np.ndarray:
        return _v(self.mc)

    def _P(self, P):
        return _v(self.P if P is None else P)


def _v(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float)


def two_link(P=P_SECTION6, g: float = G_SECTION6, J=J_SECTION6) -> RigidModel:
    """The two-link arm of section 6 (ref. [23] of the paper)."""
    P = tuple(float(v) for v in P)
    if len(P) != 5:
        raise ValueError(f"plant.P: the two-link model needs 5 parameters, got {len(P)}")
    return RigidModel(TWO_LINK, 2, P, (float(g),), tuple(float(v) for v in J), "two-link (section 6)")
