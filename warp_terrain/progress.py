"""Progress reporting shared by long calls (sweeps, large evaluate batches)."""

from __future__ import annotations

import threading


def progress_reporter(progress, total: int, unit: str = "route-step", desc: str = "sweep"):
    """(tqdm bar or None, thread-safe report(n) callback)."""
    lock = threading.Lock()
    done = [0]
    bar = None
    callback = None
    if progress is True:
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
