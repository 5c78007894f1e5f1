"""``report.html`` of a sweep: one self-contained page (figures embedded as base64 PNGs).

It states the spec, the counts of outcomes per law, the cases that did not finish with their
messages, per-law statistics (min, median, max over the finished cases) of every collected
metric, for Monte Carlo the correlation of every metric with every draw, and the summary
figures with their captions.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from coop_tools.sweep.figures import SweepFigure, draw_correlations

__all__ = ["write_sweep_report"]

#: Cases listed by name in the "did not finish" table (the table file has all of them).
MAX_LISTED = 100
_CSS = """
body { font-family: sans-serif; max-width: 70em; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
td.num { text-align: right; font-family: monospace; }
pre { background: #f5f5f5; padding: 0.8em; overflow-x: auto; }
figure { margin: 2em 0; }
figure img { max-width: 100%; }
figcaption { font-style: italic; }
"""


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else "n/a"
    return html.escape(str(v))


def _table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"]
    for row in rows:
        cells = []
        for v in row:
            cls = ' class="num"' if isinstance(v, int | float) else ""
            cells.append(f"<td{cls}>{_fmt(v)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def write_sweep_report(
    df: pd.DataFrame,
    *,
    name: str,
    description: str,
    spec_text: str,
    param_columns: Sequence[str],
    draws: Sequence[str],
    metrics: Sequence[str],
    figures: Sequence[SweepFigure],
    out: Path,
    wall_s: float | None = None,
) -> Path:
    """Write ``out/report.html``; returns its path."""
    laws = list(dict.fromkeys(df["law"])) if not df.empty else []
    outcomes = list(dict.fromkeys(df["outcome"])) if not df.empty else []
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>sweep {html.escape(name)}"
        f"</title><style>{_CSS}</style></head><body>",
        f"<h1>Sweep {html.escape(name)}</h1>",
        f"<p>{html.escape(description)}</p>" if description else "",
        f"<p>{len(df)} cases; table: <code>table.parquet</code>, <code>table.csv</code>; one "
        "folder per case in <code>cases/</code> (scenario.json, result.json, metrics.json)."
        + (f" This run took {wall_s:.1f} s." if wall_s is not None else "")
        + "</p>",
        "<h2>Outcomes</h2>",
        _table(
            ["law", *outcomes],
            [
                [law, *(int(((df.law == law) & (df.outcome == o)).sum()) for o in outcomes)]
                for law in laws
            ],
        ),
    ]
    bad = df[df["outcome"] != "FINISHED"]
    if len(bad):
        parts.append(f"<h2>Cases that did not finish ({len(bad)})</h2>")
        rows = [
            [int(r["case"]), r["law"], *(r[c] for c in param_columns), r["outcome"], r["message"]]
            for _, r in bad.head(MAX_LISTED).iterrows()
        ]
        parts.append(_table(["case", "law", *param_columns, "outcome", "message"], rows))
        if len(bad) > MAX_LISTED:
            parts.append(f"<p>... and {len(bad) - MAX_LISTED} more (see table.csv).</p>")
    parts.append("<h2>Metrics over the finished cases</h2>")
    ok = df[df["outcome"] == "FINISHED"]
    stat_rows = []
    for m in metrics:
        for law in laws:
            vals = ok[ok["law"] == law][m].dropna()
            if len(vals):
                stat_rows.append(
                    [m, law, len(vals), float(vals.min()), float(vals.median()), float(vals.max())]
                )
            else:
                stat_rows.append([m, law, 0, "n/a", "n/a", "n/a"])
    parts.append(_table(["metric", "law", "cases", "min", "median", "max"], stat_rows))
    if draws:
        corr = draw_correlations(df, draws, metrics)
        parts.append(
            "<h2>Correlation of each metric with each draw</h2><p>Pearson r over the finished "
            "cases (n/a: constant column or fewer than 3 cases).</p>"
        )
        parts.append(_table(["metric", *draws], [[m, *corr[m].values()] for m in metrics]))
    if figures:
        parts.append("<h2>Figures</h2>")
    for fig in figures:
        data = base64.b64encode(fig.path.read_bytes()).decode("ascii")
        parts.append(
            f"<figure><img alt='{html.escape(fig.path.name)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{html.escape(fig.caption)}</figcaption></figure>"
        )
    parts.append(f"<h2>Spec</h2><pre>{html.escape(spec_text)}</pre></body></html>")
    path = out / "report.html"
    path.write_text("\n".join(p for p in parts if p) + "\n", encoding="utf-8")
    return path
