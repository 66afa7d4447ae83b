"""Throughput measurements: rays/s of the vertical-ray path and vehicles/s of the tables.

Every figure is the median of ``repeats`` synchronised runs after a warm-up; kernel compile
(module load) and BVH build are timed apart. Used by ``warp-terrain bench`` and benchmarks/.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import warp as wp

from .device_scene import DEFAULT_BVH, device_scene, resolve_device
from .evaluator import Evaluator
from .fleet import corner_points
from .kernels import evaluate as k_eval
from .kernels import morton as k_morton
from .kernels import rays as k_rays
from .kernels.rays import ray_heights_kernel
from .options import EvaluateOptions, TableOptions
from .ordering import morton_order
from .rays import ray_heights_device
from .result import DeviceResult
from .scene import Scene
from .scene.model import uses_heightfield
from .schedules import Scratch
from .vehicle import FIELDS, POSE_FIELDS, kernel_columns


@dataclass
class Row:
    """One benchmark line: ``count`` items (rays or vehicles) per run of ``name``."""

    name: str
    device: str
    count: int
    median_s: float
    unit: str  # "rays" or "vehicles"
    note: str = ""

    @property
    def rate(self) -> float:
        return self.count / self.median_s

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "device": self.device,
            "count": self.count,
            "median_ms": 1e3 * self.median_s,
            f"{self.unit}_per_s": self.rate,
            "note": self.note,
        }


def timed(fn: Callable[[], object], device, repeats: int) -> float:
    """Median wall time [s] of ``fn`` over ``repeats`` runs, synchronising the device."""
    fn()  # warm-up
    wp.synchronize_device(device)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def gpu_times(fn: Callable[[], object], cuda_filter: int = wp.TIMING_ALL) -> dict[str, float]:
    """GPU time [ms] of one call of ``fn`` by activity name (kernels, copies, memsets as
    ``cuda_filter`` selects; Warp's ``timing_begin``), summed over repeats of a name; CUDA
    only."""
    wp.timing_begin(cuda_filter=cuda_filter)
    fn()
    times: dict[str, float] = {}
    for result in wp.timing_end():
        times[result.name] = times.get(result.name, 0.0) + result.elapsed
    return times


def random_points(scene: Scene, n: int, seed: int = 0) -> np.ndarray:
    """(n, 2) float32 uniform random points inside the scene's bounds."""
    rng = np.random.default_rng(seed)
    (x0, z0), (x1, z1) = scene.bounds
    return np.stack([rng.uniform(x0, x1, n), rng.uniform(z0, z1, n)], 1).astype(np.float32)


def random_fleet(scene: Scene, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """n random tanks (6-7 m x 3-3.5 m, 0.4-0.5 m clearance) anywhere on the terrain."""
    rng = np.random.default_rng(seed)
    xz = random_points(scene, n, seed)
    return {
        "cx": xz[:, 0],
        "cz": xz[:, 1],
        "heading_deg": rng.uniform(0, 360, n).astype(np.float32),
        "length": rng.uniform(6.0, 7.0, n).astype(np.float32),
        "width": rng.uniform(3.0, 3.5, n).astype(np.float32),
        "clearance": rng.uniform(0.4, 0.5, n).astype(np.float32),
    }


def device_fleet(fleet: dict[str, np.ndarray], device) -> dict[str, wp.array]:
    """``Evaluator.launch``'s fleet dict on ``device`` (``vehicle.KERNEL_FLEET_FIELDS``, kernel
    units): the fleet's columns, a vehicle field it lacks its default (a limit: off)."""
    cols = {k: fleet[k] for k in POSE_FIELDS}
    cols.update(kernel_columns(lambda k: np.asarray(fleet.get(k, [FIELDS[k].default]), np.float32)))
    return {k: wp.array(v, dtype=float, device=device) for k, v in cols.items()}


def setup_times(scene: Scene, device, bvh: str | None = None) -> dict[str, float]:
    """BVH build [s] and kernel module load/compile [s] (first use on this device)."""
    dev = resolve_device(device)
    ds = device_scene(scene, dev, bvh)
    out = {"bvh_build_s": ds.build_seconds}
    for name, module in (("rays", k_rays), ("morton", k_morton), ("evaluate", k_eval)):
        start = time.perf_counter()
        wp.load_module(module, device=dev)
        out[f"load_{name}_s"] = time.perf_counter() - start
    return out


def ray_label(scene: Scene, device, bvh: str | None = None) -> str:
    """How ``scene`` answers rays on ``device``, for bench rows: ``rays=heightfield``, or
    ``bvh=sah`` (the BVH constructor) for a mesh."""
    if uses_heightfield(scene):
        return "rays=heightfield"
    dev = resolve_device(device)
    return f"bvh={bvh or DEFAULT_BVH['cuda' if dev.is_cuda else 'cpu']}"


def bench_rays(
    scene: Scene, n: int, device=None, repeats: int = 5, bvh: str | None = None
) -> list[Row]:
    """rays/s of ``ray_heights_device`` as called (Morton sort inside where it pays,
    ``ordering.sort_pays``) vs a bare kernel on random and sorted input."""
    dev = resolve_device(device)
    ds = device_scene(scene, dev, bvh)
    pts = wp.array(random_points(scene, n), dtype=float, device=dev)
    out = wp.empty(n, dtype=float, device=dev)
    empty = wp.empty(0, dtype=int, device=dev)
    x, z = pts[:, 0], pts[:, 1]
    order = morton_order(x, z, scene.bounds).numpy()
    sorted_pts = wp.array(pts.numpy()[order], dtype=float, device=dev)

    def bare(p):
        wp.launch(
            ray_heights_kernel,
            dim=n,
            inputs=[ds.terrain, p[:, 0], p[:, 1], empty],
            outputs=[out],
            device=dev,
        )

    label = ray_label(scene, dev, bvh)
    rows = [
        Row(
            "ray_heights (as called: Morton sort inside where it pays)",
            dev.alias,
            n,
            timed(lambda: ray_heights_device(scene, pts, out=out, bvh=bvh), dev, repeats),
            "rays",
            label,
        ),
        Row(
            "bare ray kernel, random order",
            dev.alias,
            n,
            timed(lambda: bare(pts), dev, repeats),
            "rays",
            label,
        ),
        Row(
            "bare ray kernel, pre-sorted input",
            dev.alias,
            n,
            timed(lambda: bare(sorted_pts), dev, repeats),
            "rays",
            label,
        ),
    ]
    return rows


def bench_evaluate(
    scene: Scene,
    n: int,
    device=None,
    repeats: int = 5,
    options: TableOptions | None = None,
    workers: int | None = None,
) -> tuple[list[Row], float]:
    """vehicles/s of the tables with ``options`` (default :class:`TableOptions`) on n random
    vehicles; returns (rows, mean rays per vehicle).

    Rows: the device-array path (``Evaluator.launch``, Morton sort inside; the device's default
    and the other of one kernel / multi-pass), the host path
    ``evaluate()`` (uploads, chunks, CPU threads), and a bare ray kernel casting the same
    number of rays at the same vehicles' corners, the bound the tables can approach.
    """
    dev = resolve_device(device)
    fleet = random_fleet(scene, n)
    table = (options or TableOptions()).table_dict()
    tables = f"K={table['samples']}" + (
        f", hull_grid={table['hull_grid']}" if table["hull_check"] else ""
    )
    ev = Evaluator(scene, device=dev, options=EvaluateOptions(**table, sort=True))
    arrays = device_fleet(fleet, dev)
    out = DeviceResult.allocate(n, dev)
    scratch = Scratch.allocate(n, dev)
    t_launch = timed(lambda: ev.launch(arrays, out, scratch=scratch), dev, repeats)
    rays_per_vehicle = float(out.rays.numpy().mean())

    rows = [
        Row(
            "evaluate, device arrays",
            dev.alias,
            n,
            t_launch,
            "vehicles",
            f"{tables}, multipass={ev.multipass}",
        )
    ]
    other_options = EvaluateOptions(**table, sort=True, multipass=not ev.multipass)
    other = Evaluator(scene, device=dev, options=other_options)
    t_other = timed(lambda: other.launch(arrays, out, scratch=scratch), dev, repeats)
    rows.append(
        Row(
            "evaluate, device arrays, alternative",
            dev.alias,
            n,
            t_other,
            "vehicles",
            f"{tables}, multipass={other.multipass}",
        )
    )
    t_host = timed(lambda: ev.evaluate(fleet, workers=workers), dev, repeats)
    note = "incl. host<->device copies" if dev.is_cuda else f"workers={workers or 'all cores'}"
    rows.append(Row("evaluate(), host arrays", dev.alias, n, t_host, "vehicles", note))

    # Bare bound: each vehicle's own ray count, cast at its corners (corner j % 4
    # for a vehicle's j-th ray), in the vehicles' Morton order.
    counts = out.rays.numpy()  # exactly the tables' per-vehicle ray counts
    vehicle_order = morton_order(arrays["cx"], arrays["cz"], scene.bounds).numpy()
    owner = np.repeat(vehicle_order, counts[vehicle_order])
    corner_id = np.arange(len(owner)) % 4
    xz = corner_points(*(fleet[k] for k in ("cx", "cz", "heading_deg", "length", "width")))
    x, z = xz[owner, corner_id, 0], xz[owner, corner_id, 1]
    xz_sorted = wp.array(np.stack([x, z], 1).astype(np.float32), dtype=float, device=dev)
    total = len(owner)
    ds = device_scene(scene, dev)
    ray_out = wp.empty(total, dtype=float, device=dev)
    empty = wp.empty(0, dtype=int, device=dev)

    def bare():
        wp.launch(
            ray_heights_kernel,
            dim=total,
            inputs=[ds.terrain, xz_sorted[:, 0], xz_sorted[:, 1], empty],
            outputs=[ray_out],
            device=dev,
        )

    t_bare = timed(bare, dev, repeats)
    rows.append(
        Row(
            "bare rays, same count, sorted",
            dev.alias,
            n,
            t_bare,
            "vehicles",
            f"{total / n:.2f} rays/vehicle (tables: {rays_per_vehicle:.2f})",
        )
    )
    return rows, rays_per_vehicle
