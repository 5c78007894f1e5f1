"""Report of one run, or of two side by side: ``report.md`` and a self-contained ``report.html``.

Both start with what a reader wants in ten seconds: the run in one line, the verdict table
(:mod:`coop_tools.verdict`: tracking, internal wrench, estimate, legs against stroke and rating,
monitors, with units and pass/warn marks against the scenario's limits), the animation (when
there is one) and the key figures; then the run table, the full metric table grouped by topic
(one column per run) and the other figures. The HTML embeds the PNGs and the GIF as base64 data
URIs, so it can be mailed or archived as one file.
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
from coop_tools.series import DECIMATED, RunSeries, run_steps
from coop_tools.verdict import MARK_TEXT, verdict_rows

__all__ = ["KEY_FIGURES", "flatten_metrics", "run_line", "write_report"]

#: Figures shown right after the verdict (file stems), in this order; the others come last.
KEY_FIGURES = (
    "tracking_error",
    "fig6_internal_wrench_grasp1",
    "estimates",
    "fig7_leg_forces_platform2",
)
ANIMATION_CAPTION = (
    "Animation: the object (box of its true inertia) carried by the platforms, legs coloured by "
    "applied force (red push, blue pull, full colour at the peak rating), desired path (green "
    "dashed) and actual path (orange)."
)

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
p.oneline { font-size: 1.15em; background: #f3f3f3; padding: 0.5em 0.8em; }
td.pass { color: #176317; font-weight: bold; }
td.warn { color: #9a6200; font-weight: bold; }
td.fail { color: #b00020; font-weight: bold; }
h3 { margin-bottom: 0.2em; }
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
        ("steps (present / requested)", lambda s: f"{run_steps(s)} / {s.info.steps}"),
        ("simulated duration [s]", lambda s: _fmt(run_steps(s) * s.info.dt_s)),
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


def run_line(series: RunSeries) -> str:
    """The run in one line: scenario, law, mode, platforms, steps, duration, rate."""
    info = series.info
    steps = run_steps(series)
    rate = 1.0 / info.dt_s if info.dt_s > 0 else math.nan
    return (
        f"{info.scenario}: law {info.law}, {info.mode} run, {len(info.platforms)} platforms "
        f"({', '.join(info.platforms)}), {steps} of {info.steps} steps at "
        f"{rate:g} Hz ({steps * info.dt_s:.3g} s simulated)"
    )


def _verdict(
    series_list: Sequence[RunSeries], metrics_list: Sequence[dict[str, Any]]
) -> tuple[list[str], list[list[tuple[str, str]]]]:
    """Header and rows of the verdict table: cells as (text, css class)."""
    per_run = [verdict_rows(s, m) for s, m in zip(series_list, metrics_list, strict=True)]
    header = ["check"]
    for i in range(len(series_list)):
        col = f" {_COLUMN_NAMES[i]}" if len(series_list) == 2 else ""
        header += [f"value{col}", f"mark{col}"]
    header.append("limit (scenario)")
    rows = []
    for j, first in enumerate(per_run[0]):
        cells = [(first.what, "")]
        for rows_i in per_run:
            r = rows_i[j]
            cells += [(r.value, "num"), (MARK_TEXT[r.mark], r.mark)]
        cells.append((first.limit, ""))
        rows.append(cells)
    return header, rows


def _html_cells(header: list[str], rows: list[list[tuple[str, str]]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for row in rows:
        cells = [f"<th>{html.escape(row[0][0])}</th>"]
        for text, css in row[1:]:
            attr = f' class="{css}"' if css else ""
            cells.append(f"<td{attr}>{html.escape(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _groups(metric_rows: list[list[str]]) -> dict[str, list[list[str]]]:
    """Metric rows grouped by their first key part (``tracking``, ``legs``, ...); the rest: run."""
    out: dict[str, list[list[str]]] = {}
    for row in metric_rows:
        group, _, rest = row[0].partition(".")
        if not rest:
            group, rest = "run", row[0]
        out.setdefault(group, []).append([rest, *row[1:]])
    return out


def _img(path: Path, alt: str) -> str:
    mime = "image/gif" if path.suffix.lower() == ".gif" else "image/png"
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:{mime};base64,{data}" alt="{alt}">'


def write_report(
    series_list: Sequence[RunSeries],
    metrics_list: Sequence[dict[str, Any]],
    figures: Sequence[Path | str],
    out_dir: Path | str,
    *,
    animation: Path | str | None = None,
) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``out_dir``; return both paths.

    ``series_list`` and ``metrics_list`` hold one run, or two (the second is the comparison).
    ``figures`` are PNG files (those of :func:`coop_tools.figures.make_figures`); ``animation``
    a GIF (:func:`coop_tools.animation.render_animation`) shown after the verdict. The Markdown
    links them relative to ``out_dir``, the HTML embeds them.

    Raises:
        ValueError: not one or two runs, or not one metrics dict per run.
        FileNotFoundError: a figure file or the animation does not exist.
    """
    if len(series_list) not in (1, 2) or len(metrics_list) != len(series_list):
        raise ValueError(
            f"expected 1 or 2 runs with one metrics dict each, got {len(series_list)} runs and "
            f"{len(metrics_list)} metrics"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig_paths = [Path(f) for f in figures]
    anim = Path(animation) if animation is not None else None
    for f in [*fig_paths, *([anim] if anim is not None else [])]:
        if not f.is_file():
            raise FileNotFoundError(f"figure {f} does not exist")
    key = sorted(
        (f for f in fig_paths if f.stem in KEY_FIGURES), key=lambda f: KEY_FIGURES.index(f.stem)
    )
    rest = [f for f in fig_paths if f not in key]
    run_rows, metric_rows, headers = _tables(series_list, metrics_list)
    v_header, v_rows = _verdict(series_list, metrics_list)
    groups = _groups(metric_rows)
    title = "Run report: " + " vs ".join(run_rows[0][1:])
    lines = [run_line(s) for s in series_list]
    if len(series_list) == 2:
        lines = [f"{_COLUMN_NAMES[i]}: {text}" for i, text in enumerate(lines)]
    intro = (
        "Metrics in SI units; 'last5s' = the last min(5 s, whole run) of the run; orientation "
        "errors are |log(R R_d^T)|. Marks: pass = inside the scenario's warning level, warn = "
        "between warning level and limit, fail = beyond the limit."
    )
    if len(series_list) == 2:
        intro += " Column A is the first run, B the comparison (dashed in the figures)."
    for s in series_list:
        dec = s.info.extra.get(DECIMATED)
        if isinstance(dec, dict):
            intro += (
                f" The figures of this {dec['steps']}-step run are plotted decimated (one step "
                f"in {dec['every']} and the last); the metrics cover every step."
            )

    md = [f"# {title}", "", *[f"**{text}**  " for text in lines], "", "## Verdict", ""]
    md.append(_md_table(v_header, [[c[0] for c in row] for row in v_rows]))
    md += ["", intro]
    if anim is not None:
        md += ["", f"![{ANIMATION_CAPTION}]({_relative(anim, out)})"]
    md += ["", "## Key figures"]
    for f in key:
        md += ["", f"![{caption(f)}]({_relative(f, out)})", "", f"*{caption(f)}*"]
    md += ["", "## Runs", "", _md_table(["", *headers], run_rows), "", "## All metrics"]
    for group, rows in groups.items():
        md += ["", f"### {group}", "", _md_table(["metric", *headers], rows)]
    md += ["", "## Other figures"]
    for f in rest:
        md += ["", f"![{caption(f)}]({_relative(f, out)})", "", f"*{caption(f)}*"]
    md_path = out / "report.md"
    md_path.write_text("\n".join(md) + "\n", encoding="utf-8")

    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        *[f'<p class="oneline">{html.escape(text)}</p>' for text in lines],
        "<h2>Verdict</h2>",
        _html_cells(v_header, v_rows),
        f"<p>{html.escape(intro)}</p>",
    ]
    if anim is not None:
        text = html.escape(ANIMATION_CAPTION)
        parts.append(f"<figure>{_img(anim, text)}<figcaption>{text}</figcaption></figure>")
    parts.append("<h2>Key figures</h2>")
    figure_html = [
        f"<figure>{_img(f, html.escape(caption(f)))}"
        f"<figcaption>{html.escape(caption(f))}</figcaption></figure>"
        for f in (*key, *rest)
    ]
    parts += figure_html[: len(key)]
    parts += ["<h2>Runs</h2>", _html_table(["", *headers], run_rows), "<h2>All metrics</h2>"]
    for group, rows in groups.items():
        parts += [f"<h3>{html.escape(group)}</h3>", _html_table(["metric", *headers], rows)]
    parts.append("<h2>Other figures</h2>")
    parts += figure_html[len(key) :]
    parts.append("</body></html>")
    html_path = out / "report.html"
    html_path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return md_path, html_path


def _relative(path: Path, base: Path) -> str:
    try:
        return Path(os.path.relpath(path.resolve(), base.resolve())).as_posix()
    except ValueError:  # another drive
        return path.resolve().as_posix()
