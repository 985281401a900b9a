"""SimResult: one rich object with named signals (after python-control's TimeResponseData)."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._json import dumps as _strict_json
from ..controllers.registry import get as _get_law
from ..models.plant import plant_state_size


class DivergenceError(RuntimeError):
    """The closed loop blew up; carries the time, the signal and the partial result."""

    def __init__(self, t: float, signal: str, value: float, result: "SimResult | None" = None):
        what = "non-finite" if not np.isfinite(value) else f"|{signal}| = {abs(value):.3g} beyond the blow-up limit"
        super().__init__(f"simulation diverged at t = {t:.6g} s: {signal} is {what} (value {value:.6g})")
        self.t = t
        self.signal = signal
        self.value = value
        self.result = result


def state_names(n: int, n_par: int, law="ra-oftc") -> list[str]:
    """Names of the plant state (q, theta, q', theta') and of ``law``'s controller state (registry name or Law).
    Entries count from 1, as the paper's joints and the metrics do: q[1] is link 1's angle."""
    law = _get_law(law) if isinstance(law, str) else law
    names = []
    for block in ("q", "theta", "qdot", "thetadot"):
        names += [f"{block}[{i + 1}]" for i in range(n)]
    return names + law.state_names(n, n_par)


@dataclass
class SimResult:
    """Time histories of one closed-loop run.

    ``x`` holds the true plant state (q, theta, q', theta') and the controller
    state (RA-OFTC and RAC: y1, y2, P_hat, d_hat); ``signals`` the law's signals
    (RA-OFTC and RAC: s, eta, h0, u_s, u_f, v1, v2, e, Z, Phi), each (len(t), n).
    The law's state blocks are attributes too (r.P_hat), by the names it registers.

    Two torques: ``u`` is the law's torque at each recorded time (at the start of the RK4 step in a
    continuous run, what Table I's max |u| reads; the held torque in a sampled one); ``u_applied`` is the
    mean torque the plant received over [t_k, t_k+1), the integral the step applied (RK4's fourth-order
    quadrature of u over its four stages in a continuous run, the held values in a sampled one), the one
    to replay: ``OpenLoop((r.t, r.u_applied), hold="mean")`` (docs/realism.md, "Which torque is recorded").
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    tau_d: np.ndarray
    q_d: np.ndarray
    signals: dict
    n: int
    n_par: int
    controller: str
    settings: dict = field(default_factory=dict)
    law: str = "ra-oftc"          # the registry name of the law that ran
    #: the mean torque applied over [t_k, t_k+1) per row (the last row: u there); None where not recorded
    u_applied: np.ndarray | None = None

    # ---- named views
    @property
    def q(self):
        return self.x[:, 0:self.n]

    @property
    def theta(self):
        return self.x[:, self.n:2 * self.n]

    @property
    def qdot(self):
        return self.x[:, 2 * self.n:3 * self.n]

    @property
    def thetadot(self):
        return self.x[:, 3 * self.n:4 * self.n]

    @property
    def xc(self):
        return self.x[:, plant_state_size(self.n):]

    def block(self, name: str) -> np.ndarray:
        """A named block of the controller state over time (the law's state_blocks, e.g. 'P_hat')."""
        law = _get_law(self.law)
        o = 0
        for b, size in law.state_blocks:
            m = size(self.n, self.n_par)
            if b == name:
                return self.xc[:, o:o + m]
            o += m
        raise AttributeError(f"{law.title} has no state block {name!r}")

    def __getattr__(self, name):
        if name.startswith("_") or name in ("law", "n", "n_par", "x", "signals"):
            raise AttributeError(name)
        return self.block(name)

    @property
    def e(self):
        """True tracking error q_d - q."""
        return self.q_d - self.q

    def columns(self) -> dict:
        """Every recorded signal as named 1-D columns: t (s), the state (state_names: q[1], ..., then the
        controller's), q_d[i] (rad), u[i] (Nm), tau_d[i] (Nm) and the law's signals name[i]; i counts from 1."""
        cols = {"t": self.t}
        for name, col in zip(state_names(self.n, self.n_par, self.law), self.x.T):
            cols[name] = col
        for i in range(self.n):
            cols[f"q_d[{i + 1}]"] = self.q_d[:, i]
            cols[f"u[{i + 1}]"] = self.u[:, i]
            if self.u_applied is not None:
                cols[f"u_applied[{i + 1}]"] = self.u_applied[:, i]
            cols[f"tau_d[{i + 1}]"] = self.tau_d[:, i]
        for name in self.signals:
            for i in range(self.n):
                cols[f"{name}[{i + 1}]"] = self.signals[name][:, i]
        return cols

    def to_pandas(self):
        """Every recorded signal as a pandas DataFrame indexed by t (s), one column per :meth:`columns` entry
        (q[1], theta[1], ..., u[1], the law's signals; joints count from 1, as in the metrics)."""
        import pandas as pd
        return pd.DataFrame(self.columns()).set_index("t")

    def to_csv(self, path) -> None:
        """Write every recorded signal to the CSV file ``path``: a header of the :meth:`columns` names (t
        first, in s; angles in rad, torques in Nm), then one row per recorded sample.

        Each value is written as the shortest decimal that reads back to the same float64 (so the file
        round-trips exactly), by pyarrow's CSV writer: 4 times faster than numpy.savetxt on the paper's
        30001-row run (docs/performance-notes.md, 'A warm command, a faster cold one')."""
        import pyarrow as pa
        import pyarrow.csv as pacsv
        cols = self.columns()
        table = pa.table({f"c{i}": np.ascontiguousarray(v, dtype=float) for i, v in enumerate(cols.values())})
        with open(path, "wb") as fh:          # the header as written by us: pyarrow would quote the names
            fh.write((",".join(cols) + "\n").encode())
            pacsv.write_csv(table, fh, write_options=pacsv.WriteOptions(include_header=False))

    def to_npz(self, path) -> None:
        """Write the result to the NumPy file ``path`` (t, x, u, tau_d, q_d, the signals as sig_NAME, the law
        and the settings as strict JSON); :meth:`from_npz` reads it back (and reads the compressed files of
        earlier versions).  Not compressed: on the paper's 30001-row run deflate saved 18 % of the size and
        took 0.43 s, 30 times the write itself (docs/performance-notes.md, 'A warm command, a faster cold one')."""
        extra = {} if self.u_applied is None else {"u_applied": self.u_applied}
        np.savez(path, t=self.t, x=self.x, u=self.u, tau_d=self.tau_d, q_d=self.q_d,
                 settings=_strict_json(self.settings), law=self.law, n_par=self.n_par,
                 **extra, **{f"sig_{k}": v for k, v in self.signals.items()})

    def __repr__(self) -> str:
        rows = len(self.t)
        span = f"t = {self.t[0]:g} .. {self.t[-1]:g} s" if rows else "no samples"
        return (f"SimResult({self.controller}, n = {self.n} joints, {span}, {rows} samples; signals: "
                f"{', '.join(self.signals) or 'none'}; .to_pandas() for the data)")

    @classmethod
    def from_npz(cls, path) -> "SimResult":
        d = np.load(Path(path), allow_pickle=False)
        settings = json.loads(str(d["settings"]))
        sig = {k[4:]: d[k] for k in d.files if k.startswith("sig_")}
        n = d["u"].shape[1]
        law = str(d["law"]) if "law" in d.files else "ra-oftc"
        n_par = int(d["n_par"]) if "n_par" in d.files else d["x"].shape[1] - 4 * n - 2 * n - 3
        return cls(d["t"], d["x"], d["u"], d["tau_d"], d["q_d"], sig, n, n_par,
                   settings.get("controller", {}).get("controller", "?"), settings, law,
                   u_applied=d["u_applied"] if "u_applied" in d.files else None)
