"""``objects-rates``: ``evaluate`` and ``sweep`` among objects against the same scene without
(#24, SPEC §12; the issue's target: >= 0.75 of the no-object rates).

``proving_ground`` (1.6 x 1.6 km) with ``buildings`` 4-8-vertex polygons (about half concave)
and ``trees`` discs scattered over it (seed 0, ``benchmarks/objects.py``'s city, kept 10 m
inside the bounds), then: ``evaluate`` of ``vehicles`` random tanks (``bench.random_fleet``)
and a ``sweep`` of ``routes`` x ``steps`` (``Routes.random``, seed 0), each with and without
the objects, on ``workers`` threads. The two scenes share the kernels (objects are one pointer
of the kernels' ``Terrain``): the device tables (and the objects' pack) are built and the
kernels loaded by a first call of each, recorded apart (``build``); the rates are then
measured in ``rounds`` interleaved rounds (bare, then objects; ``bench.timed``: a warm-up and
the median of ``repeats`` each), and the ratio is the median of the rounds' ratios, so a
shared machine's drift hits both alike. Also recorded: the share of tanks colliding.
"""

from __future__ import annotations

import statistics
import time


def defaults(device, quick: bool) -> dict:
    routes, steps = (4_000, 200) if not device.is_cuda else (1_000_000, 200)
    return {
        "scene": "proving_ground",
        "buildings": 10_000,
        "trees": 100_000,
        "vehicles": 200_000 if quick else 1_000_000,
        "routes": routes // 2 if quick else routes,
        "steps": steps,
        "workers": ["all"],
        "rounds": 3,
        "repeats": 3,
    }


def scattered(scene, buildings: int, trees: int, margin: float = 10.0):
    """The objects: ``benchmarks/objects.py``'s city over ``scene``'s bounds less ``margin``."""
    import numpy as np

    from warp_terrain.objects import ObjectsHost

    from .objects import city

    (x0, z0), (x1, z1) = scene.bounds
    side = min(x1 - x0, z1 - z0) - 2 * margin
    start, xz, heights, tree_xz, stems = city(buildings, trees, side - 12.0)
    at = np.array([x0 + margin + 6.0, z0 + margin + 6.0])  # buildings reach 6 m from centre
    return ObjectsHost.from_arrays(start, xz + at, heights, tree_xz + at, stems)


def run(ctx) -> None:
    import numpy as np

    import warp_terrain as wt
    from warp_terrain import bench

    p = ctx.params
    bare = wt.Scene.load(p["scene"])
    t0 = time.perf_counter()
    host = scattered(bare, p["buildings"], p["trees"])
    city = bare.with_objects(host)
    sizes = {"buildings": p["buildings"], "trees": p["trees"]}
    ctx.record("objects: checks", time.perf_counter() - t0, "s", **sizes)
    fleet = bench.random_fleet(bare, p["vehicles"])
    routes = wt.Routes.random(bare, p["routes"], seed=0)
    dev = ctx.device.alias
    for w in ctx.workers():
        for name, sc in (("no objects", bare), ("objects", city)):
            t = time.perf_counter()
            result = wt.evaluate(sc, fleet, device=dev, workers=w)  # tables, pack, kernels
            ctx.record(f"build + first evaluate(), {name}", time.perf_counter() - t, "s",
                       workers=w, **sizes)  # fmt: skip
            if sc is city:
                hit = float(np.mean(result.status == wt.Status.COLLISION))
                ctx.record("tanks colliding", hit, "share", workers=w, **sizes)

        def evaluate(sc, w=w):
            wt.evaluate(sc, fleet, device=dev, workers=w)

        def sweep(sc, w=w):
            wt.sweep(sc, routes, steps=p["steps"], dt=0.2, seed=0, device=dev, workers=w)

        for what, fn, n, unit in (
            ("evaluate()", evaluate, p["vehicles"], "vehicles/s"),
            ("sweep()", sweep, p["routes"] * p["steps"], "route-steps/s"),
        ):
            rates = {"no objects": [], "objects": []}
            for _ in range(p["rounds"]):
                for name, sc in (("no objects", bare), ("objects", city)):
                    rates[name].append(n / bench.timed(lambda sc=sc, fn=fn: fn(sc), ctx.device,
                                                       p["repeats"]))  # fmt: skip
            for name, r in rates.items():
                ctx.record(f"{what}, {name}", statistics.median(r), unit, workers=w, **sizes)
            ratios = [a / b for a, b in zip(rates["objects"], rates["no objects"], strict=True)]
            ctx.record(f"{what} rate among objects / without", statistics.median(ratios), "ratio",
                       workers=w, **sizes, target=0.75,
                       rounds_ratios=[round(r, 3) for r in ratios])  # fmt: skip
