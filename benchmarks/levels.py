"""``levels``: SPEC §13 levels on ``proving_ground`` (#25): the rate with ``y_ref`` and
``hull_height`` on against the same fleet with them off.

Random vehicles (``bench.random_fleet``) uniform over the scene, evaluated three ways, per
ray backend (``-p backend=auto,mesh``; ``auto`` is the scene's heightfield): ``off`` (no
``y_ref``: today's path, every ray from the top), ``y_ref`` (each vehicle's level is the
ground under its centre, a sweep's case) and ``y_ref + hull`` (also ``hull_height`` = 2.5 m:
the headroom test's up-casts at every corner and sample). Metric: vehicles/s of the median
call after a warm-up, and each on-rate as a fraction of the ``off`` rate in the same run
(the issue's target: >= 0.7).
"""

from __future__ import annotations


def defaults(device, quick: bool) -> dict:
    return {
        "scene": "proving_ground",
        "vehicles": 200_000 if quick else 1_000_000,
        "workers": ["all"],
        "backend": ["auto", "mesh"],
        "repeats": 5,
    }


def run(ctx) -> None:
    import numpy as np

    import warp_terrain as wt
    from warp_terrain import bench

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    fleet = bench.random_fleet(scene, p["vehicles"])
    centre = np.stack([fleet["cx"], fleet["cz"]], 1)
    level = wt.ray_heights(scene, centre, device=ctx.device.alias)  # world heights
    ways = {
        "off": {},
        "y_ref": {"y_ref": level},
        "y_ref + hull": {"y_ref": level, "hull_height": np.float32(2.5)},
    }
    for backend, sc in ctx.scenes(scene):
        for w in ctx.workers():
            rates = {}
            for way, extra in ways.items():
                f = {**fleet, **extra}

                def call(f=f, sc=sc, w=w):
                    wt.evaluate(sc, f, device=ctx.device.alias, workers=w)

                rates[way] = p["vehicles"] / bench.timed(call, ctx.device, p["repeats"])
                ctx.record(f"evaluate(), levels {way}", rates[way], "vehicles/s", workers=w,
                           backend=backend)  # fmt: skip
            for way in ("y_ref", "y_ref + hull"):
                ctx.record(f"levels {way} / off", rates[way] / rates["off"], "x", workers=w,
                           backend=backend)  # fmt: skip
