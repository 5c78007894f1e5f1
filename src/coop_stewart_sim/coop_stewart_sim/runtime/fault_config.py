"""The faults a scenario injects: one type per fault, the ``faults:`` schema of a scenario.

One type per fault, used as is by the scenario loader (each entry of ``faults:`` is a mapping
with one key of :data:`FAULT_KINDS`, validated straight into the type below) and by the runtime
(:mod:`.faults`, the embedded simulation, the nodes): one set of names, SI units in the names,
as a person writes them in a scenario file. They are frozen, keyword-constructed pydantic
models: unknown keys, wrong types (a list for a tuple, ``"1"`` for 1.0), NaN/inf and values
outside the bounds raise :class:`pydantic.ValidationError` (a :class:`ValueError`) naming the
field, the value and the bound. What the runtime derives from them is a property
(:attr:`SensorFault.until_s`, :attr:`ActuatorFault.index`); a platform is named as in
``platforms:`` (the scenario checks that it exists; the runtime looks its index up among the
platform names it holds).

The behaviour of each fault, and the helpers that apply them, are in :mod:`.faults`; this
module imports no numerics (the scenario loader uses it), except the object model that checks
a new inertia.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, ClassVar, Literal

from pydantic import Field, model_validator

from ..schema import AtTime, Mat3, PlatformName, StrictModel, Vec3, Vec6, Vec6NonNeg

if TYPE_CHECKING:  # the physics is imported when a payload change is checked or applied
    from ..model.rigid_object import ObjectModel

__all__ = [
    "FAULT_KINDS",
    "ActuatorFault",
    "Fault",
    "GraspOffsetError",
    "MessageDelay",
    "MessageDrop",
    "NodeKill",
    "PayloadChange",
    "SensorFault",
]

#: A duration [s] (None: to the end of the run).
Duration = Annotated[float, Field(gt=0.0, le=3600.0)] | None


def _until(at_s: float, duration_s: float | None) -> float:
    return math.inf if duration_s is None else at_s + duration_s


class PayloadChange(StrictModel):
    """The true object changes mass (and inertia, if given; else it keeps its inertia) at
    ``at_s``: ``mass_kg`` [kg], ``inertia_O_kg_m2`` (3x3, object frame about the CoM, kg m^2,
    physically consistent)."""

    kind: ClassVar[str] = "payload"

    at_s: AtTime
    mass_kg: Annotated[float, Field(gt=0.0, le=1e5)]
    inertia_O_kg_m2: Mat3 | None = None

    @model_validator(mode="after")
    def _physical(self) -> PayloadChange:
        if self.inertia_O_kg_m2 is not None:
            from ..model.rigid_object import ObjectModel  # the one check of an inertia

            try:
                ObjectModel(mass=self.mass_kg, inertia_B=self.inertia_O_kg_m2)  # type: ignore[arg-type]
            except ValueError as exc:
                raise ValueError(f"inertia_O_kg_m2: {exc}") from None
        return self

    def new_object(self, current: ObjectModel) -> ObjectModel:
        """The object after the change (``current``'s inertia if none was given)."""
        from ..model.rigid_object import ObjectModel

        inertia = current.inertia_B if self.inertia_O_kg_m2 is None else self.inertia_O_kg_m2
        return ObjectModel(mass=self.mass_kg, inertia_B=inertia)  # type: ignore[arg-type]

    def describe(self) -> str:
        tail = "" if self.inertia_O_kg_m2 is None else ", new inertia"
        return f"payload change to {self.mass_kg:.6g} kg{tail} at {self.at_s:g} s"


class GraspOffsetError(StrictModel):
    """From ``at_s`` the controllers' grasp point of ``platform`` is off by ``offset_O_m``
    (object frame, m); the plant keeps the true grasp."""

    kind: ClassVar[str] = "grasp_offset"

    at_s: AtTime = 0.0
    platform: PlatformName
    offset_O_m: Vec3

    def describe(self) -> str:
        off = ", ".join(f"{x:.4g}" for x in self.offset_O_m)
        return f"{self.platform}: controllers' grasp offset by [{off}] m at {self.at_s:g} s"


class SensorFault(StrictModel):
    """Noise (std) and bias on the measured contact wrenches the controllers receive, grasp
    frame ``[fx, fy, fz (N), tx, ty, tz (N m)]``, from ``at_s`` for ``duration_s`` (None: to the
    end); ``platform`` None = every grasp; ``seed`` seeds the stateless generator."""

    kind: ClassVar[str] = "ft_sensor"

    at_s: AtTime = 0.0
    duration_s: Duration = None
    platform: PlatformName | None = None
    noise_std: Vec6NonNeg = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    bias: Vec6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0

    @property
    def until_s(self) -> float:
        """End of the fault [s] (``inf``: the end of the run)."""
        return _until(self.at_s, self.duration_s)

    def describe(self) -> str:
        who = self.platform or "every grasp"
        return (
            f"{who}: F/T noise std {list(self.noise_std)} bias {list(self.bias)} "
            f"from {self.at_s:g} s"
        )


class MessageDrop(StrictModel):
    """``steps`` messages of ``topic`` lost from ``at_s`` on (the receivers reuse the last)."""

    kind: ClassVar[str] = "drop"

    at_s: AtTime
    steps: Annotated[int, Field(ge=1, le=10**6)] = 1
    topic: Literal["contact_wrenches"] = "contact_wrenches"

    def describe(self) -> str:
        return f"{self.topic}: {self.steps} message(s) dropped from {self.at_s:g} s"


class MessageDelay(StrictModel):
    """Messages of ``topic`` that would arrive from ``at_s`` for ``duration_s`` (None: to the
    end) arrive ``steps`` steps late."""

    kind: ClassVar[str] = "delay"

    at_s: AtTime
    steps: Annotated[int, Field(ge=1, le=10**5)]
    duration_s: Duration = None
    topic: Literal["contact_wrenches"] = "contact_wrenches"

    @property
    def until_s(self) -> float:
        """End of the window [s] (``inf``: the end of the run)."""
        return _until(self.at_s, self.duration_s)

    def describe(self) -> str:
        end = "the end" if math.isinf(self.until_s) else f"{self.until_s:g} s"
        return f"{self.topic}: delayed by {self.steps} step(s) from {self.at_s:g} s to {end}"


class ActuatorFault(StrictModel):
    """Leg ``leg`` (1..6, as ``leg1..leg6`` on ``/<platform>/legs``) of ``platform`` is stuck
    (its force frozen at the value it had) or weakened (force = ``factor`` x command)."""

    kind: ClassVar[str] = "actuator"

    at_s: AtTime
    platform: PlatformName
    leg: Annotated[int, Field(ge=1, le=6)]
    mode: Literal["stuck", "weakened"]
    factor: Annotated[float, Field(ge=0.0, le=1.0)] = 0.5

    @property
    def index(self) -> int:
        """0-based leg index into a platform's (6,) force vector."""
        return self.leg - 1

    def describe(self) -> str:
        what = "stuck" if self.mode == "stuck" else f"weakened to {self.factor:g} x command"
        return f"{self.platform} leg {self.leg} actuator {what} at {self.at_s:g} s"


class NodeKill(StrictModel):
    """The multi-process launcher kills ``node`` at ``at_s`` (the embedded run rejects it)."""

    kind: ClassVar[str] = "kill"

    at_s: AtTime
    node: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,40}$")]

    def describe(self) -> str:
        return f"node {self.node} killed at {self.at_s:g} s"


Fault = (
    PayloadChange
    | GraspOffsetError
    | SensorFault
    | MessageDrop
    | MessageDelay
    | ActuatorFault
    | NodeKill
)

#: Keys of a fault entry of a scenario; each entry of ``faults:`` has exactly one.
FAULT_KINDS = ("payload", "grasp_offset", "ft_sensor", "drop", "delay", "actuator", "kill")
