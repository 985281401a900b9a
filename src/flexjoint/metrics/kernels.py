"""Compiled kernels of Table I's criteria: one implementation, used by metrics/tracking.py
(one run, Python) and by the batch engine (thousands of runs, compiled).

Each criterion returns (value, code): code OK, or a NOT_MET_* reason, with value NaN.
Definitions: see metrics/tracking.py.
"""
from __future__ import annotations

import math

import numpy as np

from .._jit import njit

OK = 0
NOT_MET_OUTSIDE = 1        # |e| outside the band at the end of the window
NOT_MET_NO_SAMPLES = 2     # no samples in the window
NOT_MET_NO_ADJUST = 3      # overshoot undefined: no adjusting time
NOT_MET_NO_END = 4         # the disturbance does not end before the run does
REASONS = {NOT_MET_OUTSIDE: "|e| outside the band at the end of the window",
           NOT_MET_NO_SAMPLES: "no samples in the window",
           NOT_MET_NO_ADJUST: "no adjusting time",
           NOT_MET_NO_END: "the disturbance does not end before the run does"}


@njit(nrt=False)
def settle_time(t, e, band, lo, hi, open_hi):
    """First time in [lo, hi] (or [lo, hi)) after which |e| <= band holds up to hi."""
    first = -1
    last_in = -1
    last_out = -1
    for k in range(t.shape[0]):
        tk = t[k]
        if tk < lo:
            continue
        if (open_hi and tk >= hi) or ((not open_hi) and tk > hi):
            break
        if first < 0:
            first = k
        if abs(e[k]) <= band:
            last_in = k
        else:
            last_out = k
    if first < 0:
        return math.nan, NOT_MET_NO_SAMPLES
    if last_out > last_in:
        return math.nan, NOT_MET_OUTSIDE
    if last_out < 0:
        return t[first], OK
    return t[last_out + 1], OK


@njit(nrt=False)
def adjusting_time(t, e, band, t_on):
    """First time after which |e| stays within the band until the disturbance starts (t < t_on)."""
    if t_on > t[t.shape[0] - 1]:
        return settle_time(t, e, band, t[0], t[t.shape[0] - 1], False)
    return settle_time(t, e, band, t[0], t_on, True)


@njit(nrt=False)
def overshoot(t, e, band, t_on):
    """max |e| after e's first zero crossing and before the adjusting time; 0 if no crossing."""
    ta, code = adjusting_time(t, e, band, t_on)
    return _overshoot_until(t, e, ta, code)


@njit(nrt=False)
def _overshoot_until(t, e, ta, code):
    """:func:`overshoot` given the adjusting time (ta, code)."""
    if code != OK:
        return math.nan, NOT_MET_NO_ADJUST
    i0 = -1
    for k in range(t.shape[0] - 1):
        if t[k + 1] > ta:
            break
        if e[k] * e[k + 1] < 0.0 or e[k + 1] == 0.0:
            i0 = k + 1
            break
    if i0 < 0:
        return 0.0, OK
    m = 0.0
    for k in range(i0, t.shape[0]):
        if t[k] > ta:
            break
        m = max(m, abs(e[k]))
    return m, OK


@njit(nrt=False)
def recovery_time(t, e, band, t_off):
    """Time from the end of the disturbance until |e| is back in the band for good."""
    if t_off >= t[t.shape[0] - 1]:
        return math.nan, NOT_MET_NO_END
    ts, code = settle_time(t, e, band, t_off, t[t.shape[0] - 1], False)
    if code != OK:
        return math.nan, code
    return ts - t_off, OK


@njit(nrt=False)
def max_deviation(t, e, band, t_on, t_off):
    """max |e| from the start of the disturbance to the end of the recovery (or of the run)."""
    tr, code = recovery_time(t, e, band, t_off)
    return _max_deviation_until(t, e, t_on, t_off, tr, code)


@njit(nrt=False)
def _max_deviation_until(t, e, t_on, t_off, tr, code):
    """:func:`max_deviation` given the recovery time (tr, code)."""
    t_end = t[t.shape[0] - 1] if code != OK else t_off + tr
    m = -1.0
    for k in range(t.shape[0]):
        if t[k] >= t_on and t[k] <= t_end:
            m = max(m, abs(e[k]))
    if m < 0.0:
        return math.nan, NOT_MET_NO_SAMPLES
    return m, OK


@njit(nrt=False)
def max_abs(x):
    m = 0.0
    for k in range(x.shape[0]):
        m = max(m, abs(x[k]))
    return m


@njit(nrt=False)
def rms_trapz(t, sq):
    """sqrt(integral sq dt / T) by the trapezoid rule (sq = |e|^2 or ||e||^2 samples)."""
    acc = 0.0
    for k in range(t.shape[0] - 1):
        acc += 0.5 * (sq[k] + sq[k + 1]) * (t[k + 1] - t[k])
    return math.sqrt(acc / (t[t.shape[0] - 1] - t[0]))


#: order of the per-joint criteria in a metrics row, then the run-wide ones
JOINT_CRITERIA = ("adjusting_time", "overshoot", "recovery_time", "max_deviation", "max_torque", "rms",
                  "rms_as_tabulated")


@njit
def table1_row(t, E, U, amp, band_frac, t_on, t_off, sample, vals, codes):
    """All Table I criteria of one run into vals/codes: per joint i the 7 JOINT_CRITERIA at 7 i ..,
    then rms[all], rms_as_tabulated[all].  E, U: (len(t), n).

    Note: rms_as_tabulated interpolates e linearly, then squares (as metrics.rms_as_tabulated).
    """
    n = E.shape[1]
    N = t.shape[0]
    e = np.empty(N)
    sq = np.empty(N)
    for i in range(n):
        for k in range(N):
            e[k] = E[k, i]
        band = band_frac * amp[i]
        o = 7 * i
        vals[o], codes[o] = adjusting_time(t, e, band, t_on)
        vals[o + 1], codes[o + 1] = _overshoot_until(t, e, vals[o], codes[o])
        vals[o + 2], codes[o + 2] = recovery_time(t, e, band, t_off)
        vals[o + 3], codes[o + 3] = _max_deviation_until(t, e, t_on, t_off, vals[o + 2], codes[o + 2])
        m = 0.0
        for k in range(N):
            m = max(m, abs(U[k, i]))
        vals[o + 4], codes[o + 4] = m, OK
        for k in range(N):
            sq[k] = e[k] * e[k]
        vals[o + 5], codes[o + 5] = rms_trapz(t, sq), OK
    for k in range(N):
        acc = 0.0
        for i in range(n):
            acc += E[k, i] * E[k, i]
        sq[k] = acc
    vals[7 * n], codes[7 * n] = rms_trapz(t, sq), OK
    acc = _rms_tab_sums(t, E, sample, sq)        # one pass for every joint and for all (sq: per joint)
    T = t[N - 1] - t[0]
    for i in range(n):
        vals[7 * i + 6], codes[7 * i + 6] = math.sqrt(sq[i] / T), OK
    vals[7 * n + 1], codes[7 * n + 1] = math.sqrt(acc / T), OK


@njit(nrt=False)
def _rms_tab_all(t, E, sample):
    """sqrt(sum_k ||e(t_k)||^2 / T) with e linearly interpolated at 1-ms (``sample``) instants."""
    return math.sqrt(_rms_tab_sums(t, E, sample, E[0, :0]) / (t[t.shape[0] - 1] - t[0]))


@njit(nrt=False)
def _rms_tab_sums(t, E, sample, per_joint):
    """sum_k ||e(t_k)||^2 over the ``sample`` instants t_k, e interpolated linearly; per_joint[i] (when it has
    E.shape[1] entries) gets joint i's sum."""
    t0 = t[0]
    tN = t[t.shape[0] - 1]
    n = E.shape[1]
    keep = per_joint.shape[0] >= n
    if keep:
        for i in range(n):
            per_joint[i] = 0.0
    nk = int(math.floor((tN - t0) / sample + 0.5)) + 1
    acc = 0.0
    j = 0
    for k in range(nk):
        tk = min(t0 + k * sample, tN)
        while j < t.shape[0] - 2 and t[j + 1] < tk:
            j += 1
        w = min(max((tk - t[j]) / (t[j + 1] - t[j]), 0.0), 1.0)
        for i in range(n):
            v = (1.0 - w) * E[j, i] + w * E[j + 1, i]
            acc += v * v
            if keep:
                per_joint[i] += v * v
    return acc


def compile_beside():
    """On a cold cache, compile :func:`table1_row` in a helper process (on a second core) while this one
    compiles the engine: a command's metrics come after its run, on the critical path otherwise.  None when
    the kernel is cached or a helper of this process is still at work (the n-DOF robots' helper compiles the
    metrics after its own kernels: models/plant.py::compile_ndof_kernels).  Returns the Popen or None."""
    from .._jit import compile_in_background, helper_running, is_cached
    if is_cached(table1_row) or helper_running():
        return None
    return compile_in_background("flexjoint.metrics.kernels:compile_kernels")


def compile_kernels() -> None:
    """Compile (or load from the cache) :func:`table1_row` for the argument types that
    single runs (metrics/table1.py) and batches pass it.  Run in a helper process by
    :func:`flexjoint._jit.compile_in_background` while the main one compiles the engine."""
    t = np.linspace(0.0, 1.0, 8)
    E = np.zeros((8, 2))
    U = np.zeros((8, 2))
    vals = np.zeros(16)
    codes = np.zeros(16, dtype=np.int64)
    table1_row(t, E, U, np.ones(2), 0.05, 0.5, 0.7, 1e-3, vals, codes)
