"""Morton ordering of query points / vehicle centres on the device (no host round trip)."""

from __future__ import annotations

import warp as wp

from .kernels.morton import morton_keys_kernel

#: Below this many queries the sort costs more than the coherence it buys (benchmarks/).
SORT_MIN_COUNT = 8192


def sort_pays(
    n: int,
    sort: bool | None,
    device,
    heightfield: bool,
    one_kernel: bool = False,
    objects: bool = False,
) -> bool:
    """Visit n queries in Morton order? ``sort`` if given; else (``None``) where the sort buys
    more coherence than it costs, for n >= :data:`SORT_MIN_COUNT`: a BVH walk always; a
    heightfield's O(1) lookup only for the one-kernel table launch on CUDA (``one_kernel``:
    neighbours in a warp then take the same table branches; 0.74 vs 0.43 G vehicles/s on an
    H100). Otherwise a heightfield is not sorted: one CPU thread gained 8-12% unsorted, and on
    CUDA the keys and radix sort (~2 ms for 16 M points) cost more than the sorted grid reads
    save (rays 22.6 vs 5.9 G/s, the multi-pass launch 1.82 vs 1.55 G vehicles/s: docs/notes.md,
    "GPU run (#21)"). A scene with ``objects`` (SPEC §12) is sorted on the CPU: the collision
    test's grid reads are then coherent too (one thread, proving_ground + 10 k buildings +
    100 k trees: 2.2-2.9 -> 1.7-2.2 µs a vehicle with the sort's cost; docs/notes.md
    "Objects (#24): wired"); on CUDA that is not measured yet."""
    if sort is not None:
        return bool(sort) and n > 1
    if n < SORT_MIN_COUNT:
        return False
    return not heightfield or (one_kernel and device.is_cuda) or (objects and not device.is_cuda)


def routes_sort_pays(device, sort: bool | None = None) -> bool:
    """Step a sweep's routes in the Morton order of their centres, re-sorted before each
    chunk of steps (``sweep.local``)? ``sort`` if given; else on CUDA: threads of a warp then
    read the same heightfield cells and object grid entries and take the same branches (H100,
    proving_ground, 1 M routes: bare 314 -> 398 M route-steps/s, among 10 k buildings + 100 k
    trees 223 -> 313 M). On a 2-core CPU it gained nothing (4,000 routes stay in cache)."""
    if sort is not None:
        return bool(sort)
    return device.is_cuda


def morton_scale(bounds: tuple[tuple[float, float], tuple[float, float]]) -> tuple[float, ...]:
    """``(x0, z0, inv_cell)`` of ``morton_code``: the grid origin [m] and cells per metre that
    spread ``bounds`` ``((xmin, zmin), (xmax, zmax))`` over the codes' 15 bits per axis."""
    (x0, z0), (x1, z1) = bounds
    extent = max(x1 - x0, z1 - z0, 1e-6)
    return float(x0), float(z0), 32767.0 / extent


def morton_order(
    x: wp.array,
    z: wp.array,
    bounds: tuple[tuple[float, float], tuple[float, float]],
    scratch: tuple[wp.array, wp.array] | None = None,
) -> wp.array:
    """Device ``int32`` permutation visiting points (x[i], z[i]) in Morton order.

    Args:
        x, z: (n,) float32 arrays on one device.
        bounds: ``((xmin, zmin), (xmax, zmax))`` the codes are quantised over [m].
        scratch: optional preallocated ``(keys, order)`` int32 arrays of length >= 2n.

    Returns:
        (n,) int32 view of the sorted order.
    """
    n = x.shape[0]
    dev = x.device
    x0, z0, inv_cell = morton_scale(bounds)
    if scratch is None or scratch[0].shape[0] < 2 * n:
        scratch = (wp.empty(2 * n, dtype=int, device=dev), wp.empty(2 * n, dtype=int, device=dev))
    keys, order = scratch
    wp.launch(
        morton_keys_kernel,
        dim=n,
        inputs=[x, z, x0, z0, inv_cell],
        outputs=[keys, order],
        device=dev,
    )
    wp.utils.radix_sort_pairs(keys, order, n)
    return order[:n]
