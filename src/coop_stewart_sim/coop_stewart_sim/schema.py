"""Building blocks of the scenario schema, shared by every type a scenario is validated into.

The scenario loader (:mod:`coop_stewart_sim.scenario`), the runtime's fault types
(:mod:`coop_stewart_sim.runtime.fault_config`) and the controllers' configuration
(:mod:`coop_stewart_sim.control_config`, used as is by ``coop_stewart_control.core``) are
built from :class:`StrictModel` and the bounded number types below, so a value has one type
and one set of bounds wherever it is read. No numerics here (pydantic only).

Units are SI, angles in radians unless the name says ``_deg``. Frames: ``_W`` world, ``_O``
object (CoM frame), ``_P`` platform (origin at the grasp point), ``_G`` grasp (sensor) frame.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "Angles6",
    "AtTime",
    "Finite",
    "InertiaEntry",
    "Mat3",
    "NonNeg",
    "ParamEntry",
    "PlatformName",
    "StrictModel",
    "Vec3",
    "Vec6",
    "Vec6NonNeg",
    "WrenchEntry",
]


class StrictModel(BaseModel):
    """Frozen, keyword-constructed; unknown keys, type coercion ("1" for 1.0, a list for a
    tuple) and NaN/inf are errors (a :class:`pydantic.ValidationError`, a ValueError, naming
    the field, the value and the bound)."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


#: Bounds that keep every number far from float overflow in the models (a position of 1e300 m
#: is a typo, not a robot): lengths, angles and accelerations, inertias, wrenches, parameters.
Finite = Annotated[float, Field(allow_inf_nan=False, ge=-1e4, le=1e4)]
InertiaEntry = Annotated[float, Field(allow_inf_nan=False, ge=-1e8, le=1e8)]
WrenchEntry = Annotated[float, Field(allow_inf_nan=False, ge=-1e7, le=1e7)]
ParamEntry = Annotated[float, Field(allow_inf_nan=False, ge=-1e8, le=1e8)]
Vec3 = tuple[Finite, Finite, Finite]
Vec6 = tuple[WrenchEntry, WrenchEntry, WrenchEntry, WrenchEntry, WrenchEntry, WrenchEntry]
Mat3 = tuple[
    tuple[InertiaEntry, InertiaEntry, InertiaEntry],
    tuple[InertiaEntry, InertiaEntry, InertiaEntry],
    tuple[InertiaEntry, InertiaEntry, InertiaEntry],
]
Angles6 = tuple[Finite, Finite, Finite, Finite, Finite, Finite]
#: A time from the start of the run [s].
AtTime = Annotated[float, Field(ge=0.0, le=3600.0, description="s from the start of the run")]
NonNeg = Annotated[float, Field(ge=0.0, le=1e7)]
Vec6NonNeg = tuple[NonNeg, NonNeg, NonNeg, NonNeg, NonNeg, NonNeg]
#: A platform's name (scenario key ``platforms.<i>.name``).
PlatformName = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,30}$")]
