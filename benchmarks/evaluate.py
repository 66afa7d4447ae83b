"""``evaluate``: :func:`warp_terrain.evaluate` from host (NumPy) arrays, as a user calls it.

Random vehicles (6-7 m x 3-3.5 m, clearance 0.4-0.5 m, ``bench.random_fleet``) uniform over
the scene; on the CPU once per ``workers`` value (threads of one call; ``all`` = every thread
this process may use), on CUDA including the host<->device copies. Metric: vehicles/s of the
median call after a warm-up call; on CUDA also the copy bound measured in the same run
(``copy_bound.py``: pinned H2D / D2H bandwidth, bytes a vehicle crosses) and the call's rate
as a fraction of it. ``-p backend=heightfield,mesh`` times each ray backend
(``Scene.with_ray_backend``; default ``auto``: the scene's own). Uses only the public API and ``bench.random_fleet`` /
``bench.timed``, so ``--baseline`` can time older revisions with it.
"""

from __future__ import annotations


def defaults(device, quick: bool) -> dict:
    return {
        "scene": "proving_ground",
        "vehicles": 500_000 if quick else 1_000_000,
        "workers": ["all"],
        "backend": ["auto"],
        "repeats": 5,
    }


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    from .copy_bound import record_copy_bound

    p = ctx.params
    last = {}
    scene = wt.Scene.load(p["scene"])
    fleet = bench.random_fleet(scene, p["vehicles"])
    for backend, sc in ctx.scenes(scene):
        for w in ctx.workers():

            def call(w=w, sc=sc, last=last):
                last["result"] = wt.evaluate(sc, fleet, device=ctx.device.alias, workers=w)

            seconds = bench.timed(call, ctx.device, p["repeats"])
            where = "incl. host<->device copies" if ctx.device.is_cuda else "host arrays"
            ctx.record(f"evaluate(), {where}", p["vehicles"] / seconds, "vehicles/s", workers=w,
                       backend=backend)  # fmt: skip
            if ctx.device.is_cuda:
                record_copy_bound(ctx, sc, fleet, last["result"], p["vehicles"], seconds,
                                  workers=w, backend=backend)  # fmt: skip
