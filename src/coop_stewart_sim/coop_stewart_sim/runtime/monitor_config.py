"""Thresholds and reactions of the runtime monitors: the ``monitors:`` schema of a scenario.

One type per monitor, used as is by the scenario loader (:class:`coop_stewart_sim.scenario.
Scenario` validates ``monitors:`` straight into :class:`MonitorConfig`) and by the monitors
(:mod:`.monitors`): one set of names, SI units in the names (an angle a person writes in degrees
says so, ``warn_margin_deg``, and is offered in radians by a property). They are pydantic
dataclasses: frozen, keyword-constructed, :func:`dataclasses.replace` works, unknown keys and
values outside the bounds raise :class:`pydantic.ValidationError` (a :class:`ValueError`) that
names the field, the value and the bound.

The ERROR limits of stroke, joint cones, cond(H) and forces are the hexapods' (scenario key
``hexapod``); here are the warning margins, the extra bounds and what an ERROR does:
``"flag"`` (record, saturate, go on) or ``"stop"`` (controlled stop).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, ClassVar, Literal

from pydantic import ConfigDict, Field, Strict, StrictBool
from pydantic.dataclasses import dataclass

__all__ = [
    "ActuatorForceMonitor",
    "ActuatorTrackingMonitor",
    "CondMonitor",
    "ConeMonitor",
    "InternalErrorBound",
    "MonitorConfig",
    "NonFiniteMonitor",
    "Reaction",
    "StrokeMonitor",
    "TrackingMonitor",
    "WrenchBound",
]

Reaction = Literal["flag", "stop"]
_Positive = Annotated[float, Strict(), Field(gt=0.0, le=1e7)]
_Fraction = Annotated[float, Strict(), Field(gt=0.0, le=1.0)]
#: Unknown keys rejected, no NaN/inf, every field strict (``Strict``, ``StrictBool``: no "1" for
#: 1.0, no 1 for true) as every scenario type; not ``strict=True`` for the whole dataclass,
#: which would refuse the mapping a scenario file gives.
_SCHEMA = ConfigDict(extra="forbid", allow_inf_nan=False)


@dataclass(frozen=True, config=_SCHEMA)
class StrokeMonitor:
    """ERROR when a leg leaves its stroke (margin < 0 m), WARN within ``warn_margin_m`` of it."""

    enabled: StrictBool = True
    reaction: Reaction = "stop"
    warn_margin_m: Annotated[float, Strict(), Field(ge=0.0, le=10.0)] = 0.05


@dataclass(frozen=True, config=_SCHEMA)
class ConeMonitor:
    """U (base) and S (top) joint cones: ERROR beyond the hexapod's ``*_cone_max_deg``, WARN
    within ``warn_margin_deg`` of it."""

    enabled: StrictBool = True
    reaction: Reaction = "stop"
    warn_margin_deg: Annotated[float, Strict(), Field(ge=0.0, lt=90.0)] = 2.0

    @property
    def warn_margin_rad(self) -> float:
        """``warn_margin_deg`` in rad."""
        return math.radians(self.warn_margin_deg)


@dataclass(frozen=True, config=_SCHEMA)
class CondMonitor:
    """ERROR when cond(H) exceeds the hexapod's ``cond_max``, WARN above ``warn_fraction`` of
    it."""

    enabled: StrictBool = True
    reaction: Reaction = "stop"
    warn_fraction: _Fraction = 0.8


@dataclass(frozen=True, config=_SCHEMA)
class ActuatorForceMonitor:
    """WARN when an applied leg force exceeds ``force_continuous_N``, ERROR when a demand above
    ``force_peak_N`` is clipped (by the coordinator)."""

    enabled: StrictBool = True
    reaction: Reaction = "flag"


@dataclass(frozen=True, config=_SCHEMA)
class ActuatorTrackingMonitor:
    """ERROR when a leg's applied force differs from its command by more than ``tolerance_N``."""

    enabled: StrictBool = True
    reaction: Reaction = "stop"
    tolerance_N: _Positive = 10.0


@dataclass(frozen=True, config=_SCHEMA)
class WrenchBound:
    """Bound on ``|f|`` [N] and ``|tau|`` [N m] of the internal wrench ``P F_e`` at each grasp;
    WARN above ``warn_fraction`` of it."""

    #: monitor name in events and messages
    name: ClassVar[str] = "internal_wrench"

    enabled: StrictBool = True
    reaction: Reaction = "flag"
    force_max_N: _Positive = 2000.0
    moment_max_Nm: _Positive = 1500.0
    warn_fraction: _Fraction = 0.5


@dataclass(frozen=True, config=_SCHEMA)
class InternalErrorBound(WrenchBound):
    """The same bound on the internal-wrench error ``P F_e - P F_int_d``."""

    name: ClassVar[str] = "internal_error"

    force_max_N: _Positive = 1000.0
    moment_max_Nm: _Positive = 1000.0


@dataclass(frozen=True, config=_SCHEMA)
class TrackingMonitor:
    """Bound on the object's position [m] and orientation [rad] error to the desired path."""

    enabled: StrictBool = True
    reaction: Reaction = "flag"
    position_max_m: Annotated[float, Strict(), Field(gt=0.0, le=100.0)] = 0.10
    orientation_max_rad: Annotated[float, Strict(), Field(gt=0.0, le=math.pi)] = 0.20
    warn_fraction: _Fraction = 0.5


@dataclass(frozen=True, config=_SCHEMA)
class NonFiniteMonitor:
    """A NaN or inf anywhere always stops the run."""

    reaction: Literal["stop"] = "stop"


@dataclass(frozen=True, config=_SCHEMA)
class MonitorConfig:
    """Every monitor's thresholds and reaction (scenario key ``monitors:``)."""

    stroke: StrokeMonitor = dataclasses.field(default_factory=StrokeMonitor)
    joint_cones: ConeMonitor = dataclasses.field(default_factory=ConeMonitor)
    cond_H: CondMonitor = dataclasses.field(default_factory=CondMonitor)
    actuator_force: ActuatorForceMonitor = dataclasses.field(default_factory=ActuatorForceMonitor)
    actuator_tracking: ActuatorTrackingMonitor = dataclasses.field(
        default_factory=ActuatorTrackingMonitor
    )
    internal_wrench: WrenchBound = dataclasses.field(default_factory=WrenchBound)
    internal_error: InternalErrorBound = dataclasses.field(default_factory=InternalErrorBound)
    tracking: TrackingMonitor = dataclasses.field(default_factory=TrackingMonitor)
    non_finite: NonFiniteMonitor = dataclasses.field(default_factory=NonFiniteMonitor)
