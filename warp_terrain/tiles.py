"""Spatial tiles for CPU worker threads: a batch cut into Morton-key ranges of about equal size.

Warp's CPU backend runs a launch on one thread, so a CPU batch is split among threads. Cut by
*input* range, every shard of a scattered fleet is a sparse sample of the whole terrain, and each
thread's consecutive vehicles share few BVH nodes in cache. Cut by *space*, each thread walks a
compact patch as densely as one thread walking the whole batch.

The cut is parallel sorting by regular sampling (PSRS), so no step is serial over the batch:

1. each of ``runs`` input ranges is Morton-sorted on its own thread (a Warp kernel writes the
   ranks ``key << 32 | index``, NumPy sorts them; both release the GIL, and few Python steps
   a thread keep the GIL hand-offs few: on a 16-core VM they cost more than the work);
2. evenly spaced samples of the sorted runs give ``tiles - 1`` splitters (tiny, serial);
3. tile t is the union over runs of the vehicles between splitters t - 1 and t, re-sorted on the
   thread that evaluates it.

Vehicles are sorted by the int64 rank ``key << 32 | index``: ties in the Morton key (many
vehicles at one spot) are broken by input index, so a fleet of configurations at a single
point still splits into equal tiles, and every rank is distinct (no stable sort needed).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

from .executor import shard_bounds
from .kernels.morton import morton_ranks_kernel
from .ordering import morton_scale

#: Samples taken from each sorted run to choose the splitters (PSRS's regular sample).
SAMPLES_PER_RUN = 1024


@dataclass(repr=False)
class Tile:
    """The vehicles of one tile as pieces of the sorted runs.

    Attributes:
        pieces: one sorted int64 rank array ``key << 32 | index`` per run (``index`` counts
            from the batch's first vehicle).
    """

    pieces: list[np.ndarray]

    def __len__(self) -> int:
        return sum(len(p) for p in self.pieces)

    def __repr__(self) -> str:  # what an error note names (executor.describe)
        return f"Tile of {len(self)} vehicles in {len(self.pieces)} sorted runs"

    def order(self, device) -> wp.array:
        """(m,) int32 Morton processing order of the tile's vehicles, made on this thread
        (NumPy's stable sort merges the pieces, which are sorted runs, without the GIL)."""
        ranks = np.concatenate(self.pieces)
        ranks.sort(kind="stable")
        return wp.array(ranks.astype(np.int32), dtype=int, device=device, copy=False)


def sorted_run(x: wp.array, z: wp.array, bounds, start: int, stop: int) -> np.ndarray:
    """Step 1 for points [start, stop) of the CPU arrays ``x``, ``z`` (float32 [m]).

    Returns:
        (stop - start,) sorted int64 ranks ``key << 32 | index`` (int32 Morton key, batch
        index); the low 32 bits are the index.
    """
    x0, z0, inv_cell = morton_scale(bounds)
    ranks = wp.empty(stop - start, dtype=wp.int64, device=x.device)
    wp.launch(
        morton_ranks_kernel,
        dim=stop - start,
        inputs=[x[start:stop], z[start:stop], x0, z0, inv_cell, start],
        outputs=[ranks],
        device=x.device,
    )
    ranks = ranks.numpy()  # a view: two GIL round trips a run, the kernel and the sort
    ranks.sort()
    return ranks


def guided_weights(workers: int, rounds: int = 4) -> np.ndarray:
    """Relative tile sizes for ``workers`` threads taking tiles in order: ``rounds`` rounds of
    ``workers`` tiles, each round half the size of the one before (guided self-scheduling).
    The big tiles keep the Python per tile few; the small last ones keep the threads' finishing
    times close whatever the tiles' costs (vehicles on features cost more)."""
    return np.repeat(0.5 ** np.arange(rounds), workers)


def spatial_tiles(
    x: wp.array,
    z: wp.array,
    bounds,
    weights: Sequence[float],
    runs: int,
    parallel_map: Callable[[Callable, Iterable], Iterable],
) -> list[Tile]:
    """Cut the n points of CPU arrays ``x``, ``z`` into Morton-key ranges of relative sizes
    ``weights`` (in Morton order).

    Args:
        x, z: (n,) float32 CPU arrays [m] (vehicle centres).
        bounds: ``((xmin, zmin), (xmax, zmax))`` the Morton codes are quantised over [m].
        weights: relative tile sizes (tile t gets about ``n * weights[t] / sum(weights)``
            points, up to the sampling's resolution of ``n / (runs * SAMPLES_PER_RUN)``).
        runs: input ranges sorted concurrently in step 1 (one per worker thread).
        parallel_map: ``ThreadPoolExecutor.map`` or ``map``.

    Returns:
        ``len(weights)`` tiles (some may be empty) that together hold every index of
        ``range(n)`` once.
    """
    n = x.shape[0]
    ranges = shard_bounds(n, n, runs)
    sorted_runs = list(parallel_map(lambda r: sorted_run(x, z, bounds, *r), ranges))  # step 1
    sample = np.sort(
        np.concatenate(
            [
                ranks[np.linspace(0, len(ranks) - 1, SAMPLES_PER_RUN).round().astype(int)]
                for ranks in sorted_runs
            ]
        )
    )
    ends = np.cumsum(np.asarray(weights, dtype=float))
    quantiles = ends[:-1] / ends[-1]
    splitters = sample[np.minimum((quantiles * len(sample)).astype(int), len(sample) - 1)]  # 2
    cuts = [
        np.concatenate([[0], np.searchsorted(ranks, splitters), [len(ranks)]])
        for ranks in sorted_runs
    ]
    return [
        Tile([ranks[c[t] : c[t + 1]] for ranks, c in zip(sorted_runs, cuts, strict=True)])
        for t in range(len(weights))
    ]  # step 3's pieces
