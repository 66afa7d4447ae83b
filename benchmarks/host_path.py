"""``host-path``: where ``evaluate()`` from host arrays spends its host time (#21).

For ``vehicles`` random tanks on ``proving_ground``, each step of the call on its own, in
nanoseconds a vehicle (median of ``repeats``): ``Fleet.from_any`` (the checks, on ``workers``
threads), ``Result.empty`` plus the first touch of its pages (what a fresh result's copy-out
pays in page faults), the pipeline with the device work stubbed out (fills and copy-outs on
the host threads, the async copies queued), and the whole call. On CUDA the copy bound of
the same run (``copy_bound.py``) for comparison. The gap between the whole call and the copy
bound is what the host adds.
"""

from __future__ import annotations


def defaults(device, quick: bool) -> dict:
    return {"scene": "proving_ground", "vehicles": [1_000_000] if quick else [1_000_000, 16_000_000],
            "workers": ["all"], "repeats": 3 if quick else 5}  # fmt: skip


def run(ctx) -> None:
    import warp_terrain as wt

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    workers = ctx.cores if ctx.device.is_cuda else ctx.workers()[0]
    for n in p["vehicles"]:
        _one_size(ctx, scene, int(n), workers)


def _one_size(ctx, scene, n: int, workers: int) -> None:
    import numpy as np

    import warp_terrain as wt
    from warp_terrain import bench
    from warp_terrain.fleet import Fleet
    from warp_terrain.result import Result

    dev = ctx.device
    columns = bench.random_fleet(scene, n)
    fleet = Fleet.from_any(columns, workers=workers)

    def fresh_result() -> None:
        r = Result.empty(n)
        for a in vars(r).values():
            if isinstance(a, np.ndarray):
                a.fill(0)

    ev = wt.Evaluator(scene, device=dev.alias)
    stub = wt.Evaluator(scene, device=dev.alias)
    stub.enqueue = lambda *a, **k: None  # the device work left out
    out = Result.empty(n)
    rows = {
        "Fleet.from_any (checks)": lambda: Fleet.from_any(columns, workers=workers),
        "Result.empty + first touch": fresh_result,
        "pipeline, device work stubbed (fill, copy-out)": lambda: stub._run_pipelined(
            fleet, None, out, 1 << 22, workers, lambda k: None
        ),
        "evaluate(), whole call": lambda: ev.evaluate(columns, workers=workers),
    }
    for name, fn in rows.items():
        seconds = bench.timed(fn, dev, ctx.params["repeats"])  # warm-up, synchronised median
        ctx.record(name, 1e9 * seconds / n, "ns/vehicle", vehicles=n, workers=workers)
