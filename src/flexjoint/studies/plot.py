"""`flexjoint plot SWEEP.parquet`: what a sweep shows.

- two swept parameters: a stability map per controller (stable runs coloured
  by a metric, diverged runs as red crosses, refused points as grey squares);
- one swept parameter: the metric against the parameter, one line per
  controller, diverged runs marked on the axis.
"""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def swept_columns(df) -> list[str]:
    cols = []
    for c in df.columns:
        if c.startswith("param:") and c != "param:controller.kind":
            vals = df[c].dropna().unique()
            if len(vals) > 1:
                cols.append(c)
    return cols


def _log_if_wide(ax, axis, v):
    v = np.asarray(v, float)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size and v.max() / max(v.min(), 1e-300) > 20:
        (ax.set_xscale if axis == "x" else ax.set_yscale)("log")


def plot_sweep(df, out, metric: str = "rms[all]", x: str | None = None, y: str | None = None) -> Path:
    """Draw the sweep's figure to ``out`` (PNG); returns the path."""
    errors = df["error"].fillna("").astype(str) if "error" in df else None
    if len(df) and errors is not None and (errors != "").all():
        first = next(e for e in errors if e)
        raise ValueError(f"plot: every one of the {len(df)} runs of this sweep was refused, so there is nothing to "
                         f"draw (first: {first[:160]}); see its 'error' column")
    if metric not in df.columns:
        ms = [c for c in df.columns if "[" in c and not c.startswith("param:")]
        raise ValueError(f"plot.metric: no column {metric!r}; choose one of {', '.join(ms)}")
    swept = swept_columns(df)
    if x:
        swept = [f"param:{x}" if not x.startswith("param:") else x] + [c for c in swept if c.split(":", 1)[1] != x]
    if y:
        yy = f"param:{y}" if not y.startswith("param:") else y
        swept = [swept[0], yy] + [c for c in swept if c not in (swept[0], yy)]
    for c in swept[:2]:
        if c not in df.columns:
            raise ValueError(f"plot: no swept key {c.split(':', 1)[1]!r}; swept: {[s[6:] for s in swept_columns(df)]}")
    if not swept:
        raise ValueError("plot: the sweep varies no parameter")
    ctrls = sorted(df["param:controller.kind"].dropna().unique()) if "param:controller.kind" in df else ["?"]
    diverged = df.get("diverged", False).fillna(False).astype(bool)
    refused = df.get("error", "").fillna("").astype(str) != ""
    out = Path(out)
    if len(swept) >= 2:
        xc, yc = swept[0], swept[1]
        fig, axes = plt.subplots(1, len(ctrls), figsize=(5.2 * len(ctrls), 4.4), dpi=110, layout="constrained",
                                 squeeze=False)
        good = df[metric][~diverged & ~refused]
        vmin, vmax = (np.nanmin(good), np.nanmax(good)) if good.notna().any() else (0, 1)
        for ax, c in zip(axes[0], ctrls):
            sub = df["param:controller.kind"] == c if "param:controller.kind" in df else np.ones(len(df), bool)
            ok = sub & ~diverged & ~refused
            norm = matplotlib.colors.LogNorm(vmin, vmax) if vmin > 0 and vmax / vmin > 20 else None
            sc = ax.scatter(df[xc][ok], df[yc][ok], c=df[metric][ok], cmap="viridis", s=60, norm=norm,
                            vmin=None if norm else vmin, vmax=None if norm else vmax, label="stable")
            ax.scatter(df[xc][sub & diverged], df[yc][sub & diverged], marker="x", color="red", s=60,
                       label="diverged")
            if (sub & refused).any():
                ax.scatter(df[xc][sub & refused], df[yc][sub & refused], marker="s", color="0.6", s=40,
                           label="refused")
            _log_if_wide(ax, "x", df[xc])
            _log_if_wide(ax, "y", df[yc])
            ax.set_xlabel(xc[6:])
            ax.set_ylabel(yc[6:])
            ax.set_title(f"{c}: stability map, colour = {metric}")
            ax.legend(fontsize=7, loc="best")
            ax.grid(alpha=0.3)
        fig.colorbar(sc, ax=axes[0, -1], label=metric)
    else:
        xc = swept[0]
        fig, ax = plt.subplots(figsize=(6.5, 4.2), dpi=110, layout="constrained")
        for k, c in enumerate(ctrls):
            sub = (df["param:controller.kind"] == c) if "param:controller.kind" in df else np.ones(len(df), bool)
            d = df[sub & ~diverged & ~refused].sort_values(xc)
            ax.plot(d[xc], d[metric], "o-", label=c, color=f"C{k}")
            dv = df[sub & diverged]
            if len(dv):                 # one marker per controller, each smaller and drawn above the one before:
                mk = "XPD*"[k % 4]      # where two controllers diverge at the same value, both stay visible
                ax.plot(dv[xc], np.full(len(dv), np.nanmin(df[metric]) if df[metric].notna().any() else 0), mk,
                        color=f"C{k}", ms=max(12 - 3 * k, 4), mec="black", mew=0.5, zorder=3 + k, ls="none",
                        label=f"{c}: diverged")
        _log_if_wide(ax, "x", df[xc])
        ax.set_xlabel(xc[6:])
        ax.set_ylabel(metric)
        ax.set_title(f"{metric} against {xc[6:]}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    out = Path(out)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, format="png")
        os.replace(tmp, out)          # written whole or not at all
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return out
