"""The recorder's bag writer child (``coop_tools.bag_writer``): what goes in through the pipe is
what rosbags reads back from the bag; a failed write, a bag that cannot open and a dead child
each come back to the recorder's end as a reason naming the cause."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from coop_tools import bag, bag_writer
from rosbags.rosbag2 import Reader

from coop_stewart_sim import topics as tp

STEPS = 3


def _spec(path: Path, storage: str = "mcap") -> bag_writer.BagSpec:
    return bag_writer.BagSpec(
        bag_path=str(path), storage=storage, scenario_file="paper", duration_s=STEPS * 1e-3,
        law="", run_id="test-run", parent_pid=os.getpid(),
    )  # fmt: skip


def _clock(k: int) -> bytes:
    store = bag.make_typestore()
    Clock = store.types["rosgraph_msgs/msg/Clock"]
    Time = store.types["builtin_interfaces/msg/Time"]
    msg = Clock(clock=Time(sec=k // 1000, nanosec=k % 1000 * 1_000_000))
    return bytes(store.serialize_cdr(msg, "rosgraph_msgs/msg/Clock"))


def _read(path: Path) -> list[tuple[str, int, bytes]]:
    with Reader(path) as reader:
        return [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_what_goes_through_the_pipe_is_what_the_bag_holds(tmp_path: Path, storage: str) -> None:
    sink = bag_writer.WriterProcess(_spec(tmp_path / "bag", storage))
    sink.wait_ready()
    assert sink.topics == bag_writer.bag_topics(["platform1", "platform2"])
    index = sink.topics.index(tp.CLOCK)
    sent = []
    for k in range(2_000):  # more than one SEND_BYTES and many flushes
        data = _clock(k)
        sink.put(index, k * 1_000_000, data)
        sent.append((tp.CLOCK, k * 1_000_000, data))
        if k % 300 == 0:
            sink.command(bag_writer.FLUSH)
    total = sink.finish(bag_writer.CLOSE)
    assert sink.failure() is None
    got = _read(tmp_path / "bag")
    assert [m for m in got if m[0] == tp.CLOCK] == sent
    info = [m for m in got if m[0] == bag.RUN_INFO]
    assert len(info) == 1 and info[0][1] == 0
    text = bag.make_typestore().deserialize_cdr(info[0][2], bag.RUN_INFO_TYPE).data
    assert json.loads(text)["extra"]["run_id"] == "test-run"
    assert total == len(got)
    assert sink.proc.returncode == 0


def test_a_bag_that_cannot_open_is_named(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()  # already there: rosbags refuses to write into it
    sink = bag_writer.WriterProcess(_spec(tmp_path / "bag"))
    with pytest.raises(bag_writer.WriterError, match=f"cannot open the bag {tmp_path / 'bag'}"):
        sink.wait_ready()
    assert sink.proc.poll() is not None
    assert list((tmp_path / "bag").iterdir()) == []  # nothing written into what was there


def test_a_killed_writer_is_named_and_what_was_flushed_is_on_disk(tmp_path: Path) -> None:
    sink = bag_writer.WriterProcess(_spec(tmp_path / "bag"))
    sink.wait_ready()
    index = sink.topics.index(tp.CLOCK)
    for k in range(100):
        sink.put(index, k * 1_000_000, _clock(k))
    sink.command(bag_writer.FLUSH)
    time.sleep(0.5)
    os.kill(sink.proc.pid, signal.SIGKILL)
    sink.proc.wait(timeout=10)
    assert sink.failure() == "the bag writer process died: killed by SIGKILL"
    for k in range(100, 20_000):  # the hand-over does not hang on a dead child
        sink.put(index, k * 1_000_000, _clock(k))
    sink.send()
    assert sink.failure() == "the bag writer process died: killed by SIGKILL"
    with pytest.raises(bag_writer.WriterError, match="killed by SIGKILL"):
        sink.finish(bag_writer.CLOSE)
    assert not (tmp_path / "bag" / "metadata.yaml").exists()
    mcap = next((tmp_path / "bag").glob("*.mcap"))
    assert mcap.stat().st_size > 0  # the flushed chunk: `scripts/coop recover` reads it


@pytest.mark.parametrize(
    ("exc", "reason"),
    [
        (OSError(errno.ENOSPC, "No space left"), "disk full (no space left on the device)"),
        (ValueError("a bug"), "the bag writer failed: ValueError: a bug"),
    ],
)
def test_a_failed_write_is_replied_with_the_reason_and_the_bag_abandoned(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exc: Exception, reason: str
) -> None:
    original = bag.message_writer
    calls = [0]

    def failing(writer: Any) -> Any:
        fast = original(writer)

        def write(*args: Any) -> None:
            calls[0] += 1
            if calls[0] == 50:
                raise exc
            fast(*args)

        return write

    monkeypatch.setattr(bag, "message_writer", failing)
    r_in, w_in = os.pipe()
    r_out, w_out = os.pipe()
    spec = _spec(tmp_path / "bag")
    index = bag_writer.bag_topics(["platform1", "platform2"]).index(tp.CLOCK)
    frames = bytearray()
    for k in range(100):
        data = _clock(k)
        frames += bag_writer._HEAD.pack(bag_writer.MESSAGE, index, k * 1_000_000, len(data))
        frames += data
    frames += bag_writer._HEAD.pack(bag_writer.CLOSE, 0, 0, 0)

    def feed() -> None:
        try:
            os.write(w_in, bytes(frames))
        finally:
            os.close(w_in)

    feeder = threading.Thread(target=feed)
    feeder.start()
    code = bag_writer._serve(r_in, spec, out_fd=w_out)
    feeder.join(timeout=10)
    os.close(w_out)
    os.close(r_in)
    with os.fdopen(r_out) as f:
        replies = [json.loads(line) for line in f]
    assert code == 1
    assert replies[0] == {"ready": bag_writer.bag_topics(["platform1", "platform2"])}
    # steps: the fewest messages of a per-step topic (only /clock was sent here)
    assert replies[-1] == {"error": reason, "steps": 0}
    assert not (tmp_path / "bag" / "metadata.yaml").exists()  # abandoned: recover reads it


def test_what_the_writer_prints_goes_to_the_recorders_stderr_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The child's stderr (here its traceback) comes out of the recorder's ``sys.stderr``, each
    line as ``coop recorder: ...``: so that a container routes it into ``recorder.log`` too."""
    sink = bag_writer.WriterProcess(_spec(tmp_path / "bag"))
    sink.wait_ready()
    sink.put(len(sink.topics) + 5, 0, _clock(0))  # no such topic: the child fails, loudly
    sink.send()
    with pytest.raises(bag_writer.WriterError, match="the bag writer failed: IndexError"):
        sink.finish(bag_writer.CLOSE)
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    assert "coop recorder: bag writer: Traceback (most recent call last):" in lines
    assert any(line.startswith("coop recorder: bag writer: IndexError") for line in lines)
    assert all(line.startswith("coop recorder:") for line in lines), lines


def test_what_the_writer_prints_to_stdout_is_relayed_and_the_bag_is_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """stdout is the replies' channel; a line printed there by something else (before the
    child's main() ran, and at its exit: a library's debug output, numba's NUMBA_DEBUG_CACHE
    lines) neither breaks the recorder's parsing nor costs a message: it comes out of the
    recorder's stderr, named, and the bag holds all that was sent. Before, such a line made the
    recorder fail on json.loads and a composed run lost its bag."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(
        "import atexit\n"
        "print('noise before main', flush=True)\n"
        "atexit.register(print, 'noise at exit')\n"
    )
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(site), os.environ["PYTHONPATH"]]))
    sink = bag_writer.WriterProcess(_spec(tmp_path / "bag"))
    sink.wait_ready()
    index = sink.topics.index(tp.CLOCK)
    sent = [_clock(k) for k in range(200)]
    for k, data in enumerate(sent):
        sink.put(index, k * 1_000_000, data)
    total = sink.finish(bag_writer.CLOSE)
    assert sink.failure() is None and sink.proc.returncode == 0
    got = _read(tmp_path / "bag")
    assert [d for t, _, d in got if t == tp.CLOCK] == sent
    assert total == len(got)
    err = capsys.readouterr().err.splitlines()
    assert "coop recorder: bag writer: noise before main" in err
    assert "coop recorder: bag writer: noise at exit" in err


#: A recorder's process as the preload server makes it: it forks its writer (prefork) while it
#: has no thread, then a WriterProcess adopts that child. Run in a fresh interpreter (a pytest
#: worker has threads: forking it is not what the recorder does).
_PREFORKED_RUN = """
import json, os, sys
from pathlib import Path
from coop_tools import bag, bag_writer
bag_writer.prefork()
child = bag_writer._AHEAD[0]
import time
deadline = time.monotonic() + 10  # the child sets its title once it runs
while time.monotonic() < deadline:
    cmdline = Path(f"/proc/{child.pid}/cmdline").read_bytes().rstrip(b"\\0").decode()
    if cmdline.endswith("-m coop_tools.bag_writer"):
        break
    time.sleep(0.01)
spec = bag_writer.BagSpec(
    bag_path=sys.argv[1], storage="mcap", scenario_file="paper", duration_s=0.003, law="",
    run_id="test-run", parent_pid=os.getpid(),
)
sink = bag_writer.WriterProcess(spec)
sink.wait_ready()
index = sink.topics.index("/clock")
for k, hexdata in enumerate(json.loads(sys.argv[2])):
    sink.put(index, k * 1_000_000, bytes.fromhex(hexdata))
    if k % 100 == 0:
        sink.command(bag_writer.FLUSH)
total = sink.finish(bag_writer.CLOSE)
print(json.dumps({
    "adopted": sink.proc is child, "pid": child.pid, "cmdline": cmdline, "total": total,
    "code": sink.proc.returncode, "parent": os.getpid(),
}))
"""


def test_a_preforked_writer_is_adopted_and_writes_what_a_started_one_writes(
    tmp_path: Path,
) -> None:
    clocks = [_clock(k) for k in range(500)]
    out = subprocess.run(
        [sys.executable, "-c", _PREFORKED_RUN, str(tmp_path / "bag"),
         json.dumps([c.hex() for c in clocks])],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    said = json.loads(out.stdout.strip().splitlines()[-1])
    assert said["adopted"] is True  # the child forked before, not a new python -m
    assert said["cmdline"] == f"{sys.executable} -m coop_tools.bag_writer"
    assert said["code"] == 0
    got = _read(tmp_path / "bag")
    assert [m for m in got if m[0] == tp.CLOCK] == [
        (tp.CLOCK, k * 1_000_000, c) for k, c in enumerate(clocks)
    ]
    assert said["total"] == len(got)
    info = [m for m in got if m[0] == bag.RUN_INFO]
    assert len(info) == 1  # the same bag as a started writer's: /run_info first


def test_a_preforked_writer_nobody_adopts_ends_with_its_parent() -> None:
    script = (
        "from coop_tools import bag_writer; bag_writer.prefork(); print(bag_writer._AHEAD[0].pid)"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60, check=True
    )
    pid = int(out.stdout.strip())
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
        except OSError:
            return  # gone
        if state == "Z":  # ended; its new parent has not reaped it yet
            return
        time.sleep(0.05)
    raise AssertionError(f"the unadopted bag writer {pid} still runs after its parent ended")
