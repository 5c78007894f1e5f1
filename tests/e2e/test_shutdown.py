"""Nothing lost, nothing left behind: signals to the launcher, SIGKILL of each node and of the
recorder (then ``scripts/coop recover``), and a second run right after a failed one.

Every launcher carries the marker of ``test_run_cli`` (its children inherit it); after each test
the process table must hold none of them.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from coop_tools import bag
from coop_tools.workspace import ROOT

from .test_run_cli import (
    COOP,
    NOT_PER_STEP,
    RUN_DEADLINE_S,
    STEPS,
    _coop_run,
    _marked,
    _pid_of,
    _start_long_run,
    _wait_running,
    marker,  # noqa: F401  (fixture)
)

LONG_STEPS = 20_000
pytestmark = pytest.mark.usefixtures("marker")


def _finish(proc: subprocess.Popen[str]) -> str:
    try:
        out, _ = proc.communicate(timeout=RUN_DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    return out


def _check_prefix(bag_dir: Path) -> int:
    """The bag reads, up to a last complete step; every per-step topic holds every step before
    it (the step in flight at the stop may lack the outputs published after its critical one,
    e.g. ``/<p>/legs`` after ``/<p>/contribution``)."""
    series = bag.read_bag(bag_dir)
    assert 0 < series.n_steps < LONG_STEPS
    counts = bag.message_counts(bag_dir)
    short = {t: n for t, n in counts.items() if t not in NOT_PER_STEP and n < series.n_steps - 1}
    assert not short, (series.n_steps, short)
    return series.n_steps


@pytest.mark.e2e
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_to_launcher_closes_the_bag(tmp_path: Path, sig: int, code: int) -> None:
    proc = _start_long_run(tmp_path)
    _wait_running(tmp_path, proc)
    proc.send_signal(sig)
    out = _finish(proc)
    assert proc.returncode == code, out
    assert f"interrupted by {signal.Signals(sig).name} to the launcher" in out, out
    _check_prefix(tmp_path / "bag")
    assert (tmp_path / "bag" / "metadata.yaml").is_file()


@pytest.mark.e2e
def test_composed_run_closes_the_bag_on_sigint_and_on_the_launchers_death(tmp_path: Path) -> None:
    import time

    # SIGINT to the launcher: the container stops its nodes, its recorder closes the bag.
    proc = _start_long_run(tmp_path / "int", "--compose")
    _wait_running(tmp_path / "int", proc)
    proc.send_signal(signal.SIGINT)
    out = _finish(proc)
    assert proc.returncode == 130, out
    assert "interrupted by SIGINT to the launcher" in out, out
    assert (tmp_path / "int" / "bag" / "metadata.yaml").is_file()
    _check_prefix(tmp_path / "int" / "bag")
    # SIGKILL of the launcher: the container gets the parent-death signal and closes the bag.
    proc = _start_long_run(tmp_path / "kill", "--compose")
    _wait_running(tmp_path / "kill", proc)
    cmds = [cmd for pid, cmd in _marked() if pid != proc.pid]
    # One process holds every node and the recorder; none has a process of its own.
    assert sum("coop_tools.container" in c for c in cmds) == 1, cmds
    assert not any("__node:=" in c and "coop_tools.container" not in c for c in cmds), cmds
    proc.kill()
    proc.wait(timeout=10)
    t_kill = time.monotonic()
    while _marked() and time.monotonic() - t_kill < ORPHAN_DEADLINE_S:
        time.sleep(0.05)
    assert not _marked(), _marked()
    assert (tmp_path / "kill" / "bag" / "metadata.yaml").is_file()
    assert _check_prefix(tmp_path / "kill" / "bag") > 10


@pytest.mark.e2e
@pytest.mark.parametrize(
    "node", ["object_world", "position_controller", "internal_force_controller", "coordinator"]
)
def test_sigkill_of_a_node_is_named_and_the_bag_reads(
    tmp_path: Path,
    node: str,
) -> None:
    # platform2: tests/e2e/test_run_cli.py::test_killed_node_is_reported_by_name_and_bag_still_reads
    proc = _start_long_run(tmp_path)
    _wait_running(tmp_path, proc)
    pid = _pid_of(node)
    assert pid is not None, _marked()
    os.kill(pid, signal.SIGKILL)
    out = _finish(proc)
    assert proc.returncode == 1, out
    assert f"{node} died: killed by SIGKILL" in out, out
    _check_prefix(tmp_path / "bag")


def _wait_on_disk(bag_dir: Path, proc: subprocess.Popen[str], min_steps: int = 100) -> int:
    """Until the bag on disk (what ``scripts/coop recover`` would read of it) holds
    ``min_steps`` steps of every step-tagged per-step topic; returns the fewest it holds of one.
    The recorder's progress file counts what the recorder received: its bag writer child may lag
    behind that (by more than a second once, under the parallel suite), and what it had not
    flushed dies with it."""
    import time

    from coop_stewart_sim.nodes import graph
    from coop_tools.recover import RecoverError, readable_counts

    tagged = [
        t
        for t in graph.recorded_topics(graph.wiring(["platform1", "platform2"]))
        if t not in NOT_PER_STEP
    ]
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        try:
            counts = readable_counts(bag_dir)
        except RecoverError:
            counts = {}  # no storage file yet
        n = min(counts.get(t, 0) for t in tagged)
        if n >= min_steps:
            return n
        assert proc.poll() is None, proc.communicate()[0]
        time.sleep(0.2)
    raise AssertionError(f"{bag_dir}: not {min_steps} steps on disk within 60 s")


def _recover(bag_dir: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(COOP), "recover", str(bag_dir), "--out", str(out)],
        capture_output=True, text=True, timeout=RUN_DEADLINE_S, check=False, cwd=ROOT,
    )  # fmt: skip


@pytest.mark.e2e
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_of_recorder_is_recoverable_and_a_second_run_works(
    tmp_path: Path,
    storage: str,
) -> None:
    cmd = [sys.executable, str(COOP), "run", "--duration", "20", "--out", str(tmp_path),
           "--no-report", "--step-timeout", "2", "--storage", storage]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT
    )
    _wait_running(tmp_path, proc)
    on_disk = _wait_on_disk(tmp_path / "bag", proc)
    pid = _pid_of("recorder")
    assert pid is not None, _marked()
    os.kill(pid, signal.SIGKILL)
    out = _finish(proc)
    assert proc.returncode == 1, out
    assert "recorder died: killed by SIGKILL" in out, out
    assert f"scripts/coop recover {tmp_path / 'bag'}" in out, out
    with pytest.raises(bag.BagError):
        bag.read_bag(tmp_path / "bag")  # no metadata.yaml: what recover is for
    rec = _recover(tmp_path / "bag", tmp_path / "recovered")
    assert rec.returncode == 0, rec.stdout + rec.stderr
    assert _check_prefix(tmp_path / "recovered") >= on_disk, rec.stdout
    assert bag.read_bag(tmp_path / "recovered").info.mode == "ros"
    # A second run right away, into the same folder: no stale process, lock or bag in the way.
    again = _coop_run(tmp_path, "--storage", storage)
    assert again.returncode == 0, again.stdout + again.stderr
    assert bag.read_bag(tmp_path / "bag").n_steps == STEPS


@pytest.mark.e2e
def test_a_dead_bag_writer_is_a_named_fault_and_the_bag_is_recoverable(tmp_path: Path) -> None:
    """The recorder's bag writer child (coop_tools.bag_writer) killed while the run goes: the
    recorder's FAULT names it, the nodes stop, and what was flushed is recoverable."""
    proc = _start_long_run(tmp_path)
    _wait_running(tmp_path, proc)
    on_disk = _wait_on_disk(tmp_path / "bag", proc)
    writers = [pid for pid, cmd in _marked() if "coop_tools.bag_writer" in cmd]
    assert len(writers) == 1, _marked()
    os.kill(writers[0], signal.SIGKILL)
    out = _finish(proc)
    assert proc.returncode == 1, out
    assert "the bag writer process died: killed by SIGKILL" in out, out
    assert f"scripts/coop recover {tmp_path / 'bag'}" in out, out
    rec = _recover(tmp_path / "bag", tmp_path / "recovered")
    assert rec.returncode == 0, rec.stdout + rec.stderr
    assert _check_prefix(tmp_path / "recovered") >= on_disk, rec.stdout


#: After the launcher's SIGKILL, every node and the recorder must be gone within this (s): each
#: gets SIGTERM from the kernel (parent-death signal) and stops as on Ctrl-C; seven Python
#: processes ending at once on 2 cores under a parallel suite's load took 3.1 s once.
ORPHAN_DEADLINE_S = 10.0


@pytest.mark.e2e
def test_sigkill_of_the_launcher_leaves_no_process_and_a_closed_bag(tmp_path: Path) -> None:
    import time

    proc = _start_long_run(tmp_path)
    _wait_running(tmp_path, proc)
    children = [pid for pid, _ in _marked() if pid != proc.pid]
    assert len(children) >= 7, _marked()  # recorder + 6 nodes
    proc.kill()  # SIGKILL: the launcher cannot stop anyone itself
    proc.wait(timeout=10)
    t_kill = time.monotonic()
    while _marked() and time.monotonic() - t_kill < ORPHAN_DEADLINE_S:
        time.sleep(0.05)
    left = _marked()
    assert not left, f"still running {time.monotonic() - t_kill:.1f} s after the kill: {left}"
    # The recorder got the parent-death signal and closed the bag (metadata written).
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    n = _check_prefix(tmp_path / "bag")
    assert n > 10
    # The folder's lock died with the launcher: a new run into it starts at once.
    again = _coop_run(tmp_path)
    assert again.returncode == 0, again.stdout + again.stderr
    assert bag.read_bag(tmp_path / "bag").n_steps == STEPS


@pytest.mark.e2e
def test_a_second_run_in_the_same_domain_is_named_and_kept_out_of_the_bag(
    tmp_path: Path,
) -> None:
    """Run A runs; run B starts in A's domain without the launcher's look at the graph
    (``--only`` every node but the recorder, as a second host would). B must stop before its
    first step naming A; A must name B; A's bag must hold only A's statuses."""
    a_out, b_out = tmp_path / "A", tmp_path / "B"
    a = _start_long_run(a_out)
    _wait_running(a_out, a)
    nodes = "platform1,platform2,position_controller,internal_force_controller,coordinator,"
    b = subprocess.Popen(
        [sys.executable, str(COOP), "run", "--duration", "20", "--out", str(b_out),
         "--no-report", "--step-timeout", "2", "--only", nodes + "object_world",
         "--run-id", "intruder"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
    )  # fmt: skip
    out_b = _finish(b)
    out_a = _finish(a)
    domain = os.environ["ROS_DOMAIN_ID"]
    assert b.returncode == 1, out_b
    assert f"another run is using ROS_DOMAIN_ID {domain}" in out_b, out_b
    assert "peers ready" not in (b_out / "logs" / "object_world.log").read_text()  # no step
    assert a.returncode == 1, out_a
    assert f"another run is using ROS_DOMAIN_ID {domain}" in out_a, out_a
    # A names B by what reached it first: B's RunStatus (its run id), or a second publisher of
    # a topic its graph has one of (B's node); each of A's nodes watches for both.
    assert "intruder" in out_a or re.search(
        r"\(node \w+\): /\S+ has 2 publishers, this run has 1", out_a
    ), out_a
    run_id = bag.read_bag(a_out / "bag").info.extra["run_id"]
    statuses = list(bag.iter_topic(a_out / "bag", "/run_status"))
    assert statuses and {m.run_id for _, m in statuses} == {run_id}, {
        (m.node, m.run_id) for _, m in statuses
    }
    _check_prefix(a_out / "bag")
