"""``coop_tools.recover`` of a sqlite3 bag whose recorder was killed inside a transaction: the
hot journal it leaves must be rolled back (on a copy: the source is not written) and every
committed message recovered."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from coop_tools.recover import recover
from coop_tools.workspace import coop_environment

_CHILD = """
import os, signal, sys
from pathlib import Path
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
