"""``map``: :func:`warp_terrain.mobility_map` (#17), cell-headings evaluated per second.

A square region of ``side`` metres at the centre of the scene (``side=0``: the whole scene),
a lattice of ``cell`` metres, ``headings`` headings a cell, one 6.9 x 3.4 m tank (clearance
0.45 m, pitch limit 30 deg). Metrics, the median of ``repeats`` calls after a warm-up call:

* ``mobility_map(), whole call`` [cell-headings/s]: as a user calls it (checks, the lattice
  fleet, the tables, the layers, the copy of the layers to the host).
* ``device work`` [cell-headings/s]: the map's own ``seconds["evaluate"]`` (lattice fleet +
  tables + layers, synchronised: an upper bound of the kernel time).
* on CUDA, ``GPU kernel time of one map`` [ms] summed over the kernels (``wp.timing``), per
  kernel name and in all;
* ``2 km x 2 km x 16 headings at 1 m at the device-work rate`` [s]: 64 M evaluations at that
  rate (the issue's target: < 0.1 s of kernel time on an H100);
* ``reach() from the centre`` [s]: the reachability relaxation over the map.

Public API only (``wt.mobility_map``, ``wt.Vehicle``), so ``--baseline`` can time it.
"""

from __future__ import annotations

import statistics
import time

#: The issue's target map: 2 km x 2 km at 1 m x 16 headings.
TARGET_EVALUATIONS = 2000 * 2000 * 16


def defaults(device, quick: bool) -> dict:
    if device.is_cuda:
        side = 400.0 if quick else 0.0
    else:
        side = 40.0 if quick else 120.0
    return {
        "scene": "proving_ground",
        "side": side,
        "cell": 1.0,
        "headings": 16,
        "workers": ["all"],
        "repeats": 3 if quick else 5,
    }


def run(ctx) -> None:
    import warp as wp

    import warp_terrain as wt
    from warp_terrain import bench

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    (x0, z0), (x1, z1) = scene.bounds
    region = None
    if p["side"] > 0:
        cx, cz, h = (x0 + x1) / 2, (z0 + z1) / 2, min(p["side"], x1 - x0, z1 - z0) / 2
        region = (cx - h, cz - h, cx + h, cz + h)
    tank = wt.Vehicle(6.9, 3.4, 0.45, max_pitch_deg=30.0)
    dev = ctx.device
    for w in ctx.workers():

        def one(w=w):
            return wt.mobility_map(scene, tank, cell=p["cell"], headings=p["headings"],
                                   region=region, device=dev.alias, workers=w)  # fmt: skip

        maps = []  # every call's map: the first is bench.timed's warm-up (loads, BVH build)
        wall = bench.timed(lambda maps=maps: maps.append(one()), dev, p["repeats"])
        m = maps[-1]
        dev_s = statistics.median(x.seconds["evaluate"] for x in maps[1:])
        n = m.grid.cells * m.grid.headings
        extra = dict(workers=w, cells=m.grid.cells, evaluations=n)
        ctx.record("mobility_map(), whole call", n / wall, "cell-headings/s", **extra)
        ctx.record("device work (fleet + tables + layers)", n / dev_s, "cell-headings/s", **extra)
        ctx.record("2 km x 2 km x 16 headings at 1 m at the device-work rate",
                   TARGET_EVALUATIONS * dev_s / n, "s", **extra)  # fmt: skip
        shares = m.class_shares()
        ctx.record("share of the cells GO", shares["GO"], "fraction", **extra)
    if dev.is_cuda:
        maps = []
        kernels = bench.gpu_times(lambda: maps.append(one()), wp.TIMING_KERNEL)
        m = maps[-1]
        for name, ms in sorted(kernels.items(), key=lambda kv: -kv[1]):
            ctx.record(f"GPU kernel time of one map: {name}", ms, "ms")
        total = sum(kernels.values())
        ctx.record("GPU kernel time of one map, all kernels", total, "ms")
        ctx.record("2 km x 2 km x 16 headings at 1 m at the kernel-time rate",
                   TARGET_EVALUATIONS * total / 1e3 / n, "s")  # fmt: skip
    (mx0, mz0), (mx1, mz1) = m.grid.bounds
    t0 = time.perf_counter()
    m.reach(((mx0 + mx1) / 2, (mz0 + mz1) / 2), 0.0, device=dev.alias)
    ctx.record("reach() from the centre", time.perf_counter() - t0, "s",
               reachable=float(m.reachable.mean()))  # fmt: skip
