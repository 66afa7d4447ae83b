"""``scale``: a DEM-sized heightfield scene (#16): build, 10 M vehicles, a sweep, memory.

A ``grid`` x ``grid`` heightmap at 1 m cells (rolling ground from a few sines, 16385 x 16385 =
268 M vertices by default: too large for a mesh, so the scene is mesh-less and every ray is a
heightfield lookup) with ridges and craters scattered over it. Records the scene build [s],
the first ray call (device tables built) [s], ``evaluate()`` of ``vehicles`` random vehicles
from host arrays [vehicles/s], ``sweep()`` of ``routes`` x ``steps`` [route-steps/s], the
process's peak resident memory [GiB] and, on CUDA, the device memory in use [GiB]. One run of
each (``repeats`` = 1: the point is that it fits).
"""

from __future__ import annotations

import resource
import time


def defaults(device, quick: bool) -> dict:
    if quick:
        return {"grid": 2049, "vehicles": 200_000, "routes": 2_000, "steps": 50, "features": 50}
    return {"grid": 16385, "vehicles": 10_000_000, "routes": 100_000, "steps": 100,
            "features": 2_000}  # fmt: skip


def run(ctx) -> None:
    import numpy as np
    import warp as wp

    import warp_terrain as wt
    from warp_terrain import bench

    p, dev = ctx.params, ctx.device
    n = p["grid"]
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    x = np.arange(n, dtype=np.float64)
    heights = (3.0 * np.sin(x / 211.0)[None, :] * np.cos(x / 157.0)[:, None]
               + 0.8 * np.sin(x / 37.0)[None, :] + 0.6 * np.cos(x / 29.0)[:, None])  # fmt: skip
    half = (n - 1) / 2
    features = []
    for k, (cx, cz) in enumerate(rng.uniform(-half + 50, half - 50, (p["features"], 2))):
        if k % 3 == 0:
            features.append(wt.Ridge(float(cx), float(cz), float(rng.uniform(0, 180)), 12.0, 3.0,
                                     1.5, 3.0, 3.0))  # fmt: skip
        else:
            features.append(wt.Crater(float(cx), float(cz), float(rng.uniform(2.0, 5.0)),
                                      float(rng.uniform(0.5, 1.5))))  # fmt: skip
    scene = wt.Scene.from_heightmap(heights, 1.0, origin=(-half, -half), features=features,
                                    name=f"dem{n}")  # fmt: skip
    del heights
    ctx.record("scene build", time.perf_counter() - start, "s", mesh=scene.has_mesh)
    start = time.perf_counter()
    wt.ray_heights(scene, np.zeros((1, 2)), device=dev.alias)
    ctx.record("device tables (first ray call)", time.perf_counter() - start, "s")
    fleet = bench.random_fleet(scene, p["vehicles"])
    # warm-ups: kernel loads (compiles), evaluators, allocations stay out of the one timed call
    wt.evaluate(scene, bench.random_fleet(scene, 1000, seed=1), device=dev.alias)
    wt.sweep(scene, wt.Routes.random(scene, 8, seed=1), steps=2, dt=0.2, seed=0, device=dev.alias)
    start = time.perf_counter()
    r = wt.evaluate(scene, fleet, device=dev.alias)
    wp.synchronize_device(dev)
    seconds = time.perf_counter() - start
    ctx.record("evaluate(), host arrays, one call", p["vehicles"] / seconds, "vehicles/s")
    ctx.record("vehicles OK", int((r.status == wt.Status.OK).sum()), "vehicles")
    del r, fleet
    routes = wt.Routes.random(scene, p["routes"], seed=0)
    start = time.perf_counter()
    wt.sweep(scene, routes, steps=p["steps"], dt=0.2, seed=0, device=dev.alias)
    seconds = time.perf_counter() - start
    ctx.record("sweep(), local engine", p["routes"] * p["steps"] / seconds, "route-steps/s")
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    ctx.record("peak resident memory of the process", peak_kib / 2**20, "GiB")
    if dev.is_cuda:
        import torch  # the device machines have it; Warp's allocator reports no peak itself

        free, total = torch.cuda.mem_get_info()
        ctx.record("CUDA memory in use (via torch)", (total - free) / 2**30, "GiB")
