"""``ray-peers``: other libraries' vertical rays on the CPU, on the points ``rays`` uses.

Open3D ``RaycastingScene.cast_rays`` (Embree, all threads) and trimesh + embreex
``intersects_first`` (at most 1 M points), rays/s; the warm-up call builds their BVH. Needs
``pip install "warp-terrain[bench]"`` (Open3D also Debian's ``libusb-1.0-0``); a peer that
is not installed is left out, and the benchmark is skipped if neither is.
"""

from __future__ import annotations

import sys

import numpy as np

from .suite import Skip


def defaults(device, quick: bool) -> dict:
    return {
        "scene": "proving_ground",
        "rays": 200_000 if quick else 2_000_000,
        "repeats": 2,
    }


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    n = p["rays"]
    pts = bench.random_points(scene, n)
    origins = np.stack([pts[:, 0], np.full(n, scene.top, np.float32), pts[:, 1]], 1)
    dirs = np.tile(np.array([[0.0, -1.0, 0.0]], np.float32), (n, 1))
    missing = []
    try:
        import open3d as o3d
    except ImportError:
        missing.append("open3d")
    else:
        rs = o3d.t.geometry.RaycastingScene()
        rs.add_triangles(
            o3d.core.Tensor(scene.vertices), o3d.core.Tensor(scene.faces.astype(np.uint32))
        )
        rays = o3d.core.Tensor(np.concatenate([origins, dirs], 1).astype(np.float32))
        seconds = bench.timed(lambda: rs.cast_rays(rays), "cpu", p["repeats"])
        ctx.record("Open3D RaycastingScene.cast_rays (all threads)", n / seconds, "rays/s")
    try:
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    except ImportError:
        missing.append("trimesh.ray.ray_pyembree / embreex")
    else:
        rmi = RayMeshIntersector(trimesh.Trimesh(scene.vertices, scene.faces, process=False))
        m = min(n, 1_000_000)
        seconds = bench.timed(
            lambda: rmi.intersects_first(origins[:m], dirs[:m]), "cpu", p["repeats"]
        )
        ctx.record("trimesh + embreex intersects_first", m / seconds, "rays/s", rays=m)
    if len(missing) == 2:
        raise Skip('neither open3d nor embreex installed: pip install "warp-terrain[bench]"')
    for name in missing:
        print(f"ray-peers: {name} not installed: left out", file=sys.stderr)
