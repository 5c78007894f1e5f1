# distributed leaves several client calls (LocalCluster, Client, wait, close) unannotated.
# mypy: disable-error-code="no-untyped-call"
"""Running a sweep's cases on ``dask.distributed``.

:func:`local_cluster` starts a LocalCluster on loopback only (scheduler, nannies and workers
listen on 127.0.0.1, no dashboard; one single-threaded worker process per core by default).
:func:`run_cases` submits every case that is not finished yet as one Dask future
(``client.submit``), waits for them with ``distributed.wait`` (a deadline on every wait) and
records each as it completes:

- a result -> ``result.json`` with the run's outcome (FINISHED, STOPPED, FAULT, REFUSED);
- an exception raised by the case -> outcome ``ERROR`` with its type and message (no retry:
  the same scenario raises again);
- a worker that died under the case: the scheduler reschedules the case on another worker
  (``distributed.scheduler.allowed-failures`` times); after that the future raises
  ``KilledWorker`` and the case is *lost*: not recorded, so the next run does it.

Nothing stops the sweep but Ctrl-C (``RunStats.interrupted``; the cases not completed are lost,
the finished ones kept) or a stall (no case completing for ``stall_timeout_s``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from distributed import Client, Future, KilledWorker, LocalCluster, wait
from distributed import TimeoutError as DaskTimeoutError

from coop_tools.sweep.cases import Case
from coop_tools.sweep.store import CaseStore
from coop_tools.sweep.worker import run_case

__all__ = [
    "LOOPBACK",
    "RunStats",
    "connect",
    "default_workers",
    "local_cluster",
    "pending_cases",
    "run_cases",
]

LOOPBACK = "127.0.0.1"
#: Deadline for the cluster to start / the client to connect (s).
CONNECT_TIMEOUT_S = 60.0
#: Deadline for closing the client and the cluster (s).
CLOSE_TIMEOUT_S = 30.0
#: Default stall deadline: the sweep gives up when no case completes for this long (s).
STALL_TIMEOUT_S = 3600.0
#: How often the wait for the next finished case looks whether Ctrl-C came (s).
INTERRUPT_POLL_S = 0.25


@dataclass
class RunStats:
    submitted: int = 0
    skipped: int = 0
    finished: int = 0
    failed: int = 0  # recorded with another outcome than FINISHED
    lost: list[str] = field(default_factory=list)  # case ids not recorded (worker died, stall)
    wall_s: float = 0.0
    messages: list[str] = field(default_factory=list)
    interrupted: bool = False  # Ctrl-C: the cases not completed are in ``lost``


@contextlib.contextmanager
def local_cluster(n_workers: int) -> Iterator[Client]:
    """A loopback-only LocalCluster of ``n_workers`` single-threaded processes and its client,
    both closed on exit (with a deadline)."""
    cluster = LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host=LOOPBACK,
        # No fixed port (None would still serve the scheduler's HTTP routes on :8787): a free
        # loopback port, so that two sweeps on one machine do not collide.
        dashboard_address=f"{LOOPBACK}:0",
        worker_dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    try:
        client = Client(cluster, timeout=CONNECT_TIMEOUT_S)
        try:
            client.wait_for_workers(n_workers, timeout=CONNECT_TIMEOUT_S)
            yield client
        finally:
            client.close(timeout=CLOSE_TIMEOUT_S)
    finally:
        cluster.close(timeout=CLOSE_TIMEOUT_S)


@contextlib.contextmanager
def connect(address: str) -> Iterator[Client]:
    """A client of an existing scheduler (``tcp://host:port``), closed on exit."""
    client = Client(address, timeout=CONNECT_TIMEOUT_S)
    try:
        yield client
    finally:
        client.close(timeout=CLOSE_TIMEOUT_S)


class _Progress:
    """Cases done / failed and the time left: a tqdm bar on a terminal, else a line every 10 %."""

    def __init__(self, total: int, *, enabled: bool) -> None:
        self.total, self.done, self.failed = total, 0, 0
        self.t0 = time.perf_counter()
        self._next_line = 0.1
        self._bar: Any = None
        self.enabled = enabled and total > 0
        if self.enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc="sweep", unit="case", leave=False)

    def update(self, *, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(f"failed {self.failed}", refresh=False)
            self._bar.update(1)
            return
        frac = self.done / self.total
        if frac + 1e-12 >= self._next_line or self.done == self.total:
            elapsed = time.perf_counter() - self.t0
            eta = elapsed / self.done * (self.total - self.done)
            print(
                f"sweep: {self.done}/{self.total} cases done, {self.failed} failed, "
                f"{elapsed:.0f} s elapsed, about {eta:.0f} s left",
                file=sys.stderr,
                flush=True,
            )
            while self._next_line <= frac + 1e-12:
                self._next_line += 0.1

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def pending_cases(
    cases: Sequence[Case], store: CaseStore, *, bags: bool = False, rerun_failed: bool = False
) -> list[Case]:
    """The cases to run: not finished in ``store`` (each id once: cases that share the same
    expanded scenario run once)."""
    todo: dict[str, Case] = {}
    for case in cases:
        if case.case_id not in todo and store.needs_run(case, bags=bags, rerun_failed=rerun_failed):
            todo[case.case_id] = case
    return list(todo.values())


def run_cases(
    todo: Sequence[Case],
    *,
    client: Client,
    store: CaseStore,
    metric_keys: tuple[str, ...],
    bags: bool = False,
    stall_timeout_s: float = STALL_TIMEOUT_S,
    progress: bool = True,
    task: Callable[[str, str | None], dict[str, Any]] = run_case,
) -> RunStats:
    """Run the cases ``todo`` (see :func:`pending_cases`) on ``client``; record each result.

    ``task(scenario_json, bag_dir)`` is what each future runs (:func:`run_case`; the tests give
    a stand-in that raises).
    """
    stats = RunStats()
    t0 = time.perf_counter()
    tag = uuid.uuid4().hex[:8]
    pending: dict[Future[Any], Case] = {}
    for case in todo:
        store.prepare(case)
        bag = str(store.bag_dir(case)) if bags else None
        fut = client.submit(
            task, case.scenario_json, bag, key=f"coop-case-{case.case_id}-{tag}", pure=False
        )
        pending[fut] = case
    stats.submitted = len(pending)
    bar = _Progress(len(pending), enabled=progress)
    # Ctrl-C sets a flag the loop looks at, instead of a KeyboardInterrupt raised wherever the
    # main thread is: one raised inside a finalizer (a Dask future's __del__) is printed and
    # dropped by Python, and the sweep then ran on to its end as if nothing had been asked.
    asked = threading.Event()
    installed, previous = False, None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, lambda _sig, _frame: asked.set())
        installed = True
    last = time.monotonic()  # when a case last completed (the stall deadline counts from it)
    try:
        while pending and not asked.is_set():
            try:
                left = stall_timeout_s - (time.monotonic() - last)
                done, _ = wait(
                    list(pending), timeout=max(0.0, min(INTERRUPT_POLL_S, left)),
                    return_when="FIRST_COMPLETED",
                )  # fmt: skip
            except (DaskTimeoutError, TimeoutError):
                if time.monotonic() - last < stall_timeout_s:
                    continue
                stats.messages.append(
                    f"no case completed for {stall_timeout_s:g} s: gave up on {len(pending)} "
                    "case(s); rerun the sweep to complete them"
                )
                break
            last = time.monotonic()
            for fut in done:
                case = pending.pop(fut)
                failed = _collect(fut, case, store, metric_keys, stats)
                bar.update(failed=failed)
    except KeyboardInterrupt:
        stats.interrupted = True
    finally:
        if installed:
            signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)
        stats.interrupted = stats.interrupted or asked.is_set()
        bar.close()
        for fut, case in pending.items():
            stats.lost.append(case.case_id)
            fut.cancel()
        stats.wall_s = time.perf_counter() - t0
    return stats


def _collect(
    fut: Future[Any], case: Case, store: CaseStore, metric_keys: tuple[str, ...], stats: RunStats
) -> bool:
    """Record one completed future; returns True if the case did not finish cleanly."""
    if fut.status == "finished":
        res = store.record(case, fut.result(timeout=CONNECT_TIMEOUT_S), metric_keys)
    elif fut.status == "error":
        exc = fut.exception(timeout=CONNECT_TIMEOUT_S)
        if isinstance(exc, KilledWorker):
            stats.lost.append(case.case_id)
            stats.messages.append(f"{case.label}: lost (its workers died: {exc})")
            return True
        message = f"{type(exc).__name__}: {exc}"
        res = store.record(
            case,
            {"outcome": "ERROR", "message": message, "steps_done": 0, "metrics": None},
            metric_keys,
        )
    else:  # cancelled (the scheduler lost it)
        stats.lost.append(case.case_id)
        stats.messages.append(f"{case.label}: lost ({fut.status})")
        return True
    if res["outcome"] == "FINISHED":
        stats.finished += 1
        return False
    stats.failed += 1
    return True


def default_workers() -> int:
    """One worker per core this process may run on."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
