"""Robot kind ids and the size of each kind's trig block: what the work layout (flexjoint/_layout.py) and the
rigid-body dispatchers (models/rigid.py) both need, in a module that imports nothing of the package."""
from __future__ import annotations

from numba.extending import register_jitable

#: the two-link arm of the paper's section 6 (closed form, models/two_link.py)
TWO_LINK = 0
#: a revolute tree from a URDF with the full 10 n inertial parameters (models/ndof.py)
NDOF = 1
#: a revolute tree from a URDF with the base (identifiable) parameters (models/base_params.py)
NDOF_BASE = 2


@register_jitable
def trig_size(kind, n):
    """Entries of the trig block of robot ``kind`` with n joints, its scratch included: the work layout
    reserves this many for the plant's block and for the law's.

    Two-link: 4 used (cos q1, cos q2, sin q2, cos(q1 + q2)); 4 n reserved, as always.  n-DOF: sin, cos and
    R of each joint (11 n), then the kernels' scratch (36 n + 6 n^2, models/ndof.py::ndof_work_size); with
    base parameters also pi' (10 n) and the full regressor (n x 10 n), models/rigid.py; last, 4 n for the
    baselines' inverse-dynamics jet (controllers/_baseline.py: one point's q, q', q'' and tau).
    """
    if kind == TWO_LINK:
        return 4 * n
    return rigid_size(kind, n) + 4 * n


@register_jitable
def rigid_size(kind, n):
    """Entries of an n-DOF trig block that the rigid-body dispatchers use (models/rigid.py)."""
    core = 11 * n + 36 * n + 6 * n * n
    if kind == NDOF:
        return core
    return core + 10 * n + 10 * n * n
