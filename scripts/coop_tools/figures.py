"""Figures of a run (PNG, matplotlib's Agg canvas, no pyplot state): the paper's Figs. 2-7 and more.

:func:`make_figures` draws one run, or two overlaid (the second is the comparison: dashed, with
a legend naming each run). The paper's figures: object x, y, z against the desired path
(Figs. 2, 3, 4), Z-Y-X Euler angles against the desired ones (Fig. 5), the internal force and
moment between the object and manipulator 1 (Fig. 6) and the leg forces of manipulator 2
(Fig. 7). Beyond the paper: tracking errors on a log scale, each estimated parameter against its
true value, the internal wrench in physical coordinates (squeeze, shear, torsion, bending), leg
lengths against the stroke limits and cond(H) of each platform. :func:`caption` gives the
caption of a figure file.

The figures draw every row of the series they are given; ``scripts/coop sim`` gives them a
:class:`~coop_tools.series.Decimator` series for a long run (at most about
:data:`~coop_tools.series.PLOT_ROWS_MAX` rows: every d-th step and the last), and the report
says so.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.typing import LineStyleType
from numpy.typing import NDArray
from tqdm import tqdm

from coop_tools import forked
from coop_tools.bag import COND_H_WARN
from coop_tools.metrics import (
    THETA_NAMES,
    THETA_UNITS,
    euler_zyx_rad,
    internal_physical,
    orientation_error_rad,
    position_error_m,
    theta_true_series,
)
from coop_tools.series import RunSeries

__all__ = ["CAPTIONS", "caption", "make_figures", "run_label"]

F64 = NDArray[np.float64]

#: File stem -> caption (with the paper's figure number where it has one).
CAPTIONS: dict[str, str] = {
    "fig2_object_x": "Fig. 2: object CoM position x (world) and its desired value.",
    "fig3_object_y": "Fig. 3: object CoM position y (world) and its desired value.",
    "fig4_object_z": "Fig. 4: object CoM position z (world) and its desired value.",
    "fig5_euler_zyx": "Fig. 5: object orientation as Z-Y-X Euler angles (yaw alpha, pitch beta, "
    "roll gamma) and the desired ones.",
    "fig6_internal_wrench_grasp1": "Fig. 6: internal force and moment between the object and "
    "manipulator 1 (F_int = P F_e at grasp 1, world axes, moment about the grasp point).",
    "fig7_leg_forces_platform2": "Fig. 7: applied leg forces of manipulator 2, with the "
    "continuous (dashed) and peak (dotted) actuator ratings where the forces come near them.",
    "tracking_error": "Tracking error on a log scale: position |p - p_d| and orientation "
    "|log(R R_d^T)| (not in the paper).",
    "estimates": "Estimated object parameters theta_hat (mass and inertia-matrix entries, body "
    "frame) against their true values (not in the paper).",
    "internal_physical": "Internal wrench at grasp 1 in physical coordinates along the grasp "
    "line e = (r_2 - r_1)/|r_2 - r_1|: squeeze e.f_1, shear |(I - e e^T) f_1|, torsion e.tau_1, "
    "bending |(I - e e^T) tau_1| (PHYSICS.md section 2; not in the paper).",
    "leg_lengths": "Leg lengths of every platform against the stroke limits (dashed) "
    "(not in the paper).",
    "cond_H": "Condition number of each platform's force map H (moment rows scaled by the "
    "platform radius), with the diagnostics warning threshold (not in the paper).",
}

FIG_SIZE_IN = (8.0, 4.5)
FIG_SIZE_TALL_IN = (8.0, 8.0)
DPI = 110
RUN_STYLES: tuple[LineStyleType, ...] = ("-", "--")
RUN_COLORS = ("tab:blue", "tab:orange")  # for plots of one quantity per run
DESIRED_STYLES: tuple[LineStyleType, ...] = (":", "-.")
DESIRED_STYLE = {"color": "black", "linestyle": ":", "linewidth": 1.2}
COMPONENT_COLORS = ("tab:red", "tab:green", "tab:blue")
LEG_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
#: Nonpositive values are not drawn on log axes (an error of exactly zero).
_LOG_FLOOR = 0.0


def caption(path: Path | str) -> str:
    """Caption of a figure file made by :func:`make_figures` (its stem names it)."""
    return CAPTIONS.get(Path(path).stem, Path(path).stem)


def run_label(series: RunSeries, other: RunSeries | None = None) -> str:
    """``scenario / law`` of a run, plus its mode when that is what tells two runs apart."""
    info = series.info
    label = f"{info.scenario} / {info.law}"
    if other is not None and (other.info.scenario, other.info.law) == (info.scenario, info.law):
        label += f" / {info.mode}"
    return label


def _new(title: str, rows: int = 1, cols: int = 1, *, tall: bool = False) -> tuple[Figure, F64]:
    fig = Figure(figsize=FIG_SIZE_TALL_IN if tall else FIG_SIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.asarray(fig.subplots(rows, cols, sharex=True, squeeze=False), dtype=object)
    fig.suptitle(title)
    for ax in axes[-1, :]:
        ax.set_xlabel("t [s]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    return fig, axes


def _save(fig: Figure, out_dir: Path, stem: str) -> Path:
    path = out_dir / f"{stem}.png"
    fig.savefig(path)
    return path


def _same_desired(a: RunSeries, b: RunSeries) -> bool:
    return (
        a.n_steps == b.n_steps
        and a.info.dt_s == b.info.dt_s
        and np.array_equal(a.p_d_W, b.p_d_W)
        and np.array_equal(a.q_d_WO, b.q_d_WO)
    )


class _Runs:
    """The runs to draw with their labels and line styles."""

    def __init__(self, series: RunSeries, compare: RunSeries | None) -> None:
        self.runs = [series] if compare is None else [series, compare]
        self.labels = [run_label(series, compare)]
        if compare is not None:
            self.labels.append(run_label(compare, series))
            if self.labels[0] == self.labels[1]:
                self.labels = [f"{self.labels[0]} (A)", f"{self.labels[1]} (B)"]
        self.compare = compare is not None
        self.desired = [series] if compare is None or _same_desired(series, compare) else self.runs

    def items(self) -> list[tuple[RunSeries, str, LineStyleType, str]]:
        """(series, label, line style, colour) per run."""
        return list(zip(self.runs, self.labels, RUN_STYLES, RUN_COLORS, strict=False))

    def desired_items(self) -> list[tuple[RunSeries, str, LineStyleType]]:
        """(series, label, line style) of each distinct desired path (black)."""
        if len(self.desired) == 1:
            return [(self.desired[0], "desired", DESIRED_STYLES[0])]
        return [
            (s, f"desired ({lab})", st)
            for s, lab, st in zip(self.runs, self.labels, DESIRED_STYLES, strict=False)
        ]

    def style_legend(self, ax: Axes, extra: Sequence[Line2D] = ()) -> None:
        """Legend of line styles = runs (when comparing) plus ``extra`` handles."""
        handles = list(extra)
        if self.compare:
            handles += [
                Line2D([], [], color="0.3", linestyle=st, label=lab)
                for _, lab, st, _ in self.items()
            ]
        if handles:
            ax.legend(handles=handles, fontsize="small")


def _position(runs: _Runs, axis: int, fig_no: int, out: Path) -> Path:
    name = "xyz"[axis]
    fig, axes = _new(f"Fig. {fig_no}: object position {name} vs desired")
    ax = axes[0, 0]
    for s, lab, st, col in runs.items():
        ax.plot(s.t, s.p_W[:, axis], linestyle=st, color=col, label=f"{name} ({lab})")
    for s, lab, st in runs.desired_items():
        ax.plot(s.t, s.p_d_W[:, axis], **{**DESIRED_STYLE, "linestyle": st}, label=lab)
    ax.set_ylabel(f"{name} [m]")
    ax.legend(fontsize="small")
    return _save(fig, out, f"fig{fig_no}_object_{name}")


def _euler(runs: _Runs, out: Path) -> Path:
    fig, axes = _new("Fig. 5: object Z-Y-X Euler angles vs desired", 3, 1, tall=True)
    names = ("yaw alpha", "pitch beta", "roll gamma")
    for s, lab, st, col in runs.items():
        ang = euler_zyx_rad(s.q_WO)
        for j in range(3):
            axes[j, 0].plot(s.t, ang[:, j], linestyle=st, color=col, label=lab)
    for s, lab, st in runs.desired_items():
        ang_d = euler_zyx_rad(s.q_d_WO)
        for j in range(3):
            axes[j, 0].plot(s.t, ang_d[:, j], **{**DESIRED_STYLE, "linestyle": st}, label=lab)
    for j in range(3):
        axes[j, 0].set_ylabel(f"{names[j]} [rad]")
    axes[0, 0].legend(fontsize="small")
    return _save(fig, out, "fig5_euler_zyx")


def _internal_grasp1(runs: _Runs, out: Path) -> Path:
    fig, axes = _new(
        "Fig. 6: internal force and moment, object - manipulator 1 (world)", 2, 1, tall=True
    )
    for s, _, st, _ in runs.items():
        for j in range(3):
            c = COMPONENT_COLORS[j]
            axes[0, 0].plot(s.t, s.F_int[:, 0, j], linestyle=st, color=c)
            axes[1, 0].plot(s.t, s.F_int[:, 0, 3 + j], linestyle=st, color=c)
    axes[0, 0].set_ylabel("internal force [N]")
    axes[1, 0].set_ylabel("internal moment [N m]")
    for row, names in ((0, ("f_x", "f_y", "f_z")), (1, ("tau_x", "tau_y", "tau_z"))):
        handles = [
            Line2D([], [], color=c, label=n) for c, n in zip(COMPONENT_COLORS, names, strict=True)
        ]
        runs.style_legend(axes[row, 0], handles)
    return _save(fig, out, "fig6_internal_wrench_grasp1")


def _legs_platform2(runs: _Runs, out: Path) -> Path | None:
    base = runs.runs[0]
    if base.n_platforms < 2:
        return None
    name = base.info.platforms[1]
    fig, axes = _new(f"Fig. 7: leg forces of manipulator 2 ({name})", 3, 2, tall=True)
    for s, lab, st, _ in runs.items():
        for j in range(6):
            ax = axes[j // 2, j % 2]
            ax.plot(s.t, s.leg_force[:, 1, j], linestyle=st, color=LEG_COLORS[j], label=lab)
    f_cont, f_peak = base.info.force_continuous_N[1], base.info.force_peak_N[1]
    for j in range(6):
        ax = axes[j // 2, j % 2]
        ax.set_ylabel(f"F leg{j + 1} [N]")
        y_lim = ax.get_ylim()  # the ratings show only where the forces come near them
        for sign in (-1.0, 1.0):
            ax.axhline(sign * f_cont, color="0.5", linestyle="--", linewidth=0.8)
            ax.axhline(sign * f_peak, color="0.5", linestyle=":", linewidth=0.8)
        ax.set_ylim(y_lim)
    runs.style_legend(axes[0, 0])
    return _save(fig, out, "fig7_leg_forces_platform2")


def _semilogy(ax: Axes, t: F64, y: F64, **kwargs: object) -> None:
    ax.semilogy(t, np.where(y > _LOG_FLOOR, y, np.nan), **kwargs)


def _tracking_error(runs: _Runs, out: Path) -> Path:
    fig, axes = _new("Tracking error (log scale)", 2, 1, tall=True)
    for s, lab, st, col in runs.items():
        _semilogy(axes[0, 0], s.t, position_error_m(s), linestyle=st, color=col, label=lab)
        _semilogy(axes[1, 0], s.t, orientation_error_rad(s), linestyle=st, color=col, label=lab)
    axes[0, 0].set_ylabel("|p - p_d| [m]")
    axes[1, 0].set_ylabel("|log(R R_d^T)| [rad]")
    for ax in axes[:, 0]:
        ax.legend(fontsize="small")
    return _save(fig, out, "tracking_error")


def _estimates(runs: _Runs, out: Path) -> Path:
    fig, axes = _new("Estimated object parameters vs true values", 4, 2, tall=True)
    trues = [theta_true_series(s.info, s.n_steps) for s in runs.runs]
    same_true = len(trues) == 1 or np.array_equal(trues[0], trues[1])
    for r, (s, lab, st, col) in enumerate(runs.items()):
        for j in range(7):
            ax = axes[j // 2, j % 2]
            ax.plot(s.t, s.theta_hat[:, j], linestyle=st, color=col, label=f"estimate ({lab})")
            if r == 0 or not same_true:
                label = "true" if same_true else f"true ({lab})"
                style = {**DESIRED_STYLE, "linestyle": DESIRED_STYLES[r]}
                ax.plot(s.t, trues[r][:, j], **style, label=label)
    for j in range(7):
        axes[j // 2, j % 2].set_ylabel(f"{THETA_NAMES[j]} [{THETA_UNITS[j]}]")
    axes[0, 0].legend(fontsize="small")
    spare = axes[3, 1]
    spare.axis("off")
    axes[2, 1].set_xlabel("t [s]")
    axes[2, 1].xaxis.set_tick_params(labelbottom=True)
    return _save(fig, out, "estimates")


def _internal_physical(runs: _Runs, out: Path) -> Path | None:
    if runs.runs[0].n_platforms < 2:
        return None
    fig, axes = _new("Internal wrench at grasp 1, physical coordinates", 4, 1, tall=True)
    rows = (
        ("squeeze", "squeeze e.f_1 [N]"),
        ("shear", "|shear| [N]"),
        ("torsion", "torsion e.tau_1 [N m]"),
        ("bending", "|bending| [N m]"),
    )
    for s, lab, st, col in runs.items():
        phys = internal_physical(s, 0, 1)
        for j, (key, _) in enumerate(rows):
            axes[j, 0].plot(s.t, phys[key], linestyle=st, color=col, label=lab)
    for j, (_, ylabel) in enumerate(rows):
        axes[j, 0].set_ylabel(ylabel)
    axes[0, 0].legend(fontsize="small")
    return _save(fig, out, "internal_physical")


def _leg_lengths(runs: _Runs, out: Path) -> Path:
    base = runs.runs[0]
    n = base.n_platforms
    fig, axes = _new("Leg lengths vs stroke limits", n, 1, tall=n > 1)
    for s, _, st, _ in runs.items():
        for i in range(min(n, s.n_platforms)):
            for j in range(6):
                axes[i, 0].plot(s.t, s.leg_length[:, i, j], linestyle=st, color=LEG_COLORS[j])
    for i in range(n):
        ax = axes[i, 0]
        ax.axhline(base.info.leg_min_m[i], color="black", linestyle="--", linewidth=0.9)
        ax.axhline(base.info.leg_max_m[i], color="black", linestyle="--", linewidth=0.9)
        ax.set_ylabel(f"{base.info.platforms[i]} l [m]")
    handles = [Line2D([], [], color=c, label=f"leg{j + 1}") for j, c in enumerate(LEG_COLORS)]
    handles.append(Line2D([], [], color="black", linestyle="--", label="stroke limits"))
    runs.style_legend(axes[0, 0], handles)
    return _save(fig, out, "leg_lengths")


def _cond(runs: _Runs, out: Path) -> Path:
    fig, axes = _new("cond(H) of each platform")
    ax = axes[0, 0]
    colors = LEG_COLORS
    for s, _, st, _ in runs.items():
        for i in range(s.n_platforms):
            _semilogy(ax, s.t, s.cond_H[:, i], linestyle=st, color=colors[i % len(colors)])
    ax.axhline(COND_H_WARN, color="black", linestyle=":", linewidth=1.0)
    ax.set_ylabel("cond(H) [-]")
    handles = [
        Line2D([], [], color=colors[i % len(colors)], label=name)
        for i, name in enumerate(runs.runs[0].info.platforms)
    ]
    handles.append(Line2D([], [], color="black", linestyle=":", label=f"warning {COND_H_WARN:g}"))
    runs.style_legend(ax, handles)
    return _save(fig, out, "cond_H")


def _makers(runs: _Runs, out: Path) -> list[Callable[[], Path | None]]:
    """One drawing function per figure, in the order of :data:`CAPTIONS`."""
    return [
        lambda: _position(runs, 0, 2, out),
        lambda: _position(runs, 1, 3, out),
        lambda: _position(runs, 2, 4, out),
        lambda: _euler(runs, out),
        lambda: _internal_grasp1(runs, out),
        lambda: _legs_platform2(runs, out),
        lambda: _tracking_error(runs, out),
        lambda: _estimates(runs, out),
        lambda: _internal_physical(runs, out),
        lambda: _leg_lengths(runs, out),
        lambda: _cond(runs, out),
    ]


def _draw(job: tuple[_Runs, Path], index: int) -> Path | None:
    """Figure ``index`` of :data:`CAPTIONS` (a piece of :func:`coop_tools.forked.run`)."""
    runs, out = job
    return _makers(runs, out)[index]()


def make_figures(
    series: RunSeries,
    out_dir: Path | str,
    compare: RunSeries | None = None,
    *,
    progress: bool = False,
    workers: int | None = None,
) -> list[Path]:
    """Draw every figure of ``series`` (overlaid with ``compare`` if given) into ``out_dir``.

    Returns the PNG paths in the order of :data:`CAPTIONS`. ``progress`` shows a tqdm bar.
    ``workers`` (default :func:`coop_tools.forked.workers`): the figures are drawn by that
    many forked processes, each a figure at a time (matplotlib draws in one thread, and a
    figure of a long run takes about a second); 1 draws them here. The files are the same
    either way.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = _Runs(series, compare)
    n_figures = len(CAPTIONS)
    n = forked.workers(n_figures) if workers is None else max(1, min(workers, n_figures))
    with tqdm(
        total=n_figures, desc="figures", unit="fig", disable=not progress, leave=False
    ) as bar:
        drawn = forked.run(_draw, (runs, out), n_figures, n, done=bar.update)
    return [p for p in drawn if p is not None]
