"""A separate process that knows only standard message types receives every step of a run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from coop_stewart_sim.nodes.graph import lockstep_nodes
from coop_tools.launcher import RunOptions, run
from coop_tools.workspace import coop_environment

HERE = Path(__file__).resolve().parent
DURATION_S = 0.3
PROBE_DEADLINE_S = 90.0


@pytest.mark.ros
@pytest.mark.parametrize("compose", [False, True], ids=["processes", "composed"])
def test_standard_type_subscriber_gets_every_step_in_order(tmp_path: Path, compose: bool) -> None:
    """... and sees the same node names in both deployments (one process per node, or all in
    one process on one executor)."""
    env = coop_environment()  # the test session's ROS_DOMAIN_ID and loopback-only discovery
    probe = subprocess.Popen(
        [
            sys.executable,
            str(HERE / "echo_probe.py"),
            "--max-s",
            str(PROBE_DEADLINE_S),
            "--steps",
            str(round(DURATION_S * 1000)),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        res = run(
            RunOptions(
                scenario="paper",
                duration_s=DURATION_S,
                out=tmp_path,
                report=False,
                wait_for=("observer",),
                compose=compose,
            ),
            echo=lambda s: None,
        )
        if res.exit_code != 0:
            probe.kill()
        out, err = probe.communicate(timeout=PROBE_DEADLINE_S + 10)
    finally:
        if probe.poll() is None:
            probe.kill()
            probe.wait(timeout=10)
    assert res.exit_code == 0, f"{res.failure}\nprobe: {err[-2000:]}"
    assert probe.returncode == 0, err[-2000:]
    got = json.loads(out.strip().splitlines()[-1])
    steps = round(DURATION_S * 1000)
    expected_ns = np.arange(steps, dtype=np.int64) * 1_000_000
    frames = {
        "/platform1/grasp_wrench": "platform1_grasp",
        "/object/pose": "world",
        "/platform1/legs": "platform1_base",
        "/clock": "",  # published while someone subscribes: this probe, from before step 0
    }
    for topic, frame in frames.items():
        stamps = np.asarray(got[topic]["stamps"], dtype=np.int64)
        assert stamps.size == steps, f"{topic}: {stamps.size} of {steps} steps received"
        assert np.all(np.diff(stamps) > 0), f"{topic}: stamps not strictly increasing"
        np.testing.assert_array_equal(stamps, expected_ns, err_msg=topic)
        assert set(got[topic]["frames"]) == {frame}, topic
    assert got["/platform1/legs"]["names"] == [f"leg{k}" for k in range(1, 7)]
    assert got["nodes"] == sorted(["recorder", *lockstep_nodes(["platform1", "platform2"])])
