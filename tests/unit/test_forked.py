"""Pieces of a job in forked workers (coop_tools.forked), which the figures use."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from coop_tools import forked

pytestmark = pytest.mark.unit


def _square(job: int, index: int) -> int:
    return job * index * index


def _fail_on_two(job: int, index: int) -> int:
    if index == 2:
        raise ValueError(f"piece {index} of job {job}")
    return index


def test_pieces_come_back_in_order_from_workers_and_here() -> None:
    expected = [3 * i * i for i in range(7)]
    assert forked.run(_square, 3, 7, 1) == expected
    assert forked.run(_square, 3, 7, 3) == expected
    done: list[int] = []
    assert forked.run(_square, 3, 7, 2, done=lambda: done.append(1)) == expected
    assert len(done) == 7


def test_a_piece_that_fails_in_a_worker_is_raised_here() -> None:
    with pytest.raises(ValueError, match="piece 2 of job 5"):
        forked.run(_fail_on_two, 5, 4, 2)


def test_workers_end_in_a_process_whose_sigterm_handler_lets_it_go_on() -> None:
    # rclpy installs such a handler in a process that ran a node (a test worker, a launcher):
    # the workers inherit it, and the pool's terminate() then waited for them forever.
    code = textwrap.dedent(
        """
        import signal
        from coop_tools import forked

        signal.signal(signal.SIGTERM, lambda signum, frame: None)

        def square(job, index):
            return job * index * index

        print(forked.run(square, 2, 5, 2))
        try:
            forked.run(square, None, 5, 2)  # None * 0: a piece fails, the pool is terminated
        except TypeError:
            print("raised")
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["[0,", "2,", "8,", "18,", "32]", "raised"], out.stdout
