"""``interact``: an interacting sweep (SPEC §12, ``interact=True``) against the same routes
not interacting (#24 item 3; target: >= 0.5 of the non-interacting rate on the CPU).

A small scene: ``side`` x ``side`` m of gently rolling ground on a 10 m grid (seed 0);
``routes`` routes from ``Routes.random(apart=True)`` (distinct cells a footprint diagonal
wide, as ``--interact`` draws them), 5 m/s, 5° heading noise, 45° block turns, ``steps``
steps of 0.2 s, no trajectory. The two sweeps are timed in alternating ``rounds`` (this
machine is shared: interleaving keeps a slow spell from landing on one side), each the
median of ``repeats`` after a warm-up. Records: both rates [route-steps/s] per round, the
ratio of their medians, and the share of steps blocked by another route; on CUDA also the
GPU activity (kernels, copies, memsets) of one call of each against its wall time (a call
whose GPU share is small is bound by the host).
"""

from __future__ import annotations

import statistics
import time


def defaults(device, quick: bool) -> dict:
    routes, steps = (10_000, 10) if quick else (100_000, 20)
    return {"routes": routes, "steps": steps, "side": 4000.0, "workers": ["all"],
            "rounds": 3, "repeats": 3}  # fmt: skip


def scene(side: float):
    """The benchmark's scene (see the module doc)."""
    import numpy as np

    import warp_terrain as wt

    m = int(side / 10.0) + 1
    x = np.linspace(0.0, 1.0, m)
    rng = np.random.default_rng(0)
    h = 3.0 * np.sin(6 * x)[:, None] * np.cos(5 * x)[None, :] + 0.3 * rng.standard_normal((m, m))
    return wt.Scene.from_heightmap(h.astype(np.float32), 10.0, name="rolling")


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench

    p = ctx.params
    sc = scene(p["side"])
    routes = wt.Routes.random(sc, p["routes"], seed=0, heading_noise_deg=5.0, apart=True)
    route_steps = p["routes"] * p["steps"]
    for w in ctx.workers():
        rates = {False: [], True: []}

        def sweep(interact: bool, w=w):
            return wt.sweep(sc, routes, steps=p["steps"], dt=0.2, seed=0, interact=interact,
                            device=ctx.device.alias, workers=w)  # fmt: skip

        for _ in range(p["rounds"]):
            for interact in (False, True):
                seconds = bench.timed(lambda i=interact: sweep(i), ctx.device, p["repeats"])
                rates[interact].append(route_steps / seconds)
        for interact, label in ((False, "not interacting"), (True, "interacting")):
            for k, rate in enumerate(rates[interact]):
                ctx.record(f"sweep(), {label}", rate, "route-steps/s", workers=w, round=k)
        ratio = statistics.median(rates[True]) / statistics.median(rates[False])
        ctx.record("interacting / not interacting (medians)", ratio, "x", workers=w)
        if ctx.device.is_cuda:  # where a call's wall time goes: the GPU's share of it
            for interact, label in ((False, "not interacting"), (True, "interacting")):
                start = time.perf_counter()
                busy = sum(bench.gpu_times(lambda i=interact: sweep(i)).values())
                wall = 1e3 * (time.perf_counter() - start)
                ctx.record(f"sweep(), {label}: GPU activity of one call", busy, "ms", workers=w,
                           wall_ms=wall)  # fmt: skip
        res = sweep(True)
        ctx.record("steps blocked by another route", 100.0 * res.blocked_collision.sum()
                   / res.route_steps, "%", workers=w)  # fmt: skip
