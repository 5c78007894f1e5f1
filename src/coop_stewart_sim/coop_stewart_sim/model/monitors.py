"""Runtime monitors: one pure check per step of every limit a run must respect (no rclpy).

Each monitor turns the signals of one lockstep step into :class:`MonitorEvent` s, one per monitor
and platform (the worst leg or component), at every level, so that a node can publish them all on
``/diagnostics`` and a run can record what went wrong:

============================  ==========================================  =======================
monitor (``name``)            value, unit                                 WARN / ERROR when
============================  ==========================================  =======================
``stroke``                    min over legs of the stroke margin, m       margin < ``warn_margin_m``
                              ``min(l - l_min, l_max - l)``               / margin < 0
``base_cone`` (U joint)       largest leg angle to the base normal, deg   angle > limit - margin
``top_cone`` (S joint)        largest leg angle to the platform normal    / angle > limit
``cond_H``                    cond(H), moment rows / platform radius      cond > ``warn_fraction``
                                                                          x / > ``cond_max``
``actuator_force``            largest leg force demand ``|F_m + F_f|``, N applied > continuous
                                                                          rating / demand > peak
                                                                          rating (clipped)
``actuator_tracking``         largest ``|applied - commanded|`` leg       - / > ``tolerance_N``
                              force, N (stuck or weakened actuator)
``internal_wrench``           ``|f|`` and ``|tau|`` of ``P F_e`` at the   > ``warn_fraction`` x
                              grasp, N and N m                            bound / > bound
``internal_error``            ``|f|``, ``|tau|`` of ``P F_e - P F_int_d``  same
``tracking``                  ``|p - p_d|`` (m), ``|log(R R_d^T)|`` (rad)  same
``non_finite``                number of non-finite entries                - / any (always stop)
============================  ==========================================  =======================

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

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ModelError
from .platform import PlatformModel, WorkspaceReport
from .so3 import log_so3

__all__ = [
    "MONITOR_NAMES",
    "ActuatorForceMonitor",
    "ActuatorTrackingMonitor",
    "CondMonitor",
    "ConeMonitor",
    "EventLog",
    "Level",
    "MonitorConfig",
    "MonitorEvent",
    "MonitorReport",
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
    "evaluate",
]

FloatArray = NDArray[np.float64]
Reaction = Literal["flag", "stop"]
_REACTIONS: tuple[str, ...] = ("flag", "stop")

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
# configuration
# --------------------------------------------------------------------------------------------
def _check_reaction(where: str, reaction: str) -> None:
    if reaction not in _REACTIONS:
        raise ModelError(f"{where}.reaction: {reaction!r} is not one of {_REACTIONS}")


def _check_positive(where: str, value: float, *, upper: float = math.inf) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and 0.0 < value <= upper):
        raise ModelError(f"{where}: value {value!r} violates limit 0 < value <= {upper:g}")


def _check_non_negative(where: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
        raise ModelError(f"{where}: value {value!r} violates limit >= 0 (finite)")


@dataclass(frozen=True)
class StrokeMonitor:
    """ERROR when a leg leaves its stroke (margin < 0 m), WARN within ``warn_margin_m`` of it."""

    enabled: bool = True
    reaction: Reaction = "stop"
    warn_margin_m: float = 0.05

    def __post_init__(self) -> None:
        _check_reaction("stroke", self.reaction)
        _check_non_negative("stroke.warn_margin_m", self.warn_margin_m)


@dataclass(frozen=True)
class ConeMonitor:
    """U (base) and S (top) joint cones: ERROR beyond the model's limit, WARN within the margin."""

    enabled: bool = True
    reaction: Reaction = "stop"
    warn_margin_rad: float = math.radians(2.0)

    def __post_init__(self) -> None:
        _check_reaction("joint_cones", self.reaction)
        _check_non_negative("joint_cones.warn_margin_rad", self.warn_margin_rad)


@dataclass(frozen=True)
class CondMonitor:
    """ERROR when cond(H) exceeds the model's ``cond_max``, WARN above ``warn_fraction`` of it."""

    enabled: bool = True
    reaction: Reaction = "stop"
    warn_fraction: float = 0.8

    def __post_init__(self) -> None:
        _check_reaction("cond_H", self.reaction)
        _check_positive("cond_H.warn_fraction", self.warn_fraction, upper=1.0)


@dataclass(frozen=True)
class ActuatorForceMonitor:
    """WARN when an applied leg force exceeds the continuous rating, ERROR when the demand
    exceeds the peak rating (the coordinator clipped it)."""

    enabled: bool = True
    reaction: Reaction = "flag"

    def __post_init__(self) -> None:
        _check_reaction("actuator_force", self.reaction)


@dataclass(frozen=True)
class ActuatorTrackingMonitor:
    """ERROR when a leg's applied force differs from its command by more than ``tolerance_N``."""

    enabled: bool = True
    reaction: Reaction = "stop"
    tolerance_N: float = 10.0

    def __post_init__(self) -> None:
        _check_reaction("actuator_tracking", self.reaction)
        _check_positive("actuator_tracking.tolerance_N", self.tolerance_N)


@dataclass(frozen=True)
class WrenchBound:
    """Bound on ``|f|`` [N] and ``|tau|`` [N m] of a per-grasp wrench; WARN above the fraction."""

    enabled: bool = True
    reaction: Reaction = "flag"
    force_max_N: float = 2000.0
    moment_max_Nm: float = 1500.0
    warn_fraction: float = 0.5
    name: str = "internal_wrench"

    def __post_init__(self) -> None:
        _check_reaction(self.name, self.reaction)
        _check_positive(f"{self.name}.force_max_N", self.force_max_N)
        _check_positive(f"{self.name}.moment_max_Nm", self.moment_max_Nm)
        _check_positive(f"{self.name}.warn_fraction", self.warn_fraction, upper=1.0)


@dataclass(frozen=True)
class TrackingMonitor:
    """Bound on the object's position [m] and orientation [rad] error to the desired path."""

    enabled: bool = True
    reaction: Reaction = "flag"
    position_max_m: float = 0.10
    orientation_max_rad: float = 0.20
    warn_fraction: float = 0.5

    def __post_init__(self) -> None:
        _check_reaction("tracking", self.reaction)
        _check_positive("tracking.position_max_m", self.position_max_m)
        _check_positive("tracking.orientation_max_rad", self.orientation_max_rad, upper=math.pi)
        _check_positive("tracking.warn_fraction", self.warn_fraction, upper=1.0)


def _default_internal_error() -> WrenchBound:
    return WrenchBound(force_max_N=1000.0, moment_max_Nm=1000.0, name="internal_error")


@dataclass(frozen=True)
class MonitorConfig:
    """Every monitor's thresholds and reaction (scenario key ``monitors:``)."""

    stroke: StrokeMonitor = field(default_factory=StrokeMonitor)
    joint_cones: ConeMonitor = field(default_factory=ConeMonitor)
    cond_H: CondMonitor = field(default_factory=CondMonitor)
    actuator_force: ActuatorForceMonitor = field(default_factory=ActuatorForceMonitor)
    actuator_tracking: ActuatorTrackingMonitor = field(default_factory=ActuatorTrackingMonitor)
    internal_wrench: WrenchBound = field(default_factory=WrenchBound)
    internal_error: WrenchBound = field(default_factory=_default_internal_error)
    tracking: TrackingMonitor = field(default_factory=TrackingMonitor)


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


@dataclass(frozen=True, slots=True)
class MonitorEvent:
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


@dataclass(frozen=True)
class MonitorReport:
    """All events of one step, in :data:`MONITOR_NAMES` order then platform order."""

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
        return next((e for e in self.events if e.stops), None)


def _level(value: float, error: float, warn: float, *, lower: bool = False) -> Level:
    """Level of ``value`` against an ERROR limit and a WARN threshold (NaN is an ERROR)."""
    if lower:
        if not value >= error:
            return Level.ERROR
        return Level.WARN if value < warn else Level.OK
    if not value <= error:
        return Level.ERROR
    return Level.WARN if value > warn else Level.OK


def _event(
    monitor: str,
    platform: str,
    item: str,
    value: float,
    error: float,
    warn: float,
    unit: str,
    reaction: Reaction,
    *,
    lower: bool = False,
    detail: str = "",
) -> MonitorEvent:
    lvl = _level(value, error, warn, lower=lower)
    limit = warn if lvl is Level.WARN else error
    return MonitorEvent(monitor, platform, item, value, limit, unit, lvl, reaction, detail)


def _worst(values: FloatArray, *, lower: bool) -> int:
    """Index of the worst entry (smallest if ``lower``), NaN counting as the worst."""
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        return int(bad[0])
    return int(np.argmin(values) if lower else np.argmax(values))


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
        margin = np.asarray(report.stroke_margin_m, dtype=np.float64)
        k = _worst(margin, lower=True)
        c = cfg.stroke
        out.append(
            _event(
                "stroke", name, f"leg {k + 1}", float(margin[k]), 0.0, c.warn_margin_m, "m",
                c.reaction, lower=True,
            )
        )  # fmt: skip
    if cfg.joint_cones.enabled:
        c2 = cfg.joint_cones
        for monitor, angles, limit in (
            ("base_cone", report.base_cone_rad, model.base_cone_max_rad),
            ("top_cone", report.top_cone_rad, model.top_cone_max_rad),
        ):
            a = np.asarray(angles, dtype=np.float64)
            k = _worst(a, lower=False)
            out.append(
                _event(
                    monitor, name, f"leg {k + 1}", math.degrees(float(a[k])),
                    math.degrees(limit), math.degrees(max(limit - c2.warn_margin_rad, 0.0)),
                    "deg", c2.reaction,
                )
            )  # fmt: skip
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
    demand = None if demand_N is None else np.abs(np.asarray(demand_N, dtype=np.float64))
    command = None if command_N is None else np.asarray(command_N, dtype=np.float64)
    applied = None if applied_N is None else np.asarray(applied_N, dtype=np.float64)
    if cfg.actuator_force.enabled and (demand is not None or command is not None):
        actual = applied if applied is not None else command
        peak, cont = model.force_peak_N, model.force_continuous_N
        reaction = cfg.actuator_force.reaction
        if demand is not None and not bool(np.all(demand <= peak)):
            k = _worst(demand, lower=False)
            ev = MonitorEvent(
                "actuator_force", name, f"leg {k + 1}", float(demand[k]), peak, "N",
                Level.ERROR, reaction, f"clipped to {peak:.4g} N",
            )  # fmt: skip
        elif actual is not None and not bool(np.all(np.abs(actual) <= cont)):
            k = _worst(np.abs(actual), lower=False)
            ev = MonitorEvent(
                "actuator_force", name, f"leg {k + 1}", float(abs(actual[k])), cont, "N",
                Level.WARN, reaction, "continuous rating exceeded",
            )  # fmt: skip
        else:
            mags = demand if demand is not None else np.abs(actual)  # type: ignore[arg-type]
            k = _worst(mags, lower=False)
            ev = MonitorEvent(
                "actuator_force", name, f"leg {k + 1}", float(mags[k]), peak, "N", Level.OK,
                reaction,
            )  # fmt: skip
        out.append(ev)
    if cfg.actuator_tracking.enabled and command is not None and applied is not None:
        c = cfg.actuator_tracking
        diff = np.abs(applied - command)
        k = _worst(diff, lower=False)
        detail = ""
        if not diff[k] <= c.tolerance_N:
            detail = f"commanded {command[k]:.4g} N, applied {applied[k]:.4g} N"
        out.append(
            _event(
                "actuator_tracking", name, f"leg {k + 1}", float(diff[k]), c.tolerance_N,
                c.tolerance_N, "N", c.reaction, detail=detail,
            )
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
    fi = np.asarray(internal_W, dtype=np.float64).reshape(n, 6)
    out: list[MonitorEvent] = []
    pairs: list[tuple[WrenchBound, FloatArray]] = [(cfg.internal_wrench, fi)]
    if reference_W is not None:
        ref = np.asarray(reference_W, dtype=np.float64).reshape(n, 6)
        pairs.append((cfg.internal_error, fi - ref))
    for bound, w in pairs:
        if not bound.enabled:
            continue
        f = np.sqrt(np.sum(w[:, :3] ** 2, axis=1))
        tau = np.sqrt(np.sum(w[:, 3:] ** 2, axis=1))
        frac = bound.warn_fraction
        for i, pname in enumerate(names):
            for item, value, limit, unit in (
                ("force", float(f[i]), bound.force_max_N, "N"),
                ("moment", float(tau[i]), bound.moment_max_Nm, "N m"),
            ):
                out.append(
                    _event(
                        bound.name, pname, item, value, limit, frac * limit, unit,
                        bound.reaction,
                    )
                )  # fmt: skip
    return out


def check_tracking(
    p_W: ArrayLike, R_WO: ArrayLike, p_d_W: ArrayLike, R_d_WO: ArrayLike, cfg: MonitorConfig
) -> list[MonitorEvent]:
    """``tracking``: object position error ``|p - p_d|`` [m] and ``|log(R R_d^T)|`` [rad]."""
    c = cfg.tracking
    if not c.enabled:
        return []
    e_p = float(np.linalg.norm(np.asarray(p_W, np.float64) - np.asarray(p_d_W, np.float64)))
    R = np.asarray(R_WO, dtype=np.float64)
    Rd = np.asarray(R_d_WO, dtype=np.float64)
    if np.all(np.isfinite(R)) and np.all(np.isfinite(Rd)):
        e_o = float(np.linalg.norm(log_so3(R @ Rd.T)))
    else:
        e_o = math.nan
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
    total = 0
    first = ""
    for key, value in arrays.items():
        a = np.asarray(value, dtype=np.float64)
        bad = ~np.isfinite(a)
        count = int(np.count_nonzero(bad))
        if count and not first:
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            shown = "" if a.ndim == 0 else str(list(idx))
            first = f"{key}{shown} = {a[idx] if a.ndim else float(a)}"
        total += count
    level = Level.ERROR if total else Level.OK
    return MonitorEvent("non_finite", platform, first, float(total), 0.0, "", level, "stop")


# --------------------------------------------------------------------------------------------
# one step
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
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
    per_name: dict[str, list[MonitorEvent]] = {m: [] for m in MONITOR_NAMES}
    for sig in platforms:
        if sig.workspace is not None:
            for e in check_workspace_limits(sig.name, sig.model, sig.workspace, cfg):
                per_name[e.monitor].append(e)
        for e in check_actuators(
            sig.name, sig.model, cfg,
            demand_N=sig.demand_N, command_N=sig.command_N, applied_N=sig.applied_N,
        ):  # fmt: skip
            per_name[e.monitor].append(e)
    if internal_W is not None:
        names = [s.name for s in platforms]
        for e in check_internal_wrench(names, internal_W, cfg, reference_W=internal_reference_W):
            per_name[e.monitor].append(e)
    if tracking is not None:
        per_name["tracking"] += check_tracking(*tracking, cfg)
    for m in MONITOR_NAMES[1:]:
        events += per_name[m]
    return MonitorReport(events=tuple(events))


# --------------------------------------------------------------------------------------------
# what a run keeps
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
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
    its level changes or it clears), not at every step. ``steps_at`` counts the steps spent at
    each level; ``worst`` keeps the first event at the highest level reached.
    """

    def __init__(self, *, max_records: int = 10000) -> None:
        if max_records < 1:
            raise ModelError(f"max_records: {max_records} violates limit >= 1")
        self.max_records = int(max_records)
        self.records: list[RecordedEvent] = []
        self.dropped = 0
        self.steps_at: dict[tuple[str, str], list[int]] = {}
        self.worst: dict[tuple[str, str], RecordedEvent] = {}
        self._levels: dict[tuple[str, str], Level] = {}

    def update(self, step: int, t: float, report: MonitorReport) -> list[RecordedEvent]:
        """Take one step's report; return the transitions it caused (also appended to
        ``records``)."""
        new: list[RecordedEvent] = []
        seen: dict[tuple[str, str], MonitorEvent] = {}
        for e in report.events:  # worst event per key (a platform has two internal quantities)
            k = e.key
            if k not in seen or e.level > seen[k].level:
                seen[k] = e
        for k, e in seen.items():
            counts = self.steps_at.setdefault(k, [0, 0, 0])
            counts[int(e.level)] += 1
            if e.level is not Level.OK and (
                k not in self.worst or e.level > self.worst[k].event.level
            ):
                self.worst[k] = RecordedEvent(step, t, e)
            if self._levels.get(k, Level.OK) is not e.level:
                self._levels[k] = e.level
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
            counts = self.steps_at[k]
            out.append({**rec.as_dict(), "steps_warn": counts[1], "steps_error": counts[2]})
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
