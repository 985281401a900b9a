"""The packaged studies (`flexjoint study NAME`): a sweep, a figure and the numbers behind the findings.

Each study writes NAME.parquet, NAME.png and NAME.md (the measured findings)
into the output folder.  docs/studies.md quotes them.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from ..scenarios.schema import packaged_data
from .sweep import SweepSpec, run_sweep

FILTER_KEYS = "controller.gains.A1|controller.gains.B1|controller.gains.A2|controller.gains.B2"


def _paper():
    """The packaged paper scenario, at its dt = 1e-4 (the initial torque spike is about 2 ms wide, so
    coarser recording would under-read the peak torque; 1e-4 is within the RK4 stability step of every
    study point that does not diverge)."""
    return packaged_data("paper")


def spec_stiffness():
    return SweepSpec(_paper(), None, grid={"plant.stiffness": [100.0, 300.0, 1000.0, 3000.0, 1e4, 3e4, 1e5]},
                     controllers=["ra-oftc", "rac"], name="stiffness")


def spec_uncertainty():
    return SweepSpec(_paper(), None, grid={"controller.P_hat0_scale": [0.5, 0.75, 0.9, 1.0, 1.1, 1.25, 1.5]},
                     controllers=["ra-oftc", "rac"], name="uncertainty")


def spec_payload():
    grid = {"plant.changes": [[]] + [[{"t": 1.5, "payload": m}] for m in (0.5, 1.0, 2.0, 4.0)]}
    return SweepSpec(_paper(), None, grid=grid, controllers=["ra-oftc", "rac"], name="payload")


def spec_filter():
    return SweepSpec(_paper(), None, grid={FILTER_KEYS: [50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0]},
                     controllers=["ra-oftc"], name="filter")


def spec_disturbance():
    base = _paper()
    base["disturbance"] = {}
    grid = {"disturbance.pulses": [[{"t_on": 1.0, "t_off": 2.0, "amplitude": [3.0 * s, 2.0 * s]}]
                                   for s in (0.3, 1.0, 3.0, 10.0, 30.0)]}
    return SweepSpec(base, None, grid=grid, controllers=["ra-oftc", "rac"], name="disturbance")


def spec_reproduction(samples: int = 24, seed: int = 3):
    base = _paper()
    return SweepSpec(base, None, grid={"plant.stiffness": [3000.0, 10000.0, 30000.0]},
                     ranges={"controller.P_hat0_scale": [0.9, 1.1], "controller.gains.a": [0.001, 0.1],
                             FILTER_KEYS: [100.0, 2000.0]},
                     samples=samples, seed=seed, controllers=["ra-oftc", "rac"], name="reproduction")


STUDIES = {"stiffness": spec_stiffness, "uncertainty": spec_uncertainty, "payload": spec_payload,
           "filter": spec_filter,
           "disturbance": spec_disturbance, "reproduction": spec_reproduction}


def _table(df, xcol, metrics):
    lines = ["| controller | " + xcol + " | diverged | " + " | ".join(metrics) + " |",
             "|---" * (3 + len(metrics)) + "|"]
    for _, r in df.sort_values(["param:controller.kind", f"param:{xcol}"]).iterrows():
        x = r[f"param:{xcol}"]
        xs = f"{x:g}" if isinstance(x, (int, float, np.floating)) else str(x)[:40]
        vals = ["-" if r["diverged"] or not np.isfinite(r[m]) else f"{r[m]:.4g}" for m in metrics]
        dv = f"yes (t = {r['t_diverged']:.3g} s)" if r["diverged"] else "no"
        lines.append(f"| {r['param:controller.kind']} | {xs} | {dv} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


ORDER_ROWS = ["adjusting_time[1]", "adjusting_time[2]", "overshoot[1]", "overshoot[2]", "recovery_time[1]",
              "recovery_time[2]", "max_deviation[1]", "max_deviation[2]", "max_torque[1]", "max_torque[2]",
              "rms[1]", "rms[2]", "rms[all]"]


def findings(name: str, df) -> str:
    metrics = ["rms[all]", "max_deviation[1]", "adjusting_time[1]", "max_torque[1]", "max_torque[2]"]
    if name == "disturbance":
        df = df.copy()
        df["param:pulse (Nm)"] = [str(json.loads(v)[0]["amplitude"]) for v in df["param:disturbance.pulses"]]
        return _table(df, "pulse (Nm)", metrics + ["recovery_time[1]"])
    if name == "payload":
        df = df.copy()
        df["param:payload (kg)"] = [(json.loads(v)[0]["payload"] if json.loads(v) else 0.0)
                                    for v in df["param:plant.changes"]]
        return _table(df, "payload (kg)", metrics + ["recovery_time[1]"])
    if name == "reproduction":
        from ..scenarios.paper import PAPER_TABLE1
        keys = [c for c in df.columns if c.startswith("param:") and c != "param:controller.kind"]
        ra = df[df["param:controller.kind"] == "ra-oftc"].set_index(keys)
        rc = df[df["param:controller.kind"] == "rac"].set_index(keys)
        rows = []
        for idx in ra.index.intersection(rc.index):
            a, b = ra.loc[idx], rc.loc[idx]
            if a["diverged"] or b["diverged"]:
                continue
            holds = [k for k in ORDER_ROWS if np.isfinite(a[k]) and np.isfinite(b[k]) and a[k] < b[k]]
            dist = np.mean([abs(np.log(max(a[k], 1e-12) / PAPER_TABLE1[k][0])) for k in ORDER_ROWS
                            if np.isfinite(a[k]) and a[k] > 0])
            rows.append((len(holds), -dist, idx, holds))
        rows.sort(reverse=True)
        out = ["| orderings held (of 13) | mean log-distance to the paper's RA-OFTC figures | " +
               " | ".join(k[6:] for k in keys) + " | rows that fail |", "|---" * (3 + len(keys)) + "|"]
        for nh, nd, idx, holds in rows[:10]:
            idx = idx if isinstance(idx, tuple) else (idx,)
            fails = [k for k in ORDER_ROWS if k not in holds]
            out.append(f"| {nh} | {-nd:.2f} | " + " | ".join(f"{v:.4g}" for v in idx) + f" | {', '.join(fails)} |")
        never = set(ORDER_ROWS)
        for nh, nd, idx, holds in rows:
            never -= set(holds)
        out.append(f"\nRows whose ordering never holds in any sample: {', '.join(sorted(never)) or 'none'}.")
        return "\n".join(out)
    xcol = {"stiffness": "plant.stiffness", "uncertainty": "controller.P_hat0_scale", "filter": FILTER_KEYS}[name]
    return _table(df, xcol, metrics)


#: Studies with their own runner (not a sweep of this catalogue).
OTHER_STUDIES = ("conservatism", "output-feedback")


def study_names() -> list[str]:
    """Every packaged study, in the order `flexjoint study list` and `flexjoint study --help` give them."""
    return [*STUDIES, *OTHER_STUDIES]


def run_study(name: str, out: Path, dask_address: str | None = None, progress: bool = True) -> int:
    """Run one study into ``out``: the output folder and the Dask scheduler are checked before anything is written."""
    from ..report.outputs import check_out_dir
    from .sweep import connect_dask
    if name == "list":
        for k in study_names():
            print(k)
        return 0
    if name not in study_names():
        raise ValueError(f"study: unknown study {name!r}; choose one of {', '.join(study_names())} (or 'list')")
    out = check_out_dir(out)
    if dask_address and name in OTHER_STUDIES:
        raise ValueError(f"--dask: the {name} study runs locally; leave --dask out")
    say = (lambda m: print(m, file=sys.stderr)) if progress else None
    if name == "output-feedback":
        from .output_feedback import run_output_feedback
        out.mkdir(parents=True, exist_ok=True)
        run_output_feedback(out, progress=say)
        return 0
    if name == "conservatism":
        from .conservatism import run_conservatism
        out.mkdir(parents=True, exist_ok=True)
        run_conservatism(out, progress=say)
        return 0
    spec = STUDIES[name]()
    from .plot import plot_sweep           # here: matplotlib is not needed to name the studies (the CLI's parser)
    from .sweep import validate
    validate(spec)                                   # sized and checked before the folder is made
    client = connect_dask(dask_address) if dask_address else None
    try:
        out.mkdir(parents=True, exist_ok=True)
        pq = out / f"{name}.parquet"
        df = run_sweep(spec, pq, progress=progress, client=client)
    finally:
        if client is not None:
            client.close()
    if name == "disturbance":
        df = df.copy()
        df["param:pulse scale"] = [float(json.loads(v)[0]["amplitude"][0]) / 3.0 for v in df["param:disturbance.pulses"]]
        plot_df = df.drop(columns=["param:disturbance.pulses"])
        plot_sweep(plot_df, out / f"{name}.png", metric="max_deviation[1]")
    elif name == "filter":
        plot_sweep(df, out / f"{name}.png", metric="max_torque[1]")
    elif name == "payload":
        df = df.copy()
        df["param:payload (kg)"] = [(json.loads(v)[0]["payload"] if json.loads(v) else 0.0)
                                    for v in df["param:plant.changes"]]
        plot_sweep(df.drop(columns=["param:plant.changes"]), out / f"{name}.png", metric="rms[all]")
    elif name == "reproduction":
        plot_sweep(df, out / f"{name}.png", metric="rms[all]", x="plant.stiffness", y="controller.P_hat0_scale")
    else:
        plot_sweep(df, out / f"{name}.png", metric="rms[all]")
    text = findings(name, df)
    tmp = out / f".{name}.md.{os.getpid()}.tmp"
    tmp.write_text(f"# Study: {name}\n\n{text}\n")
    os.replace(tmp, out / f"{name}.md")
    print(text)
    print(f"wrote {pq}, {out / (name + '.png')}, {out / (name + '.md')}", file=sys.stderr)
    return 0
