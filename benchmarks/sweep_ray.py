"""``sweep-ray``: the Ray engine by chunk count, against the local engine, and Ray's overhead.

``routes`` random routes x ``steps`` steps on ``scene`` (CPU), timed as ``sweep`` times
(``bench.timed``: warm-up, which also starts the Ray workers, then the median): the local
engine on all threads (the reference; every Ray result is asserted equal to it), then
``engine="ray"`` with the routes cut into each of ``chunks`` chunk counts. Records
route-steps/s per row, and the overhead a chunk adds: the slope of wall time over chunk count
(least squares) with the cluster's slots working in parallel, and that times the slots (the
driver + worker time one chunk costs). ``address`` names an existing cluster (empty: a local
instance with one slot a core). Needs ``pip install "warp-terrain[ray]"``; skipped without.
"""

from __future__ import annotations

import numpy as np

from .suite import Skip


def defaults(device, quick: bool) -> dict:
    return {
        "scene": "ridge_and_crater",
        "routes": 200 if quick else 2000,
        "steps": 20 if quick else 100,
        "chunks": [1, 2, 8] if quick else [1, 2, 8, 32, 128, 512],
        "address": "",
        "repeats": 3,
    }


def run(ctx) -> None:
    try:
        import ray
    except ImportError as e:
        raise Skip('ray not installed: pip install "warp-terrain[ray]"') from e
    import warp_terrain as wt
    from warp_terrain import bench
    from warp_terrain.sweep import RESULT_COLUMNS

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    routes = wt.Routes.random(scene, p["routes"], seed=0)
    kw = dict(steps=p["steps"], dt=0.2, seed=0, device="cpu")
    total = p["routes"] * p["steps"]
    last = {}

    def local():
        last["r"] = wt.sweep(scene, routes, workers=ctx.cores, **kw)

    t = bench.timed(local, "cpu", p["repeats"])
    reference = last["r"]
    ctx.record("sweep(), local engine", total / t, "route-steps/s", workers=ctx.cores, chunks=0)
    if p["address"]:
        ray.init(address=p["address"], log_to_driver=False)
    else:
        ray.init(address="local", num_cpus=ctx.cores, include_dashboard=False, log_to_driver=False)
    try:
        slots = int(ray.cluster_resources().get("CPU", 1))
        xs, ys = [], []
        for chunks in p["chunks"]:
            chunk_routes = -(-p["routes"] // int(chunks))

            def on_ray(c=chunk_routes):
                last["r"] = wt.sweep(scene, routes, engine="ray", chunk_routes=c, **kw)

            t = bench.timed(on_ray, "cpu", p["repeats"])
            got = last["r"]
            for k in RESULT_COLUMNS:
                assert getattr(got, k).tobytes() == getattr(reference, k).tobytes(), (
                    f"Ray result differs from the local one in {k} ({chunks} chunks)"
                )
            n = got.extra["chunks"]
            xs.append(n)
            ys.append(t)
            ctx.record("sweep(), Ray engine", total / t, "route-steps/s", chunks=n, slots=slots)
    finally:
        ray.shutdown()
    if len(xs) >= 2:
        slope = float(np.polyfit(xs, ys, 1)[0])
        ctx.record("Ray overhead a chunk, wall", slope * 1e3, "ms", slots=slots)
        ctx.record("Ray overhead a chunk, slot time", slope * slots * 1e3, "ms", slots=slots)
