"""``tune``: the CUDA launch settings of #21, swept in one run.

* ``part=pipeline``: the host pipeline's ``SLOTS``, ``MIN_PIECES`` and ``MAX_PIECE``
  (:mod:`warp_terrain.transfer`) on :meth:`Evaluator.evaluate` from host arrays. For every
  combination and fleet size the module's constants are set and the evaluator's pipeline
  dropped (the next call allocates the slots anew: that first call is the warm-up); metric:
  ``evaluate(), host arrays, pipeline`` [vehicles/s] with the pieces the call was cut into.
* ``part=blocks``: threads a block of each kernel role of :data:`warp_terrain.blocks.BLOCK_DIM`
  (one role changed at a time, the others at their values): ``Evaluator.launch`` on 1 M
  device-array vehicles (the one kernel for ``evaluate``, the multi-pass launch for the
  passes), ``ray_heights_device`` on ``rays`` points for ``rays``, a sweep of ``routes`` x
  ``steps`` for ``sweep``. The warm-up call compiles the module at that block size. A block
  size a kernel cannot launch at (too many registers) is recorded as ``failed``.

* ``part=sort``: the Morton sort on or off (``ordering.sort_pays`` decides it for ``None``):
  ``ray_heights_device`` on ``rays`` points and ``Evaluator.launch`` on 1 M vehicles (one
  kernel and multi-pass), each with ``sort=False`` and ``sort=True``.

The module values are restored after. CUDA only.
"""

from __future__ import annotations

import sys


def defaults(device, quick: bool) -> dict:
    return {
        "scene": "proving_ground",
        "part": ["sort", "pipeline", "blocks"],
        "vehicles": [1_000_000] if quick else [1_000_000, 16_000_000],
        "slots": [2, 3, 4],
        "min_pieces": [2, 4, 8],
        "max_piece": [1 << 20, 1 << 22],
        "roles": [
            "evaluate",
            "corner_rays",
            "ordinary",
            "sample_rays",
            "special",
            "rays",
            "sweep",
        ],  # fmt: skip
        "blocks": [64, 128, 256],
        "rays": 16_000_000,
        "routes": 100_000,
        "steps": 50,
        "backend": ["auto"],
        "repeats": 3 if quick else 5,
    }


def run(ctx) -> None:
    from .suite import Skip

    if not ctx.device.is_cuda:
        raise Skip("the settings tuned here are CUDA's (the CPU evaluates in shards)")
    import warp_terrain as wt

    scene = wt.Scene.load(ctx.params["scene"])
    for backend, sc in ctx.scenes(scene):
        if "sort" in ctx.params["part"]:
            tune_sort(ctx, sc, backend)
        if "pipeline" in ctx.params["part"]:
            tune_pipeline(ctx, sc, backend)
        if "blocks" in ctx.params["part"]:
            tune_blocks(ctx, sc, backend)


def tune_pipeline(ctx, scene, backend: str) -> None:
    import warp_terrain as wt
    from warp_terrain import bench, transfer

    p = ctx.params
    saved = transfer.SLOTS, transfer.MIN_PIECES, transfer.MAX_PIECE
    ev = wt.Evaluator(scene, device=ctx.device.alias)
    try:
        for n in p["vehicles"]:
            fleet = bench.random_fleet(scene, int(n))
            for slots in p["slots"]:
                for pieces in p["min_pieces"]:
                    for max_piece in p["max_piece"]:
                        transfer.SLOTS, transfer.MIN_PIECES = int(slots), int(pieces)
                        transfer.MAX_PIECE = int(max_piece)
                        ev._pipeline = None  # slots made anew at the warm-up call
                        call = lambda f=fleet: ev.evaluate(f)  # noqa: E731
                        seconds = bench.timed(call, ctx.device, p["repeats"])
                        made = (ev.last_transfer or {}).get("pieces", 0)
                        ctx.record("evaluate(), host arrays, pipeline", n / seconds, "vehicles/s",
                                   vehicles=int(n), slots=int(slots), min_pieces=int(pieces),
                                   max_piece=int(max_piece), pieces=made,
                                   backend=backend)  # fmt: skip
    finally:
        transfer.SLOTS, transfer.MIN_PIECES, transfer.MAX_PIECE = saved
        ev._pipeline = None


def launch_inputs(ctx, scene, n: int = 1_000_000):
    """``(arrays, out, scratch, xz)`` on the device: ``Evaluator.launch``'s fleet of n random
    vehicles, its outputs and working arrays, and ``rays`` random query points (local)."""
    import numpy as np
    import warp as wp

    import warp_terrain as wt
    from warp_terrain import bench
    from warp_terrain.schedules import Scratch

    dev = ctx.device.alias
    arrays = bench.device_fleet(bench.random_fleet(scene, n), dev)
    origin = np.asarray(scene.local_origin, dtype=np.float64)[[0, 2]]
    xz = wp.array(bench.random_points(scene, ctx.params["rays"]) - origin, dtype=float, device=dev)
    return arrays, wt.DeviceResult.allocate(n, dev), Scratch.allocate(n, dev), xz


def tune_sort(ctx, scene, backend: str) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    p, dev, n = ctx.params, ctx.device.alias, 1_000_000
    arrays, out, scratch, xz = launch_inputs(ctx, scene, n)
    for sort in (False, True):
        call = lambda s=sort: wt.ray_heights_device(scene, xz, sort=s)  # noqa: E731
        seconds = bench.timed(call, dev, p["repeats"])
        ctx.record("ray_heights_device, sort", p["rays"] / seconds, "rays/s", sort=sort,
                   backend=backend)  # fmt: skip
        for multipass in (False, True):
            ev = wt.Evaluator(scene, device=dev, sort=sort, multipass=multipass)
            call = lambda ev=ev: ev.launch(arrays, out, scratch=scratch)  # noqa: E731
            seconds = bench.timed(call, dev, p["repeats"])
            ctx.record("Evaluator.launch, sort", n / seconds, "vehicles/s", sort=sort,
                       multipass=multipass, backend=backend)  # fmt: skip


def tune_blocks(ctx, scene, backend: str) -> None:
    import warp_terrain as wt
    from warp_terrain import bench, blocks

    p, dev, n = ctx.params, ctx.device.alias, 1_000_000
    arrays, out, scratch, xz = launch_inputs(ctx, scene, n)
    one = wt.Evaluator(scene, device=dev, sort=True, multipass=False)
    multi = wt.Evaluator(scene, device=dev, sort=True, multipass=True)
    routes = wt.Routes.random(scene, p["routes"], seed=1)
    work = {  # role -> (call, items a call, unit)
        "evaluate": (lambda: one.launch(arrays, out, scratch=scratch), n, "vehicles/s"),
        "rays": (lambda: wt.ray_heights_device(scene, xz), p["rays"], "rays/s"),
        "sweep": (
            lambda: wt.sweep(scene, routes, steps=p["steps"], dt=0.2, device=dev),
            p["routes"] * p["steps"],
            "route-steps/s",
        ),
    }
    for role in ("corner_rays", "ordinary", "sample_rays", "special"):
        work[role] = (lambda: multi.launch(arrays, out, scratch=scratch), n, "vehicles/s")
    saved = dict(blocks.BLOCK_DIM)
    try:
        for role in p["roles"]:
            call, items, unit = work[role]
            for bd in p["blocks"]:
                blocks.BLOCK_DIM.update(saved, **{role: int(bd)})
                try:
                    seconds = bench.timed(call, dev, p["repeats"])
                except Exception as e:  # noqa: BLE001 - a block this kernel cannot launch at
                    print(f"tune: {role} block_dim={bd}: {e}", file=sys.stderr)
                    ctx.record(f"{role} at block_dim", 0.0, "failed", role=role, block_dim=int(bd),
                               backend=backend)  # fmt: skip
                    continue
                ctx.record(f"{role} at block_dim", items / seconds, unit, role=role,
                           block_dim=int(bd), backend=backend)  # fmt: skip
    finally:
        blocks.BLOCK_DIM.clear()
        blocks.BLOCK_DIM.update(saved)
