"""Layouts of the flat arrays that the compiled kernels share (Drake's namedview idea).

The kernels take one flat float64 array per object (plant parameters, law
parameters, work space, state) and named integer offsets into it.  Each law
owns the layout of its packed parameters (controllers/, e.g. adaptive.py);
every packed law starts with (law id, full_state, model kind, n, n_par, n_mc).  Reading an
array out of a tuple inside a numba kernel costs a reference-count round trip
per access, which dominated the arithmetic (measured: 330 ns against 53 ns
per plant right-hand side); flat arrays with offsets cost nothing.  When the
dimensions are compile-time constants (see WorkLayout), so are the offsets.

Lanes: the batch engine steps W runs at once, in SIMD lanes of one buffer
(simulation/lanes.py), entry k of lane l at l + k W.  Every layout takes the
stride S and the lane l (defaults 1 and 0: one run) and gives offsets l + row S;
the kernels then read entry i of a block at offset + i S.
"""
from __future__ import annotations

from typing import NamedTuple

from ._jit import njit, py
from ._kinds import trig_size
from .controllers.registry import law_of


class PlantLayout(NamedTuple):
    kind: int
    n: int
    n_par: int
    n_mc: int
    P: int
    mc: int
    J: int
    K: int
    D: int        # joint damping (n): the spring torque is K (theta - q) + D (theta' - q')
    bv: int       # motor viscous friction (n)
    Fc: int       # motor Coulomb friction (n), smoothed as Fc tanh(theta' / vc)
    vc: int       # Coulomb smoothing velocity (n)
    size: int


@njit(nrt=False)
def plant_layout(pp):
    """Offsets of the packed plant: [kind, n, n_par, n_mc | P | mc | J | K | D | bv | Fc | vc]."""
    return plant_layout_dims(pp, int(pp[1]), int(pp[2]), int(pp[3]))


@njit(nrt=False)
def plant_layout_dims(pp, n, n_par, n_mc, S=1, l=0):
    """plant_layout with the dimensions given (from a work layout, so that they can be compile-time constants);
    offsets l + row S (lanes, see the module's docstring)."""
    kind = int(pp[l])
    P = 4
    mc = P + n_par
    J = mc + n_mc
    K = J + n
    D = K + n
    bv = D + n
    Fc = bv + n
    vc = Fc + n
    return PlantLayout(kind, n, n_par, n_mc, l + P * S, l + mc * S, l + J * S, l + K * S, l + D * S, l + bv * S,
                       l + Fc * S, l + vc * S, vc + n)


#: bits of a run's structural code (:func:`law_code`): the switches that decide the compiled control flow.
#: Bits 1-128 are the engine's; a law's own switches use the bits from 256 up (controllers/registry.py).
CODE_GIVEN = 1            # the code is given (else the kernels read the switches from the packed law)
CODE_FULL_STATE = 4       # the law reads q', theta'
CODE_COULOMB = 128        # the plant has motor Coulomb friction (some F_c != 0)


def law_code(lp, pp) -> int:
    """The structural code of packed law ``lp`` on packed plant ``pp``: a run's switches as one int.

    The batch's lanes compile the kernels for it (a literal), so that their
    control flow is the same in every lane and folds away; runs with equal
    codes (and the same law) share one compilation.
    """
    law = law_of(lp)
    pl = py(plant_layout_dims)(pp, int(pp[1]), int(pp[2]), int(pp[3]))     # plain Python: no dispatch per run
    own = law.code(lp) if law.code is not None else 0
    return (CODE_GIVEN | CODE_FULL_STATE * int(lp[1]) | own
            | CODE_COULOMB * int(any(pp[pl.Fc + i] != 0.0 for i in range(pl.n))))


class WorkLayout(NamedTuple):
    """Work space: the robot's dimensions, then the plant part (depends on n), then the law part.

    The dimensions travel with the layout.  The compiled kernels take the
    dimensions as literal ints (``_jit.call_with_dims``) and build the layout
    from them, so that every dimension and offset is a compile-time constant:
    LLVM unrolls the n-loops and keeps values in registers.
    """

    n: int        # joints
    n_par: int    # identifiable parameters
    n_mc: int     # model constants (g)
    u: int        # control torque (n)
    tau_d: int    # disturbance torque (n)
    meas: int     # measurement handed to the law: q, theta, q', theta' (4n; velocities NaN for output feedback)
    ref: int      # q_d, q_d', q_d'' (3n)
    M: int        # n x n row-major: true inertia (plant)
    L: int        # n x n: Cholesky factor
    pa: int
    pb: int
    pc: int
    pd: int
    Mh: int       # n x n: M_hat
    Mx: int       # n x n: inertia inside K of eq. (33)
    MJ: int       # n x n: M_hat + J
    Y: int        # n x n_par row-major: regressor
    de: int
    qdh: int
    qr_d: int
    qr_dd: int
    alpha: int
    Cqr: int
    Gh: int
    CqG: int
    deta: int
    w1: int
    w2: int
    f: int        # 3
    tp: int       # trig block of the plant (true q), trig_size(kind, n) (flexjoint/_kinds.py), scratch included
    tl: int       # trig block of the law (measured q), as tp
    size: int


@njit(nrt=False)
def work_layout(kind, n, n_par, n_mc, S=1, l=0):
    """Offsets of the work space of a robot of ``kind`` with n joints, n_par parameters and n_mc model constants.

    Offsets l + row S (lanes, see the module's docstring); ``size`` counts rows.
    """
    u = 0
    tau_d = u + n
    meas = tau_d + n
    ref = meas + 4 * n
    M = ref + 3 * n
    L = M + n * n
    pa = L + n * n
    pb = pa + n
    pc = pb + n
    pd = pc + n
    Mh = pd + n
    Mx = Mh + n * n
    MJ = Mx + n * n
    Y = MJ + n * n
    de = Y + n * n_par
    qdh = de + n
    qr_d = qdh + n
    qr_dd = qr_d + n
    alpha = qr_dd + n
    Cqr = alpha + n
    Gh = Cqr + n
    CqG = Gh + n
    deta = CqG + n
    w1 = deta + n
    w2 = w1 + n
    f = w2 + n
    tp = f + 3
    nt = trig_size(kind, n)
    tl = tp + nt
    return WorkLayout(n, n_par, n_mc, l + u * S, l + tau_d * S, l + meas * S, l + ref * S, l + M * S, l + L * S,
                      l + pa * S, l + pb * S, l + pc * S, l + pd * S, l + Mh * S, l + Mx * S, l + MJ * S, l + Y * S,
                      l + de * S, l + qdh * S, l + qr_d * S, l + qr_dd * S, l + alpha * S, l + Cqr * S, l + Gh * S,
                      l + CqG * S, l + deta * S, l + w1 * S, l + w2 * S, l + f * S, l + tp * S, l + tl * S,
                      tl + nt)
