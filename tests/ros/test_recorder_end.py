"""When the recorder ends its bag: a run whose nodes all finished must leave every step in it.

Once, under a loaded parallel suite, the recorder of a run whose six nodes all finished got only
46 of 200 messages on three of its topics (and so 46 steps of the topics derived from them),
closed the bag after its quiet time and exited 0, and the launcher said "46 of 200 steps in the
bag" and succeeded. A reliable sample dropped on the way holds back every later one of its
topic until the writer's next heartbeat repairs it, which can come after the run's end; the
recorder closed the bag before that. It now waits for the missing steps up to
:data:`~coop_tools.recorder.REPAIR_WAIT_S` after the end (the nodes' own flush deadline), and a
bag still short then is a named FAULT. A run that stops early (a FAULT, a monitor stop) still
ends with what it has.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from coop_tools import bag
from coop_tools.recorder import REPAIR_WAIT_S, Recorder
from rclpy.serialization import serialize_message
from rclpy.utilities import try_shutdown

from coop_stewart_msgs.msg import RunStatus
from coop_stewart_sim import topics as tp

STEPS = 3


def _recorder(bag_path: Path) -> Recorder:
    """A recorder of a STEPS-step paper run into ``bag_path``."""
    args = ["scenario_file:=paper", f"duration_s:={STEPS * 0.001}", f"bag_path:={bag_path}"]
    return Recorder(
        cli_args=["--ros-args", *(w for a in [*args, "quiet_s:=0.1"] for w in ("-p", a))]
    )


@pytest.fixture
def recorder(tmp_path: Path) -> Iterator[Recorder]:
    rclpy.init()
    rec = None
    try:
        rec = _recorder(tmp_path / "bag")
        assert rec.steps == STEPS
        yield rec
    finally:
        if rec is not None:
            if rec.open:
                rec.close()
            rec.destroy_node()
        try_shutdown()


def _ended(
    rec: Recorder, state: int, node: str, counts: dict[str, int], message: str = ""
) -> str | None:
    """The reason poll() gives once the run ended with ``state`` and the quiet time passed."""
    for topic in rec.counts:
        rec.counts[topic] = counts.get(topic, STEPS)
    status = RunStatus(node=node, state=state, message=message)
    rec._on_status(rec._index[tp.RUN_STATUS], serialize_message(status))
    rec._last_msg = time.monotonic() - 1.0  # the quiet time is over
    reason: str | None = rec.poll()
    return reason


def _later(rec: Recorder, s: float) -> str | None:
    """The reason poll() gives ``s`` seconds after the run ended."""
    rec._t_ended -= s
    rec._last_msg -= s
    reason: str | None = rec.poll()
    return reason


@pytest.mark.ros
def test_a_finished_run_with_every_step_ends_the_bag(recorder: Recorder) -> None:
    reason = _ended(recorder, RunStatus.FINISHED, "object_world", {})
    assert reason == "run ended (object_world: FINISHED)"


@pytest.mark.ros
def test_a_finished_run_missing_messages_is_a_fault_naming_them(recorder: Recorder) -> None:
    missing = {tp.OBJECT_STATE: 1, "/platform2/command": 2}
    assert _ended(recorder, RunStatus.FINISHED, "object_world", missing) is None  # waits on
    assert _later(recorder, REPAIR_WAIT_S - 1.5) is None  # still within the repair wait
    reason = _later(recorder, 2.0)
    assert reason is not None and reason.startswith("FAULT: the run finished"), reason
    assert f"lacks steps of its {STEPS}: /object/state has 1, /platform2/command has 2;" in reason
    assert f"did not come within {REPAIR_WAIT_S:g} s" in reason
    recorder.close()
    assert bag.message_counts(recorder.path)[bag.RUN_INFO] == 1  # the bag still closes and reads


@pytest.mark.ros
def test_a_run_stopped_early_ends_with_what_it_has(recorder: Recorder) -> None:
    stop = "controlled stop: leg 3 over its force limit"
    reason = _ended(recorder, RunStatus.STOPPED, "platform1", {tp.OBJECT_STATE: 1}, stop)
    assert reason == f"run ended (platform1: {stop})"


@pytest.mark.ros
def test_steps_that_come_late_after_a_finished_run_complete_the_bag(recorder: Recorder) -> None:
    """The repair of a dropped sample arrives after the end: the bag waits for it."""
    assert _ended(recorder, RunStatus.FINISHED, "object_world", {tp.OBJECT_STATE: 1}) is None
    assert _later(recorder, 2.0) is None
    recorder.counts[tp.OBJECT_STATE] = STEPS  # the held-back messages came
    assert _later(recorder, 0.0) == "run ended (object_world: FINISHED)"


@pytest.mark.ros
def test_a_bag_its_writer_cannot_open_is_a_fault_naming_why(tmp_path: Path) -> None:
    """The bag writer child opens the bag while the recorder starts; a bag it cannot open (a
    folder already there) is the recorder's FAULT with rosbags' reason, before it says ready."""
    (tmp_path / "bag").mkdir()
    rclpy.init()
    rec = None
    try:
        rec = _recorder(tmp_path / "bag")
        deadline = time.monotonic() + 60.0
        reason = None
        while reason is None and time.monotonic() < deadline:
            reason = rec.poll()
            time.sleep(0.02)
        assert reason is not None and reason.startswith(
            f"FAULT: cannot open the bag {tmp_path / 'bag'}: "
        ), reason
        assert "exists already" in reason, reason
        assert not rec.ready
        assert list((tmp_path / "bag").iterdir()) == []
    finally:
        if rec is not None:
            rec.abort()
            rec.destroy_node()
        try_shutdown()
