"""A node's quiet step in one compiled call (no rclpy): the node's math, its share of the
monitors' levels and the numbers of its critical message, from the kernels its checked step is
made of.

Most steps of a run are *quiet*: no monitor of the node's share is at ERROR, the step is not one
the node publishes ``/diagnostics`` at, nothing is degenerate. The compiled embedded loop
(``coop_stewart_control.core._loop``) runs such steps without Python; a lockstep node runs its
checked Python step (the public functions, the monitor report, the message builders of
``nodes.convert``) at every step, and on this project's 2-core machines that Python around the
kernels cost 5 to 10 times the kernels themselves. Here each role's quiet step is one kernel
call with the node's buffers: the same kernels, in the same order, on the same numbers, so its
results are the checked step's bit for bit. When the call says the step is not quiet, the node
goes on with the checked step from what the call computed (nothing is computed twice, nothing
was published).

* :class:`PlatformQuietStep`: the plant of one platform (``platform_step``) and its share of
  the monitors (``runtime._levels.platform_worst``); the numbers of ``/<p>/contribution``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import kernel_cache
from ..model import _kernels as pk
from ..model._kernels import kernel
from . import _grading, _levels

__all__ = ["CONTRIBUTION_VALUES", "PlatformQuietStep", "at_rest"]

kernel_cache.drop_stale(__file__, [pk.__file__, _grading.__file__, _levels.__file__, __file__])

#: The numbers of ``/<p>/contribution`` after its stamp, step and platform, in its fields'
#: order: apparent inertia (36, row-major), bias wrench (6), leg lengths (6), leg velocities
#: (6), leg forces as applied (6), cond(H) (``nodes.convert.contribution_of_values``).
CONTRIBUTION_VALUES = 61


@kernel
def platform_quiet(
    pp: np.ndarray, gp: np.ndarray, x: np.ndarray, applied: np.ndarray, command: np.ndarray,
    mc: np.ndarray, ml: np.ndarray, scratch: np.ndarray, work: np.ndarray, values: np.ndarray,
) -> int:  # fmt: skip
    """One platform's step for the object state ``x`` and the applied leg forces (the
    plant's ``platform_step`` into ``work``), then its share of the monitors
    (``platform_worst``; ``ml`` its one row) and the contribution's numbers into ``values``
    (:data:`CONTRIBUTION_VALUES`). Returns the worst level (0, 1, 2), or -1 for a degenerate
    leg (cond(H) NaN; ``values`` not written)."""
    pk.platform_step(pp, gp, x, applied, work)
    cond = work[pk.PW_COND]
    if cond != cond:
        return -1
    worst = _levels.platform_worst(
        mc, ml, work[pk.PW_WS : pk.PW_WS + 18], cond, applied, command, scratch
    )
    for j in range(36):
        values[j] = work[pk.PW_J + j]
    for j in range(6):
        values[36 + j] = work[pk.PW_BIAS + j]
        values[42 + j] = work[pk.PW_LEN + j]
        values[48 + j] = work[pk.PW_LDOT + j]
        values[54 + j] = applied[j]
    values[60] = cond
    return worst


def at_rest() -> np.ndarray:
    """An object state vector ``x`` at rest at the origin (``[p, R row-major, v, w]``): what
    the quiet steps' constructors (these and ``coop_stewart_control.core.quiet``'s) pass their
    kernels, once, to load them."""
    return np.concatenate((np.zeros(3), np.eye(3).reshape(9), np.zeros(6)))


class PlatformQuietStep:
    """The quiet step of platform ``i`` of a :class:`~.monitors.MonitorGate` (its ``mc``, its
    row of ``ml``) with the plant ``plant`` (:class:`~coop_stewart_sim.model.plant.
    PlatformPlant`).

    ``__call__(x, applied, command)`` runs it; :attr:`work` then holds the plant's work buffer
    of the step (what :func:`~coop_stewart_sim.model.plant.output_from` makes a
    :class:`~coop_stewart_sim.model.plant.PlantOutput` of: call :meth:`take_work` to hand it
    over, a new buffer is used from the next step on) and :attr:`values` the contribution's
    numbers.
    """

    def __init__(self, plant: Any, gate: Any, i: int) -> None:
        self.plant = plant
        self.mc, self.ml = gate.mc, gate.ml[i : i + 1]
        self.scratch = np.zeros(4, dtype=np.int64)
        self.work = np.empty(pk.PW_SIZE)
        self.values = np.empty(CONTRIBUTION_VALUES)
        # load the compiled step now (from the cache), not at the first step of a run: a dry
        # call at rest into scratch arrays (each call sets what it uses)
        z6 = np.zeros(6)
        platform_quiet(
            plant.params, plant.grasp_params, at_rest(), z6, z6, self.mc, self.ml,
            np.zeros(4, dtype=np.int64), np.empty(pk.PW_SIZE), np.empty(CONTRIBUTION_VALUES),
        )  # fmt: skip

    def __call__(self, x: np.ndarray, applied: np.ndarray, command: np.ndarray) -> int:
        """The worst level of the step (-1: a degenerate leg); ``x`` (18,), ``applied`` and
        ``command`` (6,) as :meth:`PlatformPlant.actuate` returns them."""
        plant = self.plant
        return int(
            platform_quiet(
                plant.params, plant.grasp_params, pk.arg(x), pk.arg(applied), pk.arg(command),
                self.mc, self.ml, self.scratch, self.work, self.values,
            )
        )  # fmt: skip

    def take_work(self) -> np.ndarray:
        """The step's work buffer, no longer used here."""
        work, self.work = self.work, np.empty(pk.PW_SIZE)
        return work
