"""The PCIe copy bound of the CUDA host path, measured in the same run (``evaluate`` and
``batch`` record it): pinned host<->device bandwidth and the bytes a vehicle crosses.

Not a benchmark of its own (no ``defaults``/``run``): helpers of those two. Uses only Warp,
``bench.timed`` and the arrays of the call, so ``--baseline`` revisions get the same bound.
"""

from __future__ import annotations

#: Bytes of the buffer the bandwidth is timed on (256 MiB: far past any launch latency).
BANDWIDTH_BYTES = 256 << 20
BANDWIDTH_REPEATS = 7


def pinned_bandwidth(device, nbytes: int = BANDWIDTH_BYTES, repeats: int = BANDWIDTH_REPEATS):
    """Host->device and device->host bandwidth [B/s] of one ``nbytes`` ``wp.copy`` between a
    pinned host buffer and a device buffer: the median of ``repeats``, each synchronised."""
    import warp as wp

    from warp_terrain import bench

    host = wp.empty(nbytes, dtype=wp.uint8, device="cpu", pinned=True)
    dev = wp.empty(nbytes, dtype=wp.uint8, device=device)
    host.numpy()[:] = 1  # touch the pages

    def rate(dst, src) -> float:
        return nbytes / bench.timed(lambda: wp.copy(dst, src), device, repeats)

    return rate(dev, host), rate(host, dev)


def bytes_per_vehicle(scene, fleet: dict, result, n: int) -> tuple[float, float, str]:
    """(bytes in, bytes out) a vehicle of the last CUDA host-path call and where they came
    from: the evaluator's ``last_transfer`` (what its pipeline copied), else the call's
    arrays (float32 kernel columns of the fleet's length, every output array's row)."""
    cache = getattr(scene, "_device_cache", {}).get("evaluators")
    ev = next(reversed(cache.values())) if cache else None
    moved = getattr(ev, "last_transfer", None)
    if moved and moved.get("vehicles") == n:
        return moved["bytes_in"] / n, moved["bytes_out"] / n, "pipeline"
    import numpy as np

    columns = [v for v in fleet.values() if np.size(v) == n]
    inputs = 4 * len(columns)  # each as the kernels' float32
    outputs = sum(
        a.itemsize * a[0].size for a in vars(result).values() if isinstance(a, np.ndarray)
    )
    return float(inputs), float(outputs), "arrays"


def record_copy_bound(ctx, scene, fleet: dict, result, n: int, seconds: float, **params) -> None:
    """Record the bandwidths, bytes a vehicle, the copy bound (H2D then D2H: n·in/H2D +
    n·out/D2H) and the duplex bound (max of the two) [vehicles/s], and the call's rate as a
    fraction of each."""
    h2d, d2h = pinned_bandwidth(ctx.device)
    b_in, b_out, source = bytes_per_vehicle(scene, fleet, result, n)
    serial = n * b_in / h2d + n * b_out / d2h
    duplex = max(n * b_in / h2d, n * b_out / d2h)
    ctx.record("pinned host->device copy, 256 MiB", h2d / 1e9, "GB/s", **params)
    ctx.record("pinned device->host copy, 256 MiB", d2h / 1e9, "GB/s", **params)
    ctx.record("bytes in a vehicle (host->device)", b_in, "B", source=source, **params)
    ctx.record("bytes out a vehicle (device->host)", b_out, "B", source=source, **params)
    ctx.record("copy bound (H2D + D2H)", n / serial, "vehicles/s", **params)
    ctx.record("duplex copy bound (max of H2D, D2H)", n / duplex, "vehicles/s", **params)
    ctx.record("evaluate() host arrays / copy bound", serial / seconds, "fraction of bound",
               **params)  # fmt: skip
    ctx.record("evaluate() host arrays / duplex copy bound", duplex / seconds,
               "fraction of bound", **params)  # fmt: skip
