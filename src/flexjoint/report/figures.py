"""Figures matching the paper's Figs. 3-6: tracking errors and torques, both controllers overlaid."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STYLES = {"RA-OFTC (paper)": dict(color="C0", lw=1.0), "RA-OFTC (implementable)": dict(color="C2", lw=0.8, ls="--"),
          "RAC": dict(color="C3", lw=0.8)}


def paper_figures(results: dict, out_dir, dist_window=(1.0, 2.0)) -> list:
    """Write fig3..fig6 PNGs (error of links 1, 2; torque of joints 1, 2) into out_dir; return the paths."""
    paths = []
    specs = [("fig3_error_link1.png", "e", 0, "Fig. 3: tracking error of link 1", "e1 (1e-3 rad)", 1e3),
             ("fig4_error_link2.png", "e", 1, "Fig. 4: tracking error of link 2", "e2 (1e-3 rad)", 1e3),
             ("fig5_torque_joint1.png", "u", 0, "Fig. 5: torque input of joint 1", "u1 (Nm)", 1.0),
             ("fig6_torque_joint2.png", "u", 1, "Fig. 6: torque input of joint 2", "u2 (Nm)", 1.0)]
    for fname, what, i, title, ylabel, scale in specs:
        if what == "u":
            fig, (ax, ins) = plt.subplots(1, 2, figsize=(9.5, 3.6), dpi=120, layout="constrained",
                                          gridspec_kw={"width_ratios": [3, 1.2]})
        else:
            fig, ax = plt.subplots(figsize=(7.5, 3.6), dpi=120, layout="constrained")
        for name, r in results.items():
            y = (r.e if what == "e" else r.u)[:, i] * scale
            ax.plot(r.t, y, label=name, **STYLES.get(name, {}))
        ax.axvspan(*dist_window, color="0.9", zorder=0, label="disturbance")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        if what == "e":
            ax.set_ylim(-4, 4)   # the paper's scale: the initial error is off the chart, and said so below
            off = []
            for name, r in results.items():
                y = r.e[:, i] * scale
                late = r.t >= 0.5                           # after the start-up transient (off scale for all)
                if late.any() and np.max(np.abs(y[late])) > 4:
                    k = int(np.argmax(np.where(late, np.abs(y), -np.inf)))
                    off.append(f"{name} up to {abs(y[k]):.3g}e-3 rad")
                    ax.plot([r.t[k]], [np.clip(y[k], -4, 4)], marker="v" if y[k] > 0 else "^", ls="none",
                            clip_on=False, zorder=5, ms=7, mec="black", mew=0.5,
                            color=STYLES.get(name, {}).get("color", "k"))
            note = "clipped at the paper's +-4e-3 rad: the start-up error is off scale" + (
                f"; after 0.5 s so are the peaks of {', '.join(off)} (triangle: the largest)" if off else "")
            ax.text(0.01, 0.02, note, transform=ax.transAxes, fontsize=6.5, color="0.25", va="bottom", ha="left",
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85), zorder=6)
        ax.legend(loc="upper right", fontsize=7)
        if what == "u":
            for name, r in results.items():
                m = r.t <= 0.05
                ins.plot(r.t[m] * 1e3, r.u[m, i], **STYLES.get(name, {}))
            ins.set_title("zoom: first 50 ms", fontsize=9)
            ins.set_xlabel("t (ms)")
            ins.grid(alpha=0.3)
        path = f"{out_dir}/{fname}"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def joint_grid_figure(result, title: str, joint_names=None, max_cols: int = 4):
    """The tracking errors and the torques of an n-joint run, one panel per joint each: two grids of
    ceil(n / cols) x cols panels (cols = min(n, max_cols)), errors above, torques below (2 n axes in all).
    Returns the matplotlib Figure (the caller saves and closes it)."""
    import math

    import numpy as np
    n = result.n
    cols = min(n, max_cols)
    rows = math.ceil(n / cols)
    names = list(joint_names) if joint_names is not None and len(joint_names) == n else None
    fig = plt.figure(figsize=(3.6 * cols, 2.3 * 2 * rows + 0.8), dpi=110, layout="constrained")
    top, bottom = fig.subfigures(2, 1)
    for sub, what, label, scale, color in ((top, "e", "e (1e-3 rad)", 1e3, "C0"),
                                           (bottom, "u", "u (Nm)", 1.0, "C3")):
        axes = np.atleast_1d(sub.subplots(rows, cols, squeeze=False, sharex=True)).ravel()
        data = result.e if what == "e" else result.u
        for i in range(n):
            ax = axes[i]
            ax.plot(result.t, data[:, i] * scale, lw=0.8, color=color)
            joint = f"joint {i + 1}" + (f" ({names[i]})" if names else "")
            ax.set_title(("tracking error, " if what == "e" else "torque, ") + joint, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            if i % cols == 0:
                ax.set_ylabel(label, fontsize=8)
            if i >= n - cols:
                ax.set_xlabel("t (s)", fontsize=8)
                ax.tick_params(labelbottom=True)
        for ax in axes[n:]:
            ax.remove()
        sub.suptitle("tracking errors" if what == "e" else "torques", fontsize=9)
    fig.suptitle(title)
    return fig
