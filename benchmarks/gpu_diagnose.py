"""Where evaluate's time goes on one device: variants of the same 1 M-vehicle batch.

    python -m benchmarks.gpu_diagnose --device cuda:0 [--vehicles 1000000] [--out DIR]

Times (median of repeats after a warm-up, synchronised): the whole device-array launch, the
Morton sort alone, the evaluate kernel alone at several block sizes, the same kernel without
features, a minimal kernel casting each vehicle's four corner rays in one thread, the same
rays with four threads per vehicle, a two-kernel prototype (corner rays 4 threads/vehicle,
then the tables reading them), and the bare-ray bound of ``bench.bench_evaluate``. On CUDA it
also prints each kernel's registers and local memory (through the driver API).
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
from warp_terrain.kernels.evaluate import (
    broadcast,
    evaluate_kernel,
    legality_extensions,
    missed_ground,
    special_table,
    start_state,
    store_result,
)
from warp_terrain.kernels.features import FeatureGrid, FeatureParams, governing_feature
from warp_terrain.kernels.ground import make_ground, ray_height
from warp_terrain.kernels.tables import BRANCH_NORMAL, STATUS_NO_GROUND, Footprint, settle

import warp_terrain as wt
from warp_terrain import bench
from warp_terrain.device_scene import device_scene, resolve_device
from warp_terrain.evaluate import FLEET_FIELDS, OUTPUT_FIELDS, DeviceResult, Evaluator, Scratch
from warp_terrain.ordering import morton_order

wp.set_module_options({"enable_backward": False})


@wp.func
def corners(c: wp.vec2, heading: float, length: float, width: float, clearance: float):
    psi = wp.radians(heading)
    fwd = wp.vec2(wp.cos(psi), wp.sin(psi))
    right = wp.vec2(-fwd[1], fwd[0])
    half_l = 0.5 * length
    half_w = 0.5 * width
    p0 = c + half_l * fwd - half_w * right
    p1 = c + half_l * fwd + half_w * right
    p2 = c - half_l * fwd - half_w * right
    p3 = c - half_l * fwd + half_w * right
    fp = Footprint()
    fp.px = wp.vec4(p0[0], p1[0], p2[0], p3[0])
    fp.pz = wp.vec4(p0[1], p1[1], p2[1], p3[1])
    fp.clearance = clearance
    return fp


@wp.kernel
def corner_rays_1thread(
    mesh: wp.uint64,
    top: float,
    depth: float,
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    order: wp.array(dtype=int),
    y_out: wp.array(dtype=float),
):
    t = wp.tid()
    i = order[t]
    ground = make_ground(mesh, top, depth, 0.0, 0)
    fp = corners(wp.vec2(cx[i], cz[i]), heading_deg[i], length[i], width[i], 0.0)
    y = float(0.0)
    for k in range(4):
        y += ray_height(ground, fp.px[k], fp.pz[k])
    y_out[i] = 0.25 * y


@wp.kernel
def corner_rays_4threads(
    mesh: wp.uint64,
    top: float,
    depth: float,
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    order: wp.array(dtype=int),
    fleet_sorted: int,  # 1: fleet fields are already in processing order
    g_out: wp.array2d(dtype=float),  # (V, 4) in processing order
):
    t = wp.tid()
    slot = t >> 2
    k = t & 3
    i = slot
    if fleet_sorted == 0:
        i = order[slot]
    ground = make_ground(mesh, top, depth, 0.0, 0)
    fp = corners(wp.vec2(cx[i], cz[i]), heading_deg[i], length[i], width[i], 0.0)
    g_out[slot, k] = ray_height(ground, fp.px[k], fp.pz[k])


@wp.kernel
def tables_from_corners(
    mesh: wp.uint64,
    top: float,
    depth: float,
    features: wp.array(dtype=FeatureParams),
    feature_grid: FeatureGrid,
    tol: float,
    samples: int,
    hull_grid: int,
    special: int,  # 0: skip the special tables (light variant, for timing only)
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    clearance: wp.array(dtype=float),
    max_pitch: wp.array(dtype=float),
    max_roll: wp.array(dtype=float),
    previous: wp.array(dtype=wp.vec4),
    order: wp.array(dtype=int),
    corner_g: wp.array(dtype=wp.vec4),  # (V,) in processing order
    fleet_sorted: int,  # 1: fleet fields are already in processing order
    heights_out: wp.array(dtype=wp.vec4),
    y_out: wp.array(dtype=float),
    pitch_out: wp.array(dtype=float),
    roll_out: wp.array(dtype=float),
    status_out: wp.array(dtype=int),
    branch_out: wp.array(dtype=int),
    flags_out: wp.array(dtype=int),
    feature_out: wp.array(dtype=int),
    rays_out: wp.array(dtype=int),
):
    t = wp.tid()
    i = order[t]
    r = i  # where the fleet fields are read
    if fleet_sorted == 1:
        r = t
    ground = make_ground(mesh, top, depth, tol, samples)
    length_i = broadcast(length, r)
    width_i = broadcast(width, r)
    heading = broadcast(heading_deg, r)
    c = wp.vec2(broadcast(cx, r), broadcast(cz, r))
    fp = corners(c, heading, length_i, width_i, broadcast(clearance, r))
    fp.g = corner_g[t]
    feature = governing_feature(features, feature_grid, c[0], c[1])
    st = start_state()
    branch = BRANCH_NORMAL
    if missed_ground(fp):
        st.status = STATUS_NO_GROUND
    elif feature < 0 or special == 0:
        st = settle(fp, st)
    else:
        st, branch = special_table(ground, features, fp, feature, heading)
    st, angles = legality_extensions(
        ground,
        fp,
        st,
        hull_grid,
        length_i,
        width_i,
        broadcast(max_pitch, i),
        broadcast(max_roll, i),
    )
    store_result(
        i, st, branch, feature, angles, length_i, width_i, previous,
        heights_out, y_out, pitch_out, roll_out, status_out, branch_out, flags_out,
        feature_out, rays_out,
    )  # fmt: skip


@wp.kernel
def gather_fleet(
    order: wp.array(dtype=int),
    a0: wp.array(dtype=float),
    a1: wp.array(dtype=float),
    a2: wp.array(dtype=float),
    a3: wp.array(dtype=float),
    a4: wp.array(dtype=float),
    a5: wp.array(dtype=float),
    a6: wp.array(dtype=float),
    a7: wp.array(dtype=float),
    out: wp.array2d(dtype=float),  # (8, V)
):
    t = wp.tid()
    i = order[t]
    out[0, t] = broadcast(a0, i)
    out[1, t] = broadcast(a1, i)
    out[2, t] = broadcast(a2, i)
    out[3, t] = broadcast(a3, i)
    out[4, t] = broadcast(a4, i)
    out[5, t] = broadcast(a5, i)
    out[6, t] = broadcast(a6, i)
    out[7, t] = broadcast(a7, i)


# --------------------------------------------------------------------------------------------
# kernel resources through the CUDA driver API
# --------------------------------------------------------------------------------------------


def kernel_resources(module_name: str, device) -> list[dict]:
    """Registers / local bytes / max threads per block of every kernel of a loaded module."""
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
    arrays = {k: wp.array(fleet[k], dtype=float, device=dev) for k in FLEET_FIELDS}
    arrays["max_pitch"] = wp.array([np.inf], dtype=float, device=dev)
    arrays["max_roll"] = wp.array([np.inf], dtype=float, device=dev)
    out = DeviceResult.allocate(n, dev)
    scratch = Scratch.allocate(n, dev)
    ev.launch(arrays, out, scratch=scratch)
    reference = {k: getattr(out, k).numpy().copy() for k in OUTPUT_FIELDS}

    def mismatch():
        return {
            k: int(np.sum(~np.isclose(getattr(out, k).numpy(), reference[k], equal_nan=True)))
            for k in OUTPUT_FIELDS
        }

    order = wp.clone(morton_order(arrays["cx"], arrays["cz"], scene.bounds))
    empty_vec4 = wp.empty(0, dtype=wp.vec4, device=dev)
    no_features = wp.empty(0, dtype=FeatureParams, device=dev)
    vehicles = [*(arrays[k] for k in FLEET_FIELDS), arrays["max_pitch"], arrays["max_roll"]]
    outputs = [getattr(out, k) for k in OUTPUT_FIELDS]
    rows = []

    def add(name, fn, note=""):
        s = bench.timed(fn, dev, a.repeats)
        rows.append(
            {"variant": name, "median_ms": 1e3 * s, "M_vehicles_per_s": n / s / 1e6, "note": note}
        )
        print(f"{name:58s} {1e3 * s:8.3f} ms  {n / s / 1e6:8.1f} M/s  {note}", flush=True)

    def kernel(features, block_dim=256):
        wp.launch(
            evaluate_kernel,
            dim=n,
            inputs=[ds.mesh.id, ds.top, ds.depth, features, ds.feature_grid, 1e-4, 16, 0,
                    *vehicles, empty_vec4, order],
            outputs=outputs,
            device=dev,
            block_dim=block_dim,
        )  # fmt: skip

    add("Evaluator.launch, multipass=False", lambda: ev.launch(arrays, out, scratch=scratch))
    scratch_pass = Scratch.allocate(n, dev)
    add("Evaluator.launch, multipass=True",
        lambda: ev_pass.launch(arrays, out, scratch=scratch_pass))  # fmt: skip
    mismatches = {"multipass": mismatch()}
    print("multipass vs one kernel, mismatching elements:", mismatches, flush=True)
    if dev.is_cuda:  # per-kernel GPU times of one multipass launch
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
        ev_pass.launch(arrays, out, scratch=scratch_pass)
        wp.timing_print(wp.timing_end())
    if not a.quick:  # the prototypes and variants behind RESULTS.md's breakdown
        add("morton_order alone", lambda: morton_order(arrays["cx"], arrays["cz"], scene.bounds,
                                                        (scratch.keys, scratch.order)))  # fmt: skip
        for bd in (64, 128, 256):
            add(f"evaluate_kernel alone, block_dim={bd}", lambda bd=bd: kernel(ds.features, bd))
        add("evaluate_kernel, no features", lambda: kernel(no_features))
        y1 = wp.empty(n, dtype=float, device=dev)
        fl = [arrays[k] for k in ("cx", "cz", "heading_deg", "length", "width")]
        add("corner rays only, 1 thread/vehicle", lambda: wp.launch(
            corner_rays_1thread, dim=n, inputs=[ds.mesh.id, ds.top, ds.depth, *fl, order],
            outputs=[y1], device=dev))  # fmt: skip
        g4 = wp.empty((n, 4), dtype=float, device=dev)
        add("corner rays only, 4 threads/vehicle", lambda: wp.launch(
            corner_rays_4threads, dim=4 * n, inputs=[ds.mesh.id, ds.top, ds.depth, *fl, order, 0],
            outputs=[g4], device=dev))  # fmt: skip
        corner_g = g4.view(wp.vec4)

        def tables(special, fleet=vehicles, fleet_sorted=0):
            wp.launch(
                tables_from_corners,
                dim=n,
                inputs=[ds.mesh.id, ds.top, ds.depth, ds.features, ds.feature_grid, 1e-4, 16, 0,
                        special, *fleet, empty_vec4, order, corner_g, fleet_sorted],
                outputs=outputs,
                device=dev,
            )  # fmt: skip

        add("tables kernel reading corner heights", lambda: tables(1))
        add("tables kernel reading corner heights, no special", lambda: tables(0))

        def two_kernel():
            morton_order(arrays["cx"], arrays["cz"], scene.bounds, (scratch.keys, scratch.order))
            wp.launch(corner_rays_4threads, dim=4 * n, inputs=[ds.mesh.id, ds.top, ds.depth, *fl,
                      order, 0], outputs=[g4], device=dev)  # fmt: skip
            tables(1)

        add("two-kernel prototype (sort + corners x4 + tables)", two_kernel)
        mismatches["two_kernel"] = mismatch()
        print("two-kernel prototype vs Evaluator.launch, mismatching elements:", mismatches)
        sorted_fleet = wp.empty((8, n), dtype=float, device=dev)
        sorted_fields = [sorted_fleet[j] for j in range(8)]

        def gather():
            wp.launch(gather_fleet, dim=n, inputs=[order, *vehicles], outputs=[sorted_fleet],
                      device=dev)  # fmt: skip

        add("gather fleet into processing order", gather)

        def sorted_pipeline():
            morton_order(arrays["cx"], arrays["cz"], scene.bounds, (scratch.keys, scratch.order))
            gather()
            wp.launch(corner_rays_4threads, dim=4 * n, inputs=[ds.mesh.id, ds.top, ds.depth,
                      *sorted_fields[:5], order, 1], outputs=[g4], device=dev)  # fmt: skip
            tables(1, sorted_fields, 1)

        add("sorted pipeline (sort + gather + corners x4 + tables)", sorted_pipeline)
        add("  its tables kernel alone", lambda: tables(1, sorted_fields, 1))
        mismatches["sorted_pipeline"] = mismatch()
        print("sorted pipeline vs Evaluator.launch, mismatching elements:", mismatches)
    bench_rows, rays_per_vehicle = bench.bench_evaluate(scene, n, dev, a.repeats)
    for r in bench_rows:
        rows.append({"variant": r.name, "median_ms": 1e3 * r.median_s,
                     "M_vehicles_per_s": r.rate / 1e6, "note": r.note})  # fmt: skip
        print(f"{r.name:58s} {1e3 * r.median_s:8.3f} ms  {r.rate / 1e6:8.1f} M/s  {r.note}")
    resources = []
    if dev.is_cuda:
        for mod in ("warp_terrain.kernels.evaluate", "benchmarks.gpu_diagnose", __name__,
                    "warp_terrain.kernels.rays", "warp_terrain.kernels.sweep"):  # fmt: skip
            for r in kernel_resources(mod, dev):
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
