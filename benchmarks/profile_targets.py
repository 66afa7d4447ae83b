"""The #21 target workloads, once each after a warm-up, for Nsight Compute.

Run under ``ncu --profile-from-start off``: only the second (timed-shape) run of each workload
lies between ``cuProfilerStart`` and ``cuProfilerStop``, so the warm-up (compiles, first
allocations) is never profiled::

    ncu --profile-from-start off --clock-control none --section SpeedOfLight \
        --section Occupancy --section LaunchStats --section MemoryWorkloadAnalysis \
        python3 benchmarks/profile_targets.py [WORKLOAD ...]

Workloads (default: all): ``rays_hf`` (``ray_heights_device``, 16 M random points, the
heightfield), ``eval_hf`` / ``eval_mesh`` (``evaluate_device``, 1 M random tanks), ``sweep_hf``
(100 k routes x 20 steps), ``map_hf`` (a 500 m x 500 m x 16-heading map at 1 m).
"""

from __future__ import annotations

import ctypes
import os
import sys

import numpy as np
import warp as wp

wp.config.quiet = True
wp.config.log_level = wp.LOG_WARNING  # no module-load lines
import warp_terrain as wt  # noqa: E402
from warp_terrain import bench  # noqa: E402

#: Sizes: the targets' on CUDA; ``WT_PROFILE_SMALL=1`` (a CPU check of this script) shrinks them.
SMALL = os.environ.get("WT_PROFILE_SMALL") == "1"
DEVICE = "cpu" if SMALL else "cuda:0"
RAYS, VEHICLES, ROUTES = (20_000, 20_000, 2_000) if SMALL else (16_000_000, 1_000_000, 100_000)
MAP_SIDE = 40.0 if SMALL else 500.0
BVH = None if SMALL else "cubql"
_cuda = None if SMALL else ctypes.CDLL("libcuda.so.1")


def profiled(name: str, fn) -> None:
    """``fn`` once to warm up, then once between cuProfilerStart/Stop."""
    fn()
    wp.synchronize()
    if _cuda is not None:
        _cuda.cuProfilerStart()
    fn()
    wp.synchronize()
    if _cuda is not None:
        _cuda.cuProfilerStop()
    print(f"profiled {name}", flush=True)


def main(names: list[str]) -> None:
    dev = DEVICE
    base = wt.Scene.load("proving_ground")
    hf, mesh = base.with_ray_backend("heightfield"), base.with_ray_backend("mesh")
    origin = np.asarray(hf.local_origin, dtype=np.float64)[[0, 2]]
    xz = wp.array(bench.random_points(hf, RAYS) - origin, dtype=float, device=dev)

    def fleet(scene):  # evaluate_device's columns, in the scene's local frame
        cols = dict(bench.random_fleet(scene, VEHICLES))
        cols["cx"], cols["cz"] = cols["cx"] - origin[0], cols["cz"] - origin[1]
        return {k: wp.array(np.asarray(v, np.float32), device=dev) for k, v in cols.items()}

    fleet_hf, fleet_mesh = fleet(hf), fleet(mesh)
    routes = wt.Routes.random(hf, ROUTES, seed=1)
    work = {
        "rays_hf": lambda: wt.ray_heights_device(hf, xz),
        "eval_hf": lambda: wt.evaluate_device(hf, fleet_hf),
        "eval_mesh": lambda: wt.evaluate_device(mesh, fleet_mesh, bvh=BVH),
        "sweep_hf": lambda: wt.sweep(hf, routes, steps=20, dt=0.2, device=dev),
        "map_hf": lambda: wt.mobility_map(
            hf,
            wt.Vehicle(6.9, 3.4, 0.45, max_pitch_deg=30.0),
            1.0,
            16,
            _centre_square(hf, MAP_SIDE),
            dev,
        ),  # fmt: skip
    }
    for name in names or list(work):
        profiled(name, work[name])


def _centre_square(scene, side: float) -> tuple[float, float, float, float]:
    (x0, z0), (x1, z1) = scene.bounds
    cx, cz, h = (x0 + x1) / 2, (z0 + z1) / 2, min(side, x1 - x0, z1 - z0) / 2
    return (cx - h, cz - h, cx + h, cz + h)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main(sys.argv[1:])
