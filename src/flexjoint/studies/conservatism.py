"""`flexjoint study conservatism`: where the paper's conditions hold, where the Floquet test says
stable, and where the simulation diverges, on one map per gain pair."""
from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..scenarios.schema import ScenarioError, build, packaged_data, set_path  # noqa: E402

PAIRS = {
    "Ks-KD": ("controller.gains.Ks", [0.5, 2.0, 8.0, 20.0, 80.0, 320.0],
              "controller.gains.KD", [0.0005, 0.002, 0.005, 0.01, 0.05, 0.2]),
    "A-k": ("controller.gains.A1|controller.gains.B1|controller.gains.A2|controller.gains.B2",
            [50.0, 200.0, 1000.0, 5000.0], "plant.stiffness", [300.0, 1000.0, 3000.0, 10000.0, 30000.0]),
}


def evaluate_point(data, T: float = 3.0) -> dict:
    from ..simulation import DivergenceError, simulate
    from ..stability import closed_loop_floquet, paper_conditions
    try:
        sc = build(data)
    except ScenarioError as exc:
        return {"error": str(exc)}
    conds = paper_conditions(sc.plant, sc.controller, sc.x0[:sc.plant.n])
    fr = closed_loop_floquet(sc.plant, sc.controller, sc.reference, x0=sc.x0, nominal=sc.nominal)
    row = {"paper_conditions": all(c.passed for c in conds),
           "floquet_max": fr.max_modulus, "floquet_stable": fr.stable, "error": ""}
    try:
        simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=T, x0=sc.x0, record_every=10 ** 9)
        row["sim_diverged"] = False
    except DivergenceError:
        row["sim_diverged"] = True
    except ValueError as exc:        # a step the engine refuses: counted as not run
        row["sim_diverged"] = None
        row["error"] = str(exc)
    return row


def run_conservatism(out: Path, progress=print):
    import pandas as pd
    base = packaged_data("paper")
    rows = []
    for name, (kx, vx, ky, vy) in PAIRS.items():
        for x, y in itertools.product(vx, vy):
            d = base
            for k in kx.split("|"):
                d = set_path(d, k, x)
            for k in ky.split("|"):
                d = set_path(d, k, y)
            r = evaluate_point(d)
            r.update(pair=name, x=x, y=y)
            rows.append(r)
            if progress:
                progress(f"{name}: x = {x:g}, y = {y:g}: conditions {r.get('paper_conditions')}, "
                         f"Floquet {r.get('floquet_max', float('nan')):.3g}, diverged {r.get('sim_diverged')}")
    from ..report.outputs import staged
    with staged(out) as (tmp, _):         # written whole into a temporary folder, then moved into out
        df = pd.DataFrame(rows)
        df.to_parquet(tmp / "conservatism.parquet", index=False)
        fig, axes = plt.subplots(1, len(PAIRS), figsize=(6 * len(PAIRS), 4.8), dpi=110, layout="constrained")
        for ax, (name, (kx, vx, ky, vy)) in zip(np.atleast_1d(axes), PAIRS.items()):
            d = df[df["pair"] == name]
            for _, r in d.iterrows():
                colour = "tab:green" if r["floquet_stable"] else "tab:red"
                face = colour if r["paper_conditions"] else "none"
                ax.scatter(r["x"], r["y"], s=160, edgecolors=colour, facecolors=face, linewidths=2)
                if r["sim_diverged"]:
                    ax.scatter(r["x"], r["y"], marker="x", s=70, color="k")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(kx.split("|")[0].split(".")[-1] + (" = B1 = A2 = B2" if "|" in kx else ""))
            ax.set_ylabel(ky.split(".")[-1])
            ax.set_title(f"{name}: filled = paper's conditions hold; green = Floquet stable; x = simulation diverges",
                         fontsize=8)
            ax.grid(alpha=0.3)
        fig.savefig(tmp / "conservatism.png")
        plt.close(fig)
        lines = ["| pair | x | y | paper's conditions | Floquet max modulus | simulation |", "|---|---|---|---|---|---|"]
        for _, r in df.iterrows():
            fm = r.get("floquet_max", float("nan"))
            sim = "diverges" if r["sim_diverged"] else ("refused" if r["sim_diverged"] is None else "stable")
            lines.append(f"| {r['pair']} | {r['x']:g} | {r['y']:g} | {'hold' if r['paper_conditions'] else 'fail'} | "
                         f"{'inf (diverges)' if not np.isfinite(fm) else f'{fm:.3g}'} | {sim} |")
        agree = df[(df["floquet_stable"] == ~df["sim_diverged"].astype(bool))]
        held_but_div = df[df["paper_conditions"] & df["sim_diverged"].astype(bool)]
        fail_but_ok = df[~df["paper_conditions"] & ~df["sim_diverged"].astype(bool)]
        lines.append("")
        lines.append(f"Floquet verdict agrees with the simulation at {len(agree)} of {len(df)} points; the paper's "
                     f"conditions hold at {len(held_but_div)} points where the simulation diverges and fail at "
                     f"{len(fail_but_ok)} points where it is stable.")
        text = "\n".join(lines)
        (tmp / "conservatism.md").write_text("# Study: conservatism\n\n" + text + "\n")
    print(text)
    return df
