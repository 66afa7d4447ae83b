"""``objects``: SPEC §12 objects at city scale (#24): check, pack and the collision test.

A synthetic city over a ``side`` x ``side`` m square (seed 0): ``buildings`` simple polygons
of 4-8 vertices, 4-12 m across (about half of them concave: some vertices pulled in), and
``trees`` discs of 0.1-0.8 m stems. Records [s]: the vectorised checks
(``ObjectsHost.from_arrays``), the pack (convex pieces, discs, the grid; ``pack_host``) and the
copy to the device (``to_device``), each timed once (the issue's target: a million objects in
< 10 s on the CPU); then ``first_collision`` over ``vehicles`` random tanks (7 x 3.5 m, any
heading) through ``collisions_kernel`` [vehicles/s, one kernel launch], median of ``repeats``
after a warm-up, on that city and on one of the issue's proving-ground density
(``query_buildings`` and ``query_trees`` over the same square), with the fraction colliding.
"""

from __future__ import annotations

import time

import numpy as np


def defaults(device, quick: bool) -> dict:
    size = (90_000, 10_000) if quick else (900_000, 100_000)
    return {"trees": size[0], "buildings": size[1], "side": 1600.0, "vehicles": 1_000_000,
            "query_trees": 100_000, "query_buildings": 10_000, "repeats": 3}  # fmt: skip


def city(buildings: int, trees: int, side: float, seed: int = 0) -> tuple:
    """``ObjectsHost.from_arrays`` arguments of the synthetic city (see the module doc)."""
    rng = np.random.default_rng(seed)
    n = rng.integers(4, 9, buildings)
    ang = 2 * np.pi * (np.arange(8) + rng.uniform(0, 0.8, (buildings, 8))) / n[:, None]
    rad = rng.uniform(2, 6, (buildings, 8)) * np.where(rng.random((buildings, 8)) < 0.15, 0.4, 1)
    c = rng.uniform(0, side, (buildings, 2))
    xz = (c[:, None] + rad[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1))[
        np.arange(8) < n[:, None]
    ]
    start = np.concatenate([[0], np.cumsum(n)])
    heights = rng.uniform(3, 30, buildings)
    return start, xz, heights, rng.uniform(0, side, (trees, 2)), rng.uniform(0.1, 0.8, trees)


def run(ctx) -> None:
    import warp as wp

    from warp_terrain.objects.pack import pack_host
    from warp_terrain.objects.records import ObjectsHost

    p = ctx.params
    sizes = {"trees": p["trees"], "buildings": p["buildings"], "side": p["side"]}
    args = city(p["buildings"], p["trees"], p["side"])
    t0 = time.perf_counter()
    host = ObjectsHost.from_arrays(*args)
    t1 = time.perf_counter()
    packed = pack_host(host)
    t2 = time.perf_counter()
    objects = packed.to_device(ctx.device)
    wp.synchronize_device(ctx.device)
    t3 = time.perf_counter()
    shapes = len(packed.piece_object) + len(packed.disc_object)
    ctx.record("ObjectsHost.from_arrays (checks)", t1 - t0, "s", **sizes)
    ctx.record("pack (pieces + grid)", t2 - t1, "s", **sizes, shapes=shapes,
               grid_items=len(packed.grid[1]), cell_m=round(packed.grid[4], 2))  # fmt: skip
    ctx.record("to_device", t3 - t2, "s", **sizes)
    ctx.record("check + pack + to_device", t3 - t0, "s", **sizes)

    rate(ctx, objects, **sizes)
    small = city(p["query_buildings"], p["query_trees"], p["side"])
    objects = pack_host(ObjectsHost.from_arrays(*small)).to_device(ctx.device)
    rate(ctx, objects, trees=p["query_trees"],
         buildings=p["query_buildings"], side=p["side"])  # fmt: skip


def rate(ctx, objects, **sizes) -> None:
    """Record ``first_collision``'s rate over ``vehicles`` random tanks among ``objects``."""
    import warp as wp
    from warp_terrain.kernels.collisions import collisions_kernel

    from warp_terrain import bench

    p = ctx.params
    v = p["vehicles"]
    rng = np.random.default_rng(1)

    def arr(a):
        return wp.array(np.asarray(a, np.float32), dtype=float, device=ctx.device)

    cx, cz = arr(rng.uniform(0, p["side"], v)), arr(rng.uniform(0, p["side"], v))
    heading = arr(rng.uniform(-180, 180, v))
    length, width, override = arr(np.full(v, 7.0)), arr(np.full(v, 3.5)), arr(np.zeros(v))
    out = wp.zeros(v, dtype=int, device=ctx.device)
    inputs = [objects, cx, cz, heading, length, width, override, 0.05, 1, out]
    seconds = bench.timed(
        lambda: wp.launch(collisions_kernel, v, inputs=inputs, device=ctx.device),
        ctx.device,
        p["repeats"],
    )
    hit = float(np.mean(out.numpy() >= 0))
    ctx.record(
        "first_collision", v / seconds, "vehicles/s", **sizes, vehicles=v, colliding=round(hit, 3)
    )
