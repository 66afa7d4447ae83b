"""A CPU thread's contiguous copies of its tiles' vehicles (the evaluator's tiled path).

A tile's vehicles are scattered over the chunk's columns in Morton order. The tables read ~6
input columns and write ~10 outputs a vehicle; at permuted indices those reads and writes
missed the cache more than the rest of a vehicle cost (docs/notes.md "Objects speed"). So a
thread copies the tile's rows into its own contiguous buffers, runs the tables over them in
input order and puts the outputs back: two launches, each over all columns at once
(``kernels/rows.py`` ``copy_columns_kernel``), into buffers made once a
thread. On the CPU every launch and allocation is a ctypes call that lets go of the GIL, and
with many threads each hand-off costs more than a small copy (tiles.py's module doc).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import warp as wp

from .kernels.rows import copy_columns_kernel
from .outputs import OUTPUT_FIELDS
from .result import DeviceResult
from .schedules import KERNEL_FLEET_FIELDS


class Columns:
    """Arrays as ``copy_columns_kernel`` reads them: their data pointers, vec4 ones first
    (``wide`` of them; the others 4-byte scalars), and the rows every one holds (the
    shortest)."""

    def __init__(self, arrays: Sequence[wp.array], device) -> None:
        wide = [a for a in arrays if a.dtype == wp.vec4]
        narrow = [a for a in arrays if a.dtype != wp.vec4]
        if any(wp.types.type_size_in_bytes(a.dtype) != 4 for a in narrow):
            raise TypeError("columns must hold vec4 or 4-byte scalars")
        self.arrays = wide + narrow  # kept alive: the kernels hold only their pointers
        ptrs = np.array([a.ptr for a in self.arrays], np.uint64)
        self.ptrs = wp.array(ptrs, dtype=wp.uint64, device=device)
        self.wide = len(wide)
        self.rows = min(a.shape[0] for a in arrays)

    def __len__(self) -> int:
        return len(self.arrays)


class TileCopies:
    """One thread's buffers for tiles of up to ``capacity`` vehicles of one chunk.

    Args:
        fleet: the chunk's kernel fleet arrays (``KERNEL_FLEET_FIELDS``; length n or 1).
        out: the chunk's outputs (n rows).
        previous: the chunk's (n,) vec4 previous heights, or None.

    Attributes:
        fleet, out, previous: the copies (columns of length 1 are the chunk's own, shared).
    """

    def __init__(self, fleet: dict, out: DeviceResult, previous, capacity: int, device) -> None:
        taken = [k for k in KERNEL_FLEET_FIELDS if fleet[k].shape[0] > 1]
        self.fleet = dict(fleet)
        for k in taken:
            self.fleet[k] = wp.empty(capacity, dtype=fleet[k].dtype, device=device)
        self.previous = None
        if previous is not None:
            self.previous = wp.empty(capacity, dtype=previous.dtype, device=device)
        self.out = DeviceResult.allocate(capacity, device)
        src = [fleet[k] for k in taken] + ([previous] if previous is not None else [])
        dst = [self.fleet[k] for k in taken] + ([self.previous] if previous is not None else [])
        self._take = (Columns(src, device), Columns(dst, device)) if src else None
        self._put = (
            Columns([getattr(self.out, k) for k in OUTPUT_FIELDS], device),
            Columns([getattr(out, k) for k in OUTPUT_FIELDS], device),
        )
        self.device = device

    def take(self, rows: wp.array) -> None:
        """Copy the chunk's rows ``rows`` (int32, processing order) into rows 0.. of the copies."""
        if self._take is not None:
            self._launch(self._take, rows, gather=1)

    def put(self, rows: wp.array) -> None:
        """Put the copies' outputs 0.. back into the chunk's rows ``rows``."""
        self._launch(self._put, rows, gather=0)

    def _launch(self, columns: tuple[Columns, Columns], rows: wp.array, gather: int) -> None:
        src, dst = columns
        assert src.wide == dst.wide  # the same dtypes, in the same order
        wp.launch(copy_columns_kernel, dim=len(src),
                  inputs=[src.ptrs, src.rows, src.wide, rows, gather],
                  outputs=[dst.ptrs, dst.rows], device=self.device)  # fmt: skip
