"""Splitting a batch into contiguous shards for CPU worker threads (and device chunks)."""

from __future__ import annotations

import math

import numpy as np


def shard_bounds(n: int, chunk: int, workers: int, min_shard: int = 1) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges covering ``range(n)``: none longer than ``chunk``, and at least
    ``workers`` of them when every shard can still hold ``min_shard`` items."""
    if n <= 0:
        return []
    pieces = max(math.ceil(n / chunk), min(workers, math.ceil(n / min_shard)), 1)
    edges = np.linspace(0, n, pieces + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
