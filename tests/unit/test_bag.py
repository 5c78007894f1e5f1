"""Bag I/O: write_bag -> read_bag round trips, and the bag as independent readers see it.

The oracles are readers that share no code with coop_tools.bag: the ``mcap`` package with its
``mcap_ros2`` decoder for mcap bags, plain ``sqlite3`` (plus the same decoder on the embedded
definition) for sqlite3 bags.
"""

from __future__ import annotations

import dataclasses
import errno
import sqlite3
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from coop_tools.bag import (
    RUN_INFO,
    BagError,
    BagWriteError,
    iter_topic,
    make_typestore,
    message_counts,
    read_bag,
    write_bag,
)
from coop_tools.series import RunSeries
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from scipy.spatial.transform import Rotation

from coop_stewart_sim import topics as tp

from .synthetic_series import make_series

pytestmark = pytest.mark.unit

STORAGES = ("mcap", "sqlite3")
K_STEPS = 300
NS = 1_000_000_000
FIELDS = [name for name in vars(make_series(2)) if name != "info"]


def _R_OG_three() -> np.ndarray:
    return Rotation.from_euler(
        "ZYX", [[0.0, 0.0, 0.0], [0.5, -0.2, 0.1], [-1.0, 0.3, 0.0]]
    ).as_matrix()


@pytest.fixture(scope="module")
def series2() -> RunSeries:
    return make_series(K_STEPS, 2)


@pytest.fixture(scope="module")
def series3() -> RunSeries:
    return make_series(K_STEPS, 3, seed=7, R_OG=_R_OG_three())


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory, series2: RunSeries) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    return {
        s: write_bag(series2, root / s, storage=s, final_state="FAULT", final_message="leg 3 stuck")
        for s in STORAGES
    }


def assert_series_equal(got: RunSeries, want: RunSeries, *, last_acc_known: bool = False) -> None:
    assert got.info == want.info
    assert got.n_steps == want.n_steps
    for name in FIELDS:
        a, b = getattr(got, name), getattr(want, name)
        assert a.shape == b.shape, name
        assert a.dtype == b.dtype, name
        if name == "acc_W" and not last_acc_known:
            assert np.all(np.isnan(a[-1])), "the last step's acceleration is in no topic"
            a, b = a[:-1], b[:-1]
        scale = max(1.0, float(np.max(np.abs(b.astype(np.float64)))))
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12 * scale, err_msg=name)


def _expected_counts(series: RunSeries) -> dict[str, int]:
    K = series.n_steps
    counts = dict.fromkeys(tp.run_topics(series.info.platforms), K)
    counts[tp.DIAGNOSTICS] = 0  # a series has no monitor reports: write_bag(monitor_diagnostics)
    counts[tp.RUN_STATUS] = 2
    counts[RUN_INFO] = 1
    return counts


def _present(counts: dict[str, int]) -> dict[str, int]:
    """The topics with messages (what a reader of the messages sees)."""
    return {t: n for t, n in counts.items() if n}


def test_monitor_diagnostics_are_written_at_their_steps_as_the_nodes_publish_them(
    tmp_path: Path,
) -> None:
    """write_bag(monitor_diagnostics): one DiagnosticArray per node and step, the statuses of
    ``monitors.diagnostic_statuses`` (the nodes' builder); an entry of the step a monitor
    stopped (after the series' last step) is written too, at its own time."""
    from coop_stewart_sim.runtime import monitors as mon
    from coop_stewart_sim.scenario import load_scenario
    from coop_tools.sim import simulate

    published: list[tuple[int, str, Any]] = []
    series, _ = simulate(
        load_scenario("paper").with_overrides(duration_s=0.25),
        on_diagnostics=lambda *d: published.append(d),
    )
    assert sorted({k for k, _, _ in published}) == [0, 100, 200, 249]
    stopped_at = (series.n_steps, "platform2", published[-1][2])  # as a stop would give it
    path = write_bag(series, tmp_path / "bag", monitor_diagnostics=[*published, stopped_at])
    got = [
        (m.header.stamp.sec * NS + m.header.stamp.nanosec, m.status)
        for _, m in iter_topic(path, tp.DIAGNOSTICS)
    ]
    want = [
        (round(k * series.info.dt_s * NS), mon.diagnostic_statuses(node, events))
        for k, node, events in [*published, stopped_at]
    ]
    assert [t for t, _ in got] == [t for t, _ in want]
    for (_, statuses), (_, expected) in zip(got, want, strict=True):
        assert [
            (int(st.level), st.name, st.message, st.hardware_id,
             tuple((kv.key, kv.value) for kv in st.values))
            for st in statuses
        ] == [tuple(e) for e in expected]  # fmt: skip
    assert got[-1][1][0].name == "platform2/platform2"


# ------------------------------------------------------------------------------ typestore
def test_typestore_is_cached_and_has_the_custom_messages() -> None:
    store = make_typestore()
    assert make_typestore() is store
    msg_dir = Path(__file__).resolve().parents[2] / "src/coop_stewart_msgs/msg"
    stems = sorted(p.stem for p in msg_dir.glob("*.msg"))
    assert len(stems) >= 6
    for stem in stems:
        assert f"coop_stewart_msgs/msg/{stem}" in store.fielddefs
    assert "geometry_msgs/msg/InertiaStamped" in store.fielddefs


# ------------------------------------------------------------------------------ round trips
@pytest.mark.parametrize("storage", STORAGES)
def test_round_trip_two_platforms(bags: dict[str, Path], series2: RunSeries, storage: str) -> None:
    assert_series_equal(read_bag(bags[storage]), series2)


@pytest.mark.parametrize("storage", STORAGES)
def test_round_trip_three_platforms_rotated_grasps(
    tmp_path: Path, series3: RunSeries, storage: str
) -> None:
    bag = write_bag(series3, tmp_path / "bag", storage=storage)
    assert_series_equal(read_bag(bag), series3)


def test_round_trip_reads_the_storage_file_itself(
    bags: dict[str, Path], series2: RunSeries
) -> None:
    files = {"mcap": "*.mcap", "sqlite3": "*.db3"}
    for storage, pattern in files.items():
        (db,) = bags[storage].glob(pattern)
        assert_series_equal(read_bag(db), series2)


def test_truncated_series_reads_back_truncated(tmp_path: Path, series2: RunSeries) -> None:
    short = series2.truncated(123)
    got = read_bag(write_bag(short, tmp_path / "bag"))
    assert got.n_steps == 123
    assert got.info.steps == K_STEPS  # the run was asked for more
    assert_series_equal(got, short)


@pytest.mark.parametrize("storage", STORAGES)
def test_message_counts(bags: dict[str, Path], series2: RunSeries, storage: str) -> None:
    counts = message_counts(bags[storage])
    assert counts == _expected_counts(series2)
    assert all(
        counts[t] == K_STEPS
        for t in tp.run_topics(series2.info.platforms)
        if t not in (tp.DIAGNOSTICS, tp.RUN_STATUS)
    )


# --------------------------------------------------------------------------- mcap, independently
def _mcap_file(bag: Path) -> Path:
    (path,) = bag.glob("*.mcap")
    return path


def test_mcap_bag_with_the_independent_reader(bags: dict[str, Path], series2: RunSeries) -> None:
    counts: Counter[str] = Counter()
    decoded: dict[str, list[tuple[int, object]]] = {}
    schemas: dict[str, str] = {}
    qos: dict[str, bytes] = {}
    with _mcap_file(bags["mcap"]).open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            decoded.setdefault(channel.topic, []).append((message.log_time, msg))
            assert schema is not None and schema.encoding == "ros2msg"
            schemas[schema.name] = schema.data.decode()
            qos[channel.topic] = b"".join(
                channel.metadata.get(k, "").encode() for k in channel.metadata
            )
    assert dict(counts) == _present(_expected_counts(series2))
    assert "geometry_msgs/Accel accel" in schemas["coop_stewart_msgs/msg/ObjectState"]
    assert "uint8 FAULT=3" in schemas["coop_stewart_msgs/msg/RunStatus"]
    assert b"reliable" in qos[tp.OBJECT_STATE]
    assert b"transient_local" in qos[RUN_INFO]

    s = series2
    R_WO = Rotation.from_quat(s.q_WO).as_matrix()
    for k, (log_time, m) in enumerate(decoded[tp.OBJECT_STATE]):
        assert m.step == k
        assert log_time == round(k * s.info.dt_s * NS)
        assert m.header.stamp.sec * NS + m.header.stamp.nanosec == log_time
        assert m.header.frame_id == "world"
        p, q = m.pose.position, m.pose.orientation
        assert [p.x, p.y, p.z] == s.p_W[k].tolist()
        assert [q.x, q.y, q.z, q.w] == s.q_WO[k].tolist()
        a = m.accel.linear
        assert [a.x, a.y, a.z] == (s.acc_W[k - 1, :3].tolist() if k else [0.0, 0.0, 0.0])
    for k, (_, m) in enumerate(decoded["/platform2/grasp_wrench"]):
        assert m.header.frame_id == "platform2_grasp"
        f = np.array([m.wrench.force.x, m.wrench.force.y, m.wrench.force.z])
        np.testing.assert_allclose(f, R_WO[k].T @ s.F_e[k, 1, :3], rtol=1e-13, atol=1e-10)
    for k, (_, m) in enumerate(decoded[tp.OBJECT_CONTACT_WRENCHES]):
        assert list(m.frame_id) == ["platform1_grasp", "platform2_grasp"]
        assert m.wrench[1].torque.z == s.F_e[k, 1, 5]
    for k, (_, m) in enumerate(decoded["/platform1/legs"]):
        assert list(m.name) == [f"leg{j}" for j in range(1, 7)]
        assert m.header.frame_id == "platform1_base"
        assert list(m.effort) == s.leg_force[k, 0].tolist()
    cmd = decoded[tp.COMMAND_FORCES]
    assert [list(m.saturated) for _, m in cmd] == s.saturated.reshape(K_STEPS, 12).tolist()
    assert all(m.part == "motion" and len(m.saturated) == 0 for _, m in decoded[tp.MOTION_FORCES])
    est = decoded[tp.ESTIMATE][-1][1]
    assert est.header.frame_id == "object"
    assert [est.inertia.m, est.inertia.iyy] == [s.theta_hat[-1, 0], s.theta_hat[-1, 4]]
    states = decoded[tp.POSITION_STATE]
    assert list(states[0][1].names)[:3] == ["x[m]", "y[m]", "z[m]"]
    rv_err = (Rotation.from_quat(s.q_WO[-1]) * Rotation.from_quat(s.q_d_WO[-1]).inv()).as_rotvec()
    np.testing.assert_allclose(states[-1][1].error[3:], rv_err, atol=1e-15)
    status = [m for _, m in decoded[tp.RUN_STATUS]]
    assert [(m.step, m.state, m.node, m.message) for m in status] == [
        (0, 0, "embedded", ""),
        (K_STEPS - 1, 3, "embedded", "leg 3 stuck"),
    ]
    assert tp.DIAGNOSTICS not in decoded  # no monitor reports given: no /diagnostics


def test_run_info_is_json_of_the_run(bags: dict[str, Path], series2: RunSeries) -> None:
    import json

    with _mcap_file(bags["mcap"]).open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        (item,) = list(reader.iter_decoded_messages(topics=[RUN_INFO]))
    raw = json.loads(item.decoded_message.data)
    assert raw["platforms"] == ["platform1", "platform2"]
    assert raw["dt_s"] == series2.info.dt_s
    assert raw["theta_true"] == list(series2.info.theta_true)
    assert item.message.log_time == 0


# ------------------------------------------------------------------------ sqlite3, independently
def test_sqlite3_bag_with_plain_sqlite(bags: dict[str, Path], series2: RunSeries) -> None:
    (db,) = bags["sqlite3"].glob("*.db3")
    con = sqlite3.connect(db)
    try:
        rows = con.execute(
            "SELECT topics.name, COUNT(messages.id) FROM topics "
            "LEFT JOIN messages ON messages.topic_id = topics.id GROUP BY topics.name"
        ).fetchall()
        assert dict(rows) == _expected_counts(series2)  # LEFT JOIN: empty topics too
        qos = dict(con.execute("SELECT name, offered_qos_profiles FROM topics").fetchall())
        assert "reliable" in qos[tp.OBJECT_STATE]
        defs = dict(
            con.execute(
                "SELECT topic_type, encoded_message_definition FROM message_definitions "
                "WHERE encoding = 'ros2msg'"
            ).fetchall()
        )
        name = "coop_stewart_msgs/msg/ContactWrenches"
        assert "geometry_msgs/Wrench[] wrench" in defs[name]
        assert "string[] frame_id" in defs[name]
        data = con.execute(
            "SELECT messages.data FROM messages JOIN topics ON messages.topic_id = topics.id "
            "WHERE topics.name = ? ORDER BY messages.timestamp",
            (tp.OBJECT_CONTACT_WRENCHES,),
        ).fetchall()
    finally:
        con.close()
    decode = DecoderFactory().decoder_for(
        "cdr", Schema(id=1, name=name, encoding="ros2msg", data=defs[name].encode())
    )
    assert decode is not None
    k = 217
    msg = decode(data[k][0])
    assert msg.step == k
    got = [
        [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z] for w in msg.wrench
    ]
    assert got == series2.F_e[k].tolist()


# ------------------------------------------------------------------------------ ROS-recorded bags
def _rewrite(
    src: Path,
    dst: Path,
    keep: Callable[[str, int], bool] = lambda topic, step: True,
    timestamp: Callable[[int], int] = lambda ts: ts,
    dt_s: float = 0.02,
    definitions: bool = True,
    change: Callable[[str, int, bytes], bytes] = lambda topic, i, raw: raw,
) -> Path:
    """Copy a bag message by message (QoS and definitions kept), dropping, re-timing or
    changing some (``change(topic, i, raw)``: the i-th message of the topic)."""
    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=_plugin(src)) as writer:
        conns = {}
        for c in reader.connections:
            conns[c.id] = writer.add_connection(
                c.topic,
                c.msgtype,
                msgdef=c.msgdef.data if definitions else "",
                rihs01=c.digest,
                offered_qos_profiles=c.ext.offered_qos_profiles,
            )
        seen: dict[str, int] = {}
        for c, ts, raw in reader.messages():
            i = seen[c.topic] = seen.get(c.topic, -1) + 1
            if keep(c.topic, round(ts / (dt_s * NS))):
                writer.write(conns[c.id], timestamp(ts), change(c.topic, i, raw))
    return dst


def _plugin(bag: Path) -> StoragePlugin:
    return StoragePlugin.MCAP if list(bag.glob("*.mcap")) else StoragePlugin.SQLITE3


@pytest.mark.parametrize("storage", STORAGES)
def test_topics_of_different_length_truncate_to_the_common_steps(
    tmp_path: Path, bags: dict[str, Path], series2: RunSeries, storage: str
) -> None:
    def keep(topic: str, step: int) -> bool:
        if topic == "/platform2/contribution":
            return step <= 200
        if topic == tp.OBJECT_POSE_DESIRED:
            return step <= 250
        return True

    got = read_bag(_rewrite(bags[storage], tmp_path / "short", keep))
    assert got.n_steps == 201
    # state 201 is in the bag, so the acceleration of step 200 is known
    assert_series_equal(got, series2.truncated(201), last_acc_known=True)


def test_receive_timestamps_do_not_matter(
    tmp_path: Path, bags: dict[str, Path], series2: RunSeries
) -> None:
    rng = np.random.default_rng(3)
    jitter = {}

    def receive_time(ts: int) -> int:  # a recorder's clock: offset, jitter, even reordering
        jitter.setdefault(ts, int(rng.integers(0, 50_000_000)))
        return 1_700_000_000 * NS + ts + jitter[ts]

    got = read_bag(_rewrite(bags["mcap"], tmp_path / "recv", timestamp=receive_time))
    assert_series_equal(got, series2)


@pytest.mark.parametrize("storage", STORAGES)
def test_bag_without_embedded_definitions_reads_with_the_project_types(
    tmp_path: Path, bags: dict[str, Path], series2: RunSeries, storage: str
) -> None:
    bag = _rewrite(bags[storage], tmp_path / "nodefs", definitions=False)
    with Reader(bag) as reader:
        assert all(not c.msgdef.data for c in reader.connections)
    assert_series_equal(read_bag(bag), series2)


def test_iter_topic(bags: dict[str, Path]) -> None:
    got = [(ts, m.state, m.message) for ts, m in iter_topic(bags["sqlite3"], tp.RUN_STATUS)]
    assert got == [(0, 0, ""), (round(299 * 0.02 * NS), 3, "leg 3 stuck")]
    with pytest.raises(BagError, match="/nope"):
        list(iter_topic(bags["sqlite3"], "/nope"))


@pytest.mark.parametrize(
    "topic", [tp.ESTIMATE, "/platform2/internal_wrench", tp.INTERNAL_STATE, RUN_INFO]
)
def test_missing_topic_is_named(tmp_path: Path, bags: dict[str, Path], topic: str) -> None:
    bag = _rewrite(bags["mcap"], tmp_path / "missing", lambda t, step: t != topic)
    with pytest.raises(BagError, match=topic):
        read_bag(bag)


def test_lost_message_is_named(tmp_path: Path, bags: dict[str, Path]) -> None:
    def keep(topic: str, step: int) -> bool:
        return not (topic == tp.OBJECT_CONTACT_WRENCHES and step == 50)

    bag = _rewrite(bags["sqlite3"], tmp_path / "lost", keep)
    with pytest.raises(BagError, match=rf"{tp.OBJECT_CONTACT_WRENCHES}: step 50 is missing"):
        read_bag(bag)


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="bag not found"):
        read_bag(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=str(tmp_path / "empty")):
        read_bag(tmp_path / "empty")
    (tmp_path / "file.txt").write_text("hello")
    with pytest.raises(BagError, match=r"file\.txt"):
        message_counts(tmp_path / "file.txt")


# ------------------------------------------------------------------------------ writer errors
def test_write_bag_rejects_bad_arguments(tmp_path: Path, series2: RunSeries) -> None:
    with pytest.raises(FileExistsError):
        write_bag(series2, tmp_path)
    with pytest.raises(ValueError, match="storage"):
        write_bag(series2, tmp_path / "a", storage="rosbag1")
    with pytest.raises(ValueError, match="final_state"):
        write_bag(series2, tmp_path / "b", final_state="DONE")
    bad = series2.truncated(10)
    bad.q_WO = np.zeros((10, 4))
    with pytest.raises(ValueError, match=r"q_WO\[0\]"):
        write_bag(bad, tmp_path / "c")
    wrong = series2.truncated(10)
    wrong.cond_H = np.zeros((10, 3))
    with pytest.raises(ValueError, match="cond_H has shape"):
        write_bag(wrong, tmp_path / "d")
    assert not any((tmp_path / n).exists() for n in "abd")


def test_run_without_a_step_keeps_its_status(tmp_path: Path, series2: RunSeries) -> None:
    bag = write_bag(
        series2.truncated(0), tmp_path / "bag", final_state="FAULT", final_message="at step 0"
    )
    counts = message_counts(bag)
    assert {t: n for t, n in counts.items() if n} == {RUN_INFO: 1, tp.RUN_STATUS: 1}
    with pytest.raises(BagError, match="no complete step"):
        read_bag(bag)


def _fail_at_write(monkeypatch: pytest.MonkeyPatch, n: int, exc: BaseException) -> list[int]:
    """The n-th message written (by rosbags' Writer.write or the fast path the bag writer
    uses, coop_tools.bag.message_writer) raises ``exc``; returns the count of calls."""
    import coop_tools.bag as bag_module

    calls = [0]
    original_write, original_fast = Writer.write, bag_module.message_writer

    def count() -> None:
        calls[0] += 1
        if calls[0] == n:
            raise exc

    def failing_write(self: Writer, *args: Any) -> None:
        count()
        original_write(self, *args)

    def failing_fast(writer: Writer) -> Callable[..., None]:
        fast = original_fast(writer)

        def write(*args: Any) -> None:
            count()
            fast(*args)

        return write

    monkeypatch.setattr(Writer, "write", failing_write)
    monkeypatch.setattr(bag_module, "message_writer", failing_fast)
    return calls


def test_disk_full_while_writing_keeps_the_part_on_disk_and_names_it(
    tmp_path: Path, series2: RunSeries, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = _fail_at_write(monkeypatch, 500, OSError(errno.ENOSPC, "No space left on device"))
    with pytest.raises(BagWriteError) as info:
        write_bag(series2, tmp_path / "bag")
    assert calls[0] == 500
    text = str(info.value)
    assert "disk full" in text and str(tmp_path / "bag") in text, text
    assert "scripts/coop recover" in text and f"of {series2.n_steps} steps" in text, text
    assert 0 < info.value.steps_written < series2.n_steps
    assert (tmp_path / "bag").is_dir()  # what reached the disk is kept, not deleted


def test_interrupted_write_leaves_no_partial_bag(
    tmp_path: Path, series2: RunSeries, monkeypatch: pytest.MonkeyPatch
) -> None:
    _fail_at_write(monkeypatch, 500, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        write_bag(series2, tmp_path / "bag")
    assert not (tmp_path / "bag").exists()


def test_bad_grasp_rotation_is_rejected_before_writing(tmp_path: Path, series2: RunSeries) -> None:
    bad = series2.truncated(20)
    bad.info = dataclasses.replace(bad.info, extra={"R_OG": [[1.0, 0.0, 0.0]]})
    with pytest.raises(ValueError, match="R_OG"):
        write_bag(bad, tmp_path / "bag")
    assert not (tmp_path / "bag").exists()


def test_mcap_chunks_are_zstd_compressed_and_read_by_every_reader(
    bags: dict[str, Path], series2: RunSeries
) -> None:
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    (mcap_file,) = bags["mcap"].glob("*.mcap")
    with mcap_file.open("rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True).records if isinstance(r, Chunk)]
    assert chunks and {c.compression for c in chunks} == {"zstd"}
    assert sum(len(c.data) for c in chunks) < 0.6 * sum(c.uncompressed_size for c in chunks)
    # rosbags reads it back exactly (mcap's own reader: test_mcap_bag_with_the_independent_reader)
    back = read_bag(bags["mcap"])
    assert back.n_steps == series2.n_steps
    np.testing.assert_array_equal(back.leg_force, series2.leg_force)


def test_chunked_writing_gives_the_same_messages_as_one_piece(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import coop_tools.bag as bag_mod

    long = make_series(2345, 2, seed=3)  # several chunks, the last one partial
    assert bag_mod.WRITE_CHUNK_STEPS < 2345 / 2
    chunked = write_bag(long, tmp_path / "chunked", storage="sqlite3", final_state="STOPPED")
    monkeypatch.setattr(bag_mod, "WRITE_CHUNK_STEPS", 10**9)
    whole = write_bag(long, tmp_path / "whole", storage="sqlite3", final_state="STOPPED")

    def rows(path: Path) -> list[tuple[str, int, bytes]]:
        (db,) = path.glob("*.db3")
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            return con.execute(
                "SELECT t.name, m.timestamp, m.data FROM messages m JOIN topics t "
                "ON m.topic_id = t.id ORDER BY m.id"
            ).fetchall()
        finally:
            con.close()

    a, b = rows(chunked), rows(whole)
    assert len(a) == len(b) > 2345 * 20
    assert a == b  # same messages, same order, same bytes


def _write_both(tmp_path: Path, storage: str, fast: bool) -> Path:
    """Three topics, 3 MB of messages (the open chunk closes three times), timestamps out of
    order at times, written by rosbags' Writer.write or by message_writer."""
    from coop_tools.bag import make_typestore, message_writer, open_writer

    store = make_typestore()
    path = tmp_path / ("fast" if fast else "rosbags") / "bag"
    path.parent.mkdir()
    writer = open_writer(path, storage)
    conns = [
        writer.add_connection(f"/t{i}", "std_msgs/msg/String", typestore=store) for i in range(3)
    ]
    write = message_writer(writer) if fast else writer.write
    rng = np.random.default_rng(3)
    String = store.types["std_msgs/msg/String"]
    for k in range(3000):
        text = "x" * int(rng.integers(0, 2000))
        stamp = 10**9 + k * 10**6 - (5 * 10**6 if k % 97 == 0 else 0)
        write(conns[k % 3], stamp, store.serialize_cdr(String(text), "std_msgs/msg/String"))
    late = writer.add_connection("/late", "std_msgs/msg/String", typestore=store)
    write(late, 5, store.serialize_cdr(String("late"), "std_msgs/msg/String"))
    writer.close()
    return path


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_message_writer_writes_the_bag_rosbags_writes(tmp_path: Path, storage: str) -> None:
    """The recorder's and the embedded bag's fast path gives the same bytes as rosbags'
    Writer.write (the storage file and metadata.yaml), and rosbags reads every message."""
    a, b = _write_both(tmp_path, storage, False), _write_both(tmp_path, storage, True)
    files = sorted(p.name for p in a.iterdir())
    assert files == sorted(p.name for p in b.iterdir())
    for name in files:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    with Reader(b) as reader:
        assert reader.message_count == 3001
        assert sum(1 for _ in reader.messages()) == 3001


def test_message_writer_refuses_a_connection_of_another_writer(tmp_path: Path) -> None:
    from coop_tools.bag import make_typestore, message_writer, open_writer
    from rosbags.rosbag2 import WriterError

    store = make_typestore()
    one, two = open_writer(tmp_path / "one", "mcap"), open_writer(tmp_path / "two", "mcap")
    other = two.add_connection("/x", "std_msgs/msg/String", typestore=store)
    one.add_connection("/y", "std_msgs/msg/Int32", typestore=store)
    with pytest.raises(WriterError, match="unknown connection"):
        message_writer(one)(other, 1, b"\x00\x01\x00\x00")
    one.close()
    two.close()


@pytest.mark.parametrize("storage", STORAGES)
def test_the_block_reading_equals_the_reading_one_by_one(
    bags: dict[str, Path], storage: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """read_bag reads each topic's messages as one block when they share a layout
    (bag._Blocks); the handlers that read them one by one are its oracle, array for array."""
    import coop_tools.bag as bag_module

    blocks = read_bag(bags[storage])
    monkeypatch.setattr(bag_module, "_BLOCK_READ", False)
    each = read_bag(bags[storage])
    for f in dataclasses.fields(blocks):
        a, b = getattr(blocks, f.name), getattr(each, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), f.name
        else:
            assert a == b, f.name


@pytest.mark.parametrize("every", [1, 2])
def test_contact_wrenches_in_another_grasp_order_are_put_back_in_the_runs(
    tmp_path: Path,
    bags: dict[str, Path],
    series2: RunSeries,
    every: int,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every message (one layout: the block reading) or every other one (two layouts: the
    reading one by one) names the grasps in reverse order, its wrenches with them."""
    import coop_tools.bag as bag_module

    from coop_stewart_sim import topics as tp

    read, as_block = bag_module._Blocks.read, {}

    def spy(self: Any, topic: str, *args: Any) -> bool:
        as_block[topic] = read(self, topic, *args)
        return as_block[topic]

    monkeypatch.setattr(bag_module._Blocks, "read", spy)

    store = make_typestore()
    name = "coop_stewart_msgs/msg/ContactWrenches"

    def reverse(topic: str, i: int, raw: bytes) -> bytes:
        if topic != tp.OBJECT_CONTACT_WRENCHES or i % every:
            return raw
        m = store.deserialize_cdr(raw, name)
        m = dataclasses.replace(m, wrench=m.wrench[::-1], frame_id=m.frame_id[::-1])
        return bytes(store.serialize_cdr(m, name))

    bag = _rewrite(bags["mcap"], tmp_path / "reversed", change=reverse)
    with Reader(bag) as reader:
        conn = next(c for c in reader.connections if c.topic == tp.OBJECT_CONTACT_WRENCHES)
        first = next(raw for _, _, raw in reader.messages(connections=[conn]))
        assert store.deserialize_cdr(first, name).frame_id[0] == "platform2_grasp"
    assert_series_equal(read_bag(bag), series2)
    assert as_block[tp.OBJECT_CONTACT_WRENCHES] is (every == 1)
    assert all(as_block.values()) is (every == 1)  # every other topic as one block
