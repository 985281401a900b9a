"""Design rules: every registered law's default gains follow from the model it is given (docs/controllers.md,
'Design rules').

A gain left unset (``None`` in the law's parameter dataclass) is set by the law's rule (``Law.design``) from
what a control engineer knows of the arm: the nominal model's inertia M(q0) at the start pose q0, the motor
inertias J and stiffnesses K, the reference (for the adaptation gains and the torque check), and the sample
rate of a sampled-data controller.  The rules are written in physical targets, per joint:

- the joint's fast frequency, eq. (15) at the start pose:
      omega_f,i = sqrt(K_i (1/J_i + (M^-1)_ii))                                         (DR1)
- one slow-loop bandwidth for every law, below every joint's fast frequency:
      omega_s = min(OMEGA_S_MAX, omega_f,min / SEPARATION)                            (DR2)
- each law's own rule (in its module's ``design``) turns omega_s, omega_f and a damping ratio into gains.

What is shared lives here: :class:`DesignPoint` (the quantities above, computed once per resolution) and
:func:`resolve` (a law's parameters with the unset gains filled by its rule, or a one-line ValueError when the
rule cannot respect the URDF's effort limits).  A law without a rule (``Law.design = None``) is returned as
given.  Gains written explicitly are never changed, and a law whose every gain is given is not checked.

This module reads the robot only through the RigidModel's M, C, G and Y (models/), so it sits on the
controllers' floor: a reference is any callable ``reference(t) -> (q_d, q_d', q_d'')``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import cached_property

import numpy as np

#: the slow loop's bandwidth cap (rad/s), twice section 6's Lambda = 20: tracking error falls as 1/omega_s^2,
#: the gains (and the noise they pass) rise with it (docs/controllers.md, 'Design rules')
OMEGA_S_MAX = 40.0
#: omega_f,min / omega_s: the time-scale separation of (DR2).  Measured on a softened 4-DOF arm
#: (docs/controllers.md): the composite law diverges at a ratio of 1.5 to 2, RAC at 1.5, RA-OFTC and the
#: feedback linearisation still track at 1; 5 leaves a margin of 2.5 over the most fragile law.
SEPARATION = 5.0
#: the rule's probe motion when no reference is given: q_d = q0 - A + A cos(omega t), the task of
#: docs/controllers.md ('Out of the box'): 0.2 rad, 0.5 Hz on every joint, from rest at q0
PROBE_AMPLITUDE = 0.2
PROBE_OMEGA = math.pi
#: samples of the reference for the regressor's excitation (Gamma) and the torque check, and the longest
#: stretch of reference they cover (s)
SAMPLES = 48
HORIZON = 4.0
#: the start transient of (DR4a): sampled at START_SAMPLES times over [0, START_SPAN / omega_s] (its peak is
#: near 1 / omega_s; exp(-6) of the start error is left at the end)
START_SPAN = 6.0
START_SAMPLES = 61
#: the fraction of a URDF effort limit that the predicted torque may use: the rest is for the feedback
EFFORT_SHARE = 0.9
#: omega_s / the reference's highest frequency below which the rules' tracking falls short of 1 % of the
#: amplitude (measured on a softened 4-DOF arm, docs/controllers.md 'Out of the box'): a one-line warning
TRACKING_RATIO = 6.0


class _Probe:
    """The rule's probe motion (a callable reference): q_d = q0 - A + A cos(omega t) on every joint."""

    def __init__(self, q0):
        self.q0 = np.asarray(q0, float)

    def __call__(self, t):
        a, w = PROBE_AMPLITUDE, PROBE_OMEGA
        c, s = math.cos(w * t), math.sin(w * t)
        one = np.ones_like(self.q0)
        return self.q0 - a + a * c * one, -a * w * s * one, -a * w * w * c * one


@dataclass(frozen=True)
class DesignPoint:
    """What a design rule sees: the nominal plant, the start pose q0 and optionally the reference, the run's
    duration T, the start state x0 (q, theta, q', theta') and a sampled-data controller's rate (Hz).  The
    physical quantities of the rules are cached properties, each with its equation label."""

    plant: object
    q0: np.ndarray
    reference: object = None
    T: float | None = None
    x0: np.ndarray | None = None
    control_rate: float | None = None
    #: where the rate comes from, for the messages: the scenario key, or the MuJoCo loop's --control-rate
    rate_name: str = "simulation.control_rate"

    @property
    def n(self) -> int:
        return self.plant.n

    @cached_property
    def J(self) -> np.ndarray:
        return np.asarray(self.plant.J, float)

    @cached_property
    def K(self) -> np.ndarray:
        return np.asarray(self.plant.K, float)

    @cached_property
    def M(self) -> np.ndarray:
        """M(q0) of the nominal model."""
        return np.asarray(self.plant.rigid.M(self.q0), float)

    @cached_property
    def m(self) -> np.ndarray:
        """M_ii(q0): the link inertia that joint i moves with the others held."""
        return np.diag(self.M).copy()

    @cached_property
    def m_inv(self) -> np.ndarray:
        """(M^-1)_ii(q0): the inverse of the inertia joint i moves with the others free."""
        return np.diag(np.linalg.inv(self.M)).copy()

    @cached_property
    def omega_f(self) -> np.ndarray:
        """omega_f,i = sqrt(K_i (1/J_i + (M^-1)_ii)), the fast subsystem (15) per joint (DR1)."""
        return np.sqrt(self.K * (1.0 / self.J + self.m_inv))

    @cached_property
    def omega_s(self) -> float:
        """omega_s = min(OMEGA_S_MAX, omega_f,min / SEPARATION), the slow loop's bandwidth (DR2)."""
        return float(min(OMEGA_S_MAX, float(self.omega_f.min()) / SEPARATION))

    def filter_rate(self, a) -> float | np.ndarray:
        """A filter rate (1/s) capped by a sampled-data controller's rate: A Ts <= 1, half Euler's bound (DR3)."""
        if self.control_rate:
            return np.minimum(a, float(self.control_rate))
        return a

    @cached_property
    def motion(self):
        """(times, reference) the rules sample: the given reference over [0, min(T, HORIZON)], or the probe."""
        ref = self.reference if self.reference is not None else _Probe(self.q0)
        T = min(float(self.T) if self.T else HORIZON, HORIZON) if self.reference is not None else 2.0
        return (np.arange(SAMPLES) + 0.5) * T / SAMPLES, ref

    @cached_property
    def excitation(self) -> np.ndarray:
        """y_j^2 = max(mean over the motion of Y_j^T (M + J)^-1 Y_j, Y the regressor of (31) at q = q_d,
        q' = q_r' = q_d', alpha = q_d''; the start transient's peak, :attr:`start_excitation`): how strongly
        the motion excites parameter j (DR4)."""
        rig = self.plant.rigid
        ts, ref = self.motion
        acc = np.zeros(rig.n_par)
        for t in ts:
            q, qd, qdd = (np.asarray(v, float) for v in ref(float(t)))
            acc += self._weighted(q, rig.Y(q, qd, qd, qdd))
        return np.maximum(acc / len(ts), self.start_excitation)

    def _weighted(self, q, Y) -> np.ndarray:
        """Y_j^T (M(q) + J)^-1 Y_j for every column j of the regressor Y."""
        return np.einsum("ij,ik,kj->j", Y, np.linalg.inv(self.plant.rigid.M(q) + np.diag(self.J)), Y)

    @cached_property
    def start_excitation(self) -> np.ndarray:
        """The start error's own excitation of parameter j, at its peak (DR4a): max over the transient of
        dY_j^T (M + J)^-1 dY_j, dY = Y(q, q', q_r', q_r'') - Y(q_d, q_d', q_d', q_d''), along the slow loop's
        answer to the start error e0 = q_d(0) - q(0), e0' = q_d'(0) - q'(0) with Lambda = omega_s and s
        decaying at omega_s (DR7): e(t) = (e0 + s0 t) exp(-omega_s t), s0 = e0' + omega_s e0, q = q_d - e,
        q_r' = q_d' + Lambda e, q_r'' = q_d'' + Lambda e' (lambda_c s is left out: at most lambda_c / omega_s
        of Lambda e').  Zero from rest on the reference, and continuous in e0: without it an adaptation gain
        sized on the reference alone moved P_hat by its own size within 4 ms of a 0.2 rad start error on
        a UR3, until M_hat + J was singular (docs/controllers.md, 'Design rules')."""
        rig = self.plant.rigid
        if self.x0 is None or self.reference is None:
            return np.zeros(rig.n_par)
        n, w = self.n, self.omega_s
        q_d0, qd_d0, _ = (np.asarray(v, float) for v in self.reference(0.0))
        e0 = q_d0 - self.x0[:n]
        de0 = qd_d0 - self.x0[2 * n:3 * n]
        if not (np.any(e0) or np.any(de0)):
            return np.zeros(rig.n_par)
        s0 = de0 + w * e0
        peak = np.zeros(rig.n_par)
        for t in np.linspace(0.0, START_SPAN / w, START_SAMPLES):
            E = math.exp(-w * t)
            e = (e0 + s0 * t) * E
            de = (s0 - w * e0 - w * s0 * t) * E
            q_d, qd_d, qdd_d = (np.asarray(v, float) for v in self.reference(float(t)))
            dY = rig.Y(q_d - e, qd_d - de, qd_d + w * e, qdd_d + w * de) - rig.Y(q_d, qd_d, qd_d, qdd_d)
            peak = np.maximum(peak, self._weighted(q_d - e, dY))
        return peak

    def feedforward(self, at_start: bool = False) -> np.ndarray:
        """max over the motion of |(M(q_d) + J) q_d'' + C(q_d, q_d') q_d' + G(q_d)|, per joint: the torque
        the rigid inverse dynamics asks for along the reference (DR5); ``at_start``: the same at t = 0 only."""
        rig = self.plant.rigid
        ts, ref = self.motion
        ts = np.zeros(1) if at_start else np.concatenate([[0.0], ts])
        peak = np.zeros(self.n)
        for t in ts:
            q, qd, qdd = (np.asarray(v, float) for v in ref(float(t)))
            tau = rig.M(q) @ qdd + rig.Cv(q, qd, qd) + rig.G(q) + self.J * qdd
            peak = np.maximum(peak, np.abs(tau))
        return peak

    def start_error(self) -> tuple[np.ndarray, np.ndarray]:
        """(e(0), e'(0)) = (q_d(0) - q(0), q_d'(0) - q'(0)) per joint, with their signs; zero without x0 or a
        reference."""
        if self.x0 is None or self.reference is None:
            return np.zeros(self.n), np.zeros(self.n)
        n = self.n
        q, qd, _ = (np.asarray(v, float) for v in self.reference(0.0))
        return q - self.x0[:n], qd - self.x0[2 * n:3 * n]

    def start_torque(self) -> np.ndarray:
        """The slow loop's answer to the start error, |(M(q0) + J) (omega_s^2 e(0) + 2 omega_s e'(0))| per joint
        (DR6): every joint's error acts on joint i through M's row i.  Zero from rest on the reference."""
        e, de = self.start_error()
        w = self.omega_s
        return np.abs((self.M + np.diag(self.J)) @ (w * w * e + 2.0 * w * de))


def design_point(plant, q0=None, reference=None, T=None, x0=None, control_rate=None,
                 rate_name: str = "simulation.control_rate") -> DesignPoint:
    """The DesignPoint of ``plant`` at the start pose ``q0`` (default: x0's q, else q = 0, simulate's default
    start)."""
    n = plant.n
    if q0 is None:
        q0 = np.zeros(n) if x0 is None else np.asarray(x0, float)[:n]
    return DesignPoint(plant, np.asarray(q0, float).copy(), reference, T,
                       None if x0 is None else np.asarray(x0, float)[:4 * n].copy(), control_rate, rate_name)


def unset(spec) -> list[str]:
    """The fields of a law's parameters that are left to its design rule (None)."""
    return [f.name for f in fields(spec) if getattr(spec, f.name) is None and f.name not in ("P_hat0",)]


def _effort_limits(plant):
    arm = getattr(plant.rigid, "arm", None)
    if arm is None or len(getattr(arm, "effort_limit", ())) != plant.n:
        return None, None
    lim = np.asarray(arm.effort_limit, float)
    return np.where(np.isfinite(lim) & (lim > 0), lim, np.inf), tuple(arm.joint_names)


def check_effort(title: str, d: DesignPoint, start=None) -> None:
    """ValueError (one line) when the torque a rule must deliver exceeds EFFORT_SHARE of a URDF effort limit:
    the feedforward along the reference (DR5), and at t = 0 the feedforward there plus the answer to the start
    error: ``start``, the law's own (Law.start_torque), else the slow loop's (DR6)."""
    lim, names = _effort_limits(d.plant)
    if lim is None or not np.any(np.isfinite(lim)) or d.reference is None:
        return
    ff = d.feedforward()
    start = d.start_torque() if start is None else start
    need = np.maximum(ff, d.feedforward(at_start=True) + start)     # the start's answer adds to t = 0's feedforward
    over = need > EFFORT_SHARE * lim
    if np.any(over):
        i = int(np.argmax(np.where(over, need / lim, -np.inf)))
        what = ("the reference and the start error need" if start[i] > 0.05 * need[i]
                else "the reference needs")
        how = ("the reference's rigid inverse dynamics on M + J and the law's answer to the start error"
               if start[i] > 0.05 * need[i] else "rigid inverse dynamics on M + J")
        raise ValueError(f"controller: {title}'s design rule cannot stay inside joint {names[i]!r}'s URDF effort "
                         f"limit: {what} {need[i]:.4g} Nm there ({how}), over "
                         f"{EFFORT_SHARE:.0%} of its {lim[i]:g} Nm; start on the reference (initial.q), lower "
                         "reference.amplitude or reference.omega, or give controller.gains (docs/controllers.md, "
                         "'Design rules')")


def check_sampling(title: str, d: DesignPoint, limit: float | None) -> None:
    """ValueError (one line) when a sampled controller is too slow for the arm's fastest joint (DR3a):
    omega_f,max / control_rate above ``limit``, the law's measured bound (Law.sample_limit; docs/controllers.md,
    'Design rules')."""
    if limit is None or not d.control_rate:
        return
    i = int(np.argmax(d.omega_f))
    ratio = float(d.omega_f[i]) / float(d.control_rate)
    if ratio <= limit:
        return
    arm = getattr(d.plant.rigid, "arm", None)
    names = getattr(arm, "joint_names", None)
    joint = repr(names[i]) if names is not None and len(names) == d.n else str(i + 1)
    raise ValueError(f"controller: {title}'s design rule cannot control joint {joint}'s fast frequency "
                     f"{float(d.omega_f[i]):.4g} rad/s (DR1) at {d.rate_name} = {float(d.control_rate):g} "
                     f"Hz: omega_f Ts = {ratio:.2f}, above the {limit:g} up to which it was measured to hold; raise "
                     f"{d.rate_name} to at least {float(d.omega_f[i]) / limit:.4g} Hz, or give "
                     "controller.gains (docs/controllers.md, 'Design rules')")


def reference_omega(reference) -> float | None:
    """The highest frequency (rad/s) of a sum-of-sines reference's terms with an amplitude, or None."""
    om, amp = getattr(reference, "omega", None), getattr(reference, "amplitude", None)
    if om is None or amp is None:
        return None
    om, amp = np.atleast_2d(np.asarray(om, float)), np.atleast_2d(np.asarray(amp, float))
    live = np.abs(om[np.broadcast_to(amp, om.shape) != 0])
    return float(live.max()) if live.size else None


def check_tracking(title: str, d: DesignPoint) -> None:
    """A one-line warning when the joints are too soft for the rules to follow the reference closely: the slow
    bandwidth omega_s (DR2), held below its cap by the slowest joint, below TRACKING_RATIO times the reference's
    highest frequency."""
    w = reference_omega(d.reference)
    if w is None or w <= 0 or d.omega_s >= TRACKING_RATIO * w or d.omega_s >= OMEGA_S_MAX:
        return                        # fast enough, or capped by the rule rather than held down by a soft joint
    import warnings
    i = int(np.argmin(d.omega_f))
    warnings.warn(f"controller: {title}'s design rule: joint {i + 1}'s fast frequency {d.omega_f[i]:.3g} rad/s "
                  f"allows a slow-loop bandwidth of {d.omega_s:.3g} rad/s, {d.omega_s / w:.2g} times the "
                  f"reference's {w:.3g} rad/s (below {TRACKING_RATIO:g}): expect a tracking error well above 1 % "
                  "of the amplitude (docs/controllers.md, 'Out of the box')", stacklevel=3)


def resolve(spec, plant, q0=None, reference=None, T=None, x0=None, control_rate=None,
            rate_name: str = "simulation.control_rate"):
    """``spec`` with every gain it leaves unset (None) set by its law's design rule for ``plant`` (the model the
    law is built from) at the start pose ``q0``; the rule's torque check refuses (ValueError, one line) a
    reference that the arm's effort limits cannot follow.  A spec with nothing unset, or a law without a rule,
    is returned as it is.  ``control_rate``: the rate (Hz) of a sampled controller, ours or the MuJoCo loop's
    (``rate_name`` names its setting in the messages)."""
    from .registry import law_of_spec
    law = law_of_spec(spec)
    missing = unset(spec)
    if law.design is None or not missing:
        return spec
    d = design_point(plant, q0, reference, T, x0, control_rate, rate_name)
    gains = law.design(spec, d)
    out = replace(spec, **{k: _plain(v) for k, v in gains.items() if k in missing})
    start = None
    if law.start_torque is not None:
        try:
            start = np.broadcast_to(np.asarray(law.start_torque(out, d), float), (d.n,))
        except (TypeError, ValueError):      # a gain the user gave of the wrong shape: the law's own check names it
            start = None                      # later, in one line; (DR6) stands in until then
    check_effort(law.title, d, start)
    check_sampling(law.title, d, law.sample_limit)
    check_tracking(law.title, d)
    return out


def _plain(v):
    """A gain as the dataclasses hold them: a float, or a tuple of floats (one per joint)."""
    a = np.asarray(v, float)
    return float(a) if a.ndim == 0 else tuple(float(x) for x in a)


def design_table(spec, plant, q0=None, reference=None, T=None, x0=None, control_rate=None) -> dict:
    """The rule's gains for ``plant`` (every gain the rule sets, whatever ``spec`` gives) and the targets they
    come from: for docs/controllers.md's tables and `flexjoint check`'s lines."""
    from .registry import law_of_spec
    law = law_of_spec(spec)
    if law.design is None:
        return {}
    d = design_point(plant, q0, reference, T, x0, control_rate)
    out = {k: _plain(v) for k, v in law.design(spec, d).items()}
    return {"gains": out, "omega_s": d.omega_s, "omega_f": d.omega_f.tolist()}
