"""`flexjoint run FILE`: one scenario's signals (CSV, NPZ), metrics (JSON) and figures, written all at once."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..metrics.table1 import to_jsonable  # noqa: E402
from .outputs import NULL_NOTE, dumps, staged  # noqa: E402


def run_figure(result, path, title: str, joint_names=None) -> None:
    """Tracking errors (top) and torques (bottom), one panel per joint: one column per joint for n <= 2 (the
    two-link figure, as it was), two grids of panels for more joints (report/figures.py::joint_grid_figure).
    The PNG's metadata 'flexjoint-panels' says how many panels of each (e.g. 'e:7 u:7')."""
    n = result.n
    if n > 2:
        from .figures import joint_grid_figure
        fig = joint_grid_figure(result, title, joint_names)
        fig.savefig(path, metadata={"flexjoint-panels": f"e:{n} u:{n}"})
        plt.close(fig)
        return
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n, 5.2), dpi=110, layout="constrained", squeeze=False)
    for i in range(n):
        ax = axes[0, i]
        ax.plot(result.t, result.e[:, i] * 1e3, lw=0.9)
        ax.set_title(f"tracking error, link {i + 1}")
        ax.set_ylabel("e (1e-3 rad)")
        ax.grid(alpha=0.3)
        ax = axes[1, i]
        ax.plot(result.t, result.u[:, i], lw=0.8, color="C3")
        ax.set_title(f"torque, joint {i + 1}")
        ax.set_ylabel("u (Nm)")
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.savefig(path)
    plt.close(fig)


def write_run_outputs(scenario, result, metrics: dict, out: Path) -> list[Path]:
    """signals.csv / .npz, metrics.json (strict JSON) and run.png, staged and moved into ``out`` at the end."""
    with staged(out) as (tmp, written):
        result.to_csv(tmp / "signals.csv")
        result.to_npz(tmp / "signals.npz")
        doc = {"scenario": scenario.as_dict(), "source": scenario.source, "controller": result.settings.get("controller"),
               "simulation": result.settings.get("simulation"), "metrics": to_jsonable(metrics),
               "units": {"time": "s", "angle": "rad", "torque": "Nm"}, "null": NULL_NOTE}
        (tmp / "metrics.json").write_text(dumps(doc, indent=2))
        arm = getattr(scenario, "arm", None)
        run_figure(result, tmp / "run.png", f"{scenario.name}: {result.controller}",
                   getattr(arm, "joint_names", None))
    return written
