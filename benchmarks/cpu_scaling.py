"""CPU scaling: evaluate vehicles/s and sweep route-steps/s with 1, 2, 4, ... worker threads.

    python benchmarks/cpu_scaling.py --workers 1 2 [--vehicles 1000000] [--routes 4000]

Warp's CPU backend runs a launch on one thread (and releases the GIL); warp_terrain shards a
batch across ``workers`` threads: evaluate by spatial tiles (warp_terrain/tiles.py), sweep by
route shards taken from a queue. ``--compare`` also times, in the same run, evaluate's
multi-pass and one-kernel paths on tiles and the earlier splits (input ranges; one sweep
shard a thread). Median of repeats after a warm-up; results are
checked to be identical to the first row's (speed-ups are against it: 1 worker). ``--ceiling``
first times an arithmetic-only kernel on the same thread counts: the machine's own limit.
"""

from __future__ import annotations

import argparse
import importlib
import os
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

import warp_terrain as wt
from warp_terrain import bench

# The modules, not the functions of the same name that warp_terrain exports.
evaluate_mod = importlib.import_module("warp_terrain.evaluate")
sweep_mod = importlib.import_module("warp_terrain.sweep")


def median_time(fn, repeats: int):
    out = fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


@wp.kernel
def busy_kernel(iterations: int, out: wp.array(dtype=float)):
    """Arithmetic only (a dependent multiply-add chain): no memory traffic to share."""
    i = wp.tid()
    x = float(i) * 1.0e-6
    for _ in range(iterations):
        x = x * 0.999 + 0.5
    out[i] = x


def arithmetic_ceiling(workers: list[int], repeats: int) -> None:
    """Speed-up of a kernel that shares nothing between cores but the clock: what the machine
    itself allows W threads (all-core clocks, SMT, other tenants)."""
    n, iterations = 1 << 20, 400
    out = wp.empty(n, dtype=float, device="cpu")

    def run(w: int) -> None:
        bounds = np.linspace(0, n, w + 1).astype(int)

        def shard(k: int) -> None:
            a, b = int(bounds[k]), int(bounds[k + 1])
            wp.launch(busy_kernel, dim=b - a, inputs=[iterations], outputs=[out[a:b]], device="cpu")

        with ThreadPoolExecutor(w) as pool:
            list(pool.map(shard, range(w)))

    print("\n| workers | arithmetic-only kernel speed-up (the machine's ceiling) |\n|---|---|")
    base = None
    for w in workers:
        t, _ = median_time(lambda w=w: run(w), repeats)
        base = base or t
        print(f"| {w} | {base / t:.2f} |", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="proving_ground")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--vehicles", type=int, default=1_000_000)
    ap.add_argument("--routes", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--compare",
        action="store_true",
        help="also time the earlier splits: evaluate by input range, one sweep shard a thread",
    )
    ap.add_argument(
        "--ceiling", action="store_true", help="also time an arithmetic-only kernel's scaling"
    )
    ap.add_argument(
        "--tiles",
        type=int,
        nargs="*",
        default=[],
        help="also time evaluate with these tiles a worker (rounds of halving size)",
    )
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    if a.ceiling:
        arithmetic_ceiling(a.workers, a.repeats)
    scene = wt.Scene.load(a.scene)
    fleet = bench.random_fleet(scene, a.vehicles)
    routes = wt.Routes.random(scene, a.routes, seed=0)
    print(
        f"cpu cores: {os.cpu_count()}, scene {a.scene}, {a.vehicles:,} vehicles, "
        f"{a.routes:,} routes x {a.steps} steps\n"
    )
    # (label, evaluate tiles per worker, sweep shards per worker, evaluate multipass, time the
    # sweep); the first row is the default and the speed-ups' base.
    default = (evaluate_mod.TILES_PER_WORKER, sweep_mod.SHARDS_PER_WORKER)
    splits = [("default", *default, None, True)]
    if a.compare:
        splits.append(("tiles, multi-pass", *default, True, False))
        splits.append(("tiles, one kernel", *default, False, False))
        splits.append(("input ranges / 1 shard a thread", 0, 1, False, True))
    for tiles in a.tiles:
        splits.append((f"{tiles} tiles a worker", tiles, default[1], None, False))
    print("| split | workers | evaluate vehicles/s | speed-up | sweep route-steps/s | speed-up |")
    print("|---|---|---|---|---|---|")
    base_eval = base_sweep = None
    ref_eval = ref_sweep = None
    try:
        for row in splits:
            base_eval, base_sweep, ref_eval, ref_sweep = time_split(
                a, scene, fleet, routes, row, base_eval, base_sweep, ref_eval, ref_sweep
            )
    finally:  # the module defaults back, for whoever imports this next
        evaluate_mod.TILES_PER_WORKER, sweep_mod.SHARDS_PER_WORKER = default
    return 0


def time_split(a, scene, fleet, routes, row, base_eval, base_sweep, ref_eval, ref_sweep):
    """Print one split's rows; returns the (first row's) bases and reference results."""
    label, tiles, shards, multipass, with_sweep = row
    evaluate_mod.TILES_PER_WORKER, sweep_mod.SHARDS_PER_WORKER = tiles, shards
    for w in a.workers:
        te, r = median_time(
            lambda w=w, mp=multipass: wt.evaluate(
                scene, fleet, device="cpu", workers=w, multipass=mp
            ),
            a.repeats,
        )
        if ref_eval is None:
            ref_eval, base_eval = r, te
        assert np.array_equal(r.heights, ref_eval.heights, equal_nan=True), "evaluate differs"
        sweep_cols = "— | —"
        if with_sweep:
            ts, sw = median_time(
                lambda w=w: wt.sweep(scene, routes, steps=a.steps, dt=0.2, device="cpu", workers=w),
                a.repeats,
            )
            if ref_sweep is None:
                ref_sweep, base_sweep = sw, ts
            assert np.array_equal(sw.distance, ref_sweep.distance), "sweep differs"
            sweep_cols = f"{a.routes * a.steps / ts:.3g} | {base_sweep / ts:.2f}"
        print(
            f"| {label} | {w} | {a.vehicles / te:.3g} | {base_eval / te:.2f} | {sweep_cols} |",
            flush=True,
        )
    return base_eval, base_sweep, ref_eval, ref_sweep


if __name__ == "__main__":
    raise SystemExit(main())
