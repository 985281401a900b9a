"""`flexjoint study output-feedback`: what output feedback buys when velocities must come from encoders.

Three loops on the paper scenario, sampled-data:
- RA-OFTC (positions only, its own filters);
- RAC fed by differentiated encoder angles (backward difference, as a drive does);
- RAC with ideal velocities (a perfect tachometer; the comparison case).
Swept one axis at a time around a baseline (5 kHz, 2^16 counts per revolution, no noise):
noise level, encoder resolution, sampling rate.  Reported: RMS(e), RMS(u), the RMS of u
above 50 Hz (chattering), and divergence.  Seeded: the same seed gives the same numbers.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..scenarios.schema import packaged_data  # noqa: E402

BASE = {"rate": 5000.0, "counts": 2.0 ** 16, "noise": 0.0}
AXES = {"noise": [0.0, 1e-5, 1e-4, 1e-3], "counts": [2.0 ** 10, 2.0 ** 13, 2.0 ** 16, 2.0 ** 20],
        "rate": [1000.0, 2000.0, 5000.0, 10000.0]}
LOOPS = {"RA-OFTC": ("ra-oftc", False), "RAC, differentiated encoders": ("rac", False),
         "RAC, ideal velocities": ("rac", True)}


def hf_rms(t, u, f_cut: float = 50.0, t_from: float = 0.5) -> float:
    """RMS of u above f_cut Hz over t >= t_from (the torque's high-frequency content)."""
    m = t >= t_from
    tt, uu = t[m], u[m]
    dt = np.median(np.diff(tt))
    U = np.fft.rfft(uu - uu.mean(axis=0), axis=0)
    f = np.fft.rfftfreq(len(tt), dt)
    U[f < f_cut] = 0
    return float(np.sqrt(np.mean(np.sum(np.fft.irfft(U, n=len(tt), axis=0) ** 2, axis=1))))


def run_point(kind, ideal, rate, counts, noise, seed=0, T=3.0):
    from ..metrics import rms
    from ..scenarios.schema import build, set_path
    from ..simulation import DivergenceError, simulate
    from ..studies.sweep import _for_controller
    d = _for_controller(packaged_data("paper"), kind)
    d = set_path(d, "simulation.T", T)
    d = set_path(d, "simulation.dt", 1e-4)
    d = set_path(d, "simulation.control_rate", rate)
    d = set_path(d, "sensors", {"counts_link": counts, "counts_motor": counts, "noise_link": noise,
                                "noise_motor": noise, "seed": seed, "ideal_velocity": ideal})
    sc = build(d)
    try:
        r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
    except DivergenceError as exc:
        return {"diverged": True, "t_diverged": exc.t}
    late = r.t >= 0.5
    return {"diverged": False, "t_diverged": np.nan, "rms_e": rms(r.t, r.e), "rms_e_late": rms(r.t[late], r.e[late]),
            "rms_u": float(np.sqrt(np.trapezoid(np.sum(r.u ** 2, axis=1), r.t) / r.t[-1])),
            "hf_u": hf_rms(r.t, r.u)}


def run_output_feedback(out: Path, progress=print, seed: int = 0):
    import pandas as pd
    rows = []
    for axis, values in AXES.items():
        for v in values:
            p = dict(BASE, **{axis: v})
            for name, (kind, ideal) in LOOPS.items():
                row = run_point(kind, ideal, p["rate"], p["counts"], p["noise"], seed)
                row.update(axis=axis, value=v, loop=name, **p)
                rows.append(row)
                if progress:
                    progress(f"{axis} = {v:g}: {name}: " + ("diverged" if row["diverged"] else
                                                           f"RMS(e) {row['rms_e']:.4g}, HF(u) {row['hf_u']:.3g}"))
    df = pd.DataFrame(rows)
    df.to_parquet(out / "output-feedback.parquet", index=False)
    fig, axes = plt.subplots(2, 3, figsize=(14, 7), dpi=110, layout="constrained")
    for j, axis in enumerate(AXES):
        for k, name in enumerate(LOOPS):
            d = df[(df["axis"] == axis) & (df["loop"] == name)].sort_values("value")
            ok = ~d["diverged"]
            x = d["value"].replace(0.0, 1e-6) if axis == "noise" else d["value"]
            axes[0, j].plot(x[ok], d["rms_e_late"][ok], "o-", label=name, color=f"C{k}")
            axes[1, j].plot(x[ok], d["hf_u"][ok], "o-", label=name, color=f"C{k}")
            for ax in axes[:, j]:
                ax.plot(x[~ok], np.full((~ok).sum(), ax.get_ylim()[0] if ax.lines else 1e-6), "x", color=f"C{k}",
                        ms=10)
        for ax in axes[:, j]:
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(alpha=0.3)
            ax.set_xlabel({"noise": "angle noise std (rad; 0 drawn at 1e-6)", "counts": "counts per revolution",
                           "rate": "controller rate (Hz)"}[axis])
        axes[0, j].set_ylabel("RMS(e) after 0.5 s (rad)")
        axes[1, j].set_ylabel("RMS of u above 50 Hz (Nm)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Output feedback against differentiated encoders (x: diverged)")
    fig.savefig(out / "output-feedback.png")
    plt.close(fig)
    lines = ["| axis | value | loop | diverged | RMS(e) (rad) | RMS(e) after 0.5 s | RMS(u) (Nm) | u above 50 Hz (Nm) |",
             "|---|---|---|---|---|---|---|---|"]
    for _, r in df.iterrows():
        if r["diverged"]:
            lines.append(f"| {r['axis']} | {r['value']:g} | {r['loop']} | yes (t = {r['t_diverged']:.3g} s) | - | - | - | - |")
        else:
            lines.append(f"| {r['axis']} | {r['value']:g} | {r['loop']} | no | {r['rms_e']:.4g} | {r['rms_e_late']:.3g} | "
                         f"{r['rms_u']:.4g} | {r['hf_u']:.3g} |")
    text = "\n".join(lines)
    (out / "output-feedback.md").write_text("# Study: output feedback\n\n" + text + "\n")
    print(text)
    return df
