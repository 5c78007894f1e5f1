"""Runtime monitors: one pure check per step of every limit a run must respect (no rclpy).

Each monitor turns the signals of one lockstep step into :class:`MonitorEvent` s, one per monitor
and platform (the worst leg or component), at every level, so that a node can publish them all on
``/diagnostics`` and a run can record what went wrong:

* ``stroke``: smallest stroke margin ``min(l - l_min, l_max - l)`` over the legs [m];
  WARN below ``warn_margin_m``, ERROR below 0.
* ``base_cone`` (U joint) / ``top_cone`` (S joint): largest leg angle to the base / platform
  normal [deg]; WARN within ``warn_margin`` of the model's limit, ERROR beyond it.
* ``cond_H``: cond(H) with the moment rows divided by the platform radius; WARN above
  ``warn_fraction`` x the model's ``cond_max``, ERROR above ``cond_max``.
* ``actuator_force``: largest leg force [N]; WARN when an applied force exceeds the continuous
  rating, ERROR when a demand ``F_motion + F_internal`` exceeds the peak rating (it was clipped).
* ``actuator_tracking``: largest ``|applied - commanded|`` leg force [N] (a stuck or weakened
  actuator); ERROR above ``tolerance_N``.
* ``internal_wrench``: ``|f|`` [N] and ``|tau|`` [N m] of ``P F_e`` at each grasp;
  ``internal_error``: the same of ``P F_e - P F_int_d``; WARN above ``warn_fraction`` of the
  bound, ERROR above it.
* ``tracking``: object position error ``|p - p_d|`` [m] and orientation error
  ``|log(R R_d^T)|`` [rad]; WARN / ERROR as for the internal wrench.
* ``non_finite``: number of NaN / inf entries in the named arrays; ERROR if any (always stop).

Every monitor has a *reaction* for its ERROR level, configured per monitor (scenario key
``monitors:``): ``"flag"`` records the event and the run goes on (leg forces are saturated by the
coordinator anyway), ``"stop"`` asks for a controlled stop. ``non_finite`` always stops. WARN
never stops. Legs are numbered 1..6 in messages, as ``leg1 .. leg6`` on ``/<platform>/legs``.

:func:`evaluate` runs whatever checks it is given signals for, so each node can call it with its
own part (a platform node its workspace and actuator forces, the internal-force controller the
internal wrench); :class:`EventLog` keeps the level transitions of a run, and :class:`SafeHold`
holds the last command that passed the monitors once a stop was requested.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import topics as _topics
from ..model import _kernels as kn
from ..model.checks import all_finite
from ..model.errors import ModelError
from ..model.platform import PlatformModel, WorkspaceReport
from . import _grading as gr
from . import _levels
from ._levels import level_config
from .monitor_config import (
    ActuatorForceMonitor,
    ActuatorTrackingMonitor,
    CondMonitor,
    ConeMonitor,
    InternalErrorBound,
    MonitorConfig,
    NonFiniteMonitor,
    Reaction,
    StrokeMonitor,
    TrackingMonitor,
    WrenchBound,
)

__all__ = [
    "DIAGNOSTICS_PERIOD_STEPS",
    "MONITOR_NAMES",
    "QUIET",
    "ActuatorForceMonitor",
    "ActuatorTrackingMonitor",
    "CondMonitor",
    "ConeMonitor",
    "DiagnosticStatus",
    "EventLog",
    "InternalErrorBound",
    "Level",
    "MonitorConfig",
    "MonitorEvent",
    "MonitorGate",
    "MonitorReport",
    "NonFiniteMonitor",
    "PlatformSignals",
    "Reaction",
    "RecordedEvent",
    "SafeHold",
    "StrokeMonitor",
    "TrackingMonitor",
    "WrenchBound",
    "check_actuators",
    "check_finite",
    "check_internal_wrench",
    "check_tracking",
    "check_workspace_limits",
    "coordinator_report",
    "diagnostic_statuses",
    "diagnostics_due",
    "diagnostics_scheduled",
    "evaluate",
    "internal_finite",
    "internal_report",
    "level_config",
    "plant_signals",
    "platform_config",
    "platform_report",
    "position_finite",
    "position_report",
    "stop_outcome",
]

FloatArray = NDArray[np.float64]

#: Names of the monitors, in the order :func:`evaluate` reports them.
MONITOR_NAMES: tuple[str, ...] = (
    "non_finite",
    "stroke",
    "base_cone",
    "top_cone",
    "cond_H",
    "actuator_force",
    "actuator_tracking",
    "internal_wrench",
    "internal_error",
    "tracking",
)


class Level(enum.IntEnum):
    """Severity; the values are those of ``diagnostic_msgs/DiagnosticStatus`` (OK, WARN, ERROR)."""

    OK = 0
    WARN = 1
    ERROR = 2


# --------------------------------------------------------------------------------------------
# events
# --------------------------------------------------------------------------------------------
_QUANTITY = {
    "stroke": "stroke margin",
    "base_cone": "base (U) joint angle",
    "top_cone": "top (S) joint angle",
    "cond_H": "cond(H)",
    "actuator_force": "force demand",
    "actuator_tracking": "applied - commanded force",
    "internal_wrench": "internal",
    "internal_error": "internal error",
    "tracking": "tracking error",
    "non_finite": "non-finite entries",
}
#: Monitors whose value must stay ABOVE the limit (all others must stay below it).
_LOWER_BOUND = frozenset({"stroke"})


class MonitorEvent(NamedTuple):
    """One monitor's verdict for one platform (or the object / the system) at one step.

    Attributes:
        monitor: one of :data:`MONITOR_NAMES`.
        platform: platform name, or ``""`` for object-level and system-level monitors.
        item: what the value belongs to: ``"leg 3"``, ``"force"``, ``"moment"``, ``"position"``,
            ``"orientation"``, the name of a non-finite array, ...
        value: the monitored value (worst over the platform's legs or components).
        limit: the threshold the level refers to: the ERROR limit for OK and ERROR, the warning
            threshold for WARN.
        unit: unit of ``value`` and ``limit`` (``"m"``, ``"deg"``, ``"N"``, ``"N m"``, ``""``).
        level: :class:`Level`.
        reaction: what an ERROR of this monitor does (``"flag"`` or ``"stop"``).
        detail: optional extra text appended to the message.
    """

    monitor: str
    platform: str
    item: str
    value: float
    limit: float
    unit: str
    level: Level
    reaction: Reaction
    detail: str = ""

    @property
    def stops(self) -> bool:
        """True if this event asks for a controlled stop (ERROR with reaction ``"stop"``)."""
        return self.level is Level.ERROR and self.reaction == "stop"

    @property
    def key(self) -> tuple[str, str]:
        """``(monitor, platform)``: what a diagnostic status is about."""
        return self.monitor, self.platform

    @property
    def message(self) -> str:
        """Human message, e.g. ``platform1 leg 3 stroke margin -0.004 m below limit 0 m``."""
        who = " ".join(s for s in (self.platform, self.item) if s)
        unit = f" {self.unit}" if self.unit else ""
        quantity = _QUANTITY.get(self.monitor, self.monitor)
        limit = f"{self.limit:.4g}"
        value = f"{self.value:.4g}"
        if value == limit and self.value != self.limit:  # show the digits that differ
            value = f"{self.value:.9g}"
        if self.monitor == "non_finite":
            text = (
                f"{int(self.value)} non-finite value(s), first {who}, limit: all finite"
                if self.value
                else "all finite"
            )
        elif self.level is Level.OK:
            text = f"{who} {quantity} {value}{unit} within limit {limit}{unit}"
        else:
            low = self.monitor in _LOWER_BOUND
            side = "below" if low else "above"
            kind = "limit" if self.level is Level.ERROR else "warning"
            text = f"{who} {quantity} {value}{unit} {side} {kind} {limit}{unit}"
        return f"{text} ({self.detail})" if self.detail else text

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly form (level as its name)."""
        return {
            "monitor": self.monitor,
            "platform": self.platform,
            "item": self.item,
            "value": self.value,
            "limit": self.limit,
            "unit": self.unit,
            "level": self.level.name,
            "reaction": self.reaction,
            "message": self.message,
        }


@dataclasses.dataclass(frozen=True)
class MonitorReport:
    """All events of one step: ``non_finite``, then platform by platform its workspace and
    actuator monitors, then the internal wrench per grasp, then the object's tracking."""

    events: tuple[MonitorEvent, ...]

    @property
    def level(self) -> Level:
        """Worst level of the step (OK when there are no events)."""
        return max((e.level for e in self.events), default=Level.OK)

    @property
    def problems(self) -> tuple[MonitorEvent, ...]:
        """Events at WARN or ERROR."""
        return tuple(e for e in self.events if e.level is not Level.OK)

    @property
    def stop(self) -> MonitorEvent | None:
        """The first event that asks for a stop (``non_finite`` first), or None."""
        for e in self.events:
            if e.level is Level.ERROR and e.reaction == "stop":
                return e
        return None


_OK, _WARN, _ERROR = Level.OK, Level.WARN, Level.ERROR
#: ``Level`` of a grading kernel's 0, 1, 2 (``Level(i)`` costs an enum lookup, 0.8 us here)
_LEVELS = (_OK, _WARN, _ERROR)


def _graded(
    monitor: str,
    platform: str,
    item: str,
    value: float,
    level: int,
    error: float,
    warn: float,
    unit: str,
    reaction: Reaction,
    detail: str = "",
) -> MonitorEvent:
    """The event of a graded value: its limit is ``warn`` at WARN, ``error`` otherwise."""
    lv = _LEVELS[level]
    limit = warn if lv is _WARN else error
    return MonitorEvent(monitor, platform, item, value, limit, unit, lv, reaction, detail)


def _event(
    monitor: str,
    platform: str,
    item: str,
    value: float,
    error: float,
    warn: float,
    unit: str,
    reaction: Reaction,
    detail: str = "",
) -> MonitorEvent:
    """Event of a value that must stay below ``error`` (WARN above ``warn``; NaN is an ERROR:
    :func:`._grading.level_below`)."""
    value, error, warn = float(value), float(error), float(warn)
    level = gr.level_below(value, error, warn)
    return _graded(monitor, platform, item, value, level, error, warn, unit, reaction, detail)


# --------------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------------
def check_workspace_limits(
    name: str, model: PlatformModel, report: WorkspaceReport, cfg: MonitorConfig
) -> list[MonitorEvent]:
    """``stroke``, ``base_cone``, ``top_cone`` and ``cond_H`` of one platform at one pose.

    ``report`` is :func:`~.platform.workspace_report` at the pose (the plant computes it each
    step, :attr:`~.plant.PlantOutput.workspace`). Cone angles are reported in degrees.
    """
    out: list[MonitorEvent] = []
    if cfg.stroke.enabled:
        c = cfg.stroke
        level, k, v = gr.stroke_grade(kn.arg(report.stroke_margin_m), float(c.warn_margin_m))
        out.append(
            _graded("stroke", name, f"leg {k + 1}", v, level, 0.0, c.warn_margin_m, "m",
                    c.reaction)
        )  # fmt: skip
    if cfg.joint_cones.enabled:
        c2 = cfg.joint_cones
        for monitor, angles, limit in (
            ("base_cone", report.base_cone_rad, model.base_cone_max_rad),
            ("top_cone", report.top_cone_rad, model.top_cone_max_rad),
        ):
            level, k, deg, lim, warn = gr.cone_grade(
                kn.arg(angles), float(limit), float(c2.warn_margin_rad)
            )
            out.append(
                _graded(monitor, name, f"leg {k + 1}", deg, level, lim, warn, "deg", c2.reaction)
            )
    if cfg.cond_H.enabled:
        c3 = cfg.cond_H
        out.append(
            _event(
                "cond_H", name, "", float(report.cond_H), model.cond_max,
                c3.warn_fraction * model.cond_max, "", c3.reaction,
            )
        )  # fmt: skip
    return out


def check_actuators(
    name: str,
    model: PlatformModel,
    cfg: MonitorConfig,
    *,
    demand_N: ArrayLike | None = None,
    command_N: ArrayLike | None = None,
    applied_N: ArrayLike | None = None,
) -> list[MonitorEvent]:
    """``actuator_force`` and ``actuator_tracking`` of one platform's six legs.

    ``demand_N``: leg forces the controllers asked for (motion + internal part, before limits);
    ``command_N``: what the coordinator sent after its limits; ``applied_N``: what the actuators
    produced (the plant; differs from the command for a stuck or weakened leg). Any may be None
    (that part is not checked). ``actuator_force`` is ERROR when a demand exceeds the peak rating
    (the force was clipped), WARN when an applied (else commanded) force exceeds the continuous
    rating.
    """
    out: list[MonitorEvent] = []
    command = None if command_N is None else kn.arg(command_N).ravel()
    applied = None if applied_N is None else kn.arg(applied_N).ravel()
    if cfg.actuator_force.enabled and (demand_N is not None or command is not None):
        actual = applied if applied is not None else command
        demand = kn.arg(demand_N).ravel() if demand_N is not None else None
        peak, cont = float(model.force_peak_N), float(model.force_continuous_N)
        none = np.zeros(6)
        level, k, v = gr.force_grade(
            none if demand is None else demand, demand is not None,
            none if actual is None else actual, actual is not None, peak, cont,
        )  # fmt: skip
        why = {_ERROR: f"clipped to {peak:.4g} N", _WARN: "continuous rating exceeded"}
        out.append(
            MonitorEvent(
                "actuator_force", name, f"leg {k + 1}", v, cont if level == _WARN else peak, "N",
                _LEVELS[level], cfg.actuator_force.reaction, why.get(_LEVELS[level], ""),
            )
        )  # fmt: skip
    if cfg.actuator_tracking.enabled and command is not None and applied is not None:
        c = cfg.actuator_tracking
        tol = float(c.tolerance_N)
        level, k, diff = gr.tracking_grade(applied, command, tol)
        detail = ""
        if level == _ERROR:
            detail = f"commanded {command[k]:.4g} N, applied {applied[k]:.4g} N"
        out.append(
            _graded("actuator_tracking", name, f"leg {k + 1}", diff, level, tol, tol, "N",
                    c.reaction, detail)
        )  # fmt: skip
    return out


def check_internal_wrench(
    names: Sequence[str],
    internal_W: ArrayLike,
    cfg: MonitorConfig,
    *,
    reference_W: ArrayLike | None = None,
) -> list[MonitorEvent]:
    """``internal_wrench`` (``|f|``, ``|tau|`` of ``P F_e`` per grasp) and ``internal_error``.

    ``internal_W``: (6N,) or (N, 6) internal part ``P F_e`` of the measured contact wrenches
    (world, ``[f; tau about the grasp]``); ``reference_W``: the set-point ``P F_int_d`` in the
    same layout, or None (``internal_error`` not checked). One event per grasp and quantity.
    """
    n = len(names)
    fi = kn.arg(internal_W).reshape(6 * n)
    ref = None if reference_W is None else kn.arg(reference_W).reshape(6 * n)
    out: list[MonitorEvent] = []
    pairs: list[tuple[WrenchBound, FloatArray, float]] = [(cfg.internal_wrench, fi, 0.0)]
    if ref is not None:
        pairs.append((cfg.internal_error, ref, -1.0))
    for bound, other, sign in pairs:
        if not bound.enabled:
            continue
        frac = bound.warn_fraction
        fmax, tmax = bound.force_max_N, bound.moment_max_Nm
        for i, pname in enumerate(names):
            f = gr.norm3(fi, 6 * i, other, sign)  # |f_i| and |tau_i| of fi + sign * other
            tau = gr.norm3(fi, 6 * i + 3, other, sign)
            out.append(
                _event(bound.name, pname, "force", f, fmax, frac * fmax, "N", bound.reaction)
            )
            out.append(
                _event(bound.name, pname, "moment", tau, tmax, frac * tmax, "N m", bound.reaction)
            )
    return out


def check_tracking(
    p_W: ArrayLike, R_WO: ArrayLike, p_d_W: ArrayLike, R_d_WO: ArrayLike, cfg: MonitorConfig
) -> list[MonitorEvent]:
    """``tracking``: object position error ``|p - p_d|`` [m] and ``|log(R R_d^T)|`` [rad]."""
    c = cfg.tracking
    if not c.enabled:
        return []
    e_p, e_o = gr.pose_errors(
        kn.arg(p_W).ravel(), kn.arg(R_WO).reshape(3, 3), kn.arg(p_d_W).ravel(),
        kn.arg(R_d_WO).reshape(3, 3),
    )  # fmt: skip
    frac = c.warn_fraction
    return [
        _event("tracking", "", "position", e_p, c.position_max_m, frac * c.position_max_m, "m",
               c.reaction),
        _event("tracking", "", "orientation", e_o, c.orientation_max_rad,
               frac * c.orientation_max_rad, "rad", c.reaction),
    ]  # fmt: skip


def check_finite(arrays: Mapping[str, ArrayLike | float], *, platform: str = "") -> MonitorEvent:
    """``non_finite``: one event over all named arrays; ERROR (always ``stop``) if any entry is
    NaN or infinite. ``item`` names the first offending array and entry."""
    # one quick test over every entry (model.checks.all_finite); the count names them
    flat = np.concatenate(
        [v.reshape(-1) if isinstance(v, np.ndarray) else np.ravel(v) for v in arrays.values()]
    ).astype(np.float64, copy=False)
    if all_finite(flat):
        return MonitorEvent("non_finite", platform, "", 0.0, 0.0, "", _OK, "stop")
    values = [np.asarray(v, dtype=np.float64) for v in arrays.values()]
    total = 0
    first = ""
    for key, a in zip(arrays, values, strict=True):
        bad = ~np.isfinite(a)
        count = int(np.count_nonzero(bad))
        if count and not first:
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            first = f"{key}{list(idx) if a.ndim else ''} = {a[idx] if a.ndim else float(a)}"
        total += count
    level = _ERROR if total else _OK
    return MonitorEvent("non_finite", platform, first, float(total), 0.0, "", level, "stop")


# --------------------------------------------------------------------------------------------
# one step
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class PlatformSignals:
    """What one platform contributes to the monitors at one step (None = not checked).

    Attributes:
        name: platform name.
        model: its :class:`~.platform.PlatformModel` (limits).
        workspace: :func:`~.platform.workspace_report` at the step's pose.
        demand_N: (6,) leg forces asked for before the coordinator's limits [N].
        command_N: (6,) leg forces commanded after the limits [N].
        applied_N: (6,) leg forces the actuators applied [N].
    """

    name: str
    model: PlatformModel
    workspace: WorkspaceReport | None = None
    demand_N: ArrayLike | None = None
    command_N: ArrayLike | None = None
    applied_N: ArrayLike | None = None


# Each role's share of the signals, written once for its node and for the embedded loop
# (coop_tools.sim, which judges every role's signals together).
def plant_signals(
    name: str, model: PlatformModel, out: Any, demand_N: ArrayLike | None = None
) -> PlatformSignals:
    """A platform plant's signals from its step output ``out``
    (:class:`~coop_stewart_sim.model.plant.PlantOutput`: the workspace at the pose, the
    command after the actuator model's limits, the applied forces); ``demand_N``: the
    controllers' demand, which only the embedded loop has beside them."""
    return PlatformSignals(
        name=name,
        model=model,
        workspace=out.workspace,
        demand_N=demand_N,
        command_N=out.leg_force_command,
        applied_N=out.leg_force,
    )


def position_finite(
    state: Any, theta_hat: ArrayLike, F_motion: ArrayLike, F_recv: ArrayLike | None
) -> dict[str, ArrayLike]:
    """The position controller's share of ``non_finite``: the object state it got, its
    estimate and its output, and the contact wrenches it received (None at step 0)."""
    finite: dict[str, ArrayLike] = {
        "object.state.p": state.p_W,
        "object.state.R": state.R_WO,
        "object.state.v": state.v_W,
        "object.state.w": state.w_W,
        "position_controller.theta_hat": theta_hat,
        "position_controller.F_motion": F_motion,
    }
    if F_recv is not None:
        finite["contact_wrenches.received"] = F_recv
    return finite


def internal_finite(F_internal: ArrayLike) -> dict[str, ArrayLike]:
    """The internal-force controller's share of ``non_finite``."""
    return {"internal_force_controller.F_internal": F_internal}


# Each role's judgement of its step, as its node makes it; the embedded loop makes the same
# ones for /diagnostics (coop_tools.sim), beside its combined judgement of the step.
def platform_config(cfg: MonitorConfig) -> MonitorConfig:
    """A platform's share of ``cfg``: without ``actuator_force``, which needs the demand
    before the limits (the coordinator's)."""
    return dataclasses.replace(cfg, actuator_force=ActuatorForceMonitor(enabled=False))


def platform_report(cfg: MonitorConfig, name: str, model: PlatformModel, out: Any) -> MonitorReport:
    """A platform's share, ``cfg`` from :func:`platform_config`: its workspace at the pose and
    its actuators (command after the actuator model's limits against applied), from its
    plant's step output ``out``."""
    return evaluate(cfg, platforms=[plant_signals(name, model, out)])


def coordinator_report(
    cfg: MonitorConfig,
    names: Sequence[str],
    models: Sequence[PlatformModel],
    F_motion: ArrayLike,
    F_internal: ArrayLike,
    per_platform: Sequence[ArrayLike],
) -> MonitorReport:
    """The coordinator's share: ``actuator_force`` of the demand ``F_motion + F_internal``
    (6N) against the command it sends each platform (``per_platform``, after its limits)."""
    demand = kn.arg(F_motion) + kn.arg(F_internal)
    signals = [
        PlatformSignals(
            name=name,
            model=models[i],
            demand_N=demand[6 * i : 6 * i + 6],
            command_N=per_platform[i],
        )
        for i, name in enumerate(names)
    ]
    return evaluate(cfg, platforms=signals)


def position_report(
    cfg: MonitorConfig,
    state: Any,
    theta_hat: ArrayLike,
    F_motion: ArrayLike,
    p_d: ArrayLike,
    R_d: ArrayLike,
    F_recv: ArrayLike | None,
) -> MonitorReport:
    """The position controller's share: ``tracking`` of the object against the reference
    ``(p_d, R_d)`` and ``non_finite`` of :func:`position_finite`."""
    return evaluate(
        cfg,
        tracking=(state.p_W, state.R_WO, p_d, R_d),
        finite=position_finite(state, theta_hat, F_motion, F_recv),
    )


def internal_report(
    cfg: MonitorConfig,
    platforms: Sequence[PlatformSignals],
    F_internal: ArrayLike,
    measured_W: ArrayLike,
    reference_W: ArrayLike,
    F_recv_given: bool,
) -> MonitorReport:
    """The internal-force controller's share: ``internal_wrench`` and ``internal_error`` of the
    measured internal wrench (only once wrenches were received: not at step 0) and
    ``non_finite`` of its output; ``platforms``: names and models only."""
    return evaluate(
        cfg,
        platforms=platforms,
        internal_W=measured_W if F_recv_given else None,
        internal_reference_W=reference_W if F_recv_given else None,
        finite=internal_finite(F_internal),
    )


class DiagnosticStatus(NamedTuple):
    """One ``diagnostic_msgs/DiagnosticStatus`` of a node's events at one step (level 0 OK,
    1 WARN, 2 ERROR; ``values``: key -> text)."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


def diagnostic_statuses(node: str, events: Sequence[MonitorEvent]) -> list[DiagnosticStatus]:
    """``/diagnostics`` of one node's monitor events at one step: one status per platform, in
    the order the events name them (``object`` for object-level ones such as ``tracking``).

    A status is named ``<node>/<platform>``; its level is its worst event's; its message lists
    the events above OK (else ``ok``); its values hold every event:
    ``<monitor>.<item>`` -> ``value unit (level, limit L unit, reaction R)``. The nodes publish
    these (``nodes.convert.monitor_diagnostics``) and the embedded bag holds the same
    (``coop_tools.bag``).
    """
    groups: dict[str, list[MonitorEvent]] = {}
    for e in events:
        groups.setdefault(e.platform or "object", []).append(e)
    out = []
    for who, evs in groups.items():
        values = tuple(
            (
                f"{e.monitor}.{e.item}" if e.item else e.monitor,
                f"{e.value:.9g} {e.unit} ({e.level.name}, limit {e.limit:.9g} {e.unit}, "
                f"reaction {e.reaction})",
            )
            for e in evs
        )
        problems = [e.message for e in evs if e.level is not Level.OK]
        out.append(
            DiagnosticStatus(
                max(int(e.level) for e in evs),
                f"{node}/{who}",
                "; ".join(problems) or "ok",
                who,
                values,
            )
        )
    return out


#: :data:`coop_stewart_sim.topics.DIAGNOSTICS_PERIOD_STEPS` (a property of the topic).
DIAGNOSTICS_PERIOD_STEPS = _topics.DIAGNOSTICS_PERIOD_STEPS


def diagnostics_scheduled(k: int, steps: int) -> bool:
    """Whether step k is one a node publishes on ``/diagnostics`` whatever its report says:
    every :data:`DIAGNOSTICS_PERIOD_STEPS` steps and the run's last step."""
    return k % DIAGNOSTICS_PERIOD_STEPS == 0 or k == steps - 1


def diagnostics_due(k: int, steps: int, report: MonitorReport) -> bool:
    """Whether a node publishes its report of step k on ``/diagnostics``: at the steps
    :func:`diagnostics_scheduled` names and at a stop (the embedded bag holds the same steps)."""
    return diagnostics_scheduled(k, steps) or report.stop is not None


def evaluate(
    cfg: MonitorConfig,
    *,
    platforms: Sequence[PlatformSignals] = (),
    internal_W: ArrayLike | None = None,
    internal_reference_W: ArrayLike | None = None,
    tracking: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike] | None = None,
    finite: Mapping[str, ArrayLike | float] | None = None,
) -> MonitorReport:
    """Every monitor for which signals are given, for one step; pure (no state, no I/O).

    Args:
        cfg: thresholds and reactions.
        platforms: per-platform workspace and actuator signals.
        internal_W: (6N,) internal part ``P F_e`` of the measured contact wrenches, platform
            order of ``platforms`` (requires ``platforms`` for the names).
        internal_reference_W: (6N,) ``P F_int_d`` for ``internal_error``, or None.
        tracking: ``(p_W, R_WO, p_d_W, R_d_WO)`` of the object, or None.
        finite: named arrays that must be finite (``non_finite``), or None.

    Returns:
        :class:`MonitorReport`; ``report.stop`` is the event that asks for a stop, if any.
    """
    events: list[MonitorEvent] = []
    if finite is not None:
        events.append(check_finite(finite))
    for sig in platforms:
        if sig.workspace is not None:
            events += check_workspace_limits(sig.name, sig.model, sig.workspace, cfg)
        events += check_actuators(
            sig.name, sig.model, cfg,
            demand_N=sig.demand_N, command_N=sig.command_N, applied_N=sig.applied_N,
        )  # fmt: skip
    if internal_W is not None:
        names = [s.name for s in platforms]
        events += check_internal_wrench(names, internal_W, cfg, reference_W=internal_reference_W)
    if tracking is not None:
        events += check_tracking(*tracking, cfg)
    return MonitorReport(events=tuple(events))


#: The report of a step whose events a node did not need (:class:`MonitorGate`): no event, no
#: stop, nothing to publish.
QUIET = MonitorReport(events=())


class MonitorGate:
    """A node's quick judgement of its share of the monitors at one step: the worst level of
    that share, graded in one compiled call (``runtime._levels``, the kernels the compiled
    embedded loop grades with, from the rules the events are built with), so that the node
    builds its :class:`MonitorReport` (events, items, messages: tens of microseconds) only when
    it needs it, :meth:`needs_report`: at its ``/diagnostics`` steps and when a monitor of its
    share is at ERROR, for only an ERROR can ask for a stop. Otherwise its report is
    :data:`QUIET`. Each method grades what the matching ``*_report`` function judges, from
    the same signals:

    * :meth:`platform`: :func:`platform_report` (``cfg`` from :func:`platform_config`);
    * :meth:`coordinator`: :func:`coordinator_report`;
    * :meth:`internal`: :func:`internal_report`;
    * :meth:`position`: :func:`position_report`.

    A test holds each method to ``max(e.level for e in report.events)`` of its report on
    signals around every threshold, NaN and infinities included.
    """

    def __init__(self, cfg: MonitorConfig, models: Sequence[PlatformModel], steps: int) -> None:
        self.mc, self.ml = (kn.arg(a) for a in level_config(cfg, models))
        self.n = len(models)
        self.steps = int(steps)
        self._ints = np.zeros(4, dtype=np.int64)
        self._floats = np.zeros(6)
        self._none = np.zeros(0)
        gr.load()  # the kernels of the reports it asks for, now rather than in a run's loop

    def needs_report(self, k: int, worst: int) -> bool:
        """Whether step k's report must be built: ``worst`` (a method's level) is ERROR, or k
        is a step the node publishes ``/diagnostics`` at (:func:`diagnostics_scheduled`)."""
        return worst >= 2 or diagnostics_scheduled(k, self.steps)

    def report(self, k: int, worst: int, build: Callable[[], MonitorReport]) -> MonitorReport:
        """Step k's report: ``build()`` when :meth:`needs_report`, else :data:`QUIET`."""
        return build() if self.needs_report(k, worst) else QUIET

    def platform(self, i: int, out: Any) -> int:
        """Platform i's share from its plant's step output ``out``
        (:class:`~coop_stewart_sim.model.plant.PlantOutput`)."""
        ws = out.workspace
        return int(
            _levels.platform_worst(
                self.mc, self.ml[i : i + 1], _workspace(ws), float(ws.cond_H),
                kn.arg(out.leg_force), kn.arg(out.leg_force_command), self._ints,
            )
        )  # fmt: skip

    def coordinator(self, F_motion: ArrayLike, F_internal: ArrayLike, F_command: ArrayLike) -> int:
        """The coordinator's share: ``F_command`` (6N) is what it sends, platform by platform
        (``CoordinatorOutput.F_command``, of which ``per_platform`` are the slices)."""
        return int(
            _levels.coordinator_worst(
                self.mc, self.ml, kn.arg(F_motion), kn.arg(F_internal), kn.arg(F_command),
                self._floats,
            )
        )  # fmt: skip

    def internal(
        self, F_internal: ArrayLike, measured_W: ArrayLike, reference_W: ArrayLike,
        F_recv_given: bool,
    ) -> int:  # fmt: skip
        """The internal-force controller's share."""
        return int(
            _levels.internal_worst(
                self.mc, self.n, kn.arg(F_internal), kn.arg(measured_W).reshape(-1),
                kn.arg(reference_W).reshape(-1), bool(F_recv_given),
            )
        )  # fmt: skip

    def position(
        self, state: Any, theta_hat: ArrayLike, F_motion: ArrayLike, p_d: ArrayLike,
        R_d: ArrayLike, F_recv: ArrayLike | None,
    ) -> int:  # fmt: skip
        """The position controller's share (``F_recv`` None at step 0)."""
        recv = self._none if F_recv is None else kn.arg(F_recv).reshape(-1)
        return int(
            _levels.position_worst(
                self.mc, kn.arg(state.x), kn.arg(theta_hat), kn.arg(F_motion), recv,
                kn.arg(p_d), kn.arg(R_d),
            )
        )  # fmt: skip


def _workspace(ws: WorkspaceReport) -> FloatArray:
    """The (18,) stroke margins, base and top cone angles of a workspace report (the plant's
    report holds them so: no copy then)."""
    if ws.values is not None:
        return kn.arg(ws.values)
    return np.concatenate([ws.stroke_margin_m, ws.base_cone_rad, ws.top_cone_rad]).astype(
        np.float64
    )


# --------------------------------------------------------------------------------------------
# what a run keeps
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RecordedEvent:
    """A level transition of one ``(monitor, platform)``: step k, time t [s] and the event."""

    step: int
    t: float
    event: MonitorEvent

    def as_dict(self) -> dict[str, object]:
        return {"step": self.step, "t": self.t, **self.event.as_dict()}


class EventLog:
    """The level transitions of a run, per ``(monitor, platform)``; bounded.

    A flag-level problem that lasts many steps is recorded once when it starts (and again when
    its level changes or it clears), not at every step. ``steps_at[key]`` counts the steps spent
    at ``[WARN, ERROR]``; ``worst`` keeps the first event at the highest level reached.
    """

    def __init__(self, *, max_records: int = 10000) -> None:
        if max_records < 1:
            raise ModelError(f"max_records: {max_records} violates limit >= 1")
        self.max_records = int(max_records)
        self.records: list[RecordedEvent] = []
        self.dropped = 0
        self.steps_at: dict[tuple[str, str], list[int]] = {}
        self.worst: dict[tuple[str, str], RecordedEvent] = {}
        self._levels: dict[tuple[str, str], Level] = {}  # keys currently above OK

    def update(self, step: int, t: float, report: MonitorReport) -> list[RecordedEvent]:
        """Take one step's report; return the transitions it caused (also appended to
        ``records``)."""
        events = report.events
        if not self._levels and all(e.level is _OK for e in events):
            return []  # the common case: everything OK before and now
        seen: dict[tuple[str, str], MonitorEvent] = {}
        for e in events:  # worst event per key (a platform has two internal quantities)
            k = (e.monitor, e.platform)
            if k not in seen or e.level > seen[k].level:
                seen[k] = e
        new: list[RecordedEvent] = []
        for k, e in seen.items():
            lvl = e.level
            if lvl is not _OK:
                self.steps_at.setdefault(k, [0, 0])[lvl - 1] += 1
                w = self.worst.get(k)
                if w is None or lvl > w.event.level:
                    self.worst[k] = RecordedEvent(step, t, e)
            if self._levels.get(k, _OK) is not lvl:
                if lvl is _OK:
                    del self._levels[k]
                else:
                    self._levels[k] = lvl
                rec = RecordedEvent(step, t, e)
                new.append(rec)
                if len(self.records) < self.max_records:
                    self.records.append(rec)
                else:
                    self.dropped += 1
        return new

    def summary(self) -> list[dict[str, object]]:
        """Per ``(monitor, platform)`` that left OK: worst event and steps at WARN / ERROR."""
        out: list[dict[str, object]] = []
        for k, rec in self.worst.items():
            warn, error = self.steps_at[k]
            out.append({**rec.as_dict(), "steps_warn": warn, "steps_error": error})
        return out


class SafeHold:
    """Hold the last command that passed the monitors once a stop is requested.

    ``update(command, report)`` returns the command to apply: the new one while no stop was
    requested; from the step whose report asked for a stop on, the last safe one (None if the
    very first step asked for a stop: there is no safe command to hold). The first stopping
    event is kept in ``stopped_by``. Pure bookkeeping for a coordinator node.
    """

    def __init__(self) -> None:
        self.last_safe: FloatArray | None = None
        self.stopped_by: MonitorEvent | None = None

    def update(self, command: ArrayLike, report: MonitorReport) -> FloatArray | None:
        cmd = np.array(command, dtype=np.float64)
        if self.stopped_by is None and report.stop is not None:
            self.stopped_by = report.stop
        if self.stopped_by is None:
            self.last_safe = cmd
            return cmd.copy()
        return None if self.last_safe is None else self.last_safe.copy()


def stop_outcome(k: int, dt: float, event: MonitorEvent) -> tuple[str, str]:
    """The run's outcome when ``event`` stops it at step k: (state, message), state
    ``FAULT`` for ``non_finite`` and ``STOPPED`` for any other monitor, message
    ``step k (t = ... s): monitor <name>: <message> (reaction stop)``. The embedded loop
    (``coop_tools.sim``) and the nodes (``LockstepNode.check``) both word a stop with it."""
    state = "FAULT" if event.monitor == "non_finite" else "STOPPED"
    message = (
        f"step {k} (t = {k * dt:.3f} s): monitor {event.monitor}: {event.message} (reaction stop)"
    )
    return state, message
