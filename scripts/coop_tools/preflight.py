"""Limits said before they bite: steps, bag size, memory, free disk; checked before a run starts.

:func:`check_steps` refuses a run of zero steps (a ``--duration`` below one control step).
:func:`estimate` gives the bag size and the memory a run will need, from figures measured on
this project's bags (:data:`BAG_BYTES_PER_STEP_BASE` + :data:`BAG_BYTES_PER_STEP_PLATFORM` per
platform, mcap with chunk compression; sqlite3 stores uncompressed rows) and from the in-memory
series (:func:`series_bytes_per_step`): the whole run read back for the metrics of a
multi-process run, a block and the figures' decimated rows for the streamed embedded run.
:func:`check_resources` compares them with the free space of the output folder's file system
and with ``MemAvailable``: more than is free is refused (:class:`ResourceError`, exit 2) unless
the caller passes ``ignore_limits``; more than :data:`WARN_FRACTION` of it is a warning.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from coop_stewart_sim.scenario import Scenario

__all__ = [
    "Estimate",
    "ResourceError",
    "StepsError",
    "check_resources",
    "check_steps",
    "estimate",
    "format_bytes",
    "series_bytes_per_step",
]

#: mcap bag bytes per step = BASE + PLATFORM * platforms (measured, chunk-compressed, with a
#: margin of about 20 %; see the README's "Faults, limits and bad input" section).
BAG_BYTES_PER_STEP_BASE = 900.0
BAG_BYTES_PER_STEP_PLATFORM = 700.0
#: sqlite3 stores every message uncompressed, with an index row.
SQLITE_FACTOR = 3.0
#: Process memory that does not grow with the run (interpreter, numpy, scipy, rclpy; bytes).
BASE_MEMORY_BYTES = 300e6
#: Steps per block of a streamed embedded run (``simulate(on_block=...)``, ``scripts/coop sim``).
STREAM_BLOCK_STEPS = 2000
#: Above this fraction of what is free, a warning is printed (the run still starts).
WARN_FRACTION = 0.5
_FLOATS_PER_STEP_BASE = 64  # t, pose, twist, acc, desired pose, wrench command, theta, v, R, R_d
_FLOATS_PER_STEP_PLATFORM = 106  # 13 six-vectors, a 6x6 inertia, cond(H), saturation flags


class StepsError(ValueError):
    """The run would have no step: ``duration_s`` is below one control step."""


class ResourceError(ValueError):
    """The run needs more disk or memory than is free; the message gives both figures."""


@dataclass(frozen=True)
class Estimate:
    steps: int
    bag_bytes: float
    memory_bytes: float


def format_bytes(n: float) -> str:
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n:.0f} B"


def check_steps(scn: Scenario) -> None:
    """Raises StepsError if the scenario's duration holds no whole control step."""
    if scn.steps < 1:
        raise StepsError(
            f"duration {scn.duration_s:g} s is shorter than one control step "
            f"(dt = {scn.dt_s:g} s at {scn.control.rate_hz:g} Hz): nothing would run; give "
            f"--duration {scn.dt_s:g} or more"
        )


def series_bytes_per_step(platforms: int) -> float:
    """Bytes the in-memory run series holds per step (float64 arrays of RunSeries)."""
    return 8.0 * (_FLOATS_PER_STEP_BASE + _FLOATS_PER_STEP_PLATFORM * platforms)


def estimate(
    scn: Scenario, *, storage: str, record: bool = True, streamed: bool = False
) -> Estimate:
    """Bag size and peak memory of a run of ``scn`` (bytes).

    ``streamed``: the embedded run streams to its bag (``scripts/coop sim``): it holds a block
    of :data:`STREAM_BLOCK_STEPS` steps (and its copy) and the figures' decimated series
    (:data:`~coop_tools.series.PLOT_ROWS_MAX` rows at most), whatever the duration. Otherwise
    (the multi-process run) the series is read back from the bag for the metrics.
    """
    from coop_tools.series import PLOT_ROWS_MAX

    n = len(scn.platforms)
    per_step = BAG_BYTES_PER_STEP_BASE + BAG_BYTES_PER_STEP_PLATFORM * n
    if storage == "sqlite3":
        per_step *= SQLITE_FACTOR
    bag_bytes = per_step * scn.steps if record else 0.0
    if streamed:
        rows = 2 * min(STREAM_BLOCK_STEPS, scn.steps) + min(PLOT_ROWS_MAX, scn.steps)
    else:  # the series is kept for the metrics and read back from the bag once: twice
        rows = 2 * scn.steps
    memory = BASE_MEMORY_BYTES + series_bytes_per_step(n) * rows
    return Estimate(steps=scn.steps, bag_bytes=bag_bytes, memory_bytes=memory)


def _mem_available() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def _existing(path: Path) -> Path:
    p = path.resolve()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_resources(
    est: Estimate,
    out: Path,
    *,
    ignore_limits: bool = False,
    echo: Callable[[str], None] = print,
    prog: str = "coop",
) -> None:
    """Compare ``est`` with the free disk under ``out`` and the free memory.

    Raises:
        ResourceError: the bag or the memory exceeds what is free (unless ``ignore_limits``).
    """
    free_disk = float(shutil.disk_usage(_existing(out)).free)
    free_mem = _mem_available()
    problems: list[str] = []
    if est.bag_bytes > free_disk:
        problems.append(
            f"the bag of {est.steps} steps needs about {format_bytes(est.bag_bytes)}, "
            f"{format_bytes(free_disk)} are free under {_existing(out)}"
        )
    elif est.bag_bytes > WARN_FRACTION * free_disk:
        echo(
            f"{prog}: warning: the bag will take about {format_bytes(est.bag_bytes)} of the "
            f"{format_bytes(free_disk)} free under {_existing(out)}"
        )
    if free_mem is not None and est.memory_bytes > free_mem:
        problems.append(
            f"the run needs about {format_bytes(est.memory_bytes)} of memory, "
            f"{format_bytes(free_mem)} are available"
        )
    elif free_mem is not None and est.memory_bytes > WARN_FRACTION * free_mem:
        echo(
            f"{prog}: warning: the run will use about {format_bytes(est.memory_bytes)} of the "
            f"{format_bytes(free_mem)} of memory available"
        )
    if problems and not ignore_limits:
        raise ResourceError(
            "; ".join(problems)
            + ": nothing was started (shorten --duration, choose another --out, or add "
            "--ignore-limits to try anyway)"
        )
    for p in problems:
        echo(f"{prog}: warning: {p} (--ignore-limits)")
