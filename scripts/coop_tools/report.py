"""Report of one run, or of two side by side: ``report.md`` and a self-contained ``report.html``.

Both state scenario, law and mode of each run, the metrics table (one column per run) and the
figures with their captions; the HTML embeds the PNGs as base64 data URIs, so it can be mailed
or archived as one file.
"""

from __future__ import annotations

import base64
import html
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from coop_tools.figures import caption, run_label
from coop_tools.series import RunSeries

__all__ = ["flatten_metrics", "write_report"]

#: Metrics shown in the "Runs" table rather than in the metrics table.
_RUN_KEYS = ("scenario", "law", "mode", "platforms")
_SIG_DIGITS = 6
_COLUMN_NAMES = ("A", "B")
_CSS = """
body { font-family: sans-serif; max-width: 60em; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; }
td.num { text-align: right; font-family: monospace; }
figure { margin: 2em 0; }
figure img { max-width: 100%; }
figcaption { font-style: italic; }
"""


def flatten_metrics(metrics: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested metrics as ``{"tracking.pos_err_final_m": value, ...}`` (insertion order)."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten_metrics(value, f"{name}."))
        else:
            out[name] = value
    return out


def _fmt(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{_SIG_DIGITS}g}" if math.isfinite(value) else "n/a"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _tables(
    series_list: Sequence[RunSeries], metrics_list: Sequence[dict[str, Any]]
) -> tuple[list[list[str]], list[list[str]], list[str]]:
    """Rows of the run table and of the metrics table, and the column headers."""
    headers = [_COLUMN_NAMES[i] for i in range(len(series_list))]
    other = series_list[1] if len(series_list) == 2 else None
    labels = [run_label(series_list[0], other)]
    if other is not None:
        labels.append(run_label(other, series_list[0]))
    run_rows = [["run", *labels]]
    for key, getter in (
        ("scenario", lambda s: s.info.scenario),
        ("law", lambda s: s.info.law),
        ("mode", lambda s: s.info.mode),
        ("platforms", lambda s: ", ".join(s.info.platforms)),
        ("dt [s]", lambda s: _fmt(s.info.dt_s)),
        ("steps (present / requested)", lambda s: f"{s.n_steps} / {s.info.steps}"),
        ("simulated duration [s]", lambda s: _fmt(s.n_steps * s.info.dt_s)),
    ):
        run_rows.append([key, *(str(getter(s)) for s in series_list)])
    flat = [flatten_metrics(m) for m in metrics_list]
    keys: list[str] = []
    for f in flat:
        keys += [k for k in f if k not in keys and k not in _RUN_KEYS]
    metric_rows = [[k, *(_fmt(f.get(k)) for f in flat)] for k in keys]
    return run_rows, metric_rows, headers


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for row in rows:
        cells = [f"<th>{html.escape(row[0])}</th>"]
        cells += [
            f'<td class="num">{html.escape(c)}</td>'
            if _looks_numeric(c)
            else f"<td>{html.escape(c)}</td>"
            for c in row[1:]
        ]
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_report(
    series_list: Sequence[RunSeries],
    metrics_list: Sequence[dict[str, Any]],
    figures: Sequence[Path | str],
    out_dir: Path | str,
) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``out_dir``; return both paths.

    ``series_list`` and ``metrics_list`` hold one run, or two (the second is the comparison).
    ``figures`` are PNG files (those of :func:`coop_tools.figures.make_figures`); the Markdown
    links them relative to ``out_dir``, the HTML embeds them.

    Raises:
        ValueError: not one or two runs, or not one metrics dict per run.
        FileNotFoundError: a figure file does not exist.
    """
    if len(series_list) not in (1, 2) or len(metrics_list) != len(series_list):
        raise ValueError(
            f"expected 1 or 2 runs with one metrics dict each, got {len(series_list)} runs and "
            f"{len(metrics_list)} metrics"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig_paths = [Path(f) for f in figures]
    for f in fig_paths:
        if not f.is_file():
            raise FileNotFoundError(f"figure {f} does not exist")
    run_rows, metric_rows, headers = _tables(series_list, metrics_list)
    title = "Run report: " + " vs ".join(run_rows[0][1:])
    intro = (
        "Metrics in SI units; 'last5s' = the last min(5 s, whole run) of the run; orientation "
        "errors are |log(R R_d^T)|."
    )
    if len(series_list) == 2:
        intro += " Column A is the first run, B the comparison (dashed in the figures)."

    md = [f"# {title}", "", intro, "", "## Runs", "", _md_table(["", *headers], run_rows)]
    md += ["", "## Metrics", "", _md_table(["metric", *headers], metric_rows), "", "## Figures"]
    for f in fig_paths:
        text = caption(f)
        md += ["", f"![{text}]({_relative(f, out)})", "", f"*{text}*"]
    md_path = out / "report.md"
    md_path.write_text("\n".join(md) + "\n", encoding="utf-8")

    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f"<p>{html.escape(intro)}</p>",
        "<h2>Runs</h2>",
        _html_table(["", *headers], run_rows),
        "<h2>Metrics</h2>",
        _html_table(["metric", *headers], metric_rows),
        "<h2>Figures</h2>",
    ]
    for f in fig_paths:
        data = base64.b64encode(f.read_bytes()).decode("ascii")
        text = html.escape(caption(f))
        parts.append(
            f'<figure><img src="data:image/png;base64,{data}" alt="{text}">'
            f"<figcaption>{text}</figcaption></figure>"
        )
    parts.append("</body></html>")
    html_path = out / "report.html"
    html_path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return md_path, html_path


def _relative(path: Path, base: Path) -> str:
    try:
        return Path(os.path.relpath(path.resolve(), base.resolve())).as_posix()
    except ValueError:  # another drive
        return path.resolve().as_posix()
