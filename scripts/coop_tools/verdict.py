"""The ten-second verdict of a run: a few numbers against the scenario's own limits.

:func:`scenario_limits` takes the limits a reader judges a run by from the scenario (the monitors'
bounds and warning fractions, actuator ratings, stroke margin, cond(H) limit);
:func:`coop_tools.sim.run_info` stores them in ``RunInfo.extra["limits"]`` so every bag carries
them. :func:`verdict_rows` compares a run's metrics with them. Marks: ``pass`` (inside the warning
level), ``warn`` (between warning level and limit), ``fail`` (beyond the limit), ``info`` (no
limit to judge by, e.g. the estimate, or a bag without limits).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from coop_stewart_sim.scenario import Scenario

from coop_tools.series import RunSeries, run_steps

__all__ = ["MARK_TEXT", "Mark", "VerdictRow", "scenario_limits", "verdict_rows"]

Mark = Literal["pass", "warn", "fail", "info"]
#: How a mark is printed (symbol and word, so it reads without colour).
MARK_TEXT: dict[str, str] = {
    "pass": "\u2714 pass",
    "warn": "\u26a0 warn",
    "fail": "\u2718 fail",
    "info": "\u2013",
}


@dataclass(frozen=True)
class VerdictRow:
    """One line of the verdict: what, the run's value (with unit), the limit, the mark."""

    what: str
    value: str
    limit: str
    mark: Mark


def scenario_limits(scn: Scenario) -> dict[str, float]:
    """The limits of ``scn`` that the verdict uses (SI units, JSON-able)."""
    mon = scn.monitors
    hx = [scn.hexapod_of(i) for i in range(len(scn.platforms))]
    return {
        "tracking_position_max_m": mon.tracking.position_max_m,
        "tracking_orientation_max_rad": mon.tracking.orientation_max_rad,
        "tracking_warn_fraction": mon.tracking.warn_fraction,
        "internal_wrench_force_max_N": mon.internal_wrench.force_max_N,
        "internal_wrench_moment_max_Nm": mon.internal_wrench.moment_max_Nm,
        "internal_wrench_warn_fraction": mon.internal_wrench.warn_fraction,
        "internal_error_force_max_N": mon.internal_error.force_max_N,
        "internal_error_moment_max_Nm": mon.internal_error.moment_max_Nm,
        "internal_error_warn_fraction": mon.internal_error.warn_fraction,
        "stroke_warn_margin_m": mon.stroke.warn_margin_m,
        "force_continuous_N": min(h.force_continuous_N for h in hx),
        "force_peak_N": min(h.force_peak_N for h in hx),
        "cond_max": min(h.cond_max for h in hx),
        "cond_warn_fraction": mon.cond_H.warn_fraction,
    }


def _num(tree: dict[str, Any], path: str) -> float | None:
    node: Any = tree
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return float(node) if isinstance(node, int | float) and not isinstance(node, bool) else None


def _upper(value: float | None, limit: float | None, warn_at: float | None) -> Mark:
    """Mark of a value that must stay below ``limit`` (WARN above ``warn_at``)."""
    if value is None or limit is None:
        return "info"
    if value > limit:
        return "fail"
    return "warn" if warn_at is not None and value > warn_at else "pass"


def _fmt(value: float | None, unit: str, scale: float = 1.0, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value * scale:.{digits}g} {unit}"


def verdict_rows(series: RunSeries, metrics: dict[str, Any]) -> list[VerdictRow]:
    """The verdict of one run; limits from ``series.info.extra["limits"]`` (else ``info``)."""
    lim: dict[str, float] = dict(series.info.extra.get("limits") or {})

    def limit(key: str) -> float | None:
        value = lim.get(key)
        return float(value) if isinstance(value, int | float) else None

    def frac(key: str, fkey: str) -> float | None:
        a, f = limit(key), limit(fkey)
        return None if a is None or f is None else a * f

    rows: list[VerdictRow] = []
    done, asked = run_steps(series), series.info.steps
    rows.append(
        VerdictRow(
            "steps completed",
            f"{done} of {asked}",
            f"{asked}",
            "pass" if done >= asked else "fail",
        )
    )
    pos = _num(metrics, "tracking.pos_err_max_last5s_m")
    pmax = limit("tracking_position_max_m")
    rows.append(
        VerdictRow(
            "tracking: max position error, last 5 s",
            _fmt(pos, "mm", 1e3),
            _fmt(pmax, "mm", 1e3),
            _upper(pos, pmax, frac("tracking_position_max_m", "tracking_warn_fraction")),
        )
    )
    ori = _num(metrics, "tracking.ori_err_max_last5s_rad")
    omax = limit("tracking_orientation_max_rad")
    rows.append(
        VerdictRow(
            "tracking: max orientation error, last 5 s",
            _fmt(ori, "mrad", 1e3),
            _fmt(omax, "mrad", 1e3),
            _upper(ori, omax, frac("tracking_orientation_max_rad", "tracking_warn_fraction")),
        )
    )
    for what, metric, key, unit in (
        ("internal wrench: max |f|, last 5 s", "force_max_last5s_N", "force_max_N", "N"),
        ("internal wrench: max |tau|, last 5 s", "moment_max_last5s_Nm", "moment_max_Nm", "N m"),
    ):
        value = _num(metrics, f"internal_wrench.{metric}")
        bound = limit(f"internal_wrench_{key}")
        warn = frac(f"internal_wrench_{key}", "internal_wrench_warn_fraction")
        rows.append(
            VerdictRow(what, _fmt(value, unit), _fmt(bound, unit), _upper(value, bound, warn))
        )
    for what, metric, key, unit in (
        (
            "internal wrench error: max |f|, last 5 s",
            "error_force_max_last5s_N",
            "force_max_N",
            "N",
        ),
        (
            "internal wrench error: max |tau|, last 5 s",
            "error_moment_max_last5s_Nm",
            "moment_max_Nm",
            "N m",
        ),
    ):
        value = _num(metrics, f"internal_wrench.{metric}")
        bound = limit(f"internal_error_{key}")
        warn = frac(f"internal_error_{key}", "internal_error_warn_fraction")
        rows.append(
            VerdictRow(what, _fmt(value, unit), _fmt(bound, unit), _upper(value, bound, warn))
        )
    mass_rel = _num(metrics, "estimate.mass_err_final_rel")
    inertia_rel = _num(metrics, "estimate.inertia_err_final_rel")
    rows.append(
        VerdictRow(
            "estimate: final mass / inertia error (relative)",
            f"{_fmt(mass_rel, '%', 100.0)} / {_fmt(inertia_rel, '%', 100.0)}",
            "no limit (adaptation need not converge)",
            "info",
        )
    )
    margin = _num(metrics, "legs.stroke_margin_min_m")
    warn_margin = limit("stroke_warn_margin_m")
    stroke_mark: Mark = "info"
    if margin is not None and warn_margin is not None:
        stroke_mark = "fail" if margin <= 0.0 else "warn" if margin < warn_margin else "pass"
    rows.append(
        VerdictRow(
            "legs: min stroke margin",
            _fmt(margin, "mm", 1e3),
            f"> {_fmt(warn_margin, 'mm', 1e3)} (warning margin)",
            stroke_mark,
        )
    )
    force = _num(metrics, "legs.force_abs_max_N")
    cont, peak = limit("force_continuous_N"), limit("force_peak_N")
    rows.append(
        VerdictRow(
            "legs: max |force|",
            _fmt(force, "N", digits=4),
            f"{_fmt(cont, 'N', digits=4)} continuous, {_fmt(peak, 'N', digits=4)} peak",
            _upper(force, peak, cont),
        )
    )
    cond = _num(metrics, "cond_H_max")
    cmax = limit("cond_max")
    rows.append(
        VerdictRow(
            "legs: max cond(H)",
            _fmt(cond, ""),
            _fmt(cmax, ""),
            _upper(cond, cmax, frac("cond_max", "cond_warn_fraction")),
        )
    )
    rows.append(_monitors_row(series))
    return rows


def _monitors_row(series: RunSeries) -> VerdictRow:
    summary = series.info.extra.get("monitor_summary")
    if not isinstance(summary, list):
        return VerdictRow(
            "monitors that fired", "not in this bag (see /diagnostics)", "none", "info"
        )
    if not summary:
        return VerdictRow("monitors that fired", "none", "none", "pass")
    names = []
    worst: Mark = "warn"
    for entry in summary:
        if not isinstance(entry, dict):
            continue
        event = entry.get("worst", entry)
        if not isinstance(event, dict):
            continue
        who = "/".join(str(x) for x in (event.get("monitor"), event.get("platform")) if x)
        names.append(f"{who} ({event.get('level', '?')})")
        if event.get("level") == "ERROR":
            worst = "fail"
    return VerdictRow("monitors that fired", ", ".join(names) or "?", "none", worst)
