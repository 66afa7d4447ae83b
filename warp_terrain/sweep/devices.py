"""One sweep over several devices: consecutive route shards, one thread per device."""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..device_scene import resolve_device
from ..executor import Executor
from ..options import SweepOptions, check_workers
from ..progress import reporting
from ..warp_init import init as init_warp
from .local import run_local
from .result import SweepResult, merge_results
from .routes import Routes


def device_list(device) -> list:
    """``device`` as a list of Warp devices: one, a list/tuple of them, or ``"cuda:all"``."""
    if isinstance(device, (list, tuple)):
        if not device:
            raise ValueError("device list is empty")
        return [resolve_device(d) for d in device]
    if device == "cuda:all":
        init_warp()
        cuda = [d for d in wp.get_devices() if d.is_cuda]
        if not cuda:
            raise ValueError('device "cuda:all": no CUDA device here')
        return cuda
    return [resolve_device(device)]


def sweep_devices(
    scene, routes: Routes, devices: list, progress, options: SweepOptions
) -> SweepResult:
    """One sweep over several devices: consecutive route shards, one thread per device.

    Route ids travel with the shards and every draw depends on (seed, route id, step), so the
    merged result equals a one-device run on the same kind of device. CPU entries share the
    cores: each gets ``workers // (number of CPU entries)`` threads (at least 1).
    """
    n = len(routes)
    if n < len(devices):  # fewer routes than devices: one route a device, the rest idle
        devices = devices[: max(n, 1)]
    edges = np.linspace(0, n, len(devices) + 1).round().astype(int)
    n_cpu = len({d.alias for d in devices if not d.is_cuda})
    cpu_workers = max(1, check_workers(options.workers) // max(n_cpu, 1))

    def run_shard(k: int) -> SweepResult:
        done = [0]

        def shard_progress(total_done: int) -> None:
            report(total_done - done[0])
            done[0] = total_done

        shard_options = options.replace(workers=None if devices[k].is_cuda else cpu_workers)
        shard = routes[int(edges[k]) : int(edges[k + 1])]
        return run_local(scene, shard, devices[k], shard_options, shard_progress)

    # one thread per distinct device (a lane); a device named twice runs its shards one
    # after the other (a CUDA stream captures one graph at a time)
    start = time.perf_counter()
    with reporting(progress, n * options.steps) as report:
        parts = Executor(what="device shard of routes").run_lanes(
            run_shard, range(len(devices)), [d.alias for d in devices]
        )
    result = merge_results(parts, time.perf_counter() - start)
    result.device = ",".join(d.alias for d in devices)
    return result
