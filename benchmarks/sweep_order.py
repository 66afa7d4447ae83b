"""``sweep-order``: ``sweep(sort=False)`` against ``sweep(sort=True)``: routes stepped in input
order, or in the Morton order of their centres re-sorted before each chunk of steps
(``ordering.routes_sort_pays``; by default on CUDA only).

``routes`` random routes (``Routes.random``, seed 0) of ``steps`` steps of 0.2 s on ``scene``
bare and among ``objects-rates``' city (``buildings`` + ``trees``), on ``workers`` threads;
``rounds`` interleaved rounds (off, then on, each ``bench.timed``: a warm-up and the median of
``repeats``), so drift hits both. Records each rate (median of the rounds) and the median of
the rounds' on / off ratios, per scene.
"""

from __future__ import annotations

import statistics


def defaults(device, quick: bool) -> dict:
    routes, steps = ((100_000, 100) if quick else (1_000_000, 200)) if device.is_cuda else (
        (2_000, 100) if quick else (4_000, 200))  # fmt: skip
    return {
        "scene": "proving_ground",
        "buildings": 10_000,
        "trees": 100_000,
        "routes": routes,
        "steps": steps,
        "workers": ["all"],
        "rounds": 3,
        "repeats": 3,
    }


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    from .objects_rates import scattered

    p = ctx.params
    bare = wt.Scene.load(p["scene"])
    scenes = {"no objects": bare, "objects": bare.with_objects(
        scattered(bare, p["buildings"], p["trees"]))}  # fmt: skip
    routes = wt.Routes.random(bare, p["routes"], seed=0)
    n = p["routes"] * p["steps"]
    sizes = {"buildings": p["buildings"], "trees": p["trees"]}
    for w in ctx.workers():
        for name, sc in scenes.items():
            rates = {False: [], True: []}
            for _ in range(p["rounds"]):
                for sort in (False, True):
                    seconds = bench.timed(
                        lambda sc=sc, sort=sort, w=w: wt.sweep(
                            sc, routes, steps=p["steps"], dt=0.2, seed=0, device=ctx.device.alias,
                            workers=w, sort=sort,
                        ),
                        ctx.device,
                        p["repeats"],
                    )  # fmt: skip
                    rates[sort].append(n / seconds)
            for sort, r in rates.items():
                ctx.record(f"sweep(sort={sort}), {name}", statistics.median(r), "route-steps/s",
                           workers=w, **sizes)  # fmt: skip
            ratios = [a / b for a, b in zip(rates[True], rates[False], strict=True)]
            ctx.record(f"sweep() in Morton order / input order, {name}", statistics.median(ratios),
                       "ratio", workers=w, **sizes,
                       rounds_ratios=[round(r, 3) for r in ratios])  # fmt: skip
