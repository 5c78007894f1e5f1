"""Compiled grading rules of the monitors (private): each rule once.

:mod:`.monitors`' check functions call these and build the events (item, value, limit,
message) from what they return; the compiled embedded loop
(``coop_stewart_control.core._loop.monitor_levels``) calls the same kernels for the levels. A
level is 0 OK, 1 WARN, 2 ERROR (``monitors.Level``). NaN is always the worst value and an ERROR.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kernel_cache
from ..model._kernels import kernel

__all__: list[str] = []

kernel_cache.drop_stale(__file__, [__file__])

OK, WARN, ERROR = 0, 1, 2


@kernel
def level_below(value: float, error: float, warn: float) -> int:
    """The level of a value that must stay below ``error`` (WARN above ``warn``; NaN ERROR)."""
    if not value <= error:
        return ERROR
    if value > warn:
        return WARN
    return OK


@kernel
def worst_index(values: np.ndarray, lower: bool) -> int:
    """Index of the worst entry: the first NaN, else the first smallest (``lower``) or largest."""
    best = 0
    for k in range(values.shape[0]):
        v = values[k]
        if v != v:
            return k
        if (v < values[best]) if lower else (v > values[best]):
            best = k
    return best


@kernel
def stroke_grade(margins: np.ndarray, warn_margin_m: float) -> tuple[int, int, float]:
    """``(level, leg index, margin)`` of the smallest stroke margin [m]: ERROR below 0, WARN
    below ``warn_margin_m``."""
    k = worst_index(margins, True)
    v = margins[k]
    if not v >= 0.0:
        return ERROR, k, v
    if v < warn_margin_m:
        return WARN, k, v
    return OK, k, v


@kernel
def cone_grade(
    angles_rad: np.ndarray, limit_rad: float, warn_margin_rad: float
) -> tuple[int, int, float, float, float]:
    """``(level, leg index, angle, limit, warning threshold)`` of the largest joint angle, all
    in degrees: ERROR beyond the limit, WARN within ``warn_margin_rad`` of it."""
    k = worst_index(angles_rad, False)
    value = math.degrees(angles_rad[k])
    limit = math.degrees(limit_rad)
    warn = math.degrees(max(limit_rad - warn_margin_rad, 0.0))
    return level_below(value, limit, warn), k, value, limit, warn


@kernel
def force_grade(
    demand_N: np.ndarray,
    has_demand: bool,
    actual_N: np.ndarray,
    has_actual: bool,
    peak_N: float,
    continuous_N: float,
) -> tuple[int, int, float]:
    """``(level, leg index, force)`` of the actuator forces: ERROR when a demand exceeds the
    peak rating (it was clipped), WARN when an actual (applied, else commanded) force exceeds
    the continuous rating; at OK the largest demand (else actual) force. Without a demand the
    actual forces stand for it."""
    mags = np.abs(demand_N) if has_demand else np.abs(actual_N)
    k = worst_index(mags, False)
    if has_demand and not mags[k] <= peak_N:
        return ERROR, k, mags[k]
    if has_actual:
        act = np.abs(actual_N)
        j = worst_index(act, False)
        if not act[j] <= continuous_N:
            return WARN, j, act[j]
    return OK, k, mags[k]


@kernel
def tracking_grade(
    applied_N: np.ndarray, command_N: np.ndarray, tolerance_N: float
) -> tuple[int, int, float]:
    """``(level, leg index, |applied - commanded|)`` of the worst leg: ERROR above
    ``tolerance_N``."""
    diff = np.abs(applied_N - command_N)
    k = worst_index(diff, False)
    return level_below(diff[k], tolerance_N, tolerance_N), k, diff[k]


@kernel
def norm3(a: np.ndarray, i0: int, b: np.ndarray, sign: float) -> float:
    """``|a[i0:i0+3] + sign b[i0:i0+3]|`` (a force or moment of a stacked wrench)."""
    x = a[i0] + sign * b[i0]
    y = a[i0 + 1] + sign * b[i0 + 1]
    z = a[i0 + 2] + sign * b[i0 + 2]
    return math.sqrt(x * x + y * y + z * z)


@kernel
def pose_errors(
    p: np.ndarray, R: np.ndarray, p_d: np.ndarray, R_d: np.ndarray
) -> tuple[float, float]:
    """``(|p - p_d|, |log(R R_d^T)|)`` [m, rad]; the angle by the atan2 form, accurate near 0
    and pi."""
    e_p = math.sqrt((p[0] - p_d[0]) ** 2 + (p[1] - p_d[1]) ** 2 + (p[2] - p_d[2]) ** 2)
    M = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            M[r, c] = R[r, 0] * R_d[c, 0] + R[r, 1] * R_d[c, 1] + R[r, 2] * R_d[c, 2]
    s = 0.5 * math.sqrt(
        (M[2, 1] - M[1, 2]) ** 2 + (M[0, 2] - M[2, 0]) ** 2 + (M[1, 0] - M[0, 1]) ** 2
    )
    return e_p, math.atan2(s, 0.5 * (M[0, 0] + M[1, 1] + M[2, 2] - 1.0))


def load() -> None:
    """Load every grading kernel now (from the cache), with the argument types the monitors
    pass: the checked monitor paths call them from Python, and a node that did not load them
    at construction would load them at its first ``/diagnostics`` step, in the loop."""
    z3, z6, eye = np.zeros(3), np.zeros(6), np.eye(3)
    level_below(0.0, 1.0, 0.5)
    stroke_grade(z6, 0.0)
    cone_grade(z6, 1.0, 0.1)
    force_grade(z6, True, z6, True, 1.0, 1.0)
    tracking_grade(z6, z6, 1.0)
    norm3(z6, 0, z6, -1.0)
    pose_errors(z3, eye, z3, eye)
