"""``launch``: evaluate on device arrays, the launch schedules against the bare-ray bound.

``vehicles`` random vehicles on ``scene`` (proving_ground), K = 16, Morton-sorted inside the launch; the
median of ``repeats`` synchronised runs after a warm-up, each as ms, vehicles/s and the
fraction of the bound:

* ``Evaluator.launch`` with one kernel (``multipass=False``), multi-pass (the CUDA default),
  and multi-pass with the special count read between passes 2 and 3
  (``MultiPass(wait_for_count=True)``, the schedule before the no-wait one: their difference
  is the host wait; the CPU default reads it there);
* ``bench.bench_evaluate``'s rows: ``evaluate_device``-style device arrays (the device's
  default and the other schedule), ``evaluate()`` from host arrays, and the **bound**: a bare
  ray kernel casting each vehicle's own ray count at its corners, sorted;
* how many decisions (status, branch, flags, feature, rays) of each multi-pass variant differ
  from the one kernel, and the largest difference of its floats [m or rad];
* on CUDA, the GPU time [ms] of every kernel, copy and library call of one multi-pass launch
  (``wp.timing``), summed by activity name.
"""

from __future__ import annotations

import numpy as np


def defaults(device, quick: bool) -> dict:
    if device.is_cuda:
        return {
            "scene": "proving_ground",
            "vehicles": 100_000 if quick else 1_000_000,
            "repeats": 7,
            "backend": "auto",
        }
    return {"scene": "proving_ground", "vehicles": 50_000 if quick else 1_000_000, "repeats": 3,
            "backend": "auto"}  # fmt: skip


def run(ctx) -> None:

    import warp_terrain as wt
    from warp_terrain import bench
    from warp_terrain.evaluator import Evaluator
    from warp_terrain.result import OUTPUT_FIELDS, DeviceResult
    from warp_terrain.schedules import MultiPass, Scratch

    dev, n, repeats = ctx.device, ctx.params["vehicles"], ctx.params["repeats"]
    scene = wt.Scene.load(ctx.params["scene"])
    if ctx.params["backend"] != "auto":  # one ray backend a run: -p backend=mesh
        scene = scene.with_ray_backend(ctx.params["backend"])
    fleet = bench.random_fleet(scene, n)
    arrays = bench.device_fleet(fleet, dev)
    out = DeviceResult.allocate(n, dev)

    one = Evaluator(scene, device=dev, sort=True, multipass=False)
    one.launch(arrays, out, scratch=Scratch.allocate(n, dev))
    reference = {k: getattr(out, k).numpy().copy() for k in OUTPUT_FIELDS}

    def differences(label: str) -> None:
        """Decisions not equal to the one kernel's, and the largest float difference."""
        decisions, largest = 0, 0.0
        for k in OUTPUT_FIELDS:
            got, ref = getattr(out, k).numpy(), reference[k]
            if np.issubdtype(ref.dtype, np.floating):
                both_nan = np.isnan(got) & np.isnan(ref)
                diff = np.where(both_nan, 0.0, np.abs(got.astype(float) - ref.astype(float)))
                largest = max(largest, float(np.nan_to_num(diff, nan=np.inf).max(initial=0.0)))
            else:
                decisions += int((got != ref).sum())
        ctx.record(f"{label}: decisions differing from one kernel", decisions, "vehicles")
        ctx.record(f"{label}: largest float difference from one kernel", largest, "m or rad")

    timed: list[tuple[str, float]] = []
    scratch = Scratch.allocate(n, dev)
    t = bench.timed(lambda: one.launch(arrays, out, scratch=scratch), dev, repeats)
    timed.append(("Evaluator.launch, one kernel (multipass=False)", t))
    passes = Evaluator(scene, device=dev, sort=True, multipass=True)
    scratch_pass = Scratch.allocate(n, dev)
    t = bench.timed(lambda: passes.launch(arrays, out, scratch=scratch_pass), dev, repeats)
    timed.append(("Evaluator.launch, multi-pass (multipass=True)", t))
    differences("multi-pass")
    waiting = Evaluator(scene, device=dev, sort=True, schedule=MultiPass(wait_for_count=True))
    scratch_wait = Scratch.allocate(n, dev)
    t = bench.timed(lambda: waiting.launch(arrays, out, scratch=scratch_wait), dev, repeats)
    timed.append(("Evaluator.launch, multi-pass, count read mid-way", t))
    differences("multi-pass, count read mid-way")

    if dev.is_cuda:
        activities = bench.gpu_times(lambda: passes.launch(arrays, out, scratch=scratch_pass))
        for name, ms in activities.items():
            ctx.record(f"GPU time of one multi-pass launch: {name}", ms, "ms")

    rows, rays_per_vehicle = bench.bench_evaluate(scene, n, dev, repeats)
    timed += [(f"{r.name} ({r.note})", r.median_s) for r in rows]
    bound = rows[-1].median_s  # the bare rays: each vehicle's ray count at its corners
    for label, seconds in timed:
        ctx.record(label, 1e3 * seconds, "ms")
        ctx.record(label, n / seconds, "vehicles/s")
        ctx.record(label, bound / seconds, "fraction of bound")
    ctx.record("rays cast per vehicle by the tables", rays_per_vehicle, "rays")
