"""``scripts/coop recover BAG_DIR [--out DIR]``: rewrite what a killed recorder left as a bag.

A recorder that is SIGKILLed never writes ``metadata.yaml`` and, with mcap, never writes the
file's summary and footer; ``rosbags`` (and ``ros2 bag``) then refuse the bag. The recorder
flushes its storage every ``flush_period_s`` (mcap: the chunk is closed; sqlite3: the
transaction is committed), so everything before the last flush is on disk. This reads it
tolerantly (mcap: the stream reader, record by record, up to the first truncated record;
sqlite3: the committed rows) and writes a complete bag with ``metadata.yaml`` through
``rosbags.rosbag2.Writer`` with the definitions of :func:`coop_tools.bag.make_typestore`.
:func:`coop_tools.bag.read_bag` then reads it up to the last step every per-step topic holds.

Exit codes: 0 recovered, 1 nothing recoverable, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import shutil
import sqlite3
import struct
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.rosbag2 import Writer

from coop_tools import bag

__all__ = ["RecoverError", "Recovered", "main", "recover"]


class RecoverError(ValueError):
    """Nothing in ``BAG_DIR`` can be recovered (no storage file, or no message in it)."""


@dataclass(frozen=True)
class Recovered:
    out: Path
    source: Path
    messages: int
    topics: int
    truncated: bool  # the source ended inside a record (the unflushed tail is lost)


# (topic, msgtype, record timestamp ns, CDR bytes)
_Row = tuple[str, str, int, bytes]


def _mcap_rows(path: Path, note: list[bool]) -> Iterator[_Row]:
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with path.open("rb") as fh:
        reader = StreamReader(fh, validate_crcs=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    topic, msgtype = channels[rec.channel_id]
                    yield topic, msgtype, rec.log_time, bytes(rec.data)
        except (McapError, EOFError, struct.error, ValueError, OSError):
            note.append(True)  # a record cut short by the kill: the rest was never flushed


def _sqlite_rows(path: Path, note: list[bool]) -> Iterator[_Row]:
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        topics = {i: (n, t) for i, n, t in con.execute("SELECT id, name, type FROM topics")}
        for topic_id, stamp, data in con.execute(
            "SELECT topic_id, timestamp, data FROM messages ORDER BY id"
        ):
            if topic_id in topics:
                name, msgtype = topics[topic_id]
                yield name, msgtype, int(stamp), bytes(data)
    except sqlite3.DatabaseError:
        note.append(True)
    finally:
        con.close()


def _source(bag_dir: Path) -> Path:
    if bag_dir.is_file():
        return bag_dir
    files = sorted([*bag_dir.glob("*.mcap"), *bag_dir.glob("*.db3")])
    if not files:
        raise RecoverError(f"{bag_dir}: no .mcap or .db3 file to recover")
    if len(files) > 1:
        raise RecoverError(f"{bag_dir}: more than one storage file: {[f.name for f in files]}")
    return files[0]


def recover(bag_dir: Path | str, out: Path | str | None = None) -> Recovered:
    """Rewrite the storage file in ``bag_dir`` as a complete bag at ``out``.

    ``out`` defaults to ``<bag_dir>-recovered``; it is replaced if it exists. The storage of
    the new bag is the source's (mcap or sqlite3).

    Raises:
        RecoverError: no storage file, or not a single message could be read.
    """
    bag_dir = Path(bag_dir)
    src = _source(bag_dir)
    storage = "mcap" if src.suffix == ".mcap" else "sqlite3"
    out = Path(out) if out is not None else bag_dir.with_name(bag_dir.name + "-recovered")
    if out.resolve() == bag_dir.resolve():
        raise RecoverError(f"--out {out}: must differ from the bag being recovered")
    if out.exists():
        shutil.rmtree(out)
    note: list[bool] = []
    rows = _mcap_rows(src, note) if storage == "mcap" else _sqlite_rows(src, note)
    store = bag.make_typestore()
    writer = Writer(out, version=bag.ROSBAG2_VERSION, storage_plugin=bag.STORAGE_PLUGINS[storage])
    writer.open()
    conns: dict[str, object] = {}
    n = 0
    try:
        for topic, msgtype, stamp, data in rows:
            conn = conns.get(topic)
            if conn is None:
                latched = topic in (bag.RUN_INFO, "/run_status")
                conn = writer.add_connection(
                    topic,
                    msgtype,
                    typestore=store,
                    offered_qos_profiles=[bag.QOS_LATCHED if latched else bag.QOS_STREAM],
                )
                conns[topic] = conn
            writer.write(conn, stamp, data)  # type: ignore[arg-type]
            n += 1
    finally:
        writer.close()
    if n == 0:
        shutil.rmtree(out, ignore_errors=True)
        raise RecoverError(f"{src}: no message could be read")
    return Recovered(out=out, source=src, messages=n, topics=len(conns), truncated=bool(note))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scripts/coop recover",
        description="Rewrite the bag a killed recorder left (no metadata.yaml, truncated mcap "
        "or sqlite3) as a complete, readable bag.",
    )
    ap.add_argument("bag", type=Path, help="the bag directory (or its .mcap / .db3 file)")
    ap.add_argument("--out", type=Path, default=None, help="new bag (default: BAG-recovered)")
    args = ap.parse_args(argv)
    if not args.bag.exists():
        print(f"coop recover: error: {args.bag} does not exist", file=sys.stderr)
        return 2
    try:
        r = recover(args.bag, args.out)
    except RecoverError as exc:
        print(f"coop recover: error: {exc}", file=sys.stderr)
        return 1
    tail = "; the source was cut inside a record (its unflushed tail is lost)" * r.truncated
    print(
        f"coop recover: {r.messages} messages on {r.topics} topics from {r.source} -> {r.out}{tail}"
    )
    try:
        series = bag.read_bag(r.out)
        print(f"coop recover: {series.n_steps} complete steps readable by coop_tools.bag.read_bag")
    except bag.BagError as exc:
        print(f"coop recover: the recovered bag holds no complete step: {exc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
