"""``setup``: the one-off costs, timed apart from every rate.

Records [s]: ``Scene.load`` (building the scene from its TOML file), the BVH build of every
constructor in ``bvh`` (``wp.Mesh``; cuBQL and LBVH exist on CUDA only), and the first load of
the rays / Morton / evaluate kernel modules on the device (NVRTC or the C++ compiler when the
kernel cache is cold, a cache read when warm; runs first in ``all`` so it is a first use).
"""

from __future__ import annotations

import sys
import time


def defaults(device, quick: bool) -> dict:
    bvh = ["sah", "cubql", "lbvh"] if device.is_cuda else ["sah", "median"]
    return {"scene": "proving_ground", "bvh": bvh[:1] if quick else bvh}


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    start = time.perf_counter()
    scene = wt.Scene.load(ctx.params["scene"])
    ctx.record("Scene.load (build from file)", time.perf_counter() - start, "s",
               size=scene.size_text, features=len(scene.features))  # fmt: skip
    first = True
    for bvh in ctx.params["bvh"]:
        try:
            times = bench.setup_times(scene, ctx.device, bvh)
        except Exception as e:  # noqa: BLE001 - a constructor this Warp build or device lacks
            print(f"setup: bvh={bvh}: {e}", file=sys.stderr)
            continue
        ctx.record("BVH build", times.pop("bvh_build_s"), "s", bvh=bvh)
        if first:  # later calls find the modules loaded: no first use to time
            for key, seconds in times.items():
                name = key.removeprefix("load_").removesuffix("_s")
                ctx.record(f"kernel load, {name} module (first use)", seconds, "s")
            first = False
