"""Tests of the approximate differential filter v = B s / (s + A) xbar, eqs. (19)-(21).

The filter's ODE y' = -A y - A B xbar, v = y + B xbar is driven through the
package's own ``derivative`` / ``output`` (the numba kernels the control laws
use) and integrated here with a fine RK4; its steady-state gain and phase are
then fitted by least squares and compared with the transfer function.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import signal

from flexjoint.filters import DifferentialFilter, filter_derivative, filter_output


def _quiet_filter(A, B, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return DifferentialFilter(A, B, **kw)


def _drive(filt, x, t_end, dt, init="bumpless"):
    """RK4 of y' = filt.derivative(y, x(t)); returns (times, v(t)) with v = filt.output(y, x(t)).

    ``x`` maps a time to the input vector (one entry per channel).
    """
    N = int(round(t_end / dt))
    h = t_end / N
    y = filt.initial_state(x(0.0))
    ts = np.arange(N + 1) * h
    vs = np.empty((N + 1, y.size))
    vs[0] = filt.output(y, x(0.0))
    for j in range(N):
        t = ts[j]
        xm = x(t + h / 2)
        k1 = filt.derivative(y, x(t))
        k2 = filt.derivative(y + h / 2 * k1, xm)
        k3 = filt.derivative(y + h / 2 * k2, xm)
        k4 = filt.derivative(y + h * k3, x(t + h))
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        vs[j + 1] = filt.output(y, x(ts[j + 1]))
    return ts, vs


def _fit_sine(ts, v, omega):
    """Least-squares a, b of v = a sin(w t) + b cos(w t); returns the complex gain a + j b."""
    X = np.column_stack([np.sin(omega * ts), np.cos(omega * ts)])
    coef, *_ = np.linalg.lstsq(X, v, rcond=None)
    return coef[0] + 1j * coef[1]        # sin -> Im(G e^{jwt}) = |G| sin(wt + arg G)


# three channels with distinct (A, B), one of them A != B
A3 = (1000.0, 200.0, 50.0)
B3 = (1000.0, 50.0, 300.0)


def test_frequency_response_matches_transfer_function():
    filt = _quiet_filter(A3, B3)
    omega = np.array([1.0, 30.0, 200.0, 1000.0, 7000.0])
    H = filt.frequency_response(omega)
    assert H.shape == (omega.size, 3)
    for c, (a, b) in enumerate(zip(A3, B3)):
        _, h_ref = signal.freqs([b, 0.0], [1.0, a], worN=omega)
        np.testing.assert_allclose(H[:, c], h_ref, rtol=1e-12)


@pytest.mark.parametrize("omega", [20.0, 200.0, 1500.0])
def test_simulated_steady_state_gain_and_phase(omega):
    filt = _quiet_filter(A3, B3)
    t_settle = 25.0 / min(A3)                                       # e^-25 of the transient left
    period = 2 * np.pi / omega
    n_per = max(2, int(np.ceil(0.05 / period)))
    dt = min(1.0 / max(A3), period) / 40
    t_end = t_settle + n_per * period

    def x(t):
        return np.full(3, np.sin(omega * t))

    ts, vs = _drive(filt, x, t_end, dt)
    keep = ts >= t_settle
    H = filt.frequency_response([omega])[0]
    for c, (a, b) in enumerate(zip(A3, B3)):
        G = _fit_sine(ts[keep], vs[keep, c], omega)
        expected = b * 1j * omega / (1j * omega + a)
        assert abs(G) == pytest.approx(abs(expected), rel=1e-6)
        assert np.angle(G) == pytest.approx(np.angle(expected), abs=1e-6)
        assert G == pytest.approx(H[c], rel=1e-6)


def _diff_error(A, t_end):
    """max |v - x'| after the transient for x = sin(10 pi t) and A = B = A."""
    w = 10 * np.pi
    filt = DifferentialFilter((A,), (A,))
    t_settle = 30.0 / A
    dt = min(1.0 / A, 1.0 / w) / 30
    ts, vs = _drive(filt, lambda t: np.array([np.sin(w * t)]), t_settle + t_end, dt)
    keep = ts >= t_settle
    return np.abs(vs[keep, 0] - w * np.cos(w * ts[keep])).max()


def _lag_bound(A, w=10 * np.pi):
    """Amplitude of v - x' for A = B: v / x' = A / (s + A), so v - x' = -s / (s + A) x'.

    |jw / (jw + A)| * |x'|, with |x'| = w for x = sin(w t).
    """
    return abs(1j * w / (1j * w + A)) * w


def test_differentiates_within_first_order_lag_A1000():
    err = _diff_error(1000.0, 0.2)                       # one full period after the transient
    bound = _lag_bound(1000.0)                          # = 0.986 rad/s for 31.4 rad/s of x'
    assert err <= bound * (1 + 1e-4)
    assert err >= bound * (1 - 1e-3)                    # the bound is tight: it is the exact amplitude
    assert err < 0.032 * 10 * np.pi                     # i.e. about 3 % of |x'|


def test_lag_bound_of_A1000_fails_for_A10():
    err = _diff_error(10.0, 0.2)
    assert err == pytest.approx(_lag_bound(10.0), rel=1e-3)
    assert err > 10 * _lag_bound(1000.0)                # 29.9 rad/s against 0.99 rad/s


def test_initialisations():
    x0 = np.array([0.3, -0.7])
    A = B = (1000.0, 500.0)
    bump = DifferentialFilter(A, B, init="bumpless")
    y0 = bump.initial_state(x0)
    np.testing.assert_allclose(y0, -np.asarray(B) * x0)
    np.testing.assert_array_equal(bump.output(y0, x0), 0.0)              # v(0) = 0
    zero = DifferentialFilter(A, B, init="zero")
    y0 = zero.initial_state(x0)
    np.testing.assert_array_equal(y0, 0.0)
    np.testing.assert_allclose(zero.output(y0, x0), np.asarray(B) * x0)  # v(0) = B x(0)


def test_kernels_are_the_printed_equations():
    rng = np.random.default_rng(0)
    y, x = rng.normal(size=3), rng.normal(size=3)
    A, B = np.array(A3), np.array(B3)
    out = np.zeros(3)
    filter_derivative(3, y, 0, A, 0, B, 0, x, 0, out, 0)
    np.testing.assert_allclose(out, -A * y - A * B * x, rtol=1e-15)     # (20)
    filter_output(3, y, 0, B, 0, x, 0, out, 0)
    np.testing.assert_allclose(out, y + B * x, rtol=1e-15)              # (21)
    # (19): v' = y' + B x' = -A v + B x' for any x'
    c = rng.normal(size=3)
    filt = _quiet_filter(A3, B3)
    np.testing.assert_allclose(filt.derivative(y, x) + B * c, -A * filt.output(y, x) + B * c, rtol=1e-12)


def test_A_not_equal_B_warns():
    with pytest.warns(UserWarning, match="A != B"):
        DifferentialFilter((1000.0,), (500.0,))
    with warnings.catch_warnings():
        warnings.simplefilter("error")                   # no warning when A == B
        DifferentialFilter((1000.0, 20.0), (1000.0, 20.0))


@pytest.mark.parametrize("A", [0.0, -1.0, float("nan"), (1000.0, -5.0)])
def test_non_positive_A_raises_naming_field(A):
    with pytest.raises(ValueError, match=r"v1\.A\b"):
        DifferentialFilter(A, np.ones(np.size(A)) * 1000.0, label="v1")
    with pytest.raises(ValueError, match=r"filter\.A\b"):
        DifferentialFilter(A, np.ones(np.size(A)) * 1000.0)


def test_other_validation():
    with pytest.raises(ValueError, match=r"filter\.B"):
        DifferentialFilter((1000.0,), (-1.0,))
    with pytest.raises(ValueError, match=r"filter\.init"):
        DifferentialFilter((1000.0,), (1000.0,), init="nope")
    with pytest.raises(ValueError, match="same size"):
        DifferentialFilter((1000.0, 1000.0), (1000.0,))
