"""Progress reporting shared by long calls (sweeps, large evaluate batches)."""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager


def on_terminal() -> bool:
    """Both stdout and stderr are terminals (a bar in a log file or pipe is only noise)."""
    return all(getattr(f, "isatty", lambda: False)() for f in (sys.stdout, sys.stderr))


def progress_reporter(progress, total: int, unit: str = "route-step", desc: str = "sweep"):
    """(tqdm bar or None, thread-safe report(n) callback).

    ``progress=True`` shows a bar only on a terminal (:func:`on_terminal`); otherwise the bar
    is left out and nothing is written.
    """
    lock = threading.Lock()
    done = [0]
    bar = None
    callback = None
    if progress is True:
        if on_terminal():
            from tqdm.auto import tqdm

            bar = tqdm(total=total, unit=unit, unit_scale=True, desc=desc)
    elif callable(progress):
        callback = progress
    elif progress not in (False, None):
        raise TypeError(f"progress must be a bool or a callable, got {progress!r}")

    def report(k: int) -> None:
        with lock:
            done[0] += k
            if bar is not None:
                bar.update(k)
            if callback is not None:
                callback(done[0])

    return bar, report


@contextmanager
def reporting(
    progress, total: int, unit: str = "route-step", desc: str = "sweep"
) -> Iterator[Callable[[int], None]]:
    """:func:`progress_reporter`'s ``report`` for a ``with`` block; the bar is closed at its
    end, also after an error."""
    bar, report = progress_reporter(progress, total, unit, desc)
    try:
        yield report
    finally:
        if bar is not None:
            bar.close()
