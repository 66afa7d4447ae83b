"""``breakdown``: where the one kernel's time goes, on ``vehicles`` random vehicles (K = 16).

The median [ms] of ``repeats`` synchronised runs after a warm-up, Morton order computed once:
the Morton sort alone (keys + radix sort), ``evaluate_kernel`` alone at block sizes 64 / 128 /
256 and without the scene's features, and only the four corner rays of every vehicle cast one
after another in one thread against four threads a vehicle (the multi-pass launch's pass 1).
These call kernels directly, so they follow the kernels' signatures. (The prototypes behind
the first breakdown in RESULTS.md, a table kernel reading corner heights and a gathered fleet,
are in benchmarks/gpu_diagnose.py at commit c49edc7.)
"""

from __future__ import annotations

import numpy as np
import warp as wp
from warp_terrain.kernels.evaluate import vehicle_corners
from warp_terrain.kernels.ground import Terrain, terrain_height

wp.set_module_options({"enable_backward": False})


@wp.kernel
def corner_rays_1thread(
    terrain: Terrain,
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    order: wp.array(dtype=int),
    y_out: wp.array(dtype=float),
):
    """The four corner rays of vehicle ``order[t]`` one after another (compare pass 1)."""
    t = wp.tid()
    i = order[t]
    fp = vehicle_corners(wp.vec2(cx[i], cz[i]), heading_deg[i], length[i], width[i], 0.0)
    y = float(0.0)
    for k in range(4):
        y += terrain_height(terrain, fp.px[k], fp.pz[k])
    y_out[i] = 0.25 * y


def defaults(device, quick: bool) -> dict:
    """As ``launch``'s (the same vehicles, so the two benchmarks' times compare)."""
    from .launch import defaults as launch_defaults

    return launch_defaults(device, quick)


def run(ctx) -> None:
    from warp_terrain.kernels import pipeline
    from warp_terrain.kernels.evaluate import evaluate_kernel
    from warp_terrain.kernels.features import FeatureParams

    import warp_terrain as wt
    from warp_terrain import bench
    from warp_terrain.device_scene import build_feature_grid, device_scene, features_on_device
    from warp_terrain.options import TableOptions
    from warp_terrain.ordering import morton_order
    from warp_terrain.result import DeviceResult
    from warp_terrain.schedules import Scratch, fleet_arrays

    dev, n, repeats = ctx.device, ctx.params["vehicles"], ctx.params["repeats"]
    scene = wt.Scene.load(ctx.params["scene"])
    ds = device_scene(scene, dev)
    arrays = bench.device_fleet(bench.random_fleet(scene, n), dev)
    out = DeviceResult.allocate(n, dev)
    scratch = Scratch.allocate(n, dev)
    order = wp.clone(morton_order(arrays["cx"], arrays["cz"], scene.bounds))
    empty_vec4 = wp.empty(0, dtype=wp.vec4, device=dev)
    vehicles = fleet_arrays(arrays)
    outputs = [out.kernel_outputs()]

    def add(label: str, fn) -> None:
        ctx.record(label, 1e3 * bench.timed(fn, dev, repeats), "ms")

    options = TableOptions().kernel_struct()  # the defaults: K 16, tol 1e-4, no hull check

    bare = Terrain()  # the scene's mesh without its features (and their grid)
    t = ds.terrain
    bare.kind, bare.mesh, bare.top, bare.depth = t.kind, t.mesh, t.top, t.depth
    bare.heightfield = t.heightfield
    no_features = wp.empty(0, dtype=FeatureParams, device=dev)
    bare.features, _keep = features_on_device(
        no_features, build_feature_grid(np.zeros((0, 4)), dev), dev
    )

    def kernel(terrain, block_dim=256):
        wp.launch(
            evaluate_kernel,
            dim=n,
            inputs=[terrain, options, vehicles, empty_vec4, order],
            outputs=outputs,
            device=dev,
            block_dim=block_dim,
        )  # fmt: skip

    add("morton_order alone", lambda: morton_order(arrays["cx"], arrays["cz"], scene.bounds,
                                                    (scratch.keys, scratch.order)))  # fmt: skip
    for bd in (64, 128, 256):
        add(f"evaluate_kernel alone, block_dim={bd}", lambda bd=bd: kernel(ds.terrain, bd))
    add("evaluate_kernel alone, no features", lambda: kernel(bare))
    y1 = wp.empty(n, dtype=float, device=dev)
    columns = [arrays[k] for k in ("cx", "cz", "heading_deg", "length", "width")]
    add("corner rays only, 1 thread a vehicle", lambda: wp.launch(
        corner_rays_1thread, dim=n, inputs=[ds.terrain, *columns, order],
        outputs=[y1], device=dev))  # fmt: skip
    g4 = wp.empty((n, 4), dtype=float, device=dev)
    gov = wp.empty(n, dtype=int, device=dev)
    add("corner rays only, 4 threads a vehicle (pass 1)", lambda: wp.launch(
        pipeline.corner_rays_kernel, dim=4 * n, inputs=[ds.terrain, options, vehicles, order],
        outputs=[g4, gov], device=dev))  # fmt: skip
