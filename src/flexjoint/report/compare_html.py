"""The page of `flexjoint compare`: one self-contained HTML file (figures as base64 PNG, styles inline,
no script, no external asset, nothing fetched from the network).

Sections: the overall ranking, where each controller diverged (a scenario x controller grid), one bar chart
per metric, the league table of each scenario, and per scenario the error and torque traces of every
controller (the blow-up time marked).
"""
from __future__ import annotations

import base64
import html
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', Roboto, 'DejaVu Sans', sans-serif; margin: 24px auto;
       max-width: 1320px; padding: 0 16px; color: #1d2330; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; margin-top: 1.8em; border-bottom: 1px solid #d6dbe4; padding-bottom: 0.2em; }
h3 { font-size: 1.05em; margin: 1.2em 0 0.3em; }
p.meta { color: #5a6375; margin-top: 0; }
p.note { color: #5a6375; font-size: 0.92em; max-width: 1000px; }
table { border-collapse: collapse; margin: 0.6em 0 1em; font-size: 0.92em; }
th, td { border: 1px solid #d6dbe4; padding: 4px 9px; text-align: right; white-space: nowrap; }
th { background: #eef1f6; text-align: center; }
td.name, th.name { text-align: left; }
td.ok { background: #e7f5ea; color: #1f6b33; text-align: center; }
td.bad { background: #fbe4e4; color: #9b1c1c; text-align: center; font-weight: 600; }
td.refused { background: #eeeeee; color: #555; text-align: center; }
td.best { font-weight: 700; }
tr.first > td:not(.ok):not(.bad):not(.refused) { background: #f4f8ff; }
span.swatch { display: inline-block; width: 0.85em; height: 0.85em; border-radius: 2px; margin-right: 0.4em;
              vertical-align: -0.05em; }
.grid { display: grid; grid-template-columns: repeat(2, minmax(0, 1fr)); gap: 12px; }
img { max-width: 100%; height: auto; border: 1px solid #e3e7ee; }
nav a { margin-right: 1em; }
div.scroll { overflow-x: auto; max-width: 100%; }
@media (max-width: 760px) {
  body { margin: 8px auto; padding: 0 8px; }
  .grid { grid-template-columns: minmax(0, 1fr); }
  th, td { padding: 3px 5px; }
}
"""


def _png(fig, dpi: int = 90) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _img(src: str, alt: str) -> str:
    return f'<img src="{src}" alt="{html.escape(alt)}">'


class _Figure:
    """A figure of the page, drawn later (:func:`_draw_all`): ``fn(*args)`` gives its data URL."""

    def __init__(self, fn, args, alt: str):
        self.fn, self.args, self.alt = fn, args, alt


def _draw(fig: "_Figure") -> str:
    return fig.fn(*fig.args)


def _fork_is_safe() -> bool:
    """The platform forks, and this process runs no thread but this one and tqdm's monitor."""
    import multiprocessing as mp
    import threading
    others = [t for t in threading.enumerate() if t is not threading.current_thread() and t.name != "tqdm_monitor"]
    return not others and "fork" in mp.get_all_start_methods()


def _draw_all(figs, processes: int | None = None) -> list[str]:
    """The data URLs of ``figs``, in order.  matplotlib draws one figure at a time, and the page's nine to
    eighteen figures took most of a warm `flexjoint compare` (docs/performance-notes.md, 'A warm command, a
    faster cold one'), so with two cores a forked worker draws every second figure while this process draws
    the others.  The PNG bytes are the same either way (tests/test_compare.py).  ``processes``: 1 draws all
    here; None: 2 where the machine has two cores, the platform forks and this process runs no other thread
    (a fork copies only the calling thread, so a lock that another thread holds would never be released in
    the worker) but tqdm's monitor, whose lock the worker never takes."""
    import multiprocessing as mp
    import os
    n = processes if processes is not None else min(2, os.cpu_count() or 1)
    if n < 2 or len(figs) < 2 or not _fork_is_safe():
        return [_draw(f) for f in figs]
    from concurrent.futures import ProcessPoolExecutor
    out: list = [None] * len(figs)
    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork")) as ex:
        theirs = {i: ex.submit(_draw, figs[i]) for i in range(1, len(figs), 2)}
        for i in range(0, len(figs), 2):
            out[i] = _draw(figs[i])
        for i, fut in theirs.items():
            out[i] = fut.result()
    return out


def colours(controllers) -> dict:
    from matplotlib.colors import to_hex
    cyc = [to_hex(c) for c in plt.rcParams["axes.prop_cycle"].by_key()["color"]]
    return {c: cyc[i % len(cyc)] for i, c in enumerate(controllers)}


def _e(x) -> str:
    return html.escape(str(x))


def _fmt(v, digits=4):
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}g}"


def bar_chart(league, scenarios, metric, label, unit, col, titles) -> str:
    ctrls = list(col)
    fig, ax = plt.subplots(figsize=(7.2, 3.9), layout="constrained")
    w = 0.8 / max(1, len(ctrls))
    vals = league[metric].to_numpy(float)
    pos = vals[np.isfinite(vals) & (vals > 0)]
    log = pos.size > 1 and pos.max() / pos.min() > 30
    floor = (pos.min() / 3 if log else 0.0) if pos.size else (1e-6 if log else 0.0)
    for j, c in enumerate(ctrls):
        for i, s in enumerate(scenarios):
            r = league[(league["scenario"] == s.name) & (league["controller"] == c)]
            if r.empty:
                continue
            r = r.iloc[0]
            x = i - 0.4 + w * (j + 0.5)
            v = float(r[metric])
            if r["diverged"] or r["error"] or not np.isfinite(v):
                ax.plot([x], [floor if log else 0.0], marker="x", color="#c62828", ms=9, mew=2.2, zorder=3,
                        clip_on=False)
                continue
            ax.bar(x, v, width=w * 0.92, color=col[c], label=titles[c] if i == 0 else None, zorder=2)
    if log:
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
    ax.set_xticks(range(len(scenarios)), [s.name for s in scenarios])
    ax.set_ylabel(f"{label} ({unit})")
    ax.set_title(f"{label} (lower is better; red x: diverged or refused)", fontsize=10)
    ax.grid(axis="y", alpha=0.3, zorder=0)
    handles, labels = ax.get_legend_handles_labels()
    seen = {}
    for h, lab in zip(handles, labels):
        seen.setdefault(lab, h)
    if seen:
        fig.legend(seen.values(), seen.keys(), fontsize=8, ncol=min(6, len(seen)), loc="outside lower center",
                   frameon=False)
    return _png(fig)


def _limits(y, t=None, t_div=None):
    """A y range that shows the body of a trace: a short spike or a blow-up beyond it is clipped (and said).
    For a run that diverged, the body is the trace before the last tenth of the time to the blow-up."""
    a = np.abs(np.asarray(y, float))
    ok = np.isfinite(a)
    if not ok.any():
        return 1.0, None
    top = float(a[ok].max())
    if t_div is not None and t is not None and np.isfinite(t_div):
        early = ok & (np.asarray(t, float) < 0.9 * t_div)
        ok = early if early.sum() > 10 else ok
    body = float(np.percentile(a[ok], 99.0))
    if body > 0 and top > 3 * body:
        return 1.5 * body, top
    return max(top * 1.08, 1e-12), None


def events_of(scen, T: float) -> dict:
    """The scenario's disturbance pulses (t_on, t_off) and plant-change times within [0, T] (none for an arm's
    task)."""
    from ..studies.compare import scenario_data
    d = scenario_data(scen, T)
    pulses = [(p["t_on"], min(p["t_off"], T)) for p in d.get("disturbance", {}).get("pulses", []) if p["t_on"] < T]
    changes = [c["t"] for c in d.get("plant", {}).get("changes", []) if c["t"] < T]
    return {"pulses": pulses, "changes": changes}


def trace_figure(runs, scen, controllers, col, titles, events=None) -> str:
    """Rows: controllers; columns: e (mrad) and u (Nm) of every joint; the divergence time marked."""
    events = events or {}
    rows = [runs[(runs["scenario"] == scen.name) & (runs["controller"] == c)] for c in controllers]
    fig, axes = plt.subplots(len(controllers), 2, figsize=(13, 1.75 * len(controllers) + 0.6), squeeze=False,
                             sharex=True, layout="constrained")
    styles = ["-", "--", ":", "-."]
    for k, (c, d) in enumerate(zip(controllers, rows)):
        axe, axu = axes[k]
        r = d.iloc[0] if len(d) else None
        has = r is not None and isinstance(r.get("trace_t"), (list, np.ndarray)) and len(r["trace_t"]) > 1
        for ax, what, scale, unit in ((axe, "e", 1e3, "mrad"), (axu, "u", 1.0, "Nm")):
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{what} ({unit})", fontsize=8)
            ax.tick_params(labelsize=8)
            if not has:
                msg = ("refused: " + str(r["error"])[:90]) if r is not None and r["error"] else "no trace"
                ax.text(0.5, 0.5, msg, transform=ax.transAxes, ha="center", va="center", fontsize=8, color="#555")
                continue
            t = np.asarray(r["trace_t"], float)
            ys = []
            i = 1
            while f"trace_{what}[{i}]" in r and r[f"trace_{what}[{i}]"] is not None:
                y = np.asarray(r[f"trace_{what}[{i}]"], float) * scale
                ys.append(y)
                ax.plot(t, y, styles[(i - 1) % 4], color=col[c], lw=0.9, label=f"{what}{i}")
                i += 1
            tdiv = float(r["t_diverged"]) if r["diverged"] else None
            lim, top = _limits(np.concatenate(ys), np.tile(t, len(ys)), tdiv) if ys else (1.0, None)
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            for a_, b_ in events.get("pulses", []):
                ax.axvspan(a_, b_, color="#9aa5b8", alpha=0.13, lw=0)
            for tc in events.get("changes", []):
                ax.axvline(tc, color="#5a6375", lw=1.0, ls="--")
            ax.set_ylim(-lim, lim)
            # the largest |value| (a start-up spike decides the max |u| rank): a marker at its time, on the edge
            # of the axes when it is off scale, so that a spike at t = 0 does not hide on the left axis line
            allv = np.concatenate(ys)
            if np.isfinite(allv).any():
                k = int(np.nanargmax(np.where(np.isfinite(allv), np.abs(allv), -np.inf)))
                tk, yk = float(np.tile(t, len(ys))[k]), float(allv[k])
                ax.plot([tk], [float(np.clip(yk, -lim, lim))], marker="v" if yk > 0 else "^", color=col[c], ms=6,
                        mec="black", mew=0.6, clip_on=False, zorder=5, ls="none")
            if top is not None:
                ax.text(0.995, 0.96, f"peak |{what}| = {top:.4g} {unit} (off scale)", transform=ax.transAxes,
                        ha="right", va="top", fontsize=7.5, color="#555",
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
            ax.legend(fontsize=7, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=len(ys), frameon=False,
                      borderaxespad=0.1, handlelength=2.2)
            if r["diverged"]:
                ax.axvline(r["t_diverged"], color="#c62828", lw=1.5)
                ax.text(r["t_diverged"], -0.92 * lim, f"  diverged, t = {r['t_diverged']:.3g} s", color="#c62828",
                        fontsize=8, va="bottom", ha="left" if r["t_diverged"] < 0.7 * T_of(runs) else "right")
        axe.set_title(f"{titles[c]}: error", fontsize=9, loc="left")
        axu.set_title(f"{titles[c]}: torque", fontsize=9, loc="left")
    T = T_of(runs)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_xlim(-0.015 * T, T)              # a margin: what happens at t = 0 is not on the axis line
    return _png(fig, dpi=96)


def T_of(runs) -> float:
    if "trace_t" not in runs:                    # every run refused: no trace at all
        return 1.0
    ts = [r[-1] for r in runs["trace_t"] if isinstance(r, (list, np.ndarray)) and len(r)]
    return float(max(ts)) if ts else 1.0


def compare_html(league, overall, runs, scenarios, *, T: float, wall_s: float | None = None,
                 new_runs: int | None = None, controllers=None, tuned=None, tuning=None,
                 processes: int | None = None) -> str:
    """The page; ``controllers`` gives the order of the rows and colours (default: as in ``overall``).
    ``tuned``: (runs, league, overall) after tuning: the page then shows both, the design rule's gains first.
    ``processes``: how many processes draw the figures (:func:`_draw_all`)."""
    controllers = list(controllers) if controllers is not None else list(overall["controller"])
    col = colours(controllers)
    titles = dict(zip(overall["controller"], overall["title"]))
    sw = {c: f'<span class="swatch" style="background:{col[c]}"></span>{_e(titles[c])}' for c in controllers}
    what = "arms" if any(getattr(s, "data", None) is not None for s in scenarios) else "scenarios"
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           "<title>flexjoint compare: league table</title>", f"<style>{CSS}</style></head><body>",
           "<h1>flexjoint compare</h1>",
           f'<p class="meta">{len(controllers)} controllers &times; {len(scenarios)} {what}, T = {T:g} s'
           + (f"; the runs took {wall_s:.1f} s of wall time" if wall_s is not None else "")
           + (f" ({new_runs} runs done now, the rest read back)" if new_runs is not None
              and new_runs < len(league) * (2 if tuned is not None else 1) else "") + ".</p>"]
    if tuned is None:
        out += _part(league, overall, runs, scenarios, T, controllers, col, titles, sw, "")
    else:
        truns, tleague, toverall = tuned
        out += ['<nav><a href="#rule-overall">At the design rule\'s gains</a><a href="#tuned-overall">After '
                "tuning</a></nav>",
                '<h2 id="rule">At the design rule\'s gains</h2>',
                '<p class="note">Every law with the gains its design rule gives for each arm (docs/controllers.md, '
                "'Design rules'): nothing tuned by hand.</p>"]
        out += _part(league, overall, runs, scenarios, T, controllers, col, titles, sw, "rule-")
        out += [f'<h2 id="tuned">After tuning: {tuning["budget"]} evaluations per (law, arm)</h2>',
                f'<p class="note">Each (law, arm) tuned by flexjoint tune with the same budget of '
                f'{tuning["budget"]} evaluations (population {tuning["popsize"]}, seed {tuning["seed"]}, cost '
                f'RMS(e) + {tuning["weight"]} max|u| / 1000 Nm, Floquet margin 0.1), searching factors on its '
                "rule's gains.</p>"]
        out += _part(tleague, toverall, truns, scenarios, T, controllers, col, titles, sw, "tuned-")
    out.append('<p class="note">Written by flexjoint compare. Every figure is embedded in this file.</p>')
    out.append("</body></html>")
    figs = [x for x in out if isinstance(x, _Figure)]
    urls = iter(_draw_all(figs, processes))
    out = [_img(next(urls), x.alt) if isinstance(x, _Figure) else x for x in out]
    return "\n".join(out) + "\n"


def _part(league, overall, runs, scenarios, T, controllers, col, titles, sw, pre) -> list[str]:
    """One league's sections: overall ranking, divergence grid, bar charts, tables and traces (ids ``pre``...)."""
    from ..studies.compare import METRICS, RANKING, T_TRANSIENT, outcome
    h = "h3" if pre else "h2"
    hh = "h4" if pre else "h3"
    out = [f'<nav><a href="#{pre}overall">Overall</a><a href="#{pre}diverged">Divergence</a><a href="#{pre}bars">Bar '
           f'charts</a><a href="#{pre}scenarios">Scenarios</a><a href="#{pre}traces">Traces</a></nav>',
           f'<{h} id="{pre}overall">Overall ranking</{h}>', f'<p class="note">{_e(RANKING)}</p>',
           "<div class=scroll><table><tr><th>rank</th><th class=name>controller</th><th>mean scenario rank</th>"
           + "".join(f"<th>{_e(s.name)}</th>" for s in scenarios) + "<th>scenario wins</th></tr>"]
    for r in overall.to_dict("records"):
        out.append(f"<tr{' class=first' if r['rank'] == 1 else ''}><td>{r['rank']}</td><td class=name>"
                   f"{sw[r['controller']]}</td><td>{r['mean_rank']:.2f}</td>"
                   + "".join(f"<td>{r['rank@' + s.name]}</td>" for s in scenarios) + f"<td>{r['wins']}</td></tr>")
    out.append("</table></div>")

    out += [f'<{h} id="{pre}diverged">Where each controller diverged</{h}>',
            '<p class="note">Each cell: whether the run of that controller in that scenario stayed bounded over '
            f'the {T:g} s, or when it blew up and which state went first.</p>',
            "<div class=scroll><table><tr><th class=name>controller</th>"
            + "".join(f"<th>{_e(s.name)}</th>" for s in scenarios)
            + "</tr>"]
    for c in controllers:
        cells = []
        for s in scenarios:
            r = league[(league["scenario"] == s.name) & (league["controller"] == c)].iloc[0]
            if r["error"]:
                cells.append(f'<td class=refused title="{_e(r["error"])}">refused</td>')
            elif r["diverged"]:
                cells.append(f"<td class=bad>diverged at t = {r['t_diverged']:.3g} s<br>"
                             f"<small>{_e(r['diverged_signal'])}</small></td>")
            else:
                cells.append("<td class=ok>bounded</td>")
        out.append(f"<tr><td class=name>{sw[c]}</td>{''.join(cells)}</tr>")
    out.append("</table></div>")
    refused = league[league["error"] != ""]
    for r in refused.to_dict("records"):
        out.append(f'<p class="note">{_e(titles[r["controller"]])} in {_e(r["scenario"])} was refused: '
                   f'{_e(r["error"])}</p>')

    out += [f'<{h} id="{pre}bars">One bar chart per metric</{h}>', '<div class="grid">']
    for m, lab, unit in METRICS:
        out.append(_Figure(bar_chart, (league, scenarios, m, lab, unit, col, titles), f"bar chart of {lab}"))
    out.append("</div>")
    t0 = min(T_TRANSIENT, T / 2)
    out.append(f'<p class="note">RMS(e): eq. (71), sqrt(&int; |e|&sup2; dt / T) over the whole run. '
               f"max |e| after the transient: max over joints and t &ge; {t0:g} s. max |u|: over the whole run "
               f"(a filter-start spike counts). RMS of u above 50 Hz: the torque's high-frequency content for "
               f"t &ge; {t0:g} s (chattering).</p>")

    out.append(f'<{h} id="{pre}scenarios">League table per scenario</{h}>')
    for s in scenarios:
        out += [f"<{hh}>{_e(s.name)}: {_e(s.title)}</{hh}>", f'<p class="note">{_e(s.what)}.</p>',
                "<div class=scroll><table><tr><th>rank</th><th class=name>controller</th>"
                + "".join(f"<th>{_e(lab)} ({unit})</th>" for _, lab, unit in METRICS)
                + "<th>score</th><th class=name>diverged</th></tr>"]
        d = league[league["scenario"] == s.name]
        for r in d.to_dict("records"):
            cells = "".join(f"<td{' class=best' if r['rank_' + m] == 1 and not (r['diverged'] or r['error']) else ''}>"
                            f"{_fmt(r[m])} <small>({r['rank_' + m]})</small></td>" for m, _, _ in METRICS)
            oc = outcome(r)
            cls = "ok" if oc == "no" else ("refused" if r["error"] else "bad")
            out.append(f"<tr{' class=first' if r['rank'] == 1 else ''}><td>{r['rank']}</td><td class=name>"
                       f"{sw[r['controller']]}</td>{cells}<td>{r['score']:.2f}</td>"
                       f"<td class={cls}>{_e(oc)}</td></tr>")
        out.append("</table></div>")

    out += [f'<{h} id="{pre}traces">Error and torque traces</{h}>',
            '<p class="note">Per scenario, one row per controller: the tracking error e = q<sub>d</sub> - q of '
            "each link (left, mrad) and the motor torque u of each joint (right, Nm). Grey band: the disturbance "
            "pulses; dashed line: the payload is picked up; red line: the run diverged. A short spike or a "
            "blow-up beyond the body of a trace is clipped and its peak written in the corner; a triangle marks "
            "the time of each trace's largest value (on the edge when it is off scale).</p>"]
    for s in scenarios:
        out += [f"<{hh}>{_e(s.name)}: {_e(s.title)}</{hh}>",
                _Figure(trace_figure, (runs, s, controllers, col, titles, events_of(s, T)), f"traces, {s.name}")]
    return out
