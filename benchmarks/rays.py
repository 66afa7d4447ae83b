"""``rays``: vertical rays/s, per ray backend and BVH constructor.

``bench.bench_rays`` on ``rays`` uniform random points: ``ray_heights_device`` as users call
it (Morton sort inside where it pays, ``ordering.sort_pays``), the bare ray kernel (one ray a
thread: ``mesh_query_ray`` or the heightfield lookup) on the same points in random order and
pre-sorted (no sort cost: the bound). Median of ``repeats`` synchronised runs after a warm-up;
the BVH build is in ``setup``, not here. Both ray backends in one run (``backend``: the
heightfield lookup, #16, and the mesh's BVH per constructor).
"""

from __future__ import annotations

import sys


def defaults(device, quick: bool) -> dict:
    bvh = ["cubql", "sah", "lbvh"] if device.is_cuda else ["sah", "median"]
    if quick:
        return {"scene": "proving_ground", "rays": 200_000, "bvh": bvh[:1], "repeats": 3,
                "backend": ["heightfield", "mesh"]}  # fmt: skip
    rays = 16_000_000 if device.is_cuda else 2_000_000
    return {"scene": "proving_ground", "rays": rays, "bvh": bvh, "repeats": 5,
            "backend": ["heightfield", "mesh"]}  # fmt: skip


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    for backend, sc in ctx.scenes(scene):
        grid = sc.rays.startswith("heightfield") if hasattr(sc, "rays") else False
        for bvh in p["bvh"][:1] if grid else p["bvh"]:  # a heightfield has no BVH
            try:
                rows = bench.bench_rays(sc, p["rays"], ctx.device, p["repeats"], bvh)
            except Exception as e:  # noqa: BLE001 - a constructor this Warp build lacks
                print(f"rays: bvh={bvh}: {e}", file=sys.stderr)
                continue
            for row in rows:
                ctx.record(row.name, row.rate, "rays/s", bvh="-" if grid else bvh,
                           backend=backend)  # fmt: skip
