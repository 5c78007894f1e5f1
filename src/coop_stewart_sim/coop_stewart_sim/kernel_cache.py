"""Keeps numba's on-disk kernel cache consistent across modules.

numba keys a cached kernel on its own source file only: a cached caller in module A keeps the
machine code of a callee in module B that it inlined, even after B was edited (TOOLCHAIN.md).
:func:`drop_stale` fingerprints the sources a module's kernels are compiled from and, when the
fingerprint differs from the one recorded beside the cache, deletes that module's cache files
before any of its kernels is loaded, so they recompile from the current sources.

Several processes may start at once: each one that sees a stale stamp deletes (missing files
are fine) and recompiles; the stamp is written atomically (rename).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

__all__ = ["cache_dir", "drop_stale", "fingerprint"]


def fingerprint(sources: Sequence[Path]) -> str:
    """sha256 of the contents of ``sources`` (in the given order)."""
    h = hashlib.sha256()
    for path in sources:
        h.update(path.name.encode())
        h.update(b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def cache_dir(module_file: str) -> Path:
    """Where numba caches the kernels of the module at ``module_file`` (its ``__pycache__``)."""
    return Path(module_file).parent / "__pycache__"


def drop_stale(module_file: str, sources: Sequence[str]) -> bool:
    """Delete the cached kernels of ``module_file`` unless ``sources`` are unchanged since they
    were compiled; returns True if files were deleted.

    ``sources`` are the files the module's kernels are compiled from (itself included). Call it
    at import, before the first kernel call. Unwritable caches are left alone (numba then
    compiles in memory).
    """
    paths = [Path(s).resolve() for s in sources]
    value = fingerprint(paths)
    folder = cache_dir(module_file)
    stem = Path(module_file).stem
    stamp = folder / f"{stem}.kernels.sha256"
    try:
        if stamp.read_text().strip() == value:
            return False
    except OSError:
        pass
    dropped = False
    if folder.is_dir():
        for entry in folder.glob(f"{stem}.*.nb[ic]"):
            try:
                entry.unlink()
                dropped = True
            except FileNotFoundError:
                pass
            except OSError:
                return False
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{stem}.", suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(value + "\n")
        os.replace(tmp, stamp)
    except OSError:
        pass
    return dropped
