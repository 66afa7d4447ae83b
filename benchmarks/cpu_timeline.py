"""Where a multi-threaded CPU ``evaluate`` spends its wall time: one call, traced per thread.

    python -m benchmarks.cpu_timeline --workers 16 [--vehicles 1000000] [--repeats 3]

Wraps the host steps of :func:`warp_terrain.evaluate` (fleet validation, the spatial cut,
each tile's order merge and kernel launch, `Evaluator._launch_one_kernel`) with timers that note the thread, then prints for
the median call: the serial prelude before the first kernel, the epilogue after the last, how
busy the threads were in between, and when each thread started and finished. The wrappers
cost a few microseconds a tile (64 tiles at 16 workers), so the call is timed bare too.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import threading
import time

import numpy as np
import warp as wp

import warp_terrain as wt
from warp_terrain import bench

evaluate_mod = importlib.import_module("warp_terrain.evaluate")
tiles_mod = importlib.import_module("warp_terrain.tiles")


class Tracer:
    """Intervals ``(step, thread id, start s, stop s, thread CPU s)`` noted by wrapped
    functions; wall time well above CPU time is waiting (for the GIL, or for a core)."""

    def __init__(self) -> None:
        self.events: list[tuple[str, int, float, float, float]] = []
        self._undo: list[tuple[object, str, object]] = []

    def wrap(self, owner: object, name: str, step: str) -> None:
        original = getattr(owner, name)
        stored = inspect.getattr_static(owner, name)  # a classmethod stays one when restored

        def traced(*args, **kwargs):
            t0, cpu0 = time.perf_counter(), time.thread_time()
            try:
                return original(*args, **kwargs)
            finally:
                cpu = time.thread_time() - cpu0
                self.events.append((step, threading.get_ident(), t0, time.perf_counter(), cpu))

        setattr(owner, name, traced)
        self._undo.append((owner, name, stored))

    def restore(self) -> None:
        for owner, name, stored in reversed(self._undo):
            setattr(owner, name, stored)
        self._undo.clear()


def traced_call(scene, fleet, workers: int) -> tuple[float, list]:
    """One evaluate call with the host steps traced; returns (start time, events)."""
    tracer = Tracer()
    tracer.wrap(evaluate_mod.Fleet, "from_any", "validate")
    tracer.wrap(evaluate_mod, "spatial_tiles", "cut")
    tracer.wrap(tiles_mod, "sorted_run", "sort run")
    tracer.wrap(tiles_mod.Tile, "order", "merge")
    tracer.wrap(evaluate_mod.Evaluator, "_launch_one_kernel", "launch")
    try:
        start = time.perf_counter()
        wt.evaluate(scene, fleet, device="cpu", workers=workers)
        tracer.events.append(("call", threading.get_ident(), start, time.perf_counter(), 0.0))
    finally:
        tracer.restore()
    return start, tracer.events


def summarise(start: float, events: list, workers: int) -> None:
    call = next(e for e in events if e[0] == "call")
    total = call[3] - start
    launches = [e for e in events if e[0] == "launch"]
    first, last = min(e[2] for e in launches), max(e[3] for e in launches)
    ms = 1e3

    def step_total(step: str) -> float:
        return sum(e[3] - e[2] for e in events if e[0] == step)

    def step_line(step: str) -> str:
        steps = [e for e in events if e[0] == step]
        wall, cpu = step_total(step), sum(e[4] for e in steps)
        return f"{step:9s} {wall * ms:7.1f} ms wall, {cpu * ms:7.1f} ms thread CPU ({len(steps)}x)"

    print(f"call {total * ms:.1f} ms; tiles launched {len(launches)}")
    print(f"  prelude (call start -> first kernel) {(first - start) * ms:.1f} ms:")
    for step in ("validate", "cut"):
        print(f"    {step_line(step)}")
    runs = [e for e in events if e[0] == "sort run"]
    cut = next(e for e in events if e[0] == "cut")
    print(
        f"    cut: sorted runs from {(min(e[2] for e in runs) - cut[2]) * ms:.1f} to "
        f"{(max(e[3] for e in runs) - cut[2]) * ms:.1f} ms; {step_line('sort run')}"
    )
    print(f"  epilogue (last kernel -> return)     {(call[3] - last) * ms:.1f} ms")
    span = last - first
    busy = step_total("launch")
    print(f"  in between {span * ms:.1f} ms: threads in launch {busy / (workers * span):.3f} of it")
    print(f"    {step_line('launch')}\n    {step_line('merge')}")
    threads = sorted({e[1] for e in launches})
    begins = np.array([min(e[2] for e in launches if e[1] == t) for t in threads]) - first
    ends = np.array([max(e[3] for e in launches if e[1] == t) for t in threads]) - first
    print(f"  threads' first kernel at [ms]: {np.round(np.sort(begins) * ms, 1).tolist()}")
    print(f"  threads' last kernel end [ms]: {np.round(np.sort(ends) * ms, 1).tolist()}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="proving_ground")
    ap.add_argument("--workers", type=int, default=16)
    ap.add_argument("--vehicles", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    scene = wt.Scene.load(a.scene)
    fleet = bench.random_fleet(scene, a.vehicles)
    bare = bench.timed(
        lambda: wt.evaluate(scene, fleet, device="cpu", workers=a.workers), "cpu", a.repeats
    )  # after a warm-up call: compile, allocate
    traced = [traced_call(scene, fleet, a.workers) for _ in range(a.repeats)]
    totals = [next(e[3] for e in ev if e[0] == "call") - s for s, ev in traced]
    median = traced[int(np.argsort(totals)[len(totals) // 2])]
    print(
        f"{a.vehicles:,} vehicles, {a.workers} workers: bare call median "
        f"{bare * 1e3:.1f} ms; traced (median call):"
    )
    summarise(*median, a.workers)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
