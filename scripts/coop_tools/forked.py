"""Independent pieces of one job done by forked worker processes that inherit the job.

The figures of a run and the parts of a long bag are each a second or more of single-threaded
Python (matplotlib, rosbags' MCAP reading); :func:`run` spreads them over the CPUs. The workers
are forked after the job is set, so they read it from the memory they inherit instead of
unpickling a copy (a run's series is tens of MB); only each piece's index goes to a worker and
only its result comes back.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["DEADLINE_S", "run", "workers"]

T = TypeVar("T")

#: The longest one piece may take in a worker (s).
DEADLINE_S = 600.0

#: ``(fn, job)`` of the :func:`run` whose workers are being forked (they inherit it).
_JOB: tuple[Callable[[Any, int], Any], Any] | None = None


def workers(n_pieces: int) -> int:
    """Processes for ``n_pieces`` pieces: one per CPU this process may run on, at most one per
    piece; 1 in a daemonic process (a Dask or multiprocessing worker, which may not have
    children) or where ``fork`` is not available."""
    if multiprocessing.current_process().daemon:
        return 1
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    return max(1, min(len(os.sched_getaffinity(0)), n_pieces))


def _worker_start() -> None:
    """A worker ends on SIGTERM and SIGINT as a new process does, whatever handlers it inherited
    (rclpy's, a test runner's: they catch SIGTERM and let the process go on), so that the
    pool's ``terminate()`` (SIGTERM to each worker, then an unbounded join) ends it."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _piece(index: int) -> Any:
    assert _JOB is not None, "a forked worker without its job"
    fn, job = _JOB
    return fn(job, index)


def run(
    fn: Callable[[Any, int], T],
    job: Any,
    n_pieces: int,
    n_workers: int,
    *,
    done: Callable[[], None] | None = None,
) -> list[T]:
    """``[fn(job, i) for i in range(n_pieces)]``, computed by ``n_workers`` forked processes
    (here when ``n_workers`` is 1), in order; ``done()`` after each piece.

    ``fn`` must be a module-level function; its result must pickle. An exception of a piece is
    raised here; a piece that takes longer than :data:`DEADLINE_S` raises
    ``multiprocessing.TimeoutError``. The workers are terminated on the way out either way.
    """
    global _JOB
    if n_workers <= 1:
        out = []
        for i in range(n_pieces):
            out.append(fn(job, i))
            if done is not None:
                done()
        return out
    _JOB = (fn, job)
    try:
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(n_workers, initializer=_worker_start) as pool:  # exit: terminate
            pending = [pool.apply_async(_piece, (i,)) for i in range(n_pieces)]
            results = []
            for result in pending:
                results.append(result.get(DEADLINE_S))
                if done is not None:
                    done()
            return results
    finally:
        _JOB = None
