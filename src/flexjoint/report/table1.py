"""Table I side by side with the paper's, as Markdown and CSV."""
from __future__ import annotations

import csv
import io

from ..metrics.tracking import NotMet
from ..scenarios.paper import PAPER_TABLE1, TABLE1_ROWS

COL_PAPER = "RA-OFTC (paper)"
COL_IMPL = "RA-OFTC (implementable)"
COL_RAC = "RAC"


def _fmt(v, scale=1.0, digits=4):
    if v is None:
        return "-"
    if isinstance(v, NotMet):
        return "not met"
    return f"{v * scale:.{digits}g}"


def _ratio(a, b):
    if isinstance(a, NotMet) or isinstance(b, NotMet) or a is None or b is None or b == 0:
        return None
    return a / b


def table1_rows(metrics: dict) -> list[dict]:
    """One row per Table I criterion: paper's and our figures, ratios RA-OFTC / RAC and orderings."""
    rows = []
    for key, crit, link, scale in TABLE1_ROWS + [
        ("rms_as_tabulated[1]", "RMS as tabulated? (rad)", "e1", 1.0),
        ("rms_as_tabulated[2]", "RMS as tabulated? (rad)", "e2", 1.0),
        ("rms_as_tabulated[all]", "RMS as tabulated? (rad)", "e", 1.0),
    ]:
        paper = PAPER_TABLE1.get(key.replace("rms_as_tabulated", "rms"))
        p_ra, p_rac = paper if paper else (None, None)
        o_pa = metrics[COL_PAPER][key]
        o_im = metrics[COL_IMPL][key]
        o_rac = metrics[COL_RAC][key]
        r_paper = _ratio(p_ra, p_rac)
        r_pa = _ratio(o_pa, o_rac)
        r_im = _ratio(o_im, o_rac)
        rows.append({
            "key": key, "criterion": crit, "link": link, "scale": scale,
            "paper_raoftc": p_ra, "paper_rac": p_rac,
            "ours_raoftc_paper": o_pa, "ours_raoftc_impl": o_im, "ours_rac": o_rac,
            "ratio_paper": r_paper, "ratio_ours_paper": r_pa, "ratio_ours_impl": r_im,
            "ordering_paper": None if r_paper is None else r_paper < 1,
            "ordering_ours_paper": None if r_pa is None else r_pa < 1,
            "ordering_ours_impl": None if r_im is None else r_im < 1,
        })
    return rows


def _yn(b):
    return "-" if b is None else ("yes" if b else "no")


def table1_markdown(rows: list[dict]) -> str:
    head = ("| criterion | link | paper RA-OFTC | ours RA-OFTC (paper) | ours RA-OFTC (impl.) | paper RAC | ours RAC "
            "| ratio paper | ratio ours (paper) | ratio ours (impl.) | RA-OFTC < RAC holds (paper / impl.) |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        s = r["scale"]
        lines.append(
            f"| {r['criterion']} | {r['link']} | {_fmt(r['paper_raoftc'], s)} | {_fmt(r['ours_raoftc_paper'], s)} "
            f"| {_fmt(r['ours_raoftc_impl'], s)} | {_fmt(r['paper_rac'], s)} | {_fmt(r['ours_rac'], s)} "
            f"| {_fmt(r['ratio_paper'], 1, 3)} | {_fmt(r['ratio_ours_paper'], 1, 3)} | {_fmt(r['ratio_ours_impl'], 1, 3)} "
            f"| {_yn(r['ordering_ours_paper'])} / {_yn(r['ordering_ours_impl'])} |")
    return "\n".join(lines) + "\n"


def table1_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    cols = ["key", "criterion", "link", "paper_raoftc", "ours_raoftc_paper", "ours_raoftc_impl", "paper_rac",
            "ours_rac", "ratio_paper", "ratio_ours_paper", "ratio_ours_impl"]
    w = csv.writer(buf)
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r[c] is None else ("not met" if isinstance(r[c], NotMet) else r[c]) for c in cols])
    return buf.getvalue()
