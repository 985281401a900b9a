"""sin and cos that LLVM can vectorise: Cephes' kernels, branch-free.

The batch engine steps several runs at once in SIMD lanes (simulation/lanes.py).
numba vectorises math.sin / math.cos only through Intel's SVML, which the
llvmlite wheels on PyPI are not built with (``llvmlite.binding.targets.has_svml()``
is False), so a libm call would stop the vectoriser.  These are the
polynomial kernels of Cephes (S. L. Moshier, sin.c: octant reduction with
pi/4 split in three parts, Cody-Waite; minimax polynomials on [-pi/4, pi/4]),
written without branches: both polynomials are evaluated and the octant
picks between them by selects.  Relative error about 1 ulp (tests/test_trig.py
compares with libm) for |x| <= 1e8; beyond that the three-part reduction loses
accuracy and the result is NaN-free but inexact (Cephes' own domain is 1.07e9).
One implementation serves the single runs and the lanes.
"""
from __future__ import annotations

from ._jit import njit

_DP1 = 7.85398125648498535156e-1
_DP2 = 3.77489470793079817668e-8
_DP3 = 2.69515142907905952645e-15
_FOPI = 1.27323954473516268615      # 4 / pi
# Cephes sincof / coscof
_S0 = 1.58962301576546568060e-10
_S1 = -2.50507477628578072866e-8
_S2 = 2.75573136213857245213e-6
_S3 = -1.98412698295895385996e-4
_S4 = 8.33333333332211858878e-3
_S5 = -1.66666666666666307295e-1
_C0 = -1.13585365213876817300e-11
_C1 = 2.08757008419747316778e-9
_C2 = -2.75573141792967388112e-7
_C3 = 2.48015872888517045348e-5
_C4 = -1.38888888888730564116e-3
_C5 = 4.16666666666665929218e-2

#: |x| up to which sin_cos is within about 1 ulp of libm
ACCURATE_TO = 1e8


@njit(nrt=False)
def sin_cos(x):
    """(sin x, cos x) from one octant reduction; no branches, so a loop of them vectorises."""
    ax = abs(x)
    j = int(ax * _FOPI)                  # octant (truncation: ax >= 0)
    j += j & 1                           # map zeros to origin (Cephes)
    y = float(j)
    z = ((ax - y * _DP1) - y * _DP2) - y * _DP3     # ax - j pi/4, in [-pi/4, pi/4]
    zz = z * z
    ps = z + z * zz * (((((_S0 * zz + _S1) * zz + _S2) * zz + _S3) * zz + _S4) * zz + _S5)
    pc = 1.0 - 0.5 * zz + zz * zz * (((((_C0 * zz + _C1) * zz + _C2) * zz + _C3) * zz + _C4) * zz + _C5)
    q = j & 7                            # 0, 2, 4 or 6
    swap = (q & 2) != 0                  # octants 2 and 6: sin <-> cos
    s = pc if swap else ps
    c = ps if swap else pc
    s = -s if (q & 4) != 0 else s        # sin(x + pi) = -sin x
    c = -c if ((q + 2) & 4) != 0 else c  # cos: negative in octants 2, 4
    s = -s if x < 0.0 else s             # sin is odd, cos even
    return s, c
