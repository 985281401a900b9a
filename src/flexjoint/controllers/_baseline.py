"""What the three baseline laws share: pd_gravity.py, spong_composite.py, feedback_linearisation.py.

Packed layout (every law's first six slots, registry.py, then ours)::

    [id, full_state, kind, n, n_par, n_mc, opt0, opt1, opt2, opt3 | mc (n_mc) | P (n_par) | J (n) | K (n)
     | gain block 0 (n) | gain block 1 (n) | ...]

P, J, K, mc are the NOMINAL model the law is built from (``spec.kernel(plant)``: the
plant handed to it, scenario ``controller.nominal`` when given).  opt0-opt3 are small
ints (0-15): the law's structural switches, compiled in as the law's code bits
(registry contract: bits from 256 up, 4 bits per option).

Compiled building blocks:

- :func:`inverse_dynamics_jet`: tau = M(q) q'' + C(q, q') q' + G(q) and its first and
  second time derivatives along a trajectory whose q, q', q'', q''', q'''' are given.
  Closed form for the two-link arm, by the chain rule on the section-6 M, C, G
  (docs/controllers.md, 'Derivatives of the inverse dynamics').  Why closed form and not
  complex-step or finite differences: complex-step needs complex work arrays that the
  float64 kernels do not have, and plain finite differences of a second derivative lose
  about half the digits; the closed form is exact to rounding and costs about as much as
  one M, C, G evaluation.  Tested against a truncated-Taylor-series (jet) oracle in
  tests/test_baselines_laws.py.
  For n-DOF trees (URDF) there is no closed form, and the jet is taken by differences
  done as well as they can be: the inverse dynamics is evaluated along the quartic
  Taylor path q(t + s) = q + s q' + s^2/2 q'' + s^3/6 q''' + s^4/24 q'''' (its tau' and
  tau'' at s = 0 are exactly those of the true path, which need q up to q'''' only) at
  s = -2h..2h and differenced by the five-point stencils (error O(h^4)), with
  h = JET_STEP / r, r = max(1, |q^(k)|^(1/k)) the path's rate, and JET_STEP = 2e-3
  (about eps^(1/6), which balances the O(h^4) truncation against the eps / h^2 rounding
  of the second difference).  Checked against the closed form on the section-6 arm's
  URDF (tests/test_robots.py).
- :func:`reference_filter`: q_d''' and q_d'''' estimated from q_d'' by two cascaded
  first-order differentiators of rate a (the engines hand a law q_d, q_d', q_d'' only):
  v3 = a (q_d'' - z3), z3' = v3;  v4 = a (v3 - z4), z4' = v4.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from .._jit import njit
from .._kinds import rigid_size
from .._trig import sin_cos
from ..models.rigid import TWO_LINK, by_kind, kind_value, rigid_id, rigid_M, rigid_trig
from .adaptive import _choice, _vec

HEADER = 10
N_OPTIONS = 4
CODE_GIVEN = 1


class BaselineLayout(NamedTuple):
    mc: int
    P: int
    J: int
    K: int
    G: int        # gain block 0; block k at G + k n S


@njit(nrt=False)
def baseline_layout(n, n_par, n_mc, S=1, l=0):
    """Offsets (l + row S) of the packed baseline law for the dimensions given."""
    mc = HEADER
    P = mc + n_mc
    J = P + n_par
    K = J + n
    G = K + n
    return BaselineLayout(l + mc * S, l + P * S, l + J * S, l + K * S, l + G * S)


@njit(nrt=False)
def option(lp, l, S, code_, k):
    """Option k (0-3) of the packed law: from the literal code when it is given (lanes), else from lp."""
    if code_ & CODE_GIVEN:
        return (code_ >> (8 + 4 * k)) & 15
    return int(lp[l + (6 + k) * S])


def baseline_code(lp) -> int:
    """The law's structural switches as code bits (registry.Law.code): option k at bits 8 + 4k."""
    c = 0
    for k in range(N_OPTIONS):
        c |= (int(lp[6 + k]) & 15) << (8 + 4 * k)
    return c


@register_jitable
def reference_filter_state_size(n: int, n_par: int) -> int:
    """The state of a law whose only state is the reference filter: z3, z4 (n each)."""
    return 2 * n


def packed_size_for(n_gains: int):
    """Entries of a packed baseline law with ``n_gains`` gain blocks (the layout of :func:`baseline_layout`)."""
    @register_jitable
    def packed_size(n: int, n_par: int, n_mc: int) -> int:
        return HEADER + n_mc + n_par + (2 + n_gains) * n
    return packed_size


def no_initial_state(lp, xc, w, wl):
    """A law without state: nothing to set."""


def reference_filter_initial_state(lp, xc, w, wl):
    """z3(0) = q_d''(0), z4(0) = 0: the filter starts at rest (v3 = v4 = 0 at t = 0)."""
    n = int(lp[3])
    for i in range(n):
        xc[i] = w[wl.ref + 2 * n + i]
        xc[n + i] = 0.0


class BaselineSpec:
    """Packing and validation shared by the baseline laws' frozen dataclasses.

    A subclass names its n-vector gains in ``_GAINS`` (packing order) and its string
    options in ``_OPTIONS`` ((field, {value: code}), in slot order); ``_extra(n)`` may
    return more option codes (ints) or raise for a bad combination.
    """

    _GAINS: tuple = ()
    _OPTIONS: tuple = ()
    _ALLOW_ZERO: tuple = ()
    _TEXTBOOK: dict = {}

    name = "baseline"
    key = ""
    full_state = 1

    def _gains(self, n):
        out = []
        for g in self._GAINS:
            out.append(np.broadcast_to(_vec(f"controller.gains.{g}", getattr(self, g), n,
                                            allow_zero=g in self._ALLOW_ZERO), (n,)))
        return out

    def _option_codes(self):
        return [_choice(f"controller.{f}", getattr(self, f), table) for f, table in self._OPTIONS]

    def _extra(self, n):
        return []

    def validate(self, n: int, n_par: int) -> None:
        from .design import unset
        if unset(self):
            from dataclasses import replace
            return replace(self, **{k: 1.0 for k in unset(self)}).validate(n, n_par)
        self._gains(n)
        self._option_codes()
        self._extra(n)

    @classmethod
    def textbook(cls, **kw):
        """The law with its textbook gains (``_TEXTBOOK``: docs/controllers.md, each law's 'Defaults
        ("textbook")', designed for the paper's arm), ``kw`` replacing any field."""
        return cls(**{**cls._TEXTBOOK, **kw})

    def kernel(self, plant) -> np.ndarray:
        """Packed parameters for ``plant`` (the nominal model known to the law); layout: module docstring.
        Gains left None are set first by the law's design rule at q = 0 (controllers/design.py)."""
        from .design import resolve, unset
        from .registry import get
        if unset(self):
            return resolve(self, plant).kernel(plant)
        rig = plant.rigid
        n, n_par, n_mc = rig.n, rig.n_par, len(rig.mc)
        gains = self._gains(n)
        opts = self._option_codes() + self._extra(n)
        opts = opts + [0] * (N_OPTIONS - len(opts))
        head = [get(self.key).id, self.full_state, rig.kind, n, n_par, n_mc] + opts
        blocks = [np.asarray(rig.mc, float), np.asarray(rig.P, float), np.asarray(plant.J, float),
                  np.asarray(plant.K, float)] + [np.asarray(g, float) for g in gains]
        return np.concatenate([np.asarray(head, float)] + blocks)

    def settings(self) -> dict:
        """Every field, as plain data (for the JSON of a run)."""
        from .adaptive import spec_settings
        return spec_settings(self)


def _positive_int(label, v, hi=15):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v <= hi:
        raise ValueError(f"{label}: must be an integer in [0, {hi}], got {v!r}")
    return int(v)


# ---------------------------------------------------------------------------------------------------------
# Compiled building blocks (entry k of every array at offset + k S)
# ---------------------------------------------------------------------------------------------------------
@njit(nrt=False, ir_inline=True)
def _two_link_jet(lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, S):
    """Two-link arm: tau, tau', tau'' of tau = M(q) q'' + C(q, q') q' + G(q) along the trajectory
    (q, q', q'', q''', q'''' at qo, d1o, ..., d4o); M(q) -> out[Mo:] (row-major)."""
    p1 = lp[Po]
    p2 = lp[Po + S]
    p3 = lp[Po + 2 * S]
    p4 = lp[Po + 3 * S]
    p5 = lp[Po + 4 * S]
    g = lp[mco]
    a1 = x[qo]
    a2 = x[qo + S]
    b1 = x[d1o]
    b2 = x[d1o + S]
    c1_ = x[d2o]
    c2_ = x[d2o + S]
    d1 = x[d3o]
    d2 = x[d3o + S]
    e1 = x[d4o]
    e2 = x[d4o + S]
    s1, c1 = sin_cos(a1)
    s2, c2 = sin_cos(a2)
    s12, c12 = sin_cos(a1 + a2)
    # M(q) of section 6 and its time derivatives (only cos q2 moves)
    m11 = p1 + p2 + 2.0 * p3 * c2
    m12 = p2 + p3 * c2
    m22 = p2
    dc2 = -s2 * b2                                    # (cos q2)'
    ddc2 = -c2 * b2 * b2 - s2 * c2_                   # (cos q2)''
    dm11 = 2.0 * p3 * dc2
    dm12 = p3 * dc2
    ddm11 = 2.0 * p3 * ddc2
    ddm12 = p3 * ddc2
    # M q'':  (M q'')' = M' q'' + M q''',  (M q'')'' = M'' q'' + 2 M' q''' + M q''''
    Mq0 = m11 * c1_ + m12 * c2_
    Mq1 = m12 * c1_ + m22 * c2_
    dMq0 = dm11 * c1_ + dm12 * c2_ + m11 * d1 + m12 * d2
    dMq1 = dm12 * c1_ + m12 * d1 + m22 * d2
    ddMq0 = ddm11 * c1_ + ddm12 * c2_ + 2.0 * (dm11 * d1 + dm12 * d2) + m11 * e1 + m12 * e2
    ddMq1 = ddm12 * c1_ + 2.0 * dm12 * d1 + m12 * e1 + m22 * e2
    # C(q, q') q' = (-p3 sin q2 (2 q1' q2' + q2'^2), p3 sin q2 q1'^2)
    A = 2.0 * b1 * b2 + b2 * b2
    dA = 2.0 * (c1_ * b2 + b1 * c2_) + 2.0 * b2 * c2_
    ddA = 2.0 * (d1 * b2 + 2.0 * c1_ * c2_ + b1 * d2) + 2.0 * (c2_ * c2_ + b2 * d2)
    B = b1 * b1
    dB = 2.0 * b1 * c1_
    ddB = 2.0 * (c1_ * c1_ + b1 * d1)
    ds2 = c2 * b2                                     # (sin q2)'
    dds2 = -s2 * b2 * b2 + c2 * c2_                   # (sin q2)''
    h0 = -p3 * s2 * A
    dh0 = -p3 * (ds2 * A + s2 * dA)
    ddh0 = -p3 * (dds2 * A + 2.0 * ds2 * dA + s2 * ddA)
    h1 = p3 * s2 * B
    dh1 = p3 * (ds2 * B + s2 * dB)
    ddh1 = p3 * (dds2 * B + 2.0 * ds2 * dB + s2 * ddB)
    # G(q) = (p4 g cos q1 + p5 g cos(q1 + q2), p5 g cos(q1 + q2))
    dc1 = -s1 * b1
    ddc1 = -c1 * b1 * b1 - s1 * c1_
    sb = b1 + b2
    sc = c1_ + c2_
    dc12 = -s12 * sb
    ddc12 = -c12 * sb * sb - s12 * sc
    G0 = g * (p4 * c1 + p5 * c12)
    G1 = g * p5 * c12
    dG0 = g * (p4 * dc1 + p5 * dc12)
    dG1 = g * p5 * dc12
    ddG0 = g * (p4 * ddc1 + p5 * ddc12)
    ddG1 = g * p5 * ddc12
    out[t0o] = Mq0 + h0 + G0
    out[t0o + S] = Mq1 + h1 + G1
    out[t1o] = dMq0 + dh0 + dG0
    out[t1o + S] = dMq1 + dh1 + dG1
    out[t2o] = ddMq0 + ddh0 + ddG0
    out[t2o + S] = ddMq1 + ddh1 + ddG1
    out[Mo] = m11
    out[Mo + S] = m12
    out[Mo + 2 * S] = m12
    out[Mo + 3 * S] = m22


#: step of the jet's finite differences in units of the trajectory's time scale (eps^(1/6), module docstring)
JET_STEP = 2.0e-3
#: how closely a law built on the jet agrees with its exact numpy reference (registry.Reference.rtol): the
#: n-DOF jet's tau'' carries about 5 eps |tau| / h^2 of rounding, which reaches u through J K^-1 tau''
#: (measured: 1.4e-10 of |u| for feedback linearisation on the Panda, with q'''' = v near 3e5 rad/s^4)
JET_RTOL = 1e-9


@njit(nrt=False)
def _ndof_jet(kind, n, lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, tb, S):
    """n-DOF trees: tau, tau', tau'' along the trajectory by five-point central differences in time of the
    inverse dynamics along its quartic Taylor path (module docstring); M(q) -> out[Mo:].

    tb: a trig block of the robot in x (trig_size entries, flexjoint/_kinds.py) that is free to overwrite
    (the callers pass the plant's, which the plant writes before it reads it); its last 4 n entries hold
    the current point's q, q', q'' and tau."""
    pt = tb + rigid_size(kind, n) * S
    sc = 1.0                                    # the trajectory's rate: max |q^(k)|^(1/k)
    moving = False                              # at rest (G(q) alone, as pd-gravity asks): tau' = tau'' = 0
    for i in range(n):
        a1 = abs(x[d1o + i * S])
        a2 = abs(x[d2o + i * S])
        a3 = abs(x[d3o + i * S])
        a4 = abs(x[d4o + i * S])
        moving = moving or a1 != 0.0 or a2 != 0.0 or a3 != 0.0 or a4 != 0.0
        sc = max(sc, a1, math.sqrt(a2), a3 ** (1.0 / 3.0), math.sqrt(math.sqrt(a4)))
    h = JET_STEP / sc
    for i in range(n):
        out[t1o + i * S] = 0.0
        out[t2o + i * S] = 0.0
    for k in range(-2, 3):
        if k != 0 and not moving:
            continue                            # one inverse dynamics instead of five
        s = k * h
        for i in range(n):
            a0 = x[qo + i * S]
            a1 = x[d1o + i * S]
            a2 = x[d2o + i * S]
            a3 = x[d3o + i * S]
            a4 = x[d4o + i * S]
            x[pt + i * S] = a0 + s * (a1 + s * (0.5 * a2 + s * (a3 / 6.0 + s * a4 / 24.0)))   # q(t + s)
            x[pt + (n + i) * S] = a1 + s * (a2 + s * (0.5 * a3 + s * a4 / 6.0))              # q'(t + s)
            x[pt + (2 * n + i) * S] = a2 + s * (a3 + s * 0.5 * a4)                           # q''(t + s)
        rigid_trig(kind, n, lp, mco, x, pt, x, tb, S)
        rigid_id(kind, n, lp, Po, lp, mco, x, tb, x, pt + n * S, x, pt + 2 * n * S, x, pt + 3 * n * S, S)
        if k == -2:
            c1, c2 = 1.0, -1.0
        elif k == -1:
            c1, c2 = -8.0, 16.0
        elif k == 0:
            c1, c2 = 0.0, -30.0
        elif k == 1:
            c1, c2 = 8.0, 16.0
        else:
            c1, c2 = -1.0, -1.0
        c1 = c1 / (12.0 * h)                    # tau'  = (t(-2) - 8 t(-1) + 8 t(1) - t(2)) / (12 h)
        c2 = c2 / (12.0 * h * h)                # tau'' = (-t(-2) + 16 t(-1) - 30 t(0) + 16 t(1) - t(2)) / (12 h^2)
        for i in range(n):
            tk = x[pt + (3 * n + i) * S]
            out[t1o + i * S] += c1 * tk
            out[t2o + i * S] += c2 * tk
            if k == 0:
                out[t0o + i * S] = tk
        if k == 0:
            rigid_M(kind, n, lp, Po, lp, mco, x, tb, out, Mo, S)


@by_kind
def inverse_dynamics_jet(kind, n, lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, tb, S):
    """tau = M(q) q'' + C(q, q') q' + G(q) (the rigid inverse dynamics, Spong's reduced model's link
    equation) and tau', tau'' along the trajectory given by q, ..., q'''' (all in x); M(q) -> out[Mo:].

    tau'  = M q''' + M' q'' + (C q')' + G'
    tau'' = M q'''' + 2 M' q''' + M'' q'' + (C q')'' + G''
    The robot's parameters P at lp[Po:], its constants at lp[mco:]: the nominal model.  Two-link: the
    closed form; n-DOF trees: :func:`_ndof_jet` (tb: a trig block free to overwrite, the plant's).
    Dispatched on the literal kind, as models/rigid.py's dispatchers are.
    """
    if kind_value(kind) == TWO_LINK:
        def impl(kind, n, lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, tb, S):
            _two_link_jet(lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, S)
    else:
        def impl(kind, n, lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, tb, S):
            _ndof_jet(kind, n, lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, tb, S)
    return impl


@njit(nrt=False)
def reference_filter(n, lp, ao, xc, zo, dxc, dzo, w, rdd, v3o, v4o, neglect, S):
    """q_d''' -> w[v3o:], q_d'''' -> w[v4o:] from q_d'' (w[rdd:]) by two cascaded differentiators of
    rate a (lp[ao:], per joint), state z3 = xc[zo:], z4 = xc[zo + n S:]; their derivatives -> dxc[dzo:].

    v3 = a (q_d'' - z3), z3' = v3;  v4 = a (v3 - z4), z4' = v4.  ``neglect``: v3 = v4 = 0 (the filter
    still runs, unused).
    """
    for i in range(n):
        a = lp[ao + i * S]
        v3 = a * (w[rdd + i * S] - xc[zo + i * S])
        v4 = a * (v3 - xc[zo + (n + i) * S])
        dxc[dzo + i * S] = v3
        dxc[dzo + (n + i) * S] = v4
        w[v3o + i * S] = 0.0 if neglect else v3
        w[v4o + i * S] = 0.0 if neglect else v4


def reference_filter_rates(gain_index):
    """Law.filter_rates for a law whose gain block ``gain_index`` is the filter rate a (both z3 and z4)."""
    def rates(lp):
        n, n_par, n_mc = int(lp[3]), int(lp[4]), int(lp[5])
        o = HEADER + n_mc + n_par + 2 * n + gain_index * n
        a = np.asarray(lp[o:o + n], float)
        return np.concatenate([a, a])
    return rates

