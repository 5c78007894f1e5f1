"""Checks of numbers that the model, the monitors and the nodes share.

:func:`all_finite` is the one quick finiteness test of the per-step paths (a plant's command, a
received message's arrays, the monitors' ``non_finite`` signal).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["all_finite"]


def all_finite(a: np.ndarray) -> bool:
    """True if every entry of the float64 array ``a`` is finite (neither NaN nor infinite).

    One sum of squares decides almost always: it is finite exactly when no entry is NaN or
    infinite, unless finite entries overflow it (|x| above about 1e154), and then the exact
    entry-by-entry test decides. A BLAS dot product costs a third of ``np.isfinite(a).all()``
    and sets no floating-point flags, so no warning either.
    """
    flat = a.ravel()  # a view of a contiguous array; 0.2 us less than reshape(-1) here
    return math.isfinite(flat.dot(flat)) or bool(np.isfinite(flat).all())
