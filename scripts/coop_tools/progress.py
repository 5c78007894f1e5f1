"""Progress display for long work: a tqdm bar on a terminal, silence otherwise."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from tqdm import tqdm

__all__ = ["progress_bar"]

_EVERY = 200


@contextmanager
def progress_bar(total: int, desc: str) -> Iterator[Callable[[int], None]]:
    """Yields ``tick(k)`` to call after item k; updates the bar every few hundred items."""
    bar = tqdm(total=total, desc=desc, unit="step", disable=not sys.stderr.isatty(), leave=False)

    def tick(k: int) -> None:
        if (k + 1) % _EVERY == 0 or k + 1 == total:
            bar.update(k + 1 - bar.n)

    try:
        yield tick
    finally:
        bar.close()
