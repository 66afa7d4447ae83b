"""``sweep``: :func:`warp_terrain.sweep`, the local engine, as ``warp-terrain sweep`` runs it.

``routes`` random routes (``Routes.random``, seed 0) of ``steps`` steps of 0.2 s, no
trajectory recorded; on the CPU once per ``workers`` value (``all`` = every thread), on CUDA
one device. Metric: route-steps/s (routes x steps over the median wall time after a warm-up
run, which loads the kernels and builds the BVH). ``-p backend=heightfield,mesh``: each ray
backend (default ``auto``). Public API only, so ``--baseline`` can time
older revisions with it.
"""

from __future__ import annotations


def defaults(device, quick: bool) -> dict:
    if device.is_cuda:
        routes, steps = (100_000, 200) if quick else (1_000_000, 500)
    else:
        routes, steps = (2_000, 200) if quick else (4_000, 200)
    return {
        "scene": "proving_ground",
        "routes": routes,
        "steps": steps,
        "workers": ["all"],
        "backend": ["auto"],
        "repeats": 5,
    }


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    routes = wt.Routes.random(scene, p["routes"], seed=0)
    for backend, sc in ctx.scenes(scene):
        for w in ctx.workers():
            seconds = bench.timed(
                lambda w=w, sc=sc: wt.sweep(
                    sc, routes, steps=p["steps"], dt=0.2, seed=0, device=ctx.device.alias,
                    workers=w,
                ),
                ctx.device,
                p["repeats"],
            )  # fmt: skip
            ctx.record("sweep(), local engine", p["routes"] * p["steps"] / seconds,
                       "route-steps/s", workers=w, backend=backend)  # fmt: skip
