"""Many messages of one fixed layout encoded and decoded at once (numpy), byte for byte as
rosbags' CDR serializer writes them.

A run's per-step messages keep their shape from step to step: the strings (frame ids, joint
names, the ``part`` of LegForces) and the lengths of the sequences are the same, only numbers
change. :func:`layout` walks one serialised message (XCDR1 little endian, as ROS 2 sends and
rosbags writes: primitives aligned to their size counted from the end of the 4-byte
encapsulation header, strings and sequences a uint32 length aligned to 4, nothing aligned
before an empty sequence) and returns where each number is (:class:`Leaf`) and which bytes fix
the layout (the lengths, and the strings' bytes). Then

- :func:`encode` fills copies of a template message (one message rosbags serialised) with
  columns of numbers, one row per message, and cuts them into messages;
- :func:`decode` checks that every message of a block has the template's length and layout
  bytes and reads a column of numbers from all of them.

Layouts are cached by type and length: the walk reads only the length fields, so a message
whose layout bytes equal the cached ones has the cached layout.
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

from coop_tools.cdr import HEADER, PRIMITIVES

__all__ = ["Layout", "LayoutError", "Leaf", "column", "decode", "encode", "layout"]

_LE = b"\x00\x01"
_U32 = struct.Struct("<I").unpack_from
#: rosbags' deserializer accepts at most this many bytes after a message's end.
_SLACK = 3


class LayoutError(ValueError):
    """Bytes that are not a little-endian message of the type, or not of the expected layout."""


@dataclasses.dataclass(frozen=True)
class Leaf:
    """``count`` numbers of base type ``base`` at byte ``offset`` of the message (header
    included); ``path`` is the field path, ``a.b``, with ``.i`` for an element of a sequence
    or an array of messages or strings."""

    path: str
    offset: int
    base: str
    count: int

    @property
    def dtype(self) -> np.dtype[Any]:
        return np.dtype(PRIMITIVES[self.base])

    @property
    def stop(self) -> int:
        return self.offset + self.count * self.dtype.itemsize


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where the numbers of a message are, and which bytes fix that (see the module doc)."""

    msgtype: str
    length: int  # bytes of the message, header included
    end: int  # where the message ends (header included): length, or up to 3 bytes before
    leaves: tuple[Leaf, ...]
    fixed: NDArray[np.intp]  # indices of the bytes that fix the layout (lengths, strings)
    strings: Mapping[str, str]
    sizes: Mapping[str, int]  # element counts of the sequences

    _spans: dict[str, Leaf] = dataclasses.field(default_factory=dict, compare=False, repr=False)
    _covers: set[tuple[tuple[str, ...], tuple[str, ...]]] = dataclasses.field(
        default_factory=set, compare=False, repr=False
    )

    def check_cover(self, columns: Sequence[str], constants: Sequence[str]) -> None:
        """Every number of the layout is under exactly one of the paths.

        Raises:
            ValueError: a number is under none of them or under two.
        """
        key = (tuple(columns), tuple(constants))
        if key in self._covers:
            return
        covered = np.zeros(self.length, np.int8)
        for path in (*columns, *constants):
            leaf = self.span(path)
            covered[leaf.offset : leaf.stop] += 1
        for leaf in self.leaves:
            c = covered[leaf.offset : leaf.stop]
            if not np.all(c == 1):
                how = "none" if np.any(c == 0) else "two paths"
                raise ValueError(f"{self.msgtype}.{leaf.path} is set by {how}")
        self._covers.add(key)

    def span(self, path: str) -> Leaf:
        """The numbers under ``path`` (a leaf or a message of them) as one run: they must be of
        one base type and follow each other without padding (``""``: all of them).

        Raises:
            KeyError: no number under ``path``; LayoutError: they are not one run.
        """
        leaf = self._spans.get(path)
        if leaf is None:
            under = [
                f
                for f in self.leaves
                if not path or f.path == path or f.path.startswith(path + ".")
            ]
            if not under:
                raise KeyError(f"{self.msgtype} has no number at {path!r}")
            first, stop = under[0], under[0].offset
            for f in under:
                if f.base != first.base or f.offset != stop:
                    raise LayoutError(f"{self.msgtype}: the numbers under {path!r} are not one run")
                stop = f.stop
            leaf = Leaf(path, first.offset, first.base, sum(f.count for f in under))
            self._spans[path] = leaf
        return leaf


class _Walk:
    def __init__(self, data: bytes, store: Typestore) -> None:
        self.d = data
        self.n = len(data) - HEADER
        self.store = store
        self.p = 0  # offset after the encapsulation header
        self.leaves: list[Leaf] = []
        self.fixed: list[range] = [range(0, 2)]
        self.strings: dict[str, str] = {}
        self.sizes: dict[str, int] = {}

    def need(self, size: int) -> None:
        if self.p + size > self.n:
            raise LayoutError(f"ends before byte {HEADER + self.p + size}")

    def u32(self) -> int:
        self.p += -self.p % 4
        self.need(4)
        self.fixed.append(range(HEADER + self.p, HEADER + self.p + 4))
        value: int = _U32(self.d, HEADER + self.p)[0]
        self.p += 4
        return value

    def string(self, path: str) -> None:
        size = self.u32()
        self.need(size)
        a = HEADER + self.p
        if size < 1 or self.d[a + size - 1] != 0:
            raise LayoutError(f"string {path!r} has no terminator")
        try:
            self.strings[path] = bytes(self.d[a : a + size - 1]).decode()
        except UnicodeDecodeError as exc:
            raise LayoutError(f"string {path!r}: {exc}") from None
        self.fixed.append(range(a, a + size))
        self.p += size

    def numbers(self, path: str, base: str, count: int) -> None:
        size = np.dtype(PRIMITIVES[base]).itemsize
        if count:
            self.p += -self.p % size
            self.need(size * count)
            self.leaves.append(Leaf(path, HEADER + self.p, base, count))
            self.p += size * count

    def node(self, node: tuple[Any, Any], path: str) -> None:
        kind, spec = node
        if kind == Nodetype.BASE:
            if spec[0] in ("string", "wstring"):
                if spec[0] == "wstring":
                    raise LayoutError("wstring is not supported")
                self.string(path)
            else:
                self.numbers(path, spec[0], 1)
            return
        if kind == Nodetype.NAME:
            for name, field in self.store.fielddefs[spec][1]:
                self.node(field, f"{path}.{name}" if path else name)
            return
        sub, count = spec
        if kind == Nodetype.SEQUENCE:
            count = self.u32()
            self.sizes[path] = count
        elif kind != Nodetype.ARRAY:
            raise LayoutError(f"unknown field kind {kind!r}")
        if sub[0] == Nodetype.BASE and sub[1][0] in PRIMITIVES:
            self.need(count)  # a bogus length fails here, before anything is allocated
            self.numbers(path, sub[1][0], count)
            return
        for i in range(count):
            self.node(sub, f"{path}.{i}")


def _walk(data: bytes, msgtype: str, store: Typestore) -> Layout:
    if len(data) < HEADER or bytes(data[:2]) != _LE:
        raise LayoutError(f"{msgtype}: not little-endian CDR")
    w = _Walk(data, store)
    try:
        w.node((Nodetype.NAME, msgtype), "")
    except LayoutError as exc:
        raise LayoutError(f"{msgtype}: {exc}") from None
    end = HEADER + w.p
    if len(data) - end > _SLACK:
        raise LayoutError(f"{msgtype}: {len(data) - end} bytes after the message's end")
    fixed = np.fromiter((i for r in w.fixed for i in r), dtype=np.intp)
    return Layout(msgtype, len(data), end, tuple(w.leaves), fixed, w.strings, w.sizes)


_LAYOUTS: dict[tuple[str, int, Typestore], list[tuple[bytes, Layout]]] = {}
_MAX_KEYS = 1024


def layout(data: bytes, msgtype: str, store: Typestore) -> Layout:
    """The layout of the serialised message ``data`` (header included) of type ``msgtype``.

    Raises:
        LayoutError: not little-endian CDR, shorter than its lengths say, a string without its
            terminator or not UTF-8, more than 3 bytes after the end (what rosbags refuses).
    """
    key = (msgtype, len(data), store)
    if key not in _LAYOUTS and len(_LAYOUTS) >= _MAX_KEYS:
        _LAYOUTS.clear()  # many lengths of a type: the cache would only grow
    known = _LAYOUTS.setdefault(key, [])
    buf = np.frombuffer(data, np.uint8)
    for fixed_bytes, lay in known:
        if np.array_equal(buf[lay.fixed], np.frombuffer(fixed_bytes, np.uint8)):
            return lay
    lay = _walk(data, msgtype, store)
    if len(known) < 8:  # a few variants (frames) per type and length, not a growing list
        known.append((buf[lay.fixed].tobytes(), lay))
    return lay


def encode(
    template: bytes,
    lay: Layout,
    rows: int,
    columns: Mapping[str, ArrayLike],
    constants: Mapping[str, ArrayLike] | None = None,
) -> list[bytes]:
    """``rows`` messages: copies of ``template`` (of layout ``lay``) with the numbers under
    each path of ``columns`` set from its rows (``(rows, ...)``, as many numbers per row as the
    path holds) and those under ``constants`` set to the same numbers in every message. Every
    number of the layout must be set by one of them (so that nothing of the template's own
    values survives by mistake).

    Raises:
        KeyError: a path holds no number; ValueError: a column has the wrong size, or a number
            of the layout is set by none or by two paths.
    """
    L = lay.length
    if len(template) != L:
        raise ValueError(f"{lay.msgtype}: template of {len(template)} bytes, layout of {L}")
    constants = constants or {}
    lay.check_cover(list(columns), list(constants))
    buf = np.empty((rows, L), np.uint8)
    buf[:] = np.frombuffer(template, np.uint8)
    for values, per_row in ((columns, True), (constants, False)):
        for path, value in values.items():
            leaf = lay.span(path)
            a = np.asarray(value, dtype=leaf.dtype)
            if per_row:
                if a.size != rows * leaf.count:
                    raise ValueError(
                        f"{lay.msgtype}.{path}: {a.size} numbers for {rows} x {leaf.count}"
                    )
                a = a.reshape(rows, leaf.count)
            elif a.size != leaf.count:
                raise ValueError(f"{lay.msgtype}.{path}: {a.size} numbers for {leaf.count}")
            else:
                a = np.broadcast_to(a.reshape(1, leaf.count), (rows, leaf.count))
            buf[:, leaf.offset : leaf.stop] = np.ascontiguousarray(a).view(np.uint8)
    flat = buf.tobytes()
    return [flat[i : i + L] for i in range(0, rows * L, L)]


def decode(
    messages: Sequence[bytes], msgtype: str, store: Typestore
) -> tuple[Layout, NDArray[np.uint8]] | None:
    """The layout of the first of ``messages`` and all of them as one ``(n, length)`` byte
    array (:func:`column` reads its numbers), if every one has that length and those layout
    bytes; None if one differs or the first is not a well-formed message (the caller then
    decodes them one by one)."""
    if not messages:
        return None
    L = len(messages[0])
    if any(len(m) != L for m in messages):
        return None
    try:
        lay = layout(messages[0], msgtype, store)
    except LayoutError:
        return None
    buf = np.frombuffer(b"".join(messages), np.uint8).reshape(len(messages), L)
    fixed = buf[:, lay.fixed]
    if not np.all(fixed == fixed[0]):
        return None
    return lay, buf


def column(lay: Layout, buf: NDArray[np.uint8], path: str) -> NDArray[Any]:
    """The numbers under ``path`` of every row of ``buf`` (from :func:`decode`):
    ``(rows, count)`` of the leaf's dtype (a new array)."""
    leaf = lay.span(path)
    # a copy (writable, whatever the rows): a one-row slice of the read-only bytes would
    # otherwise come back as a read-only view
    return buf[:, leaf.offset : leaf.stop].copy().view(leaf.dtype)
