"""Splitting a batch into contiguous shards for CPU worker threads (and device chunks), and
the threads that run them."""

from __future__ import annotations

import math
import os
import threading
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor

import numpy as np

#: Thread pools kept (one per distinct ``workers`` value, least recently used dropped first):
#: a process that calls with workers=1..64 keeps the threads of four pools, not of 64.
MAX_POOLS = 4

_pools: OrderedDict[int, ThreadPoolExecutor] = OrderedDict()
_pools_lock = threading.Lock()


def _forget_pools_in_child() -> None:
    """A forked child has none of the parent's threads: its pools start afresh (a pool whose
    threads were not forked would take work and never run it)."""
    global _pools_lock
    _pools.clear()
    _pools_lock = threading.Lock()


os.register_at_fork(after_in_child=_forget_pools_in_child)


def shard_bounds(n: int, chunk: int, workers: int, min_shard: int = 1) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges covering ``range(n)``: none longer than ``chunk``, and at least
    ``workers`` of them when every shard can still hold ``min_shard`` items."""
    if n <= 0:
        return []
    pieces = max(math.ceil(n / chunk), min(workers, math.ceil(n / min_shard)), 1)
    edges = np.linspace(0, n, pieces + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def worker_pool(workers: int) -> ThreadPoolExecutor:
    """A pool of ``workers`` threads kept for later calls, so a batch does not start its
    threads anew (~0.1 ms a thread). At most ``MAX_POOLS`` pools (one per size) are kept, the
    least recently used dropped first; a dropped pool's threads end once no caller holds it
    (a caller using it meanwhile is not disturbed). Tasks must not wait on tasks of the same
    pool; concurrent callers share its threads."""
    with _pools_lock:
        pool = _pools.get(workers)
        if pool is None:
            pool = _pools[workers] = ThreadPoolExecutor(workers, thread_name_prefix="warp_terrain")
        _pools.move_to_end(workers)
        while len(_pools) > MAX_POOLS:
            # no shutdown(): a caller may still be mapping on it. Its threads hold only a weak
            # reference to it and exit when it is collected.
            _pools.popitem(last=False)
        return pool


#: Fewest items of one column worth a host thread of their own (fleet checks, the CUDA
#: pipeline's fills and copy-outs).
MIN_PART = 1 << 16


def part_bounds(m: int, parts: int, min_part: int = MIN_PART) -> list[tuple[int, int]]:
    """``[a, b)`` ranges covering ``range(m)`` for host threads: at most ``parts``, each of at
    least ``min_part`` items (one range when ``m`` is small)."""
    if m <= 0:
        return []
    k = max(1, min(parts, m // max(min_part, 1)))
    edges = [m * i // k for i in range(k + 1)]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
