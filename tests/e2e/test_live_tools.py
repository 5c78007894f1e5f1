"""``scripts/coop topics | echo | hz | plot`` against a short live run, checked against its bag.

One paced run (``--real-time 0.1``: at most 100 steps per wall second) is started in the
background; the tools run against it as subprocesses in the same ROS_DOMAIN_ID; then the run is
stopped with SIGINT (its bag is closed) and the bag is the oracle: the message ``echo --once``
printed is in the bag with the same values,
``hz`` finds 1000 messages per second of sim time (dt = 1 ms) and a wall rate below the pace,
``plot --out`` writes a PNG whose summary lies inside the bag's range of that field. A bad
topic or field is a one-line error naming it, exit code 2, for every tool.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from coop_tools import bag
from coop_tools.workspace import ROOT
from PIL import Image

from .test_run_cli import marker  # noqa: F401  (fixture: no process left behind)

COOP = ROOT / "scripts" / "coop"
RUN_DURATION_S = 8.0
PACE = 0.1
TOOL_DEADLINE_S = 90.0
RUN_DEADLINE_S = 120.0


def _tool(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(COOP), *args],
        capture_output=True,
        text=True,
        timeout=TOOL_DEADLINE_S,
        check=False,
        cwd=ROOT,
    )


@pytest.fixture
def live_run(tmp_path: Path, marker: str) -> Iterator[Callable[[], Path]]:  # noqa: F811
    """Start the run; yields ``stop()``: SIGINT to the launcher, wait, return the closed bag."""
    out = tmp_path / "run"
    cmd = [sys.executable, str(COOP), "run", "--duration", str(RUN_DURATION_S)]
    cmd += ["--real-time", str(PACE), "--out", str(out), "--no-report"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def stop() -> Path:
        if proc.poll() is None:  # still running (as expected): the documented stop
            proc.send_signal(signal.SIGINT)
        text, _ = proc.communicate(timeout=RUN_DEADLINE_S)
        assert proc.returncode in (0, 130), text  # finished, or stopped by SIGINT
        return out / "bag"

    try:
        yield stop
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate(timeout=10)


def _one_line_error(r: subprocess.CompletedProcess[str], name: str) -> None:
    assert r.returncode == 2, r.stdout + r.stderr
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err and name in err, err


@pytest.mark.e2e
def test_live_tools_against_a_run(live_run: Callable[[], Path], tmp_path: Path) -> None:
    # the first call also waits for the run to come up (its --timeout)
    echo = _tool("echo", "/object/pose", "--once", "--timeout", "60")
    assert echo.returncode == 0, echo.stderr
    fields = dict(re.findall(r"^\s*(\w+): (\S+)$", echo.stdout.split("---")[0], re.M))
    sec, nsec = int(fields["sec"]), int(fields["nanosec"])
    assert fields["frame_id"] == "'world'"
    # every node may not be discovered yet when the first message arrived: look again, bounded
    names = ("/scene", "/tf", "/tf_static", "/object/pose", "/clock")
    deadline = time.monotonic() + TOOL_DEADLINE_S
    while True:
        topics = _tool("topics")
        assert topics.returncode == 0
        missing = [n for n in names if not re.search(rf"^{re.escape(n)}\s", topics.stdout, re.M)]
        if not missing or time.monotonic() > deadline:
            break
    assert not missing, topics.stdout
    field = _tool("echo", "/object/pose", "--once", "--field", "pose.position.z")
    assert field.returncode == 0, field.stderr
    z_once = float(field.stdout.split("---")[0])
    hz = _tool("hz", "/object/pose", "--seconds", "3")
    assert hz.returncode == 0, hz.stderr
    last = hz.stdout.strip().splitlines()[-1]
    wall, sim = map(float, re.findall(r"([\d.]+) Hz", last))
    assert sim == pytest.approx(1000.0, rel=1e-3), last  # dt = 1 ms
    # pacing caps the wall rate; how far below the cap a loaded machine runs is not asserted
    assert 0.0 < wall < 1.3 * PACE * 1000.0, last
    png = tmp_path / "legs.png"
    plot = _tool("plot", "/platform1/legs", "effort[2]", "--seconds", "3", "--out", str(png))
    assert plot.returncode == 0, plot.stderr
    with Image.open(png) as im:
        assert im.size[0] > 400 and im.size[1] > 300
    summary = re.search(r"(\d+) samples.*min (\S+), max (\S+)", plot.stdout)
    assert summary, plot.stdout
    scene = _tool("echo", "/scene", "--once", "--field", "markers[0].header.frame_id")
    assert scene.returncode == 0 and scene.stdout.startswith("'world'"), scene.stdout

    bad = [
        (("echo", "/no_such_topic", "--timeout", "2"), "/no_such_topic"),
        (("hz", "/no_such_topic", "--timeout", "2"), "/no_such_topic"),
        (("plot", "/no_such_topic", "x", "--timeout", "2", "--out", "x.png"), "/no_such_topic"),
        (("echo", "/object/pose", "--field", "pose.nope"), "pose.nope"),
        (("plot", "/object/pose", "pose.nope", "--out", str(tmp_path / "x.png")), "pose.nope"),
    ]
    with ThreadPoolExecutor(max_workers=len(bad)) as pool:  # independent: at once
        results = list(pool.map(lambda item: _tool(*item[0]), bad))
    for (_, name), result in zip(bad, results, strict=True):
        _one_line_error(result, name)
    assert not (tmp_path / "x.png").exists()

    # then stop the run: its bag is the oracle
    live_run_bag = live_run()
    poses = {
        (m.header.stamp.sec, m.header.stamp.nanosec): m.pose
        for _, m in bag.iter_topic(live_run_bag, "/object/pose")
    }
    p = poses[(sec, nsec)]
    xyz = re.search(r"position:\n\s+x: (\S+)\n\s+y: (\S+)\n\s+z: (\S+)", echo.stdout)
    assert xyz, echo.stdout
    assert tuple(map(float, xyz.groups())) == (p.position.x, p.position.y, p.position.z)
    assert z_once in {q.position.z for q in poses.values()}
    efforts = [m.effort[2] for _, m in bag.iter_topic(live_run_bag, "/platform1/legs")]
    n, lo, hi = int(summary.group(1)), float(summary.group(2)), float(summary.group(3))
    assert n >= 2 and min(efforts) <= lo <= hi <= max(efforts)
