"""Route-sweep throughput: local engine with 1/2/all CPU threads, and the Ray engine by chunks.

    python benchmarks/bench_sweep.py                      # ridge_and_crater, 2000 routes x 100
    python benchmarks/bench_sweep.py --scene proving_ground --routes 4000 --chunks 1,4,16,64
    python benchmarks/bench_sweep.py --address auto       # Ray: an existing cluster

Prints a markdown table of route-steps/s (best of ``--repeats`` after a warm-up run) and the
Ray overhead per chunk: the slope of wall time over chunk count (least squares), i.e. the wall
time each extra chunk adds with the cluster's slots working in parallel, and that times the
slots (the driver + worker time a chunk costs). Needs ``pip install "warp-terrain[ray]"`` for
the Ray rows (skipped without Ray, or with ``--chunks ''``).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import warp as wp

import warp_terrain as wt
from warp_terrain.sweep import RESULT_COLUMNS


def timed(fn, repeats: int) -> tuple[float, wt.SweepResult]:
    fn()  # warm-up: kernel load, BVH build, Ray worker start
    best, res = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        res = fn()
        best = min(best, time.perf_counter() - t)
    return best, res


def same(a: wt.SweepResult, b: wt.SweepResult) -> bool:
    return all(getattr(a, k).tobytes() == getattr(b, k).tobytes() for k in RESULT_COLUMNS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="ridge_and_crater")
    ap.add_argument("--routes", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--chunks", default="1,2,8,32,128,512", help="Ray chunk counts ('' = none)")
    ap.add_argument("--address", default=None, help="Ray cluster (default: a local instance)")
    ap.add_argument("--json", default=None, help="also write the rows here")
    args = ap.parse_args()

    wp.config.log_level = wp.LOG_WARNING
    scene = wt.Scene.load(args.scene)
    routes = wt.Routes.random(scene, args.routes, seed=0)
    kw = dict(steps=args.steps, dt=0.2, seed=0, device="cpu")
    total = args.routes * args.steps
    cores = os.cpu_count() or 1
    rows = []

    base = None
    for workers in sorted({1, 2, cores}):
        s, res = timed(lambda w=workers: wt.sweep(scene, routes, workers=w, **kw), args.repeats)
        base = base or res
        rows.append(
            dict(
                engine="local", workers=workers, chunks="-", seconds=s, route_steps_per_s=total / s
            )
        )

    chunk_counts = [int(c) for c in args.chunks.split(",") if c.strip()]
    slope = None
    if chunk_counts:
        try:
            import ray
        except ImportError:
            print('no Ray rows: pip install "warp-terrain[ray]"')
            chunk_counts = []
        else:
            if args.address is None:
                ray.init(
                    address="local", num_cpus=cores, include_dashboard=False, log_to_driver=False
                )
            else:
                ray.init(address=args.address, log_to_driver=False)
            slots = int(ray.cluster_resources().get("CPU", 1))
    xs, ys = [], []
    for chunks in chunk_counts:
        chunk_routes = -(-args.routes // chunks)

        def run(c=chunk_routes):
            return wt.sweep(scene, routes, engine="ray", chunk_routes=c, **kw)

        s, res = timed(run, args.repeats)
        assert same(base, res), "Ray result differs from the local one"
        n = res.extra["chunks"]
        xs.append(n)
        ys.append(s)
        rows.append(dict(engine="ray", workers=1, chunks=n, seconds=s, route_steps_per_s=total / s))
    if len(xs) >= 2:
        slope = float(np.polyfit(xs, ys, 1)[0])

    keys = list(rows[0])
    print(f"\nscene {args.scene}, {args.routes} routes x {args.steps} steps, {cores} CPU cores\n")
    print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
    for r in rows:
        print(
            "| "
            + " | ".join(f"{v:,.4g}" if isinstance(v, float) else str(v) for v in r.values())
            + " |"
        )
    if slope is not None:
        print(
            f"\nRay overhead per chunk: {slope * 1e3:.2f} ms wall with {slots} slots "
            f"(~{slope * slots * 1e3:.2f} ms of slot time a chunk)"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "ray_overhead_s_per_chunk_wall": slope}, f, indent=1)


if __name__ == "__main__":
    main()
