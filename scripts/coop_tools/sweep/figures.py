"""Summary figures of a sweep, from its table (PNG files).

- one grid axis (or more than two): each metric against each axis, a line per law (the mean
  over the other axes and the draws; bars show the spread, min to max, when there is one);
- two grid axes: each metric as a heat map over the two axes, one panel per law, and one map of
  the outcomes (which cases stopped, faulted, were refused or raised);
- Monte Carlo draws: a histogram of each metric, one per law, and the metric against the draw
  it correlates with most (:func:`draw_correlations`), a colour per law.

Only FINISHED cases enter the metric figures; the others are counted in the captions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm, Normalize

__all__ = ["SweepFigure", "draw_correlations", "make_sweep_figures"]

_DPI = 110
_OUTCOME_CODES = {"FINISHED": 0, "STOPPED": 1, "FAULT": 2, "REFUSED": 3, "ERROR": 4, "PENDING": 5}
_HIST_BINS = 20
_LOG_DECADES = 2


@dataclass(frozen=True)
class SweepFigure:
    path: Path
    caption: str


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def _numeric(values: Sequence[object]) -> bool:
    return all(isinstance(v, int | float | np.integer | np.floating) for v in values)


def _axis_values(df: pd.DataFrame, axis: str) -> list[object]:
    return list(dict.fromkeys(df[axis].tolist()))  # spec order, each once


def _line_figure(df: pd.DataFrame, axis: str, metric: str, out: Path) -> SweepFigure:
    ok = df[df["outcome"] == "FINISHED"]
    values = _axis_values(df, axis)
    x = np.asarray(values, dtype=float) if _numeric(values) else np.arange(len(values))
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for law in dict.fromkeys(df["law"]):
        sel = ok[ok["law"] == law]
        grouped = sel.groupby(axis, sort=False)[metric]
        mean = np.array([grouped.mean().get(v, np.nan) for v in values], dtype=float)
        lo = np.array([grouped.min().get(v, np.nan) for v in values], dtype=float)
        hi = np.array([grouped.max().get(v, np.nan) for v in values], dtype=float)
        line = ax.plot(x, mean, marker="o", label=f"law {law}")[0]
        if np.any(hi > lo):
            ax.fill_between(x, lo, hi, alpha=0.15, color=line.get_color())
    if not _numeric(values):
        ax.set_xticks(x, [str(v) for v in values], rotation=30)
    ax.set_xlabel(axis)
    ax.set_ylabel(metric)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / f"line_{_slug(metric)}_vs_{_slug(axis)}.png"
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    n_bad = int((df["outcome"] != "FINISHED").sum())
    return SweepFigure(
        path,
        f"{metric} against {axis}, a line per law (mean over the other parameters; the band "
        f"spans min to max). {n_bad} case(s) not FINISHED are left out.",
    )


def _grid2(df: pd.DataFrame, law: str, axes: tuple[str, str], column: str) -> np.ndarray:
    a_vals, b_vals = _axis_values(df, axes[0]), _axis_values(df, axes[1])
    grid = np.full((len(b_vals), len(a_vals)), np.nan)
    sel = df[df["law"] == law]
    for i, b in enumerate(b_vals):
        for j, a in enumerate(a_vals):
            cell = sel[(sel[axes[0]] == a) & (sel[axes[1]] == b)][column]
            cell = cell.dropna()
            if len(cell):
                grid[i, j] = float(cell.mean())
    return grid


def _heat_figure(
    df: pd.DataFrame, axes: tuple[str, str], column: str, out: Path, *, outcome: bool = False
) -> SweepFigure:
    laws = list(dict.fromkeys(df["law"]))
    a_vals, b_vals = _axis_values(df, axes[0]), _axis_values(df, axes[1])
    data = df.copy()
    if outcome:
        data["_code"] = data["outcome"].map(_OUTCOME_CODES).astype(float)
        column = "_code"
    else:
        data.loc[data["outcome"] != "FINISHED", column] = np.nan
    grids = [_grid2(data, law, axes, column) for law in laws]
    finite = np.concatenate([g[np.isfinite(g)] for g in grids])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if outcome:
        vmin, vmax = 0.0, float(max(_OUTCOME_CODES.values()))
    # Values over more than _LOG_DECADES decades (all > 0): a log colour scale, so that a law
    # whose values are orders of magnitude smaller still shows its structure.
    log = not outcome and vmin > 0.0 and vmax / vmin > 10.0**_LOG_DECADES
    norm = LogNorm(vmin=vmin, vmax=vmax) if log else Normalize(vmin=vmin, vmax=vmax)
    fig, axs = plt.subplots(1, len(laws), figsize=(4.6 * len(laws) + 1.0, 4.0), squeeze=False)
    cmap = plt.get_cmap("tab10" if outcome else "viridis").with_extremes(bad="lightgray")
    im = None
    for ax, law, grid in zip(axs[0], laws, grids, strict=True):
        im = ax.imshow(
            np.ma.masked_invalid(grid),
            origin="lower",
            aspect="auto",
            cmap=cmap,
            norm=norm,
        )
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                v = grid[i, j]
                if outcome:
                    names = [k for k, c in _OUTCOME_CODES.items() if c == v]
                    text = names[0][:4] if names else "?"
                else:
                    text = "x" if not np.isfinite(v) else f"{v:.3g}"
                # Dark text on the light end of the colour map, white on the dark end.
                light = np.isfinite(v) and float(norm(v)) > 0.6 and not outcome
                color = "black" if light or not np.isfinite(v) else "white"
                ax.text(j, i, text, ha="center", va="center", fontsize=7, color=color)
        ax.set_xticks(range(len(a_vals)), [f"{v:g}" if _numeric([v]) else str(v) for v in a_vals])
        ax.set_yticks(range(len(b_vals)), [f"{v:g}" if _numeric([v]) else str(v) for v in b_vals])
        ax.set_xlabel(axes[0])
        ax.set_ylabel(axes[1])
        ax.set_title(f"law {law}")
    if im is not None and not outcome:
        fig.colorbar(im, ax=axs[0].tolist(), label=column + (" (log scale)" if log else ""))
    name = "outcome" if outcome else _slug(column)
    path = out / f"heat_{name}.png"
    fig.savefig(path, dpi=_DPI, bbox_inches="tight")
    plt.close(fig)
    if outcome:
        return SweepFigure(
            path,
            "Outcome of each case (FINI = finished, STOP = stopped by a "
            "monitor, FAUL = fault, REFU = refused, ERRO = raised).",
        )
    return SweepFigure(
        path,
        f"{column} over {axes[0]} x {axes[1]}, one panel per law (mean over the draws); "
        "x marks a case that did not finish.",
    )


def _hist_figure(df: pd.DataFrame, metric: str, out: Path) -> SweepFigure:
    ok = df[(df["outcome"] == "FINISHED") & df[metric].notna()]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    values = ok[metric].to_numpy(dtype=float)
    edges = list(np.histogram_bin_edges(values, bins=_HIST_BINS)) if values.size else _HIST_BINS
    for law in dict.fromkeys(df["law"]):
        sel = ok[ok["law"] == law][metric].to_numpy(dtype=float)
        ax.hist(sel, bins=edges, alpha=0.55, label=f"law {law} ({sel.size} cases)")
    ax.set_xlabel(metric)
    ax.set_ylabel("cases")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / f"hist_{_slug(metric)}.png"
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    n_bad = int((df["outcome"] != "FINISHED").sum())
    return SweepFigure(
        path,
        f"Distribution of {metric} over the Monte Carlo draws, one histogram per law "
        f"({n_bad} case(s) not FINISHED are left out).",
    )


def draw_correlations(
    df: pd.DataFrame, draws: Sequence[str], metrics: Sequence[str]
) -> dict[str, dict[str, float]]:
    """Pearson correlation of each metric with each draw column over the FINISHED cases
    (``{metric: {draw: r}}``; NaN where a column is constant or has fewer than 3 cases)."""
    ok = df[df["outcome"] == "FINISHED"]
    out: dict[str, dict[str, float]] = {}
    for m in metrics:
        row: dict[str, float] = {}
        for d in draws:
            pair = ok[[m, d]].apply(pd.to_numeric, errors="coerce").dropna()
            x, y = pair[d].to_numpy(dtype=float), pair[m].to_numpy(dtype=float)
            ok_shape = len(pair) >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0
            row[d] = float(np.corrcoef(x, y)[0, 1]) if ok_shape else float("nan")
        out[m] = row
    return out


def _scatter_figure(df: pd.DataFrame, metric: str, draw: str, r: float, out: Path) -> SweepFigure:
    ok = df[(df["outcome"] == "FINISHED") & df[metric].notna()]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for law in dict.fromkeys(df["law"]):
        sel = ok[ok["law"] == law]
        ax.scatter(sel[draw].astype(float), sel[metric], s=12, alpha=0.7, label=f"law {law}")
    ax.set_xlabel(draw)
    ax.set_ylabel(metric)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / f"scatter_{_slug(metric)}_vs_{_slug(draw)}.png"
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return SweepFigure(
        path, f"{metric} against the draw it correlates with most, {draw} (Pearson r = {r:.2f})."
    )


def make_sweep_figures(
    df: pd.DataFrame,
    *,
    axes: Sequence[str],
    draws: Sequence[str],
    metrics: Sequence[str],
    out: Path,
) -> list[SweepFigure]:
    """Every summary figure of the table ``df`` into ``out`` (created); returns them in order."""
    out.mkdir(parents=True, exist_ok=True)
    figs: list[SweepFigure] = []
    if df.empty:
        return figs
    if len(axes) == 2:
        a, b = axes[0], axes[1]
        figs.append(_heat_figure(df, (a, b), "outcome", out, outcome=True))
        figs += [_heat_figure(df, (a, b), m, out) for m in metrics]
    elif axes:
        figs += [_line_figure(df, axis, m, out) for m in metrics for axis in axes]
    if draws:
        figs += [_hist_figure(df, m, out) for m in metrics]
        for m, row in draw_correlations(df, draws, metrics).items():
            finite = {d: r for d, r in row.items() if np.isfinite(r)}
            if finite:
                best = max(finite, key=lambda d: abs(finite[d]))
                figs.append(_scatter_figure(df, m, best, finite[best], out))
    return figs
