"""Controller specifications: gains and documented switches as frozen dataclasses.

``RAOFTC`` is the paper's law (eqs. 33-41), ``RAC`` the baseline (66)-(69).
Defaults are the section-6 gains (paper, section 6) and SPEC.md's readings.
Each spec builds a :class:`~flexjoint.controllers.laws.LawKernel` for a plant
(its nominal model: kind, constants, J, K; and, for the ``paper`` reading only,
the TRUE P that the printed (33) and (36) need).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, fields

import numpy as np

from .._layout import LAW_BLOCKS, LAW_HEADER, law_block_sizes
from ..filters.differential import INIT_CODES
from . import laws

READINGS = {"paper": laws.READING_PAPER, "implementable": laws.READING_IMPLEMENTABLE}
REGRESSORS = {"improved": laws.REGRESSOR_IMPROVED, "standard": laws.REGRESSOR_STANDARD}
FAST_GAINS = {"constant": laws.FAST_CONSTANT, "computed": laws.FAST_COMPUTED}
H0DOT = {"zero": laws.H0DOT_ZERO, "filter": laws.H0DOT_FILTER}


def _fmt(arr) -> str:
    return "[" + ", ".join(f"{v:g}" for v in np.atleast_1d(arr)) + "]"


def _vec(label, value, size, positive=True, allow_zero=False):
    """``value`` (a scalar for every entry, or ``size`` entries) checked: a float, or an array of ``size``."""
    if type(value) is float or type(value) is int:       # the common case, without numpy's overhead (batches)
        v = float(value)
        if math.isfinite(v) and (not positive or v > 0 or (allow_zero and v == 0)):
            return v
    arr = np.broadcast_to(np.asarray(value, float), (size,)) if np.ndim(value) == 0 else np.asarray(value, float)
    if arr.shape != (size,):
        raise ValueError(f"{label}: needs {size} diagonal entries, got {_fmt(np.asarray(value, float))}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{label}: must be finite, got {_fmt(arr)}")
    if positive and not allow_zero and np.any(arr <= 0):
        raise ValueError(f"{label}: must be positive definite, got {_fmt(arr)}")
    if positive and allow_zero and np.any(arr < 0):
        raise ValueError(f"{label}: must be positive semi-definite, got {_fmt(arr)}")
    return arr.copy()


def _choice(label, value, table):
    if value not in table:
        raise ValueError(f"{label}: must be one of {sorted(table)}, got {value!r}")
    return table[value]


@dataclass(frozen=True)
class _LawSpec:
    """Fields shared by both laws (section 6: 'same value for the same parameters')."""

    Lambda: float | tuple = 20.0
    Ks: float | tuple = 80.0
    Gamma: float | tuple = 1000.0
    Gamma_d: float | tuple = 20.0
    a: float | tuple = 0.01          # leakage of (37)/(68): not given by the paper; SPEC default 0.01 I
    KP: float | tuple = 1.0
    KD: float | tuple = 0.01
    P_hat0: tuple | None = None      # None: the plant's P (SPEC default P_hat(0) = P)
    d_hat0: float | tuple = 0.0      # not given by the paper; ours: 0

    name = "law"
    kind = -1
    full_state = 0

    def validate(self, n: int, n_par: int) -> None:
        """Raise ValueError naming the field for any bad value."""
        self._common(n, n_par)

    def _common(self, n, n_par):
        p = "controller.gains"
        d = {}
        d["Lam"] = _vec(f"{p}.Lambda", self.Lambda, n)
        d["Ks"] = _vec(f"{p}.Ks", self.Ks, n)
        d["Gamma"] = _vec(f"{p}.Gamma", self.Gamma, n_par)
        d["Gamma_d"] = _vec(f"{p}.Gamma_d", self.Gamma_d, 3)
        d["a"] = _vec(f"{p}.a", self.a, 3, allow_zero=True)
        d["KP"] = _vec(f"{p}.KP", self.KP, n, positive=False)
        d["KD"] = _vec(f"{p}.KD", self.KD, n, allow_zero=True)
        d["d_hat0"] = _vec("controller.d_hat0", self.d_hat0, 3, allow_zero=True)
        if self.P_hat0 is not None:
            d["P_hat0"] = _vec("controller.P_hat0", self.P_hat0, n_par, positive=False)
        return d

    def kernel(self, plant) -> np.ndarray:
        """Packed parameters for ``plant`` (a FlexibleJointPlant: the nominal model known to the law).

        Layout: flexjoint/_layout.py (law_layout); read it back with :func:`unpack_law`.
        """
        rig = plant.rigid
        n, n_par = rig.n, rig.n_par
        d = self._common(n, n_par)
        P_true = np.asarray(rig.P, float)
        P_hat0 = d.get("P_hat0", P_true.copy())
        vals = dict(
            kind=self.kind, full_state=self.full_state, model_kind=rig.kind, n=n, n_par=n_par, n_mc=len(rig.mc),
            mc=np.asarray(rig.mc, float), J=np.asarray(plant.J, float), K=np.asarray(plant.K, float),
            Lam=d["Lam"], Ks=d["Ks"], Gamma=d["Gamma"], Gamma_d=d["Gamma_d"], a=d["a"],
            KP=d["KP"], KD=d["KD"], P_hat0=P_hat0, d_hat0=d["d_hat0"], P_true=P_true,
        )
        vals.update(self._specific(n, n_par))
        sizes = law_block_sizes(n, n_par, len(rig.mc))
        lp = np.empty(len(LAW_HEADER) + sum(sizes.values()))
        lp[:len(LAW_HEADER)] = [vals[h] for h in LAW_HEADER]
        o = len(LAW_HEADER)
        for b in LAW_BLOCKS:
            lp[o:o + sizes[b]] = vals[b]          # a float fills the block; an array must have its size
            o += sizes[b]
        return lp

    def settings(self) -> dict:
        """Every field, as plain data (for the JSON of a run)."""
        out = {"controller": self.name}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


@dataclass(frozen=True)
class RAOFTC(_LawSpec):
    """Robust adaptive output-feedback tracking controller, eqs. (33)-(41).

    reading: ``implementable`` (default: K = lc (M_hat + J) - Ks in (33), leakage
    sigma in (36)) or ``paper`` (as printed: TRUE M in K and the oracle Gamma P_tilde
    in (36); simulation only). regressor: ``improved`` Y(q_r'' + lc s) or ``standard``
    Y(q_r'') in (36).  fast_gains: ``constant`` K_P, K_D (section 6) or ``computed``
    from k_p, k_v and M_hat(q) by (40).
    """

    lambda_c: float = 1.0
    m1: float = math.pi / 2
    l1: float = 2.0
    A1: float | tuple = 1000.0
    B1: float | tuple = 1000.0
    A2: float | tuple = 1000.0
    B2: float | tuple = 1000.0
    kp: float | tuple = 0.0
    kv: float | tuple = 0.0
    fast_gains: str = "constant"
    reading: str = "implementable"
    regressor: str = "improved"
    sigma: float = 0.0
    filter_init: str = "bumpless"

    name = "RA-OFTC"
    kind = laws.RAOFTC
    full_state = 0

    def __post_init__(self):
        for a, b, label in ((self.A1, self.B1, "A1/B1"), (self.A2, self.B2, "A2/B2")):
            try:
                differ = not np.allclose(np.asarray(a, float), np.asarray(b, float))
            except (TypeError, ValueError):
                continue           # malformed values are reported by kernel() with the field's name
            if differ:
                warnings.warn(f"controller.gains.{label}: A != B, so the filter output is B/A times the "
                              "derivative at low frequency, not the derivative (SPEC section 3)", stacklevel=3)

    def _specific(self, n, n_par):
        p = "controller.gains"
        for label, v in (("lambda_c", self.lambda_c), ("m1", self.m1), ("l1", self.l1)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{p}.{label}: must be positive, got {v}")
        if not (np.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"controller.sigma: must be >= 0, got {self.sigma}")
        fast = _choice("controller.fast_gains", self.fast_gains, FAST_GAINS)
        kp = _vec(f"{p}.kp", self.kp, n, allow_zero=fast == laws.FAST_CONSTANT)
        kv = _vec(f"{p}.kv", self.kv, n, allow_zero=fast == laws.FAST_CONSTANT)
        A1, B1 = _vec(f"{p}.A1", self.A1, n), _vec(f"{p}.B1", self.B1, n)
        A2, B2 = _vec(f"{p}.A2", self.A2, n), _vec(f"{p}.B2", self.B2, n)
        init = _choice("controller.filter_init", self.filter_init, INIT_CODES)
        return dict(
            lam_c=float(self.lambda_c), m1=float(self.m1), l1=float(self.l1),
            A1=A1, B1=B1, A2=A2, B2=B2, kp=kp, kv=kv, fast_gains=fast,
            reading=_choice("controller.reading", self.reading, READINGS),
            regressor=_choice("controller.regressor", self.regressor, REGRESSORS),
            sigma=float(self.sigma), init1=init, init2=init, h0dot=laws.H0DOT_ZERO,
        )

    def validate(self, n, n_par):
        self._common(n, n_par)
        self._specific(n, n_par)

    @property
    def is_simulation_only(self) -> bool:
        """True for the ``paper`` reading: it needs the TRUE M and P (an oracle)."""
        return self.reading == "paper"


@dataclass(frozen=True)
class RAC(_LawSpec):
    """Robust adaptive baseline of section 6, eqs. (66)-(69) (the paper's ref. [23]).

    Full-state: reads q' and theta' exactly.  M_hat in (66) is read as M_hat + J
    (as for the slow subsystem (9)).  h0dot: ``zero`` (default, SPEC section 6):
    eta' = -K (theta' - q'); ``filter``: h0' from a differential filter (19)-(21)
    of bandwidth ``h0_filter`` (the continuous-time form of SPEC's backward difference).
    """

    regressor: str = "standard"
    h0dot: str = "zero"
    h0_filter: float = 1000.0
    lambda_c: float = 1.0            # only used by regressor="improved"

    name = "RAC"
    kind = laws.RAC
    full_state = 1

    def _specific(self, n, n_par):
        one = np.ones(n)
        hf = _vec("controller.h0_filter", self.h0_filter, n)
        return dict(
            lam_c=float(self.lambda_c), m1=1.0, l1=1.0, A1=one, B1=one, A2=hf, B2=hf,
            kp=np.zeros(n), kv=np.zeros(n),
            fast_gains=laws.FAST_CONSTANT, reading=laws.READING_IMPLEMENTABLE,
            regressor=_choice("controller.regressor", self.regressor, REGRESSORS),
            sigma=0.0, init1=0, init2=0, h0dot=_choice("controller.h0dot", self.h0dot, H0DOT),
        )

    def validate(self, n, n_par):
        self._common(n, n_par)
        self._specific(n, n_par)

    is_simulation_only = False


CONTROLLERS = {"ra-oftc": RAOFTC, "rac": RAC}


def unpack_law(lp) -> dict:
    """Named view of a packed law (header values and blocks)."""
    lp = np.asarray(lp, float)
    n, n_par, n_mc = int(lp[3]), int(lp[4]), int(lp[5])
    out = {h: lp[i] for i, h in enumerate(LAW_HEADER)}
    o = len(LAW_HEADER)
    for b, size in law_block_sizes(n, n_par, n_mc).items():
        out[b] = lp[o:o + size]
        o += size
    return out


def controller_from_name(name: str, **kwargs) -> _LawSpec:
    """Build a controller spec by name; unknown names get a one-line error."""
    key = name.lower()
    if key not in CONTROLLERS:
        raise ValueError(f"controller: unknown controller {name!r}; choose one of {sorted(CONTROLLERS)}")
    return CONTROLLERS[key](**kwargs)
