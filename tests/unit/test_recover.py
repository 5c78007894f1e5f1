"""``coop_tools.recover`` of what a killed recorder left.

- A sqlite3 bag whose recorder was killed inside a transaction: the hot journal it leaves must
  be rolled back (on a copy: the source is not written) and every committed message recovered.
- A bag whose writer was killed while it lagged, with step-tagged messages on disk but not
  (all) the people-facing and scene messages made from them: those are made again, and the
  oracle is the complete bag the recorder's bag writer child writes of the same messages.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from coop_tools.recover import recover
from coop_tools.workspace import coop_environment

_CHILD = """
import os, signal, sys
from pathlib import Path
from typing import Any

import pytest
from coop_tools import bag
from coop_tools.bag_writer import flush_storage

store = bag.make_typestore()
writer = bag.open_writer(Path(sys.argv[1]), "sqlite3")
conn = writer.add_connection("/t", "std_msgs/msg/String", typestore=store)
String = store.types["std_msgs/msg/String"]
for i in range(100):
    writer.write(conn, i, bytes(store.serialize_cdr(String(data=f"c{i:04d}" * 50), conn.msgtype)))
flush_storage(writer)  # the 100 are committed
writer.storage.conn.execute("PRAGMA cache_size=1")  # what is not committed spills to the file
for i in range(100, 3000):
    writer.write(conn, i, bytes(store.serialize_cdr(String(data="u" * 200), conn.msgtype)))
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_bag_killed_inside_a_transaction_gives_its_committed_messages(tmp_path: Path) -> None:
    src = tmp_path / "bag"
    child = subprocess.run(
        [sys.executable, "-c", _CHILD, str(src)],
        env=coop_environment(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert child.returncode == -9, child.stderr
    db, journal = src / "bag.db3", src / "bag.db3-journal"
    assert journal.is_file(), sorted(os.listdir(src))  # a hot journal, as a killed recorder's
    before = {p.name: p.read_bytes() for p in src.iterdir()}
    rec = recover(src, tmp_path / "recovered")
    assert (rec.messages, rec.topics) == (100, 1)
    assert {p.name: p.read_bytes() for p in src.iterdir()} == before  # the source is untouched
    assert db.is_file()


# ------------------------------------------- what the recorder had not made yet is made again
def _recorder_bag(path: Path, storage: str) -> list[tuple[str, int, bytes]]:
    """The bag the recorder's bag writer child writes of an embedded paper run's step-tagged
    messages (through its pipe, flushes every 70 steps): the oracle of a complete bag."""
    from coop_tools import bag_writer

    from .test_derived_fast import DURATION_S, _embedded, _source_messages

    scn, series = _embedded()
    spec = bag_writer.BagSpec(
        bag_path=str(path), storage=storage, scenario_file="paper", duration_s=DURATION_S,
        law="", run_id="test-recover", parent_pid=os.getpid(),
    )  # fmt: skip
    sink = bag_writer.WriterProcess(spec)
    sink.wait_ready()
    for k, messages in enumerate(_source_messages(scn, series)):
        for topic, data in messages:
            sink.put(sink.topics.index(topic), round(k * scn.dt_s * 1e9), data)
        if k % 70 == 69:
            sink.command(bag_writer.FLUSH)
    sink.finish(bag_writer.CLOSE)
    return _messages(path)


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        return [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]


def _by_topic(messages: list[tuple[str, int, bytes]]) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    for topic, stamp, data in messages:
        out.setdefault(topic, []).append((stamp, data))
    return out


@pytest.mark.parametrize(
    ("storage", "cut_step"),
    [("mcap", None), ("mcap", 120), ("sqlite3", None), ("sqlite3", 37)],
)
def test_the_people_facing_and_scene_topics_a_killed_writer_lacked_are_made_again(
    tmp_path: Path, storage: str, cut_step: int | None
) -> None:
    """A bag writer killed while it lagged leaves step-tagged messages on disk whose
    people-facing and scene messages it had not written (none of them, or up to a step):
    ``recover`` makes them again, and the recovered bag holds, topic by topic and byte for
    byte, what the recorder's complete bag of the same messages holds."""
    from coop_tools import bag, derived, scene_stream
    from rosbags.rosbag2 import Writer

    whole = _recorder_bag(tmp_path / "whole", storage)
    made_topics = {*derived.derived_topics(["platform1", "platform2"]), *scene_stream.SCENE_TOPICS}
    cut_ns = -1 if cut_step is None else round(cut_step * 1e6)
    kept = [m for m in whole if m[0] not in made_topics or m[1] <= cut_ns]
    assert len(kept) < len(whole)
    if cut_step is None:  # not one people-facing or scene message reached the disk
        assert not made_topics & {t for t, _, _ in kept}
    store = bag.make_typestore()
    src = tmp_path / "killed"
    types = {c.topic: c.msgtype for c in _connections(tmp_path / "whole")}
    writer = Writer(src, version=bag.ROSBAG2_VERSION, storage_plugin=bag.STORAGE_PLUGINS[storage])
    writer.open()
    conns: dict[str, object] = {}
    for topic, stamp, data in kept:
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, types[topic], typestore=store)
        writer.write(conns[topic], stamp, data)  # type: ignore[arg-type]
    writer.close()
    (src / "metadata.yaml").unlink()  # as a killed recorder leaves it
    rec = recover(src, tmp_path / "recovered")
    assert rec.not_made == ""
    assert rec.made == len(whole) - len(kept)
    got = _by_topic(_messages(tmp_path / "recovered"))
    want = _by_topic(whole)
    assert sorted(got) == sorted(want)
    for topic in want:
        assert got[topic] == want[topic], topic
    for topic in derived.derived_topics(["platform1", "platform2"]):
        assert len(got[topic]) == 200, topic  # every step of the run: the oracle is whole
    assert len(got["/scene"]) > 1 and len(got["/tf_static"]) == 1


def _connections(path: Path) -> list[Any]:
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        return list(reader.connections)


def test_a_bag_whose_scenario_does_not_load_is_copied_and_says_why(tmp_path: Path) -> None:
    """``/run_info`` whose scenario ``extends`` a file by a path that is not there: the
    step-tagged messages are copied, nothing is made, and the reason names the file."""
    import json

    from coop_tools import bag
    from rosbags.rosbag2 import Writer

    whole = _recorder_bag(tmp_path / "whole", "mcap")
    store = bag.make_typestore()
    types = {c.topic: c.msgtype for c in _connections(tmp_path / "whole")}
    info = json.loads(store.deserialize_cdr(whole[0][2], bag.RUN_INFO_TYPE).data)
    assert whole[0][0] == bag.RUN_INFO
    info["scenario_yaml"] = "extends: ./no_such_base.yaml\nname: mine\n"
    String = store.types[bag.RUN_INFO_TYPE]
    src = tmp_path / "killed"
    writer = Writer(src, version=bag.ROSBAG2_VERSION, storage_plugin=bag.STORAGE_PLUGINS["mcap"])
    writer.open()
    conns: dict[str, object] = {}
    kept = 0
    for topic, stamp, data in whole:
        if topic == "/object/pose":
            continue  # a people-facing topic the killed writer had not written
        if topic == bag.RUN_INFO:
            data = bytes(store.serialize_cdr(String(json.dumps(info)), bag.RUN_INFO_TYPE))
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, types[topic], typestore=store)
        writer.write(conns[topic], stamp, data)  # type: ignore[arg-type]
        kept += 1
    writer.close()
    (src / "metadata.yaml").unlink()
    rec = recover(src, tmp_path / "recovered")
    assert rec.made == 0 and rec.messages == kept
    assert "no_such_base.yaml" in rec.not_made, rec.not_made
    assert "/object/pose" not in _by_topic(_messages(tmp_path / "recovered"))


def test_made_from_a_later_step_is_what_is_made_from_the_start() -> None:
    """``MadeTopics(first_derived_step=...)`` (what ``recover`` uses to make only what a bag
    lacks): from step 123 on, the people-facing messages are those made from step 0, and none
    is made before; the scene is made whole either way."""
    from coop_tools import bag, bag_writer, derived

    from .test_derived_fast import _embedded, _source_messages

    scn, series = _embedded()
    store = bag.make_typestore()
    per_step = _source_messages(scn, series)

    def made(start: int | None) -> list[tuple[str, int, bytes]]:
        m = bag_writer.MadeTopics(series.info, store, scn, first_derived_step=start or 0)
        out = [x for messages in per_step for t, d in messages for x in m.feed(t, d)]
        return out + m.take()

    people = set(derived.derived_topics(["platform1", "platform2"]))
    cut_ns = 123 * 1_000_000
    whole, part = made(None), made(123)
    assert [x for x in part if x[0] not in people] == [x for x in whole if x[0] not in people]
    assert [x for x in part if x[0] in people] == [
        x for x in whole if x[0] in people and x[1] >= cut_ns
    ]
    assert len([x for x in part if x[0] == "/object/pose"]) == 200 - 123
