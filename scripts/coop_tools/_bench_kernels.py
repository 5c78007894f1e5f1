"""Benchmark-only kernels: the plant's step as the compiled embedded loop calls it."""

from __future__ import annotations

import numpy as np
from coop_stewart_sim.model import _kernels as pk

from coop_stewart_sim import kernel_cache

__all__ = ["plant_steps"]

kernel_cache.drop_stale(__file__, [pk.__file__, __file__])


@pk.kernel
def plant_steps(
    n_steps: int,
    pp: np.ndarray,
    gr: np.ndarray,
    op: np.ndarray,
    g: np.ndarray,
    x: np.ndarray,
    F: np.ndarray,
    dt: float,
    work: np.ndarray,
    xdd: np.ndarray,
    F_e: np.ndarray,
    x_next: np.ndarray,
) -> bool:
    """``plant_step`` ``n_steps`` times from the same state ``x`` (its cost does not depend on
    the state: no iteration but the eigenvalues of cond(H)); False if one failed."""
    ok = True
    for _ in range(n_steps):
        ok = pk.plant_step(pp, gr, op, g, x, F, dt, work, xdd, F_e, x_next) and ok
    return ok
