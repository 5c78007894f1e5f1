"""Progress display for long work: a tqdm bar on a terminal, silence (or lines) otherwise.

:func:`progress_bar` serves loops that count their own items (the embedded simulation).
:class:`RunProgress` shows a running system's progress from the file its recorder rewrites every
flush period (``{"steps": n, "t_s": t}``): steps done, sim time, real-time factor and time left,
as a bar on a terminal, else a line every :data:`LINE_EVERY_S`.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tqdm import tqdm

__all__ = ["RunProgress", "format_progress", "progress_bar"]

_EVERY = 200
#: Without a terminal: one progress line this often (wall s).
LINE_EVERY_S = 5.0
#: How often the recorder's file is looked at (wall s); it is rewritten every 0.5 s.
READ_EVERY_S = 0.25


@contextmanager
def progress_bar(total: int, desc: str) -> Iterator[Callable[[int], None]]:
    """Yields ``tick(k)`` to call after item k; updates the bar every few hundred items."""
    bar = tqdm(total=total, desc=desc, unit="step", disable=not sys.stderr.isatty(), leave=False)

    def tick(k: int) -> None:
        if (k + 1) % _EVERY == 0 or k + 1 == total:
            bar.update(k + 1 - bar.n)

    try:
        yield tick
    finally:
        bar.close()


def _duration(seconds: float) -> str:
    s = max(0, round(seconds))
    return f"{s // 60} min {s % 60:02d} s" if s >= 60 else f"{s} s"


def format_progress(steps: int, total: int, t_s: float, dt_s: float, rate: float | None) -> str:
    """``step 4000 of 20000 (t = 4.000 of 20.000 s), 176 steps/s, real-time factor 0.18,
    about 1 min 31 s left``; ``rate`` (steps per wall s) None before it is known."""
    text = f"step {steps} of {total} (t = {t_s:.3f} of {total * dt_s:.3f} s)"
    if rate:
        left = (total - steps) / rate
        text += (
            f", {rate:.0f} steps/s, real-time factor {rate * dt_s:.2f}, "
            f"about {_duration(left)} left"
        )
    return text


class RunProgress:
    """The progress of a run, read from its recorder's progress file and shown.

    ``tty``: a tqdm bar on stderr; else ``echo`` gets a line every :data:`LINE_EVERY_S`. Call
    :meth:`update` often (it reads the file at most every :data:`READ_EVERY_S`), :meth:`close`
    at the end.
    """

    def __init__(
        self,
        path: Path,
        total_steps: int,
        dt_s: float,
        *,
        echo: Callable[[str], None],
        tty: bool,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path, self.total, self.dt_s = path, total_steps, dt_s
        self.echo, self.clock = echo, clock
        self._bar: Any = (
            tqdm(total=total_steps, desc="coop run", unit="step", leave=False) if tty else None
        )
        self._read_at = self._line_at = clock()
        self._first: tuple[float, int] | None = None  # (wall, steps) when steps were first seen
        self._changed = 0.0  # wall time the step count last changed
        self.steps = 0

    def rate(self) -> float | None:
        """Steps per wall second from the first steps seen to the last; None until known."""
        if self._first is None or self._changed - self._first[0] < 0.5:
            return None
        return (self.steps - self._first[1]) / (self._changed - self._first[0])

    def update(self) -> None:
        now = self.clock()
        if now - self._read_at < READ_EVERY_S:
            return
        self._read_at = now
        try:
            d = json.loads(self.path.read_text())
            steps, t_s = int(d["steps"]), float(d["t_s"])
        except (OSError, ValueError, KeyError, TypeError):
            return  # not written yet (or being replaced): next time
        if steps != self.steps:
            self.steps, self._changed = steps, now
        if self._first is None and steps > 0:
            self._first = (now, steps)
        rate = self.rate()
        if self._bar is not None:
            self._bar.update(steps - self._bar.n)
            if rate:
                self._bar.set_postfix_str(f"t={t_s:.2f} s, RTF {rate * self.dt_s:.2f}")
        elif now - self._line_at >= LINE_EVERY_S and steps > 0:
            self._line_at = now
            self.echo("coop run: " + format_progress(steps, self.total, t_s, self.dt_s, rate))

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
