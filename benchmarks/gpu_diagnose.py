"""Where evaluate's time goes on one device: variants of the same 1 M-vehicle batch.

    python -m benchmarks.gpu_diagnose --device cuda:0 [--vehicles 1000000] [--quick] [--out DIR]

Times (median of repeats after a warm-up, synchronised): ``Evaluator.launch`` one kernel and
multi-pass (with the GPU times of every kernel, copy and library call of one multi-pass
launch), the multi-pass launch with the flagged count read between passes 2 and 3 (the
schedule before the no-wait one: their difference is the host wait), and unless ``--quick``:
the
Morton sort alone, the one kernel alone at several block sizes and without features, the four
corner rays per vehicle in one thread or four (pass 1); then ``bench.bench_evaluate``'s rows
and bare-ray bound. On CUDA it also prints each kernel's registers and local memory (through
the driver API). The prototypes behind the first breakdown in RESULTS.md (a table kernel
reading corner heights, a gathered fleet) are in this file at commit c49edc7.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import json
import os
import re
import sys
from pathlib import Path

import numpy as np
import warp as wp
from warp_terrain.kernels import pipeline
from warp_terrain.kernels.evaluate import evaluate_kernel, vehicle_corners
from warp_terrain.kernels.features import FeatureParams
from warp_terrain.kernels.ground import Terrain, terrain_height

import warp_terrain as wt
from warp_terrain import bench
from warp_terrain.device_scene import device_scene, resolve_device
from warp_terrain.evaluate import (
    OUTPUT_FIELDS,
    DeviceResult,
    Evaluator,
    Scratch,
    fleet_arrays,
    table_options,
)
from warp_terrain.ordering import morton_order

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


# --------------------------------------------------------------------------------------------
# kernel resources through the CUDA driver API
# --------------------------------------------------------------------------------------------


def driver_kernel_resources(module_name: str, device) -> list[dict]:
    """Registers / local bytes / max threads per block of every kernel of a loaded module, from
    the CUDA driver (benchmarks/kernel_resources.py gives the same without a GPU)."""
    try:
        cu = ctypes.CDLL("libcuda.so.1")
    except OSError as e:
        return [{"error": str(e)}]
    cu.cuCtxSetCurrent(ctypes.c_void_p(device.context))
    rows = []
    pattern = os.path.join(wp.config.kernel_cache_dir, f"wp_{module_name}_*", "*")
    files = [f for f in glob.glob(pattern) if f.endswith((".cubin", ".ptx"))]
    for path in sorted(files, key=os.path.getmtime)[-2:]:
        data = Path(path).read_bytes()
        names = sorted(set(re.findall(rb"(\w+_cuda_kernel_forward)", data)))
        mod = ctypes.c_void_p()
        rc = cu.cuModuleLoadData(ctypes.byref(mod), ctypes.c_char_p(data + b"\0"))
        if rc != 0:
            rows.append({"file": os.path.basename(path), "error": f"cuModuleLoadData rc={rc}"})
            continue
        for name in names:
            fn = ctypes.c_void_p()
            if cu.cuModuleGetFunction(ctypes.byref(fn), mod, name) != 0:
                continue
            row = {"file": os.path.basename(path), "kernel": name.decode()[:60]}
            for attr, key in ((4, "registers"), (3, "local_bytes"), (0, "max_threads_per_block")):
                v = ctypes.c_int()
                cu.cuFuncGetAttribute(ctypes.byref(v), attr, fn)
                row[key] = v.value
            rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--vehicles", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="only the product paths and the bound")
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    dev = resolve_device(a.device)
    scene = wt.Scene.load("proving_ground")
    n = a.vehicles
    fleet = bench.random_fleet(scene, n)
    ds = device_scene(scene, dev)
    ev = Evaluator(scene, device=dev, sort=True, multipass=False)
    ev_pass = Evaluator(scene, device=dev, sort=True, multipass=True)
    arrays = bench.device_fleet(fleet, dev)
    out = DeviceResult.allocate(n, dev)
    scratch = Scratch.allocate(n, dev)
    ev.launch(arrays, out, scratch=scratch)
    reference = {k: getattr(out, k).numpy().copy() for k in OUTPUT_FIELDS}

    def mismatch():
        """Per output: (elements not bit-equal, largest absolute difference)."""
        found = {}
        for k in OUTPUT_FIELDS:
            got, ref = getattr(out, k).numpy().astype(float), reference[k].astype(float)
            differ = ~((got == ref) | (np.isnan(got) & np.isnan(ref)))
            found[k] = (int(differ.sum()), float(np.abs(got - ref)[differ].max(initial=0.0)))
        return found

    order = wp.clone(morton_order(arrays["cx"], arrays["cz"], scene.bounds))
    empty_vec4 = wp.empty(0, dtype=wp.vec4, device=dev)
    no_features = wp.empty(0, dtype=FeatureParams, device=dev)
    vehicles = fleet_arrays(arrays)
    outputs = [out.kernel_outputs()]
    rows = []

    def add(name, fn, note=""):
        s = bench.timed(fn, dev, a.repeats)
        rows.append(
            {"variant": name, "median_ms": 1e3 * s, "M_vehicles_per_s": n / s / 1e6, "note": note}
        )
        print(f"{name:58s} {1e3 * s:8.3f} ms  {n / s / 1e6:8.1f} M/s  {note}", flush=True)

    def kernel(features, block_dim=256):
        terrain = Terrain()
        terrain.mesh, terrain.top, terrain.depth = ds.mesh.id, ds.top, ds.depth
        terrain.features, terrain.feature_grid = features, ds.feature_grid
        wp.launch(
            evaluate_kernel,
            dim=n,
            inputs=[terrain, table_options(16, 1e-4, 0), vehicles, empty_vec4, order],
            outputs=outputs,
            device=dev,
            block_dim=block_dim,
        )  # fmt: skip

    add("Evaluator.launch, multipass=False", lambda: ev.launch(arrays, out, scratch=scratch))
    scratch_pass = Scratch.allocate(n, dev)
    scratch_wait = Scratch.allocate(n, dev)
    add("Evaluator.launch, multipass=True",
        lambda: ev_pass.launch(arrays, out, scratch=scratch_pass))  # fmt: skip
    mismatches = {"multipass": mismatch()}
    ev_wait = Evaluator(scene, device=dev, sort=True, multipass=True)
    ev_wait._count_first = True  # the earlier schedule: read the count, then passes 3-4
    add("Evaluator.launch, multipass=True, count read mid-way",
        lambda: ev_wait.launch(arrays, out, scratch=scratch_wait))  # fmt: skip
    mismatches["multipass, count read mid-way"] = mismatch()
    print("multipass vs one kernel, mismatching elements:", mismatches, flush=True)
    if dev.is_cuda:  # per-kernel GPU times of one multipass launch
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
        ev_pass.launch(arrays, out, scratch=scratch_pass)
        wp.timing_print(wp.timing_end())
    if not a.quick:
        add("morton_order alone", lambda: morton_order(arrays["cx"], arrays["cz"], scene.bounds,
                                                        (scratch.keys, scratch.order)))  # fmt: skip
        for bd in (64, 128, 256):
            add(f"evaluate_kernel alone, block_dim={bd}", lambda bd=bd: kernel(ds.features, bd))
        add("evaluate_kernel, no features", lambda: kernel(no_features))
        y1 = wp.empty(n, dtype=float, device=dev)
        fl = [arrays[k] for k in ("cx", "cz", "heading_deg", "length", "width")]
        add("corner rays only, 1 thread/vehicle", lambda: wp.launch(
            corner_rays_1thread, dim=n, inputs=[ds.terrain, *fl, order],
            outputs=[y1], device=dev))  # fmt: skip
        g4 = wp.empty((n, 4), dtype=float, device=dev)
        gov = wp.empty(n, dtype=int, device=dev)
        add("corner rays only, 4 threads/vehicle (pass 1)", lambda: wp.launch(
            pipeline.corner_rays_kernel, dim=4 * n, inputs=[ds.terrain, ev.options,
            vehicles, order], outputs=[g4, gov], device=dev))  # fmt: skip
    bench_rows, rays_per_vehicle = bench.bench_evaluate(scene, n, dev, a.repeats)
    for r in bench_rows:
        rows.append({"variant": r.name, "median_ms": 1e3 * r.median_s,
                     "M_vehicles_per_s": r.rate / 1e6, "note": r.note})  # fmt: skip
        print(f"{r.name:58s} {1e3 * r.median_s:8.3f} ms  {r.rate / 1e6:8.1f} M/s  {r.note}")
    resources = []
    if dev.is_cuda:
        for mod in ("warp_terrain.kernels.evaluate", "warp_terrain.kernels.pipeline", __name__,
                    "warp_terrain.kernels.rays", "warp_terrain.kernels.sweep"):  # fmt: skip
            for r in driver_kernel_resources(mod, dev):
                resources.append(r)
                print("resources", mod, r)
    if a.out:
        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / "diagnose.json").write_text(
            json.dumps(
                {"device": dev.name, "rows": rows, "mismatch": mismatches, "resources": resources},
                indent=1,
            )  # fmt: skip
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
