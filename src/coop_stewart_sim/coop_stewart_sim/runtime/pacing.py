"""Pacing a lockstep loop to a multiple of real time (``--real-time X``), and its late steps.

Step k is due at wall time ``start + k dt / X``. A loop that is early waits; one that is behind
cannot catch up, and each step it starts more than :data:`LATE_TOLERANCE_S` after it was due
is a late step. :class:`Pacer` is the schedule and the tally; object_world (the clock) asks it
how long to wait before each step and reports :meth:`Pacer.summary` when the run ends (the
launcher puts it into ``metrics.json`` and the summary). Pure Python, no rclpy.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

__all__ = ["LATE_TOLERANCE_S", "Pacer", "PacingSummary", "parse_summary"]

#: A step that starts more than this after its due time is late (s, wall clock).
LATE_TOLERANCE_S = 1e-3

_SUMMARY = re.compile(
    r"paced at ([0-9.eE+-]+)x real time: (\d+) of (\d+) steps late by more than "
    r"([0-9.eE+-]+) ms, worst ([0-9.eE+-]+) ms"
)


@dataclass(frozen=True)
class PacingSummary:
    """How a paced run kept pace: ``late_steps`` of ``steps`` started late, the worst by
    ``worst_lateness_s``."""

    real_time_factor: float
    steps: int
    late_steps: int
    worst_lateness_s: float
    tolerance_s: float = LATE_TOLERANCE_S

    def line(self) -> str:
        """The text object_world prints (:func:`parse_summary` reads it back)."""
        return (
            f"paced at {self.real_time_factor:g}x real time: {self.late_steps} of {self.steps} "
            f"steps late by more than {self.tolerance_s * 1e3:g} ms, worst "
            f"{self.worst_lateness_s * 1e3:.3f} ms"
        )

    def as_dict(self) -> dict[str, float | int]:
        return {
            "real_time_factor_target": self.real_time_factor,
            "steps": self.steps,
            "late_steps": self.late_steps,
            "worst_lateness_s": self.worst_lateness_s,
            "late_tolerance_s": self.tolerance_s,
        }


def parse_summary(text: str) -> PacingSummary | None:
    """The last :meth:`PacingSummary.line` in ``text`` (a node's log), or None."""
    found = _SUMMARY.findall(text)
    if not found:
        return None
    factor, late, steps, tol_ms, worst_ms = found[-1]
    return PacingSummary(
        real_time_factor=float(factor),
        steps=int(steps),
        late_steps=int(late),
        worst_lateness_s=float(worst_ms) / 1e3,
        tolerance_s=float(tol_ms) / 1e3,
    )


class Pacer:
    """The wall-clock schedule of a loop paced to ``factor`` times real time.

    Raises:
        ValueError: ``dt`` or ``factor`` is not a finite number > 0.
    """

    def __init__(self, dt: float, factor: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"pacing: dt = {dt} s is not a finite number > 0")
        if not (math.isfinite(factor) and factor > 0.0):
            raise ValueError(f"pacing: real-time factor {factor} is not a finite number > 0")
        self.dt, self.factor = float(dt), float(factor)
        self.start = 0.0
        self.steps = 0
        self.late_steps = 0
        self.worst_lateness_s = 0.0

    def wait_s(self, k: int, now: float) -> float:
        """How long to wait (s, >= 0) before step k starts at wall time ``now``; a step
        already more than :data:`LATE_TOLERANCE_S` past due counts as late."""
        if k == 0:
            self.start = now
        due = self.start + k * self.dt / self.factor
        self.steps += 1
        late = now - due
        if late > LATE_TOLERANCE_S:
            self.late_steps += 1
            self.worst_lateness_s = max(self.worst_lateness_s, late)
        return max(0.0, -late)

    def summary(self) -> PacingSummary:
        return PacingSummary(self.factor, self.steps, self.late_steps, self.worst_lateness_s)
