"""Compiled levels of the monitors (private): what each monitor's level is at one step, without
its event.

:mod:`.monitors` builds the events (item, value, limit, message) of a step with the rules of
:mod:`._grading`; the kernels here give the same levels from the same rules in one compiled
call, for the two places that need only the levels:

* :func:`monitor_levels`, every monitor of the whole system, is how the compiled embedded loop
  (``coop_stewart_control.core._loop``) decides whether a step needs the Python monitors;
* :func:`platform_worst`, :func:`coordinator_worst`, :func:`internal_worst` and
  :func:`position_worst`, each node's share (as ``monitors.platform_report`` and the other
  ``*_report`` functions judge it), are how a node decides whether it needs its report
  (:class:`.monitors.MonitorGate`).

Both are made of the same share kernels (:func:`workspace_levels`, :func:`force_level`,
:func:`tracking_act_level`, :func:`wrench_level`, :func:`tracking_level`). The thresholds come
as two arrays, :func:`level_config`'s ``mc`` (the scenario's monitor configuration) and ``ml``
(each platform's limits). A level is 0 OK, 1 WARN, 2 ERROR; NaN is an ERROR.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import kernel_cache
from ..model import _kernels as pk
from ..model._kernels import kernel
from . import _grading as gr

__all__: list[str] = []

kernel_cache.drop_stale(__file__, [pk.__file__, gr.__file__, __file__])

# ---- monitor configuration array ``mc`` ----
MC_STROKE_ON = 0
MC_STROKE_WARN_M = 1
MC_CONE_ON = 2
MC_CONE_WARN_RAD = 3
MC_COND_ON = 4
MC_COND_FRAC = 5
MC_FORCE_ON = 6
MC_TRACK_ACT_ON = 7
MC_TRACK_ACT_TOL = 8
MC_IW = 9  # on, force max, moment max, warn fraction
MC_IE = 13  # the same for internal_error
MC_TRACKING = 17  # on, position max, orientation max, warn fraction
MC_SIZE = 21
# ---- per-platform limits ``ml`` (N, ML_SIZE) ----
ML_BASE_CONE = 0
ML_TOP_CONE = 1
ML_COND = 2
ML_PEAK = 3
ML_CONT = 4
ML_SIZE = 5


def level_config(cfg: Any, models: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """``(mc, ml)`` of a :class:`~.monitor_config.MonitorConfig` and the platforms'
    :class:`~coop_stewart_sim.model.platform.PlatformModel` s (their limits)."""
    iw, ie, tr = cfg.internal_wrench, cfg.internal_error, cfg.tracking
    mc = np.array(
        [
            cfg.stroke.enabled, cfg.stroke.warn_margin_m,
            cfg.joint_cones.enabled, cfg.joint_cones.warn_margin_rad,
            cfg.cond_H.enabled, cfg.cond_H.warn_fraction,
            cfg.actuator_force.enabled,
            cfg.actuator_tracking.enabled, cfg.actuator_tracking.tolerance_N,
            iw.enabled, iw.force_max_N, iw.moment_max_Nm, iw.warn_fraction,
            ie.enabled, ie.force_max_N, ie.moment_max_Nm, ie.warn_fraction,
            tr.enabled, tr.position_max_m, tr.orientation_max_rad, tr.warn_fraction,
        ],
        dtype=np.float64,
    )  # fmt: skip
    assert mc.shape == (MC_SIZE,)
    ml = np.array(
        [
            [m.base_cone_max_rad, m.top_cone_max_rad, m.cond_max, m.force_peak_N,
             m.force_continuous_N]
            for m in models
        ],
        dtype=np.float64,
    ).reshape(len(models), ML_SIZE)  # fmt: skip
    return mc, ml


# --------------------------------------------------------------------------------------------
# the shares
# --------------------------------------------------------------------------------------------
@kernel
def workspace_levels(
    mc: np.ndarray, ml: np.ndarray, i: int, ws: np.ndarray, cond: float, levels: np.ndarray, b: int
) -> None:
    """``levels[b : b + 4]``: stroke, base_cone, top_cone, cond_H of platform i; ``ws``: its
    (18,) stroke margins, base and top cone angles."""
    for m in range(4):
        levels[b + m] = 0
    if mc[MC_STROKE_ON] != 0.0:
        levels[b] = gr.stroke_grade(ws[0:6], mc[MC_STROKE_WARN_M])[0]
    if mc[MC_CONE_ON] != 0.0:
        for c in range(2):
            lim = ml[i, ML_BASE_CONE + c]
            angles = ws[6 + 6 * c : 12 + 6 * c]
            levels[b + 1 + c] = gr.cone_grade(angles, lim, mc[MC_CONE_WARN_RAD])[0]
    if mc[MC_COND_ON] != 0.0:
        cmax = ml[i, ML_COND]
        levels[b + 3] = gr.level_below(cond, cmax, mc[MC_COND_FRAC] * cmax)


@kernel
def force_level(
    mc: np.ndarray, ml: np.ndarray, i: int, demand: np.ndarray, actual: np.ndarray
) -> int:
    """``actuator_force`` of platform i: its (6,) demand before the limits against the (6,)
    forces after them (applied, else commanded)."""
    if mc[MC_FORCE_ON] == 0.0:
        return 0
    return gr.force_grade(demand, True, actual, True, ml[i, ML_PEAK], ml[i, ML_CONT])[0]


@kernel
def tracking_act_level(mc: np.ndarray, applied: np.ndarray, command: np.ndarray) -> int:
    """``actuator_tracking``: (6,) applied against (6,) commanded leg forces."""
    if mc[MC_TRACK_ACT_ON] == 0.0:
        return 0
    return gr.tracking_grade(applied, command, mc[MC_TRACK_ACT_TOL])[0]


@kernel
def wrench_level(
    mc: np.ndarray, at: int, w: np.ndarray, ref: np.ndarray, sign: float, i: int
) -> int:
    """Worst level of ``|f|`` and ``|tau|`` of grasp i of ``w + sign ref`` (the WrenchBound at
    ``mc[at:]``: ``MC_IW`` internal_wrench with ``ref = w`` and sign 0, as
    ``monitors.check_internal_wrench``, so that a NaN in the set-point is no internal_wrench
    ERROR; ``MC_IE`` internal_error with the set-point and -1)."""
    if mc[at] == 0.0:
        return 0
    fmax, tmax, frac = mc[at + 1], mc[at + 2], mc[at + 3]
    lf = gr.level_below(gr.norm3(w, 6 * i, ref, sign), fmax, frac * fmax)
    lt = gr.level_below(gr.norm3(w, 6 * i + 3, ref, sign), tmax, frac * tmax)
    return max(lf, lt)


@kernel
def tracking_level(
    mc: np.ndarray, p: np.ndarray, R: np.ndarray, p_d: np.ndarray, R_d: np.ndarray
) -> int:
    """``tracking`` of the object pose ``(p, R)`` against the reference ``(p_d, R_d)``."""
    if mc[MC_TRACKING] == 0.0:
        return 0
    pmax, omax, frac = mc[MC_TRACKING + 1], mc[MC_TRACKING + 2], mc[MC_TRACKING + 3]
    e_p, e_o = gr.pose_errors(p, R, p_d, R_d)
    return max(gr.level_below(e_p, pmax, frac * pmax), gr.level_below(e_o, omax, frac * omax))


@kernel
def _finite(a: np.ndarray) -> bool:
    for v in a.ravel():
        if not math.isfinite(v):
            return False
    return True


# --------------------------------------------------------------------------------------------
# the whole system (the embedded loop)
# --------------------------------------------------------------------------------------------
@kernel
def monitor_levels(
    mc: np.ndarray,
    ml: np.ndarray,
    work: np.ndarray,
    demand: np.ndarray,
    command: np.ndarray,
    applied: np.ndarray,
    meas: np.ndarray,
    ref: np.ndarray,
    x: np.ndarray,
    ds: np.ndarray,
    levels: np.ndarray,
) -> None:
    """The level of every monitor key at one step, as
    ``coop_stewart_sim.runtime.monitors.evaluate`` grades the same signals: 0 ``non_finite``
    (left to the caller: 0 here); ``1 + 8 i + m`` for platform i and m = stroke, base_cone,
    top_cone, cond_H, actuator_force, actuator_tracking, internal_wrench, internal_error;
    ``1 + 8 N`` tracking. ``work``: the platforms' ``platform_step`` buffers (N, PW_SIZE);
    ``x``: the object state (18,); ``ds``: the path sample (``model._kernels.DS_SIZE``)."""
    n = ml.shape[0]
    levels[0] = 0
    for i in range(n):
        b = 1 + 8 * i
        workspace_levels(mc, ml, i, work[i, pk.PW_WS : pk.PW_WS + 18], work[i, pk.PW_COND],
                         levels, b)  # fmt: skip
        levels[b + 4] = force_level(mc, ml, i, demand[6 * i : 6 * i + 6], applied[i])
        levels[b + 5] = tracking_act_level(mc, applied[i], command[6 * i : 6 * i + 6])
        levels[b + 6] = wrench_level(mc, MC_IW, meas, meas, 0.0, i)
        levels[b + 7] = wrench_level(mc, MC_IE, meas, ref, -1.0, i)
    levels[1 + 8 * n] = tracking_level(
        mc, x[0:3], x[3:12].reshape(3, 3), ds[0:3], ds[9:18].reshape(3, 3)
    )


# --------------------------------------------------------------------------------------------
# each node's share (monitors.MonitorGate)
# --------------------------------------------------------------------------------------------
@kernel
def platform_worst(
    mc: np.ndarray,
    ml: np.ndarray,
    ws: np.ndarray,
    cond: float,
    applied: np.ndarray,
    command: np.ndarray,
    scratch: np.ndarray,
) -> int:
    """A platform's share (``monitors.platform_report``, ``mc`` of ``platform_config``): its
    workspace at the pose and its actuators' tracking; ``ml``: its one row; ``scratch``: (4,)
    int64."""
    workspace_levels(mc, ml, 0, ws, cond, scratch, 0)
    worst = tracking_act_level(mc, applied, command)
    for m in range(4):
        worst = max(worst, scratch[m])
    return worst


@kernel
def coordinator_worst(
    mc: np.ndarray, ml: np.ndarray, F_motion: np.ndarray, F_internal: np.ndarray,
    F_command: np.ndarray, scratch: np.ndarray,
) -> int:  # fmt: skip
    """The coordinator's share (``monitors.coordinator_report``): ``actuator_force`` of the
    demand ``F_motion + F_internal`` against the command after its limits, every platform;
    ``scratch``: (6,) float64."""
    worst = 0
    for i in range(ml.shape[0]):
        for k in range(6):
            scratch[k] = F_motion[6 * i + k] + F_internal[6 * i + k]
        worst = max(worst, force_level(mc, ml, i, scratch, F_command[6 * i : 6 * i + 6]))
    return worst


@kernel
def internal_worst(
    mc: np.ndarray, n: int, F_internal: np.ndarray, measured: np.ndarray, reference: np.ndarray,
    received: bool,
) -> int:  # fmt: skip
    """The internal-force controller's share (``monitors.internal_report``): ``non_finite`` of
    its output (ERROR), then, once wrenches were received, ``internal_wrench`` and
    ``internal_error`` of every grasp."""
    if not _finite(F_internal):
        return 2
    worst = 0
    if received:
        for i in range(n):
            worst = max(worst, wrench_level(mc, MC_IW, measured, measured, 0.0, i))
            worst = max(worst, wrench_level(mc, MC_IE, measured, reference, -1.0, i))
    return worst


@kernel
def position_worst(
    mc: np.ndarray, x: np.ndarray, theta_hat: np.ndarray, F_motion: np.ndarray,
    F_recv: np.ndarray, p_d: np.ndarray, R_d: np.ndarray,
) -> int:  # fmt: skip
    """The position controller's share (``monitors.position_report``): ``non_finite`` (ERROR) of
    the object state ``x`` (18,), the estimate, its output and the wrenches received (empty at
    step 0), then ``tracking``."""
    if not (_finite(x) and _finite(theta_hat) and _finite(F_motion) and _finite(F_recv)):
        return 2
    return tracking_level(mc, x[0:3], x[3:12].reshape(3, 3), p_d, R_d)
