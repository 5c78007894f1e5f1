"""Output folders that are ours: a marker written first, a lock per writer, unique default names.

A folder is *ours* when it carries :data:`MARKER` (``run.json``, written before anything else
the first time a command writes into it). :func:`claim` is how every command that writes a run
folder (``run``, ``sim``, ``analyze``) takes one:

* a path that exists and is not a folder, or that cannot be created (``/proc/x``, a read-only
  file system), is an :class:`OutputError` naming it;
* an existing folder that is not empty and has no marker is refused (the error names what is in
  it) unless ``force``; even then only the entries the command itself writes are replaced, and
  never one that is (or holds) an input of the same command (``protect``);
* :data:`LOCK` in the folder is locked (``flock``) for as long as the command runs; a second
  writer is refused with the holder's pid and command. The lock dies with its process, so a
  killed run leaves no stale lock;
* default folders are unique per run (``runs/<kind>-<scenario>-<law>-<run id>``) and
  :func:`update_latest` points ``runs/<kind>-<scenario>-<law>-latest`` at the newest one (a
  symbolic link; a real file or folder of that name is never replaced).

:func:`check_not_related` is the both-ways path check of ``recover`` (same path, parent, child,
file in folder), by resolved path.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import fcntl
import json
import os
import secrets
import shutil
import socket
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "LOCK",
    "MARKER",
    "OutputDir",
    "OutputError",
    "check_not_related",
    "check_target",
    "claim",
    "default_out",
    "describe_os_error",
    "new_run_id",
    "update_latest",
]

#: Written first into every folder a command creates; its presence makes the folder ours.
MARKER = "run.json"
#: Locked (flock) by the one process writing into the folder.
LOCK = ".coop.lock"
#: Where default output folders go (relative to the working directory).
RUNS = Path("runs")
_TOOL = "coop_stewart"


class OutputError(ValueError):
    """An output folder cannot be used: it is a file, not ours, locked, or not writable.

    The message names the folder and the reason (and, when locked, the holder).
    """


def new_run_id() -> str:
    """``20261217T060102Z-3fa2c1``: UTC start time and 24 random bits (unique per run)."""
    now = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return f"{now}-{secrets.token_hex(3)}"


def default_out(kind: str, scenario: str, law: str, run_id: str, *, root: Path = RUNS) -> Path:
    """``runs/<kind>-<scenario>-<law>-<run id>``: a new folder for every run."""
    return root / f"{kind}-{scenario}-{law}-{run_id}"


def describe_os_error(exc: OSError) -> str:
    """``'No space left on device'`` etc.; ``'disk full'`` spelled out for ENOSPC/EDQUOT."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "disk full (no space left on the device)"
    return exc.strerror or str(exc)


@dataclass
class OutputDir:
    """A claimed output folder; :meth:`release` (or leaving the ``with`` block) unlocks it."""

    path: Path
    run_id: str
    _fd: int | None

    def release(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    def __enter__(self) -> OutputDir:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.release()


def _inside(child: Path, parent: Path) -> bool:
    return child == parent or parent in child.parents


def check_not_related(source: Path, target: Path, *, what: str = "--out") -> None:
    """Refuse ``target`` if it is ``source``, holds it, or lies inside it (resolved paths).

    Raises:
        OutputError: naming both paths and how they are related.
    """
    src, tgt = source.resolve(), target.resolve()
    if src == tgt:
        raise OutputError(f"{what} {target}: is the input {source} itself")
    if _inside(src, tgt):
        raise OutputError(f"{what} {target}: holds the input {source} (it would be replaced)")
    if _inside(tgt, src):
        raise OutputError(f"{what} {target}: lies inside the input {source}")


def check_target(out: Path) -> None:
    """Fail early (before anything is started or changed) if ``out`` cannot be an output folder.

    Raises:
        OutputError: ``out`` exists and is not a folder, or the folder it would be created in
            (its nearest existing parent) is not a writable folder.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"output folder {out}: exists and is not a folder")
    parent = out.resolve()
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"cannot create output folder {out}: {parent} is not a folder")
    try:  # a real test (read-only mounts, /proc, root's permissions): make and remove a folder
        os.rmdir(tempfile.mkdtemp(prefix=".coop-probe-", dir=parent))
    except OSError as exc:
        raise OutputError(
            f"cannot create output folder {out}: {parent} is not writable "
            f"({describe_os_error(exc)})"
        ) from None


def _holder(lock: Path) -> str:
    try:
        info = json.loads(lock.read_text() or "{}")
    except (OSError, ValueError):
        return "another process"
    return (
        f"pid {info.get('pid', '?')} ({info.get('command', '?')}, since {info.get('since', '?')})"
    )


def _entries(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir() if p.name != LOCK)


def claim(
    out: Path,
    *,
    command: str,
    run_id: str,
    replace: Sequence[str] = (),
    force: bool = False,
    protect: Iterable[Path] = (),
) -> OutputDir:
    """Take ``out`` for writing: create it (marker first) or check that it is ours, lock it,
    then delete the entries named in ``replace`` (a previous run's ``bag``, ``logs``, ...).

    ``force`` also takes a non-empty folder without the marker (a run folder of an older
    version); it still replaces only the ``replace`` entries and never a ``protect`` path.

    Raises:
        OutputError: ``out`` is a file or cannot be created; it is not ours (and not
            ``force``); a replaced entry is or holds a protected input; another process holds
            the lock.
    """
    out = Path(out)
    check_target(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create output folder {out}: {describe_os_error(exc)}") from None
    resolved = out.resolve()
    for name in replace:
        entry = resolved / name
        for p in protect:
            if _inside(p.resolve(), entry):
                raise OutputError(
                    f"output folder {out}: its {name!r} is or holds the input {p}; choose "
                    "another --out"
                )
    present = _entries(out)
    if present and MARKER not in present and not force:
        shown = ", ".join(present[:5]) + (", ..." if len(present) > 5 else "")
        raise OutputError(
            f"output folder {out} exists, is not empty ({shown}) and was not made by "
            f"scripts/coop (no {MARKER}); nothing was changed. Choose a new --out, or add "
            f"--force to write into it (only {', '.join(replace) or 'new files'} would be "
            "replaced)"
        )
    lock = out / LOCK
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise OutputError(
            f"cannot write into output folder {out}: {describe_os_error(exc)}"
        ) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutputError(
            f"output folder {out} is in use by {_holder(lock)}; wait for it or choose another --out"
        ) from None
    since = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    holder = {"pid": os.getpid(), "command": command, "since": since, "run_id": run_id}
    claimed = OutputDir(path=out, run_id=run_id, _fd=fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(holder).encode(), 0)
        marker = out / MARKER
        if not marker.exists():
            tmp = out / f".{MARKER}.{os.getpid()}"
            tmp.write_text(
                json.dumps(
                    {
                        "tool": _TOOL,
                        "command": command,
                        "run_id": run_id,
                        "created_utc": since,
                        "host": socket.gethostname(),
                    },
                    indent=1,
                )
                + "\n"
            )
            os.replace(tmp, marker)
        for name in replace:
            entry = out / name
            if entry.is_symlink() or entry.is_file():
                entry.unlink()
            elif entry.is_dir():
                shutil.rmtree(entry)
    except OSError as exc:
        claimed.release()
        raise OutputError(
            f"cannot write into output folder {out}: {describe_os_error(exc)}"
        ) from None
    return claimed


def update_latest(out: Path, link: Path) -> Path | None:
    """Point the symbolic link ``link`` at ``out`` (relative when they share a folder).

    A ``link`` that exists and is not a symbolic link is left alone (returns None).
    """
    if link.exists() and not link.is_symlink():
        return None
    target = out.name if out.parent.resolve() == link.parent.resolve() else str(out.resolve())
    tmp = link.with_name(f".{link.name}.{os.getpid()}")
    try:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(target, tmp)
        os.replace(tmp, link)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        return None
    return link
