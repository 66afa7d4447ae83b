"""``cpu-timeline``: where a multi-threaded CPU ``evaluate`` spends its wall time.

Wraps the host steps of :func:`warp_terrain.evaluate` (fleet validation, the spatial cut and
its sorted runs, each tile's order merge and kernel launch, ``Evaluator._launch_one_kernel``)
with timers that note the thread (``sort=True``: the tiled path, which a heightfield scene
takes only when asked), and reports for the median of ``repeats`` traced calls [ms]:
the serial prelude before the first kernel, the epilogue after the last, each step's summed
wall and thread CPU time (wall well above CPU is waiting: for the GIL, or for a core), how
busy the threads were in between, and when the threads' first kernels started and last ones
ended. The wrappers cost a few microseconds a tile, so the call is also timed bare
(``bench.timed``). The wrappers are private names: they follow the evaluator's layout.
"""

from __future__ import annotations

import importlib
import inspect
import threading
import time

import numpy as np

import warp_terrain as wt
from warp_terrain import bench

evaluator_mod = importlib.import_module("warp_terrain.evaluator")
schedules_mod = importlib.import_module("warp_terrain.schedules")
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
    tracer.wrap(evaluator_mod.Fleet, "from_any", "validate")
    tracer.wrap(evaluator_mod, "spatial_tiles", "cut")
    tracer.wrap(tiles_mod, "sorted_run", "sort run")
    tracer.wrap(tiles_mod.Tile, "order", "merge")
    tracer.wrap(schedules_mod.OneKernel, "launch", "launch")
    try:
        start = time.perf_counter()
        wt.evaluate(scene, fleet, device="cpu", workers=workers, sort=True)
        tracer.events.append(("call", threading.get_ident(), start, time.perf_counter(), 0.0))
    finally:
        tracer.restore()
    return start, tracer.events


def summarise(ctx, start: float, events: list) -> None:
    ms = 1e3
    call = next(e for e in events if e[0] == "call")
    launches = [e for e in events if e[0] == "launch"]
    first, last = min(e[2] for e in launches), max(e[3] for e in launches)

    def steps(step: str) -> list:
        return [e for e in events if e[0] == step]

    def wall(step: str) -> float:
        return sum(e[3] - e[2] for e in steps(step))

    ctx.record("traced call", (call[3] - start) * ms, "ms")
    ctx.record("tiles launched", len(launches), "tiles")
    ctx.record("prelude: call start to first kernel", (first - start) * ms, "ms")
    for step in ("validate", "cut", "sort run", "merge", "launch"):
        ctx.record(f"{step}: wall, summed over threads", wall(step) * ms, "ms")
        ctx.record(f"{step}: thread CPU", sum(e[4] for e in steps(step)) * ms, "ms")
        ctx.record(f"{step}: calls", len(steps(step)), "calls")
    runs, cut = steps("sort run"), steps("cut")[0]
    ctx.record("cut: first sorted run starts after", (min(e[2] for e in runs) - cut[2]) * ms, "ms")
    ctx.record("cut: last sorted run ends after", (max(e[3] for e in runs) - cut[2]) * ms, "ms")
    ctx.record("epilogue: last kernel end to return", (call[3] - last) * ms, "ms")
    span = last - first
    ctx.record("first kernel to last kernel end", span * ms, "ms")
    workers = ctx.params["workers"]
    ctx.record("threads in launch, of that span", wall("launch") / (workers * span), "fraction")
    threads = sorted({e[1] for e in launches})
    begins = np.array([min(e[2] for e in launches if e[1] == t) for t in threads]) - first
    ends = np.array([max(e[3] for e in launches if e[1] == t) for t in threads]) - first
    for label, values in (("first kernel start", begins), ("last kernel end", ends)):
        ctx.record(f"threads' {label}, earliest", values.min() * ms, "ms")
        ctx.record(f"threads' {label}, latest", values.max() * ms, "ms")


def defaults(device, quick: bool) -> dict:
    from .suite import available_threads

    return {
        "scene": "proving_ground",
        "workers": available_threads(),
        "vehicles": 100_000 if quick else 1_000_000,
        "repeats": 3,
    }


def run(ctx) -> None:
    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    fleet = bench.random_fleet(scene, p["vehicles"])
    bare = bench.timed(
        lambda: wt.evaluate(scene, fleet, device="cpu", workers=p["workers"], sort=True),
        "cpu",
        p["repeats"],
    )  # after a warm-up call: compile, allocate
    ctx.record("bare call (median)", bare * 1e3, "ms")
    traced = [traced_call(scene, fleet, p["workers"]) for _ in range(p["repeats"])]
    totals = [next(e[3] for e in ev if e[0] == "call") - s for s, ev in traced]
    summarise(ctx, *traced[int(np.argsort(totals)[len(totals) // 2])])
