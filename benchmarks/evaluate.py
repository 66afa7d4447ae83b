"""``evaluate``: :func:`warp_terrain.evaluate` from host (NumPy) arrays, as a user calls it.

Random vehicles (6-7 m x 3-3.5 m, clearance 0.4-0.5 m, ``bench.random_fleet``) uniform over
the scene; on the CPU once per ``workers`` value (threads of one call; ``all`` = every thread
this process may use), on CUDA including the host<->device copies. Metric: vehicles/s of the
median call after a warm-up call. ``-p backend=heightfield,mesh`` times each ray backend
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

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    fleet = bench.random_fleet(scene, p["vehicles"])
    for backend, sc in ctx.scenes(scene):
        for w in ctx.workers():
            seconds = bench.timed(
                lambda w=w, sc=sc: wt.evaluate(sc, fleet, device=ctx.device.alias, workers=w),
                ctx.device,
                p["repeats"],
            )
            where = "incl. host<->device copies" if ctx.device.is_cuda else "host arrays"
            ctx.record(f"evaluate(), {where}", p["vehicles"] / seconds, "vehicles/s", workers=w,
                       backend=backend)  # fmt: skip
