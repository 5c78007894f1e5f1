"""``scripts/coop recover BAG_DIR [--out DIR]``: rewrite what a killed recorder left as a bag.

A recorder that is SIGKILLed never writes ``metadata.yaml`` and, with mcap, never writes the
file's summary and footer; ``rosbags`` (and ``ros2 bag``) then refuse the bag. The recorder
flushes its storage every ``flush_period_s`` (mcap: the chunk is closed; sqlite3: the
transaction is committed), so everything before the last flush is on disk. This reads it
tolerantly (mcap: the stream reader, record by record, up to the first truncated record;
sqlite3: the committed rows) and writes a complete bag with ``metadata.yaml`` through
``rosbags.rosbag2.Writer`` with the definitions of :func:`coop_tools.bag.make_typestore`.
:func:`coop_tools.bag.read_bag` then reads it up to the last step every per-step topic holds.

What the recorder makes from the step-tagged messages (the people-facing topics and the 3D
scene: :class:`coop_tools.bag_writer.MadeTopics`) reaches the disk a block of steps after them,
and a bag writer that lagged behind when it was killed may have flushed step-tagged messages
whose people-facing ones it never made. ``recover`` makes them again, by the same code, from the
bag's ``/run_info`` (its scenario) and step-tagged messages, for every step the source lacks them
of; what the source holds is copied as it is. A bag whose scenario cannot be loaded again (say
one that ``extends`` a file by a relative path) is copied as it is, and the command says why.

The target is checked against the source by resolved path, both ways (the same path, a
folder holding the source, a folder inside it): such a target is refused, ``--force``
included. An existing target is replaced only if it is a bag this command wrote (its metadata
carries :data:`RECOVERED_KEY`) or, with ``--force``, if it holds nothing but a bag's files.

Exit codes: 0 recovered, 1 nothing recoverable or the target could not be written, 2 bad
arguments (a missing source, a target that is or holds the source, a target that is not ours).
"""

from __future__ import annotations

import argparse
import contextlib
import shutil
import sqlite3
import struct
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer

from coop_tools import bag
from coop_tools.outdir import OutputError, check_not_related, describe_os_error

__all__ = ["RECOVERED_KEY", "RecoverError", "RecoverTargetError", "Recovered", "main", "recover"]

#: custom_data key in the metadata of every bag ``recover`` writes (value: the source file).
RECOVERED_KEY = "coop_recovered_from"
#: What a bag folder may hold for ``--force`` to replace it.
_BAG_FILES = (".mcap", ".db3", ".db3-shm", ".db3-wal", ".yaml")


class RecoverError(ValueError):
    """Nothing in ``BAG_DIR`` can be recovered (no storage file, or no message in it)."""


class RecoverTargetError(ValueError):
    """``--out`` cannot be used: it is, holds or lies in the source, or it exists and is not a
    bag written by ``recover`` (the message names it and what is in it)."""


@dataclass(frozen=True)
class Recovered:
    out: Path
    source: Path
    messages: int
    topics: int
    truncated: bool  # the source ended inside a record (the unflushed tail is lost)
    made: int = 0  # messages made again from the step-tagged ones (the source lacked them)
    not_made: str = ""  # why the people-facing topics could not be made again ("" if they could)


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


#: The files beside a sqlite3 database that hold its state after a kill: a rollback journal
#: (rosbags writes in that mode) or a write-ahead log and its index.
_SQLITE_SIDE_FILES = ("-journal", "-wal", "-shm")


@contextlib.contextmanager
def _sqlite_copy(path: Path) -> Iterator[Path]:
    """A copy of the bag's database and its journal, in a temporary folder, rolled back there.

    A recorder killed in the middle of a transaction leaves a hot journal beside the database:
    SQLite must roll it back before it reads anything, which a read-only connection to the
    source cannot do ("attempt to write a readonly database", and nothing recovered). The copy
    is rolled back by its first reader; the source is never written.
    """
    with tempfile.TemporaryDirectory(prefix="coop-recover-") as tmp:
        copy = Path(tmp) / path.name
        shutil.copyfile(path, copy)
        for suffix in _SQLITE_SIDE_FILES:
            side = path.with_name(path.name + suffix)
            if side.is_file():
                shutil.copyfile(side, copy.with_name(copy.name + suffix))
        yield copy


@contextlib.contextmanager
def _row_source(src: Path, note: list[bool]) -> Iterator[Callable[[], Iterator[_Row]]]:
    """A maker of iterators over the readable rows of ``src`` (each reads them from the start)."""
    if src.suffix == ".mcap":
        yield lambda: _mcap_rows(src, note)
        return
    with _sqlite_copy(src) as copy:
        yield lambda: _committed_rows(copy, note)


def _committed_rows(path: Path, note: list[bool]) -> Iterator[_Row]:
    con = sqlite3.connect(path)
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


def _check_replaceable(out: Path, *, force: bool) -> None:
    """An existing ``out`` may go only if ``recover`` wrote it, or (``force``) it is a bag."""
    if out.is_symlink() or not out.is_dir():
        raise RecoverTargetError(
            f"--out {out}: exists and is not a bag folder; nothing was changed"
        )
    meta = out / "metadata.yaml"
    if meta.is_file() and RECOVERED_KEY in meta.read_text(errors="replace"):
        return
    entries = sorted(p.name for p in out.iterdir())
    foreign = [n for n in entries if _is_foreign(out / n)]
    if force and not foreign:
        return
    shown = ", ".join(entries[:5]) + (", ..." if len(entries) > 5 else "")
    why = (
        f"holds more than a bag ({', '.join(foreign[:5])})"
        if foreign
        else "is a bag not written by scripts/coop recover (add --force to replace it)"
    )
    raise RecoverTargetError(
        f"--out {out}: exists ({shown or 'empty'}) and {why}; nothing was changed"
    )


def _is_foreign(p: Path) -> bool:
    return p.is_dir() or p.is_symlink() or not p.name.endswith(_BAG_FILES)


def readable_counts(bag_dir: Path | str) -> dict[str, int]:
    """Messages per topic that :func:`recover` would read from ``bag_dir`` now (what has reached
    the disk); the bag may be open in a running recorder. Raises :class:`RecoverError` as
    :func:`recover` does when there is no storage file."""
    counts: dict[str, int] = {}
    with _row_source(_source(Path(bag_dir)), []) as rows:
        for topic, _msgtype, _stamp, _data in rows():
            counts[topic] = counts.get(topic, 0) + 1
    return counts


@dataclass
class _Survey:
    run_info: bytes | None  # the first /run_info message
    last: dict[str, int]  # each topic's latest record time


def _survey(rows: Iterator[_Row]) -> _Survey:
    run_info: bytes | None = None
    last: dict[str, int] = {}
    for topic, _msgtype, stamp, data in rows:
        if run_info is None and topic == bag.RUN_INFO:
            run_info = data
        if stamp > last.get(topic, -1):
            last[topic] = stamp
    return _Survey(run_info, last)


def _maker(run_info: bytes, store: Any, last: dict[str, int]) -> tuple[Any, dict[str, str]]:
    """The :class:`~coop_tools.bag_writer.MadeTopics` of the run ``run_info`` describes, its
    people-facing topics starting at the first step the source lacks of one of them (``last``:
    each topic's latest record time in the source), and the message types of its topics;
    raises ``ValueError`` (or ``OSError``) naming why not."""
    from coop_stewart_sim.scenario import load_run_scenario

    from coop_stewart_sim import topics as tp
    from coop_tools import bag_writer, derived, scene_stream

    info = bag.run_info_from_json(store.deserialize_cdr(run_info, bag.RUN_INFO_TYPE).data)
    if not info.scenario_yaml:
        raise ValueError("its /run_info holds no scenario")
    with tempfile.TemporaryDirectory(prefix="coop-recover-") as tmp:
        scn_file = Path(tmp) / "scenario.yaml"
        scn_file.write_text(info.scenario_yaml)
        scn = load_run_scenario(str(scn_file), info.duration_s)
    dt_ns = info.dt_s * 1e9
    first = min(
        (round(last[t] / dt_ns) + 1 if t in last else 0
         for t in derived.derived_topics(info.platforms)),
        default=0,
    )  # fmt: skip
    types = {**tp.run_topics(list(info.platforms)), **scene_stream.SCENE_TOPICS}
    return bag_writer.MadeTopics(info, store, scn, first_derived_step=first), types


def recover(
    bag_dir: Path | str, out: Path | str | None = None, *, force: bool = False
) -> Recovered:
    """Rewrite the storage file in ``bag_dir`` as a complete bag at ``out``.

    ``out`` defaults to ``<bag folder>-recovered``. An existing ``out`` is replaced only if
    ``recover`` wrote it, or with ``force`` if it holds nothing but a bag's files; ``out`` may
    never be, hold or lie inside the source. The storage of the new bag is the source's.

    Raises:
        RecoverError: no storage file, or not a single message could be read.
        RecoverTargetError: ``out`` is related to the source or is not ours to replace.
    """
    bag_dir = Path(bag_dir)
    src = _source(bag_dir)
    storage = "mcap" if src.suffix == ".mcap" else "sqlite3"
    source_dir = src.parent
    out = Path(out) if out is not None else source_dir.with_name(source_dir.name + "-recovered")
    try:
        check_not_related(source_dir, out)
        check_not_related(src, out)
    except OutputError as exc:
        raise RecoverTargetError(f"{exc}; nothing was changed") from None
    if out.exists() or out.is_symlink():
        _check_replaceable(out, force=force)
        shutil.rmtree(out)
    note: list[bool] = []
    store = bag.make_typestore()
    writer = Writer(out, version=bag.ROSBAG2_VERSION, storage_plugin=bag.STORAGE_PLUGINS[storage])
    if storage == "mcap":
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.set_custom_data(RECOVERED_KEY, str(src.resolve()))
    conns: dict[str, object] = {}
    n = made = 0
    not_made = ""

    def put(topic: str, msgtype: str, stamp: int, data: bytes) -> None:
        conn = conns.get(topic)
        if conn is None:
            qos = bag.QOS_LATCHED if topic in bag.LATCHED_TOPICS else bag.QOS_STREAM
            conn = writer.add_connection(
                topic, msgtype, typestore=store, offered_qos_profiles=[qos]
            )
            conns[topic] = conn
        writer.write(conn, stamp, data)  # type: ignore[arg-type]

    with _row_source(src, note) as rows:
        survey = _survey(rows())
        maker: Any = None
        types: dict[str, str] = {}
        if survey.run_info is not None:
            try:
                maker, types = _maker(survey.run_info, store, survey.last)
            except Exception as exc:  # a scenario that does not load again, a foreign bag
                maker, not_made = None, f"{type(exc).__name__}: {exc}"

        def put_made(items: list[tuple[str, int, bytes]]) -> None:
            nonlocal made
            for topic, stamp, data in items:
                if stamp > survey.last.get(topic, -1):  # the source lacks it: make it again
                    put(topic, types[topic], stamp, data)
                    made += 1

        writer.open()
        try:
            for topic, msgtype, stamp, data in rows():
                put(topic, msgtype, stamp, data)
                n += 1
                if maker is not None:
                    put_made(maker.feed(topic, data))
            if maker is not None:
                put_made(maker.take())
                not_made = maker.stopped or ""
        finally:
            writer.close()
    if n == 0:
        shutil.rmtree(out, ignore_errors=True)
        raise RecoverError(f"{src}: no message could be read")
    return Recovered(
        out=out, source=src, messages=n + made, topics=len(conns), truncated=bool(note),
        made=made, not_made=not_made,
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scripts/coop recover",
        description="Rewrite the bag a killed recorder left (no metadata.yaml, truncated mcap "
        "or sqlite3) as a complete, readable bag.",
    )
    ap.add_argument("bag", type=Path, help="the bag directory (or its .mcap / .db3 file)")
    ap.add_argument("--out", type=Path, default=None, help="new bag (default: BAG-recovered)")
    ap.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out that holds only a bag's files (never the source)",
    )
    args = ap.parse_args(argv)
    if not args.bag.exists():
        print(f"coop recover: error: {args.bag} does not exist", file=sys.stderr)
        return 2
    try:
        r = recover(args.bag, args.out, force=args.force)
    except RecoverTargetError as exc:
        print(f"coop recover: error: {exc}", file=sys.stderr)
        return 2
    except RecoverError as exc:
        print(f"coop recover: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(
            f"coop recover: error: cannot write {args.out}: {describe_os_error(exc)}",
            file=sys.stderr,
        )
        return 1
    tail = "; the source was cut inside a record (its unflushed tail is lost)" * r.truncated
    if r.made:
        tail += (
            f"; {r.made} of them made again from the step-tagged messages (the people-facing "
            "and scene topics the recorder had not written yet)"
        )
    if r.not_made:
        tail += f"; the people-facing topics were not made again: {r.not_made}"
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
