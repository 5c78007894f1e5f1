"""Exceptions of the control core, and the boundary checks that raise them.

Every error names the offending argument (or configuration key), the value that was given and
the limit or shape it violated, so a typo in a scenario file is reported where it was made.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ConfigError", "ControlError", "as_finite_array", "as_finite_scalar"]


class ControlError(ValueError):
    """An argument of a control-core function is invalid (shape, finiteness, range)."""


class ConfigError(ControlError):
    """A configuration value (scenario key, gain, bound) is invalid; the message names the key."""


def as_finite_array(
    name: str,
    value: ArrayLike,
    shape: Sequence[int | None],
    *,
    error: type[ControlError] = ControlError,
) -> NDArray[np.float64]:
    """Return ``value`` as a float64 array after checking its shape and finiteness.

    ``shape`` may contain ``None`` for an axis of any length. Raises ``error`` (ControlError by
    default) naming ``name``, the shape given and the shape expected, or the first non-finite
    entry.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise error(f"{name}: cannot convert {value!r} to a float array ({exc})") from exc
    expected = tuple(shape)
    if arr.ndim != len(expected) or any(
        e is not None and e != s for e, s in zip(expected, arr.shape, strict=False)
    ):
        shown = tuple("n" if e is None else e for e in expected)
        raise error(f"{name}: shape {arr.shape} given, expected {shown}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise error(
            f"{name}: entry {tuple(int(i) for i in bad)} is {arr[tuple(bad)]}, must be finite"
        )
    return arr


def as_finite_scalar(
    name: str,
    value: float,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    strict_minimum: bool = False,
    error: type[ControlError] = ControlError,
) -> float:
    """Return ``value`` as a float after checking it is finite and within the given bounds.

    ``minimum`` is inclusive unless ``strict_minimum``; ``maximum`` is inclusive. Raises ``error``
    naming ``name``, the value and the violated limit.
    """
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise error(f"{name}: {value!r} is not a number") from exc
    if not math.isfinite(x):  # x is a float: 20 times faster than np.isfinite
        raise error(f"{name}: {x} must be finite")
    if minimum is not None:
        if strict_minimum and not x > minimum:
            raise error(f"{name}: {x} must be > {minimum}")
        if not strict_minimum and not x >= minimum:
            raise error(f"{name}: {x} must be >= {minimum}")
    if maximum is not None and not x <= maximum:
        raise error(f"{name}: {x} must be <= {maximum}")
    return x
