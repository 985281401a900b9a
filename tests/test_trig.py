"""The vectorisable sin/cos (flexjoint/_trig.py) against libm."""
import math

import numpy as np
import pytest

from flexjoint._jit import njit
from flexjoint._trig import ACCURATE_TO, sin_cos


@njit
def _many(x, s, c):
    for i in range(x.shape[0]):
        s[i], c[i] = sin_cos(x[i])


@pytest.mark.parametrize("R", [1.0, 10.0, 1e3, ACCURATE_TO])
def test_sin_cos_within_one_ulp_of_libm(R):
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-R, R, 20000), [0.0, -0.0, math.pi / 4, math.pi / 2, math.pi, -3 * math.pi / 4]])
    s, c = np.empty_like(x), np.empty_like(x)
    _many(x, s, c)
    for got, want in ((s, np.sin(x)), (c, np.cos(x))):
        ulp = np.spacing(np.maximum(np.abs(want), np.finfo(float).tiny))
        err = np.abs(got - want)
        assert np.all(err <= np.maximum(ulp, 2.3e-16)), float(np.max(err / ulp))   # 1 ulp, or 1 ulp of 1 near zeros


def test_sin_cos_signs_by_octant():
    for k in range(-16, 17):
        x = k * math.pi / 4 + 0.1
        assert math.copysign(1, sin_cos(x)[0]) == math.copysign(1, math.sin(x))
        assert math.copysign(1, sin_cos(x)[1]) == math.copysign(1, math.cos(x))
