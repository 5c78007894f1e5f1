"""``scripts/coop run`` as a subprocess: exit code, bags read by two readers, faults, no leftovers.

Every launcher started here carries a marker in its environment, which its children inherit;
after each test the process table must hold no process with that marker.
"""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
import uuid
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest
from coop_tools import bag
from coop_tools.workspace import ROOT

COOP = ROOT / "scripts" / "coop"
DURATION_S = 0.2
STEPS = round(DURATION_S * 1000)
RUN_DEADLINE_S = 120.0
# /scene, /tf (scene rate) and /tf_static (once): coop_tools.scene
NOT_PER_STEP = ("/diagnostics", "/run_status", "/run_info", "/scene", "/tf", "/tf_static")
CUSTOM = (
    "/object/state",
    "/platform1/contribution",
    "/object/contact_wrenches",
    "/coordinator/leg_forces",
    "/position_controller/state",
)


def _marked() -> list[tuple[int, str]]:
    """(pid, command line) of every process whose environment holds this test's marker."""
    marker = os.environ.get("COOP_E2E_MARKER", "").encode()
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            if marker and marker in (d / "environ").read_bytes():
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                out.append((int(d.name), cmd))
        except OSError:
            continue
    return out


@pytest.fixture
def marker(monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    value = f"coop-e2e-{uuid.uuid4().hex}"
    monkeypatch.setenv("COOP_E2E_MARKER", value)
    yield value
    deadline = time.monotonic() + 2.0
    while _marked() and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _marked()
    for pid, _ in left:  # do not leak them into the next test, but fail this one
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert not left, f"processes left behind: {left}"


def _coop_run(out: Path, *args: str) -> subprocess.CompletedProcess[str]:
    cmd = [
        sys.executable,
        str(COOP),
        "run",
        "--duration",
        str(DURATION_S),
        "--out",
        str(out),
        "--no-report",
        *args,
    ]
    return subprocess.run(
        cmd, capture_output=True, text=True, timeout=RUN_DEADLINE_S, check=False, cwd=ROOT
    )


def _check_counts(counts: dict[str, int], steps: int) -> None:
    per_step = {t: n for t, n in counts.items() if t not in NOT_PER_STEP}
    assert len(per_step) >= 20, sorted(per_step)
    assert set(per_step.values()) == {steps}, per_step
    assert counts["/run_info"] == 1


@pytest.mark.e2e
def test_run_mcap_reads_back_with_rosbags_and_mcap(tmp_path: Path, marker: str) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    r = _coop_run(tmp_path, "--storage", "mcap")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "metrics.json" in r.stdout
    _check_counts(bag.message_counts(tmp_path / "bag"), STEPS)
    series = bag.read_bag(tmp_path / "bag")
    assert series.n_steps == STEPS and series.info.mode == "ros"
    (mcap_file,) = (tmp_path / "bag").glob("*.mcap")
    counts: Counter[str] = Counter()
    decoded = {}
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            decoded.setdefault(channel.topic, msg)
    _check_counts(dict(counts), STEPS)
    for topic in CUSTOM:
        assert topic in decoded, topic
    assert decoded["/object/state"].step == 0
    assert len(decoded["/platform1/contribution"].apparent_inertia) == 36
    assert decoded["/platform1/grasp_wrench"].header.frame_id == "platform1_grasp"
    assert "pacing" not in json.loads((tmp_path / "metrics.json").read_text())  # not paced


@pytest.mark.e2e
def test_a_paced_run_reports_its_late_steps(tmp_path: Path, marker: str) -> None:
    # This 2-core machine cannot keep 1x real time at 1 kHz: the run says by how much.
    r = _coop_run(tmp_path, "--real-time", "1")
    assert r.returncode == 0, r.stdout + r.stderr
    pacing = json.loads((tmp_path / "metrics.json").read_text())["pacing"]
    assert pacing["real_time_factor_target"] == 1.0 and pacing["steps"] == STEPS, pacing
    assert 0 <= pacing["late_steps"] <= STEPS, pacing
    assert (pacing["late_steps"] == 0) == (pacing["worst_lateness_s"] == 0.0), pacing
    assert f"pacing: 1x real time, {pacing['late_steps']} of {STEPS} steps late" in r.stdout


@pytest.mark.e2e
def test_compose_run_is_one_process_equals_the_embedded_run_and_loads_no_kernel_in_its_loop(
    tmp_path: Path, marker: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numpy as np
    from coop_stewart_sim.scenario import load_scenario
    from coop_tools.sim import simulate

    from .test_faults_ros import COMPARED, TOL

    # numba says on stdout each kernel it loads from its cache: the nodes load theirs while they
    # are built, none in the loop (a load there stalls the step it happens at, 15-80 ms each).
    # It prints in the bag writer child too, whose stdout carries its replies to the recorder.
    monkeypatch.setenv("NUMBA_DEBUG_CACHE", "1")
    r = _coop_run(tmp_path, "--compose")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (
        "coop run: container: recorder, platform1, platform2, position_controller, "
        "internal_force_controller, coordinator, object_world in one process on one executor, "
        "messages intra-process"
    ) in r.stdout, r.stdout
    _check_counts(bag.message_counts(tmp_path / "bag"), STEPS)
    got = bag.read_bag(tmp_path / "bag")
    ref, outcome = simulate(load_scenario("paper").with_overrides(duration_s=DURATION_S))
    assert outcome.state == "FINISHED" and got.n_steps == ref.n_steps == STEPS
    for name in COMPARED:
        a = np.asarray(getattr(got, name), dtype=float)
        b = np.asarray(getattr(ref, name), dtype=float)
        err = float(np.max(np.abs(a - b)))
        assert err <= TOL, f"{name}: max |composed - embedded| = {err:.3e} > {TOL}"
    assert "real-time factor" in r.stdout  # the loop time came from object_world's own log
    logs = {p.name for p in (tmp_path / "logs").glob("*.log")}
    assert {"container.log", "object_world.log", "recorder.log", "platform2.log"} <= logs
    lines = (tmp_path / "logs" / "container.log").read_text().splitlines()
    start = [i for i, line in enumerate(lines) if f"running {STEPS} steps" in line]
    assert len(start) == 1, lines[-20:]
    before = [line for line in lines[: start[0]] if line.startswith("[cache] data loaded")]
    assert len(before) >= 10, lines[: start[0]]  # the oracle works: the nodes' loads are seen
    in_loop = [
        line
        for line in lines[start[0] :]
        if line.startswith("[cache]")  # not the bag writer's: "coop recorder: bag writer: ..."
    ]
    assert not in_loop, in_loop


@pytest.mark.e2e
def test_run_sqlite3_reads_back_with_rosbags_and_sqlite(tmp_path: Path, marker: str) -> None:
    r = _coop_run(tmp_path, "--storage", "sqlite3")
    assert r.returncode == 0, r.stdout + r.stderr
    (db,) = (tmp_path / "bag").glob("*.db3")
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        rows = con.execute(
            "SELECT t.name, t.type, COUNT(m.id) FROM topics t LEFT JOIN messages m "
            "ON m.topic_id = t.id GROUP BY t.id"
        ).fetchall()
        blobs = dict(
            con.execute(
                "SELECT t.name, m.data FROM messages m JOIN topics t ON m.topic_id = t.id "
                "WHERE t.name IN ('/object/state', '/platform1/contribution') ORDER BY m.id"
            ).fetchall()
        )
    finally:
        con.close()
    _check_counts({name: n for name, _, n in rows}, STEPS)
    types = {name: t for name, t, _ in rows}
    assert types["/object/state"] == "coop_stewart_msgs/msg/ObjectState"
    store = bag.make_typestore()
    contrib = store.deserialize_cdr(
        blobs["/platform1/contribution"], types["/platform1/contribution"]
    )
    assert contrib.platform == 1 and contrib.apparent_inertia.shape == (36,)
    assert bag.read_bag(tmp_path / "bag").n_steps == STEPS


def _pid_of(node: str) -> int | None:
    for pid, cmd in _marked():
        if f"__node:={node} " in cmd + " ":
            return pid
    return None


def _start_long_run(out: Path, *args: str) -> subprocess.Popen[str]:
    cmd = [
        sys.executable,
        str(COOP),
        "run",
        "--duration",
        "20",
        "--out",
        str(out),
        "--no-report",
        "--step-timeout",
        "2",
        *args,
    ]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT
    )


def _wait_running(
    out: Path, proc: subprocess.Popen[str], deadline_s: float = 60.0, min_steps: int = 100
) -> None:
    """Until the recorder has flushed ``min_steps`` steps (its progress file), whatever the
    machine's speed: a fixed sleep after the start gave 8 steps once on a loaded machine."""
    progress = out / "logs" / "progress.json"
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        try:
            if json.loads(progress.read_text())["steps"] >= min_steps:
                return
        except (OSError, ValueError, KeyError):
            pass  # not written yet, or being replaced
        assert proc.poll() is None, proc.communicate()[0]
        time.sleep(0.1)
    raise AssertionError(f"the run did not record {min_steps} steps within {deadline_s} s")


@pytest.mark.e2e
@pytest.mark.slow
def test_killed_node_is_reported_by_name_and_bag_still_reads(tmp_path: Path, marker: str) -> None:
    proc = _start_long_run(tmp_path)
    try:
        _wait_running(tmp_path, proc)
        pid = _pid_of("platform2")
        assert pid is not None, _marked()
        os.kill(pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=RUN_DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode != 0
    assert "platform2 died: killed by SIGKILL" in out, out
    series = bag.read_bag(tmp_path / "bag")  # closed and readable up to the last full step
    assert 0 < series.n_steps < 20_000


@pytest.mark.e2e
@pytest.mark.slow
def test_hung_node_is_a_named_step_timeout(tmp_path: Path, marker: str) -> None:
    proc = _start_long_run(tmp_path)
    try:
        _wait_running(tmp_path, proc)
        pid = _pid_of("coordinator")
        assert pid is not None, _marked()
        os.kill(pid, signal.SIGSTOP)  # alive and matched, but silent: only deadlines catch it
        out, _ = proc.communicate(timeout=RUN_DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode != 0
    # The platforms wait for the coordinator's commands, object_world for the platforms, the
    # controllers for the next state: the first to give up (each has its own 2 s deadline, and
    # on two loaded cores any of them can fire first) is reported by name, with the topics and
    # the steps it did not get.
    m = re.search(
        r"(\w+) died: exit code 1 .*\n(?:.*\n)*?.*coop \1: FAULT: no /\S+ step \d+"
        r"(?:, /\S+ step \d+)* within 2 s",
        out,
    )
    assert m, out
    # ... and the launcher follows who waited for whom to the node that froze.
    assert "coordinator stopped answering first (it was still running but silent" in out, out
    assert re.search(r"platform\d waited for /platform\d/command from coordinator", out), out
    assert bag.read_bag(tmp_path / "bag").n_steps > 0


@pytest.mark.e2e
@pytest.mark.slow
def test_a_stopped_container_is_named_as_stalled_and_nothing_is_left(
    tmp_path: Path, marker: str
) -> None:
    # One thread runs every composed node: when it stops, no peer's step deadline can fire.
    # The launcher sees the container's heartbeat go stale, says so, and stops the process.
    proc = _start_long_run(tmp_path, "--compose")
    try:
        _wait_running(tmp_path, proc)
        (pid,) = [p for p, cmd in _marked() if "coop_tools.container" in cmd]
        os.kill(pid, signal.SIGSTOP)
        out, _ = proc.communicate(timeout=RUN_DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 1, out
    assert re.search(r"container stalled: its loop \(recorder, .*object_world\) did not come back "
                     r"for 1\d\.\d s", out), out  # fmt: skip
    assert "it wrote no stack: the process is stopped (SIGSTOP)" in out, out
    assert "scripts/coop recover" in out, out  # the bag kept what was flushed before
