"""``cpu-scaling``: evaluate vehicles/s and sweep route-steps/s over CPU worker threads.

Warp's CPU backend runs a launch on one thread (and releases the GIL); warp_terrain shards a
batch across ``workers`` threads: evaluate by spatial tiles (warp_terrain/tiles.py), sweep by
route shards taken from a queue. For each split and thread count: vehicles/s, route-steps/s
and the speed-up over the first row (the default split, first ``workers`` value). Results are
asserted identical to the first row's. ``compare`` adds, in the same run, evaluate's
multi-pass and one-kernel paths on tiles and the earlier splits (input ranges; one sweep shard
a thread); ``tiles`` other tile counts a worker. ``ceiling`` first times an arithmetic-only
kernel on the same thread counts: the machine's own limit (all-core clocks, SMT, tenants).
"""

from __future__ import annotations

import importlib
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp


@wp.kernel
def busy_kernel(iterations: int, out: wp.array(dtype=float)):
    """Arithmetic only (a dependent multiply-add chain): no memory traffic to share."""
    i = wp.tid()
    x = float(i) * 1.0e-6
    for _ in range(iterations):
        x = x * 0.999 + 0.5
    out[i] = x


def defaults(device, quick: bool) -> dict:
    from .suite import available_threads

    cores = available_threads()
    return {
        "scene": "proving_ground",
        "workers": sorted({1, min(4, cores), cores}),
        "vehicles": 100_000 if quick else 1_000_000,
        "routes": 500 if quick else (8_000 if cores >= 8 else 4_000),  # as in RESULTS.md
        "steps": 50 if quick else 200,
        "repeats": 3,
        "ceiling": True,
        "compare": False,
        "tiles": [],
    }


def arithmetic_ceiling(ctx) -> None:
    """Speed-up of a kernel that shares nothing between cores but the clock."""
    from warp_terrain import bench

    n, iterations = 1 << 20, 400
    out = wp.empty(n, dtype=float, device="cpu")

    def run(w: int) -> None:
        bounds = np.linspace(0, n, w + 1).astype(int)

        def shard(k: int) -> None:
            a, b = int(bounds[k]), int(bounds[k + 1])
            wp.launch(busy_kernel, dim=b - a, inputs=[iterations], outputs=[out[a:b]], device="cpu")

        with ThreadPoolExecutor(w) as pool:
            list(pool.map(shard, range(w)))

    base = None
    for w in ctx.workers():
        t = bench.timed(lambda w=w: run(w), "cpu", ctx.params["repeats"])
        base = base or t
        ctx.record("arithmetic-only kernel speed-up (the machine's ceiling)", base / t, "x",
                   workers=w)  # fmt: skip


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    # The modules, not the functions of the same name that warp_terrain exports.
    evaluate_mod = importlib.import_module("warp_terrain.evaluator")
    sweep_mod = importlib.import_module("warp_terrain.sweep.local")
    p = ctx.params
    if p["ceiling"]:
        arithmetic_ceiling(ctx)
    scene = wt.Scene.load(p["scene"])
    fleet = bench.random_fleet(scene, p["vehicles"])
    routes = wt.Routes.random(scene, p["routes"], seed=0)
    # (label, evaluate tiles a worker, sweep shards a worker, evaluate multipass, time the
    # sweep); the first row is the default and the speed-ups' base.
    default = (evaluate_mod.TILES_PER_WORKER, sweep_mod.SHARDS_PER_WORKER)
    splits = [("default", *default, None, True)]
    if p["compare"]:
        splits.append(("tiles, multi-pass", *default, True, False))
        splits.append(("tiles, one kernel", *default, False, False))
        splits.append(("input ranges / 1 shard a thread", 0, 1, False, True))
    for tiles in p["tiles"]:
        splits.append((f"{tiles} tiles a worker", int(tiles), default[1], None, False))
    base: dict[str, float] = {}
    ref: dict[str, object] = {}
    last: dict[str, object] = {}  # the latest result of each timed call
    try:
        for label, tiles, shards, multipass, with_sweep in splits:
            evaluate_mod.TILES_PER_WORKER, sweep_mod.SHARDS_PER_WORKER = tiles, shards
            for w in ctx.workers():

                def call(w=w, mp=multipass):
                    last["r"] = wt.evaluate(scene, fleet, device="cpu", workers=w, multipass=mp)

                t = bench.timed(call, "cpu", p["repeats"])
                ref.setdefault("evaluate", last["r"])
                base.setdefault("evaluate", t)
                assert np.array_equal(last["r"].heights, ref["evaluate"].heights, equal_nan=True), (
                    f"evaluate differs: split {label!r}, workers={w}"
                )
                ctx.record("evaluate", p["vehicles"] / t, "vehicles/s", split=label, workers=w)
                ctx.record("evaluate speed-up", base["evaluate"] / t, "x", split=label, workers=w)
                if not with_sweep:
                    continue

                def call_sweep(w=w):
                    last["s"] = wt.sweep(
                        scene, routes, steps=p["steps"], dt=0.2, device="cpu", workers=w
                    )

                t = bench.timed(call_sweep, "cpu", p["repeats"])
                ref.setdefault("sweep", last["s"])
                base.setdefault("sweep", t)
                assert np.array_equal(last["s"].distance, ref["sweep"].distance), (
                    f"sweep differs: split {label!r}, workers={w}"
                )
                rate = p["routes"] * p["steps"] / t
                ctx.record("sweep", rate, "route-steps/s", split=label, workers=w)
                ctx.record("sweep speed-up", base["sweep"] / t, "x", split=label, workers=w)
    finally:  # the module defaults back, for whoever imports them next
        evaluate_mod.TILES_PER_WORKER, sweep_mod.SHARDS_PER_WORKER = default
