"""Table I's criteria (section 6 and SPEC section 8), each a documented function.

The paper's definitions are loose; ours are:

- band: +-``band_frac`` (5 %) of the amplitude of q_d,i (the "final value" of a
  tracking task is the trajectory, not zero).
- adjusting time: the first time after which |e_i| stays in the band until
  the disturbance starts.
- overshoot: max |e_i| after e_i's first zero crossing and before the
  adjusting time (0 when e_i reaches the band without crossing zero).
- recovery time: from the end of the disturbance until |e_i| is back in the
  band for good.
- maximum deviation: max |e_i| from the start of the disturbance to the end
  of the recovery (to the end of the run if it never recovers).
- maximum torque: max |u_i| over the run.
- RMS (70), (71): sqrt(integral |e|^2 dt / T), trapezoid rule; and the
  "as tabulated" hypothesis sqrt(sum_k e_k^2 / T) over 1 ms samples.

A criterion that is never met returns :class:`NotMet`, never a number.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NotMet:
    """A criterion that the run never met (for instance an error that never settles)."""

    reason: str

    def __str__(self):
        return f"not met ({self.reason})"

    def __float__(self):
        return math.nan


def _check(t, e):
    t = np.asarray(t, float)
    e = np.asarray(e, float)
    if t.ndim != 1 or e.shape != t.shape:
        raise ValueError(f"metrics: t and e must be 1-D of the same length, got {t.shape} and {e.shape}")
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("metrics: t must be strictly increasing with at least 2 samples")
    return t, e


def _settle_time(t, inside, lo, hi, open_hi=False):
    """First time in [lo, hi] (or [lo, hi)) after which ``inside`` holds up to hi; NotMet otherwise."""
    win = (t >= lo) & ((t < hi) if open_hi else (t <= hi))
    idx = np.flatnonzero(win)
    if idx.size == 0:
        return NotMet(f"no samples in [{lo}, {hi}] s")
    ins = inside[idx]
    if not ins[-1]:
        return NotMet(f"|e| outside the band at t = {t[idx[-1]]:.4g} s")
    out = np.flatnonzero(~ins)
    first = idx[0] if out.size == 0 else idx[out[-1] + 1]
    return float(t[first])


def band(amplitude: float, band_frac: float = 0.05) -> float:
    """Half-width of the settling band: band_frac times the reference amplitude."""
    if not (amplitude > 0 and band_frac > 0):
        raise ValueError(f"metrics.band: amplitude and band_frac must be positive, got {amplitude}, {band_frac}")
    return band_frac * amplitude


def adjusting_time(t, e, band_halfwidth: float, t_dist_on: float):
    """First time after which |e| stays within the band until the disturbance starts (t < t_dist_on)."""
    t, e = _check(t, e)
    if t_dist_on > t[-1]:
        return _settle_time(t, np.abs(e) <= band_halfwidth, t[0], t[-1])
    return _settle_time(t, np.abs(e) <= band_halfwidth, t[0], t_dist_on, open_hi=True)


def overshoot(t, e, band_halfwidth: float, t_dist_on: float):
    """max |e| after e's first zero crossing and before the adjusting time; 0 if no crossing."""
    t, e = _check(t, e)
    ta = adjusting_time(t, e, band_halfwidth, t_dist_on)
    if isinstance(ta, NotMet):
        return NotMet(f"no adjusting time: {ta.reason}")
    sgn = np.sign(e)
    cross = np.flatnonzero((sgn[:-1] * sgn[1:] < 0) | (sgn[1:] == 0))
    cross = cross[t[cross + 1] <= ta]
    if cross.size == 0:
        return 0.0
    i0 = cross[0] + 1
    win = (np.arange(t.size) >= i0) & (t <= ta)
    return float(np.max(np.abs(e[win]))) if np.any(win) else 0.0


def recovery_time(t, e, band_halfwidth: float, t_dist_off: float):
    """Time from the end of the disturbance until |e| is back in the band for good."""
    t, e = _check(t, e)
    if t_dist_off >= t[-1]:
        return NotMet("the disturbance does not end before the run does")
    ts = _settle_time(t, np.abs(e) <= band_halfwidth, t_dist_off, t[-1])
    return ts if isinstance(ts, NotMet) else ts - t_dist_off


def max_deviation(t, e, band_halfwidth: float, t_dist_on: float, t_dist_off: float):
    """max |e| from the start of the disturbance to the end of the recovery (or of the run)."""
    t, e = _check(t, e)
    tr = recovery_time(t, e, band_halfwidth, t_dist_off)
    t_end = t[-1] if isinstance(tr, NotMet) else t_dist_off + tr
    win = (t >= t_dist_on) & (t <= t_end)
    if not np.any(win):
        return NotMet(f"no samples in the disturbance window [{t_dist_on:g}, {t_end:g}] s")
    return float(np.max(np.abs(e[win])))


def max_torque(u) -> float:
    """max |u| over the run."""
    return float(np.max(np.abs(np.asarray(u, float))))


def rms(t, e) -> float:
    """Eq. (70) (1-D e) or (71) (e of shape (len(t), n)): sqrt(integral ||e||^2 dt / T), trapezoid rule."""
    t = np.asarray(t, float)
    e = np.asarray(e, float)
    sq = e ** 2 if e.ndim == 1 else np.sum(e ** 2, axis=1)
    T = t[-1] - t[0]
    return float(np.sqrt(np.trapezoid(sq, t) / T))


def rms_as_tabulated(t, e, sample: float = 1e-3) -> float:
    """The hypothesis for the paper's RMS column: sqrt(sum_k ||e_k||^2 / T) over ``sample``-spaced samples.

    Not a fact: SPEC section 8 suspects the paper dropped the dt of the sum
    (a factor 1/sqrt(dt) = 31.6 at 1 ms).  Samples are linearly interpolated.
    """
    t = np.asarray(t, float)
    e = np.asarray(e, float)
    ts = np.arange(t[0], t[-1] + 0.5 * sample, sample)
    cols = [e] if e.ndim == 1 else list(e.T)
    sq = sum(np.interp(ts, t, c) ** 2 for c in cols)
    return float(np.sqrt(np.sum(sq) / (t[-1] - t[0])))
