"""``batch``: one ``evaluate()`` call on a batch larger than one launch, from host arrays.

``vehicles`` random vehicles on proving_ground (100 M on CUDA: 16 M-vehicle chunks, host<->
device copies and host-side fleet checks included; 10 M on the CPU, 1 M a launch, ``workers``
threads). Records the median call [s] and vehicles/s (after one warm-up call), how many
vehicles ended in each status (the same random fleet gives the same counts on every device),
and the process's peak resident memory; on CUDA the copy bound of the same run and the call
as a fraction of it (``copy_bound.py``).
"""

from __future__ import annotations

import resource


def defaults(device, quick: bool) -> dict:
    if device.is_cuda:
        vehicles = 2_000_000 if quick else 100_000_000
    else:
        vehicles = 500_000 if quick else 10_000_000
    return {"scene": "proving_ground", "vehicles": vehicles, "workers": ["all"], "repeats": 1}


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    from .copy_bound import record_copy_bound

    p = ctx.params
    scene = wt.Scene.load(ctx.params["scene"])
    fleet = bench.random_fleet(scene, p["vehicles"])
    last = {}
    for w in ctx.workers():

        def call(w=w):
            last["result"] = wt.evaluate(scene, fleet, device=ctx.device.alias, workers=w)

        seconds = bench.timed(call, ctx.device, p["repeats"])
        ctx.record("evaluate(), host arrays, one call", seconds, "s", workers=w)
        ctx.record("evaluate(), host arrays, one call", p["vehicles"] / seconds, "vehicles/s",
                   workers=w)  # fmt: skip
        if ctx.device.is_cuda:
            record_copy_bound(ctx, scene, fleet, last["result"], p["vehicles"], seconds,
                              workers=w)  # fmt: skip
        for status, count in last["result"].counts()["status"].items():
            ctx.record(f"vehicles with status {status}", count, "vehicles", workers=w)
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    ctx.record("peak resident memory of the process", peak_kib / 2**20, "GiB")
