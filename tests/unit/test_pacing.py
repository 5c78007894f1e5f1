"""The pacing schedule of ``--real-time X`` and its late-step tally."""

from __future__ import annotations

import pytest
from coop_stewart_sim.runtime.pacing import LATE_TOLERANCE_S, Pacer, parse_summary

pytestmark = pytest.mark.unit


def test_an_early_loop_waits_and_is_never_late() -> None:
    pacer = Pacer(dt=0.001, factor=0.5)  # one step every 2 ms of wall time
    assert pacer.wait_s(0, 100.0) == 0.0
    assert pacer.wait_s(1, 100.0005) == pytest.approx(0.0015)
    assert pacer.wait_s(2, 100.004) == 0.0  # exactly due
    s = pacer.summary()
    assert (s.steps, s.late_steps, s.worst_lateness_s) == (3, 0, 0.0)


def test_a_loop_behind_counts_its_late_steps_and_the_worst() -> None:
    pacer = Pacer(dt=0.001, factor=1.0)
    pacer.wait_s(0, 10.0)
    pacer.wait_s(1, 10.001 + LATE_TOLERANCE_S / 2)  # within the tolerance: on time
    pacer.wait_s(2, 10.0075)  # 5.5 ms late
    pacer.wait_s(3, 10.005)  # 2 ms late
    s = pacer.summary()
    assert (s.steps, s.late_steps) == (4, 2)
    assert s.worst_lateness_s == pytest.approx(0.0055)


def test_the_summary_line_reads_back() -> None:
    pacer = Pacer(dt=0.001, factor=2.0)
    for k, now in enumerate([0.0, 0.01, 0.02]):
        pacer.wait_s(k, now)
    s = pacer.summary()
    log = f"coop object_world: FINISHED 3 steps in 0.020 s (150 steps/s); {s.line()}\n"
    got = parse_summary("coop object_world: ready\n" + log)
    assert got is not None
    assert (got.real_time_factor, got.steps, got.late_steps) == (2.0, 3, 2)
    assert got.worst_lateness_s == pytest.approx(s.worst_lateness_s, abs=1e-6)
    assert parse_summary("FINISHED 3 steps in 0.020 s (150 steps/s)") is None


@pytest.mark.parametrize("dt, factor", [(0.0, 1.0), (0.001, 0.0), (0.001, float("nan"))])
def test_bad_schedule_is_refused(dt: float, factor: float) -> None:
    with pytest.raises(ValueError, match="pacing"):
        Pacer(dt=dt, factor=factor)
