"""One script for every throughput figure in benchmarks/RESULTS.md, on one device.

    python benchmarks/run_benchmarks.py --device cuda:0 --rays 16000000 --vehicles 1000000 \
        --out results/bench_cuda.json

Prints markdown tables (rays/s, vehicles/s, BVH build and kernel load times) and writes the
same rows as JSON. Peers (trimesh+embreex, Open3D) run on the CPU when installed:
``pip install "warp-terrain[bench]"``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

import warp_terrain as wt
from warp_terrain import bench
from warp_terrain.device_scene import resolve_device


def markdown(rows: list[dict]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in r.values()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def peer_rows(scene: wt.Scene, n: int, repeats: int) -> list[dict]:
    """trimesh+embreex and Open3D RaycastingScene on the same random points (CPU)."""
    rows = []
    pts = bench.random_points(scene, n)
    origins = np.stack([pts[:, 0], np.full(n, scene.top, np.float32), pts[:, 1]], 1)
    dirs = np.tile(np.array([[0.0, -1.0, 0.0]], np.float32), (n, 1))
    try:
        import open3d as o3d

        rs = o3d.t.geometry.RaycastingScene()
        rs.add_triangles(
            o3d.core.Tensor(scene.vertices), o3d.core.Tensor(scene.faces.astype(np.uint32))
        )
        rays = o3d.core.Tensor(np.concatenate([origins, dirs], 1).astype(np.float32))
        rs.cast_rays(rays)  # warm-up (builds the BVH)
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            rs.cast_rays(rays)
            times.append(time.perf_counter() - t)
        rows.append(
            bench.Row(
                "Open3D RaycastingScene (all threads)", "cpu", n, float(np.median(times)), "rays"
            ).as_dict()
        )
    except ImportError:
        print("open3d not installed: skipped", file=sys.stderr)
    try:
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        mesh = trimesh.Trimesh(scene.vertices, scene.faces, process=False)
        rmi = RayMeshIntersector(mesh)
        m = min(n, 1_000_000)
        rmi.intersects_first(origins[:1000], dirs[:1000])
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            rmi.intersects_first(origins[:m], dirs[:m])
            times.append(time.perf_counter() - t)
        rows.append(
            bench.Row(
                "trimesh + embreex intersects_first", "cpu", m, float(np.median(times)), "rays"
            ).as_dict()
        )
    except ImportError:
        print("trimesh.ray.ray_pyembree / embreex not installed: skipped", file=sys.stderr)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--scene", default="proving_ground")
    p.add_argument("--rays", type=int, default=2_000_000)
    p.add_argument("--vehicles", type=int, default=1_000_000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--bvh", nargs="*", default=None, help="BVH constructors to compare")
    p.add_argument("--peers", action="store_true", help="also time Open3D / embreex (CPU)")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)

    wp.config.log_level = wp.LOG_WARNING  # no init banner or module-load lines
    dev = resolve_device(a.device)
    start = time.perf_counter()
    scene = wt.Scene.load(a.scene)
    scene_s = time.perf_counter() - start
    info = {
        "device": dev.alias,
        "device_name": dev.name,
        "warp": wp.__version__,
        "python": platform.python_version(),
        "scene": a.scene,
        "triangles": len(scene.faces),
        "features": len(scene.features),
        "scene_build_s": scene_s,
    }
    bvhs = a.bvh or (["sah", "cubql", "lbvh"] if dev.is_cuda else ["sah", "median"])
    setup = []
    ray_rows: list[dict] = []
    for bvh in bvhs:
        try:
            t = bench.setup_times(scene, dev, bvh)
        except Exception as e:  # a constructor this Warp build lacks
            print(f"bvh={bvh}: {e}", file=sys.stderr)
            continue
        setup.append({"bvh": bvh, **t})
        ray_rows += [r.as_dict() for r in bench.bench_rays(scene, a.rays, dev, a.repeats, bvh)]
    if a.peers:
        ray_rows += peer_rows(scene, a.rays, max(1, a.repeats // 2))
    eval_rows, rays_per_vehicle = bench.bench_evaluate(
        scene, a.vehicles, dev, a.repeats, workers=a.workers
    )
    eval_dicts = [r.as_dict() for r in eval_rows]
    bound = eval_rows[-1].rate
    for r in eval_dicts:
        r["fraction_of_bare_bound"] = r["vehicles_per_s"] / bound

    print(
        f"## {info['device']} ({info['device_name']}), Warp {info['warp']}, {a.scene}: "
        f"{info['triangles']} triangles, {info['features']} features\n"
    )
    print("### setup (seconds)\n\n" + markdown(setup) + "\n")
    print(f"### vertical rays ({a.rays} random points)\n\n" + markdown(ray_rows) + "\n")
    print(
        f"### evaluate ({a.vehicles} random vehicles, K=16, {rays_per_vehicle:.2f} rays/vehicle)\n"
    )
    print(markdown(eval_dicts) + "\n")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(
            json.dumps(
                {"info": info, "setup": setup, "rays": ray_rows, "evaluate": eval_dicts}, indent=1
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
