"""Actuator limits on leg forces: saturation that always reports what it clipped."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ControlError, as_finite_array

__all__ = ["saturate_leg_forces"]


def saturate_leg_forces(
    F: ArrayLike, limit_N: float | ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Clip leg forces to ``[-limit_N, +limit_N]`` and return ``(F_sat, saturated_mask)``.

    ``F`` leg forces [N] (n,) (push > 0); ``limit_N`` [N] scalar or (n,), each > 0.
    ``saturated_mask[k]`` is True where ``|F_k| > limit_k`` and the force was clipped: nothing
    is clipped silently. Raises ControlError on non-finite input or a non-positive limit.
    """
    F_arr = as_finite_array("F", F, (None,))
    lim = np.asarray(limit_N, dtype=np.float64)
    if lim.ndim == 0:
        lim = np.full(F_arr.shape, float(lim))
    lim = as_finite_array("limit_N", lim, F_arr.shape)
    if np.any(lim <= 0.0):
        k = int(np.argmax(lim <= 0.0))
        raise ControlError(f"limit_N[{k}]: {lim[k]} N must be > 0")
    mask = np.abs(F_arr) > lim
    return np.clip(F_arr, -lim, lim), mask
