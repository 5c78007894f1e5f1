"""The figure of ``scripts/coop plot``: numeric fields of a topic over time.

Time is the message's header stamp (sim time) when it has one, else the receive time since the
first message (wall). One line per field; a field that holds a sequence of numbers gives one
line per element (``effort`` of a JointState: six lines).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coop_tools.live_graph import LiveError, get_field, stamp_s

__all__ = ["LivePlot"]

#: Seconds between redraws of the live window.
REDRAW_S = 0.25
#: Samples kept per line.
SAMPLES_MAX = 200_000


class LivePlot:
    """Collects samples (:meth:`add`) and draws them (window or :meth:`save`)."""

    def __init__(self, topic: str, fields: Sequence[str], msgtype: str, *, window: bool) -> None:
        import matplotlib

        if not window:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.topic, self.fields, self.msgtype = topic, list(fields), msgtype
        self.t: list[float] = []
        self.values: list[list[float]] = []
        self.labels: list[str] = []
        self.sim_time: bool | None = None
        self._t0 = time.monotonic()
        self._plt = plt
        self.fig, self.ax = plt.subplots(figsize=(8.0, 4.5))
        self.ax.set_title(f"{topic} ({msgtype})")
        self.ax.grid(True)
        self._lines: list[Any] = []
        self._window = window
        self._last_draw = 0.0
        if window:
            plt.ion()
            plt.show(block=False)

    @property
    def n(self) -> int:
        return len(self.t)

    def add(self, msg: Any) -> None:
        """One message: its time and every field's value(s).

        Raises:
            LiveError: a field is missing or not numeric.
        """
        row: list[float] = []
        labels: list[str] = []
        for path in self.fields:
            value = get_field(msg, path, self.msgtype)
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf" or arr.ndim > 1:
                raise LiveError(f"field {path!r} of {self.msgtype} is not a number or numbers")
            flat = arr.reshape(-1).astype(np.float64).tolist()
            row += flat
            labels += [path] if arr.ndim == 0 else [f"{path}[{j}]" for j in range(len(flat))]
        if not self.labels:
            self.labels = labels
        if len(row) != len(self.labels):
            return  # a sequence changed length; keep the lines we have
        stamp = stamp_s(msg)
        if self.sim_time is None:
            self.sim_time = stamp is not None
        now = stamp if (self.sim_time and stamp is not None) else time.monotonic() - self._t0
        if self.n < SAMPLES_MAX:
            self.t.append(now)
            self.values.append(row)

    def _draw(self) -> None:
        if not self.n:
            return
        data = np.asarray(self.values)
        if not self._lines:
            self._lines = [self.ax.plot([], [], label=lab)[0] for lab in self.labels]
            self.ax.legend(loc="upper right", fontsize=8)
            self.ax.set_xlabel("sim time [s]" if self.sim_time else "receive time [s]")
        for j, line in enumerate(self._lines):
            line.set_data(self.t, data[:, j])
        self.ax.relim()
        self.ax.autoscale_view()

    def refresh(self) -> None:
        """Redraw the live window every :data:`REDRAW_S` (no-op without a window)."""
        if not self._window or time.monotonic() - self._last_draw < REDRAW_S:
            return
        self._draw()
        self.fig.canvas.draw_idle()
        self._plt.pause(0.001)
        self._last_draw = time.monotonic()

    def open(self) -> bool:
        """False once the user closed the window."""
        return not self._window or bool(self._plt.fignum_exists(self.fig.number))

    def save(self, path: Path) -> None:
        self._draw()
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fig.savefig(path, dpi=100)

    def summary(self) -> list[str]:
        """One line per plotted line: samples, first and last time, min and max."""
        if not self.n:
            return []
        data = np.asarray(self.values)
        return [
            f"{lab}: {self.n} samples, t {self.t[0]:.6g} .. {self.t[-1]:.6g} s, "
            f"min {data[:, j].min():.9g}, max {data[:, j].max():.9g}"
            for j, lab in enumerate(self.labels)
        ]
