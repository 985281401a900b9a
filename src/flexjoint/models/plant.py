"""Spong's flexible-joint robot, eqs. (1)-(3) and (22).

    M(q) q'' + C(q, q') q' + G(q) + w = K (theta - q)      (1), (22)
    J theta'' + K (theta - q) = u                          (2)
    Z = K (theta - q)                                      (3)

The external disturbance torque tau_d acts on the links, w = -tau_d (SPEC
section 1).  State x = (q, theta, q', theta'), 4n entries.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from .._jit import njit

from .._linalg import solve_spd
from .rigid import rigid_Cv, rigid_G, rigid_M, rigid_potential
from .two_link import RigidModel


class PlantKernel(NamedTuple):
    """Flat, numba-friendly view of a FlexibleJointPlant."""

    kind: int
    n: int
    P: np.ndarray   # true identifiable parameters
    mc: np.ndarray  # model constants (g, ...)
    J: np.ndarray   # motor inertias, diag (n)
    K: np.ndarray   # joint stiffnesses, diag (n)


@dataclass(frozen=True)
class FlexibleJointPlant:
    """A rigid link model plus motor inertias J and joint stiffnesses K (both diagonal).

    ``K`` is the diagonal of the stiffness matrix (eq. (4): K = k K~ with K~ = I
    when all entries are equal).
    """

    rigid: RigidModel
    K: tuple[float, ...]
    J: tuple[float, ...] | None = None
    name: str = field(default="flexible-joint robot")

    def __post_init__(self):
        n = self.rigid.n
        J = self.rigid.J if self.J is None else self.J
        object.__setattr__(self, "J", tuple(float(v) for v in J))
        object.__setattr__(self, "K", tuple(float(v) for v in np.broadcast_to(np.asarray(self.K, float), (n,))))
        for label, vals in (("plant.stiffness", self.K), ("plant.J", self.J)):
            if len(vals) != n:
                raise ValueError(f"{label}: needs {n} entries, got {len(vals)}")
            if not all(np.isfinite(v) and v > 0 for v in vals):
                raise ValueError(f"{label}: must be positive and finite, got {list(vals)}")

    @property
    def n(self) -> int:
        return self.rigid.n

    @property
    def mu(self) -> float:
        """Perturbation parameter mu = 1/k of eq. (8), k the smallest stiffness."""
        return 1.0 / min(self.K)

    def kernel(self) -> PlantKernel:
        return PlantKernel(self.rigid.kind, self.n, np.asarray(self.rigid.P, float),
                           np.asarray(self.rigid.mc, float), np.asarray(self.J, float),
                           np.asarray(self.K, float))

    def with_stiffness(self, k) -> "FlexibleJointPlant":
        return FlexibleJointPlant(self.rigid, K=tuple(np.broadcast_to(np.asarray(k, float), (self.n,))),
                                  J=self.J, name=self.name)

    def rest_state(self, q0) -> np.ndarray:
        """State at rest held against gravity: theta = q + K^-1 G(q) (SPEC section 1)."""
        q0 = np.asarray(q0, float)
        G = np.zeros(self.n)
        k = self.kernel()
        rigid_G(k.kind, k.P, k.mc, q0, G)
        x = np.zeros(4 * self.n)
        x[: self.n] = q0
        x[self.n: 2 * self.n] = q0 + G / k.K
        return x

    def rhs(self, x, u, tau_d=None) -> np.ndarray:
        """dx/dt for one state (Python convenience around :func:`plant_rhs`)."""
        from .._scratch import make_scratch
        k = self.kernel()
        ws = make_scratch(self.n, len(k.P))
        dx = np.zeros(4 * self.n)
        tau = np.zeros(self.n) if tau_d is None else np.asarray(tau_d, float)
        plant_rhs(k, np.asarray(x, float), np.asarray(u, float), tau, dx, ws)
        return dx

    def energy(self, x) -> float:
        """Kinetic + spring + gravity energy (conserved when u = 0 and w = 0)."""
        return plant_energy(self.kernel(), np.asarray(x, float))


@njit
def plant_rhs(pk, x, u, tau_d, dx, ws):
    """Right-hand side of eqs. (1)-(3) with w = -tau_d (22); writes dx.

    q'' = M^-1 (Z + tau_d - C q' - G),  theta'' = J^-1 (u - Z),  Z = K (theta - q).
    """
    n = pk.n
    M = ws.M
    rigid_M(pk.kind, pk.P, x[0:n], M)                       # M(q)
    q = x[0:n]
    th = x[n:2 * n]
    qd = x[2 * n:3 * n]
    thd = x[3 * n:4 * n]
    Cqd = ws.pa
    rigid_Cv(pk.kind, pk.P, q, qd, qd, Cqd)                 # C(q, q') q'
    G = ws.pb
    rigid_G(pk.kind, pk.P, pk.mc, q, G)                     # G(q)
    rhs = ws.pc
    for i in range(n):
        Z = pk.K[i] * (th[i] - q[i])                        # eq. (3)
        rhs[i] = Z + tau_d[i] - Cqd[i] - G[i]               # eq. (22), w = -tau_d
        dx[i] = qd[i]
        dx[n + i] = thd[i]
        dx[3 * n + i] = (u[i] - Z) / pk.J[i]                # eq. (2)
    solve_spd(M, rhs, ws.pd, ws.L)                           # eq. (1)
    for i in range(n):
        dx[2 * n + i] = ws.pd[i]


@njit
def plant_energy(pk, x):
    """1/2 q'^T M q' + 1/2 theta'^T J theta' + 1/2 (theta-q)^T K (theta-q) + U(q)."""
    n = pk.n
    M = np.zeros((n, n))
    rigid_M(pk.kind, pk.P, x[0:n], M)
    E = rigid_potential(pk.kind, pk.P, pk.mc, x[0:n])
    for i in range(n):
        qd_i = x[2 * n + i]
        E += 0.5 * pk.J[i] * x[3 * n + i] ** 2
        E += 0.5 * pk.K[i] * (x[n + i] - x[i]) ** 2
        for j in range(n):
            E += 0.5 * qd_i * M[i, j] * x[2 * n + j]
    return E
