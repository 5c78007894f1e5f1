"""The embedded run streamed block by block gives the bag, the metrics and the figures' series
of the run held whole: BagStream == write_bag, MetricsAccumulator == compute_metrics, and
``scripts/coop sim`` does not grow in memory with the duration."""

from __future__ import annotations

import dataclasses
import json
import resource
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from coop_stewart_sim.scenario import load_scenario
from coop_tools import bag, metrics, sim
from coop_tools.series import DECIMATED, Decimator, RunSeries, run_steps
from coop_tools.workspace import ROOT, coop_environment

from tests.unit.synthetic_series import make_series

pytestmark = pytest.mark.unit

#: Keys of RunInfo.extra that only the end of a run knows (BagStream.close(extra=...)).
OUTCOME = ("monitor_events", "monitor_summary", "faults_applied")


def _blocks(series: RunSeries, sizes: list[int]) -> list[tuple[RunSeries, int]]:
    out, k0, i = [], 0, 0
    while k0 < series.n_steps:
        m = sizes[i % len(sizes)]
        out.append((bag._steps(series, k0, min(k0 + m, series.n_steps)), k0))
        k0 += m
        i += 1
    return out


def _rows(path: Path) -> list[tuple[str, int, bytes]]:
    (db,) = path.glob("*.db3")
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return con.execute(
            "SELECT t.name, m.timestamp, m.data FROM messages m JOIN topics t "
            "ON m.topic_id = t.id ORDER BY m.id"
        ).fetchall()
    finally:
        con.close()


def _assert_same_series(a: RunSeries, b: RunSeries) -> None:
    assert a.info == b.info
    for name, value in vars(b).items():
        if name != "info":
            np.testing.assert_array_equal(getattr(a, name), value, err_msg=name)


@pytest.mark.parametrize("sizes", [[1], [37, 250, 99], [100], [5000]])
def test_stream_in_any_blocks_is_write_bag_message_for_message(
    tmp_path: Path, sizes: list[int]
) -> None:
    series = make_series(1234, 2, seed=5)
    whole = bag.write_bag(series, tmp_path / "whole", storage="sqlite3", final_state="STOPPED",
                          final_message="why")  # fmt: skip
    stream = bag.BagStream(tmp_path / "stream", series.info, storage="sqlite3")
    for block, k0 in _blocks(series, sizes):
        stream.write(block, k0)
    stream.close("STOPPED", "why")
    a, b = _rows(tmp_path / "stream"), _rows(whole)
    assert len(a) == len(b) > 1234 * 20
    assert a == b  # same messages, same order, same bytes


def test_stream_refuses_a_gap_and_a_write_after_close(tmp_path: Path) -> None:
    series = make_series(50, 2)
    stream = bag.BagStream(tmp_path / "bag", series.info)
    stream.write(bag._steps(series, 0, 10), 0)
    with pytest.raises(ValueError, match="expected step 10"):
        stream.write(bag._steps(series, 20, 30), 20)
    stream.close()
    with pytest.raises(ValueError, match="closed"):
        stream.write(bag._steps(series, 10, 20), 10)
    assert bag.read_bag(tmp_path / "bag").n_steps == 10


def _held_and_streamed(
    name: str, duration_s: float, block_steps: int, tmp_path: Path
) -> tuple[RunSeries, Path, Path, list[tuple[RunSeries, int]], RunSeries]:
    scn = load_scenario(name).with_overrides(duration_s=duration_s)
    held, out_held = sim.simulate(scn)
    whole = bag.write_bag(held, tmp_path / "held", final_state=out_held.state,
                          final_message=out_held.message)  # fmt: skip
    info = sim.run_info(scn, scn.control.law, "embedded", scn.steps)
    stream = bag.BagStream(tmp_path / "streamed", info, theta_true=sim.true_theta_steps(scn))
    blocks: list[tuple[RunSeries, int]] = []

    def on_block(block: RunSeries, k0: int) -> None:
        stream.write(block, k0)
        blocks.append((block, k0))

    empty, out = sim.simulate(scn, on_block=on_block, block_steps=block_steps)
    assert empty.n_steps == 0 and out.state == out_held.state and out.message == out_held.message
    extra = {k: v for k, v in empty.info.extra.items() if k in OUTCOME}
    stream.close(out.state, out.message, extra=extra)
    return held, whole, tmp_path / "streamed", blocks, empty


@pytest.mark.parametrize(
    ("name", "duration_s"), [("paper", 1.25), ("faults_mass_step", 0.0), ("faults_stuck_leg", 0.0)]
)
def test_streamed_sim_bag_reads_back_as_the_held_run_bag(
    tmp_path: Path, name: str, duration_s: float
) -> None:
    if duration_s == 0.0:  # a fault scenario, whole (faults_stuck_leg stops early)
        duration_s = load_scenario(name).duration_s
    held, whole, streamed, _, _ = _held_and_streamed(name, duration_s, 333, tmp_path)
    a, b = bag.read_bag(streamed), bag.read_bag(whole)
    assert a.n_steps == b.n_steps == held.n_steps
    _assert_same_series(a, b)  # every array exactly, and the same RunInfo
    assert bag.message_counts(streamed) == bag.message_counts(whole)
    if name == "faults_mass_step":
        assert "theta_true_series" in a.info.extra  # from /object/inertia_true
        assert a.info.extra["theta_true_series"] == held.info.extra["theta_true_series"]


@pytest.mark.parametrize(
    ("name", "duration_s", "block_steps"),
    [("paper", 6.0, 1000), ("paper", 2.0, 777), ("tri", 1.5, 400), ("faults_stuck_leg", 0.0, 500)],
)
def test_accumulated_metrics_are_compute_metrics_of_the_whole_run(
    name: str, duration_s: float, block_steps: int
) -> None:
    scn = load_scenario(name)
    if duration_s:
        scn = scn.with_overrides(duration_s=duration_s)
    held, out = sim.simulate(scn)
    if name == "faults_stuck_leg":
        assert out.state != "FINISHED" and held.n_steps < scn.steps  # it stops early
    acc = metrics.MetricsAccumulator(sim.run_info(scn, scn.control.law, "embedded", scn.steps))
    decimator = Decimator(acc.info, max_rows=held.n_steps // 7)
    for block, k0 in _blocks(held, [block_steps]):
        acc.update(block, k0)
        decimator.update(block, k0)
    expected = metrics.compute_metrics(held, wall_s=1.5)
    assert acc.result(wall_s=1.5, info=held.info) == expected  # exactly, every entry
    # the figures' series: every d-th step and the last, of the same values
    plotted = decimator.series(held.info)
    d = decimator.every
    assert d > 1 and run_steps(plotted) == held.n_steps
    assert plotted.info.extra[DECIMATED] == {"every": d, "steps": held.n_steps}
    rows = np.unique(np.append(np.arange(0, held.n_steps, d), held.n_steps - 1))
    np.testing.assert_array_equal(plotted.t, held.t[rows])
    np.testing.assert_array_equal(plotted.leg_force, held.leg_force[rows])


def test_metrics_of_a_synthetic_run_in_blocks() -> None:
    series = make_series(1500, 3, dt_s=0.005, seed=2)
    acc = metrics.MetricsAccumulator(series.info)
    for block, k0 in _blocks(series, [1, 311, 64]):
        acc.update(block, k0)
    assert acc.result() == metrics.compute_metrics(series)
    with pytest.raises(ValueError, match="expected step 1500"):
        acc.update(series, 0)


def test_bag_outcome_in_metadata_reads_into_the_info(tmp_path: Path) -> None:
    series = make_series(20, 2)
    stream = bag.BagStream(tmp_path / "bag", series.info)
    stream.write(series, 0)
    stream.close(extra={"wall_s": 0.25, "monitor_summary": []})
    info = bag.read_bag(tmp_path / "bag").info
    assert info.extra["wall_s"] == 0.25 and info.extra["monitor_summary"] == []
    assert dataclasses.replace(info, extra=series.info.extra) == series.info


_RSS_SCRIPT = """
import resource, sys
from coop_tools import preflight, series, sim
preflight.STREAM_BLOCK_STEPS = 500  # several blocks in both runs
series.PLOT_ROWS_MAX = 500
code = sim.main(["--duration", sys.argv[1], "--out", sys.argv[2], "--ignore-limits"])
print("RSS_KB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "EXIT", code)
"""


def _peak_rss_kb(duration_s: float, out: Path) -> int:
    env = coop_environment(domain_id=81)
    r = subprocess.run(
        [sys.executable, "-c", _RSS_SCRIPT, str(duration_s), str(out)],
        capture_output=True, text=True, timeout=600, check=False, cwd=ROOT, env=env,
    )  # fmt: skip
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RSS_KB")]
    assert line, r.stdout + r.stderr
    _, rss, _, code = line[0].split()
    assert code == "0", r.stdout + r.stderr
    return int(rss)


@pytest.mark.slow
def test_sim_memory_does_not_grow_with_the_duration(tmp_path: Path) -> None:
    short = _peak_rss_kb(3.0, tmp_path / "short")
    long = _peak_rss_kb(12.0, tmp_path / "long")
    held_growth_kb = 9000 * 8 * (64 + 2 * 106) / 1024  # what a held series of 9 s would add
    assert long - short < 6 * 1024, (short, long)  # a few MB at most
    assert held_growth_kb > 3 * 6 * 1024  # ... the held run grew by far more than that
    m = json.loads((tmp_path / "long" / "metrics.json").read_text())
    assert m["steps"] == 12000 and (tmp_path / "long" / "report.html").is_file()
    assert bag.read_bag(tmp_path / "long" / "bag").n_steps == 12000
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss > 0
