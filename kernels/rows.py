"""Rows of an array in another order on the device: ``dst[i] = src[rows[i]]``.

The interacting sweep (``warp_terrain/sweep/interact.py``) keeps its routes in the Morton order
of their starts on the device; these gathers put the caller's rows into that order and the
results back, without a round trip through host memory (a structured NumPy gather of 100 k
route states cost ~4 ms of host time against the whole GPU step loop's ~5 ms). A CPU tile
(``warp_terrain/evaluator.py``) copies all its vehicles' columns in one launch each way
(``copy_columns_kernel``): on the CPU every launch is a GIL hand-off.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def take_rows_kernel(
    src: wp.array(dtype=Any),  # (m,) any dtype, structs included
    rows: wp.array(dtype=int),  # (n,) indices into src
    # Out:
    dst: wp.array(dtype=Any),  # (n,) src's dtype
):
    """``dst[i] = src[rows[i]]``."""
    i = wp.tid()
    dst[i] = src[rows[i]]


@wp.kernel
def take_rows_2d_kernel(
    src: wp.array2d(dtype=Any),  # (m, k)
    rows: wp.array(dtype=int),  # (n,) indices into src's rows
    # Out:
    dst: wp.array2d(dtype=Any),  # (n, k) src's dtype
):
    """``dst[i, j] = src[rows[i], j]``."""
    i, j = wp.tid()
    dst[i, j] = src[rows[i], j]


@wp.func
def copy_rows(
    src: wp.array(dtype=Any), dst: wp.array(dtype=Any), rows: wp.array(dtype=int), gather: int
):
    """``dst[i] = src[rows[i]]`` (``gather`` 1) or ``dst[rows[i]] = src[i]`` (0) for every i
    of ``rows``, one after another (a ``while`` loop: Warp's CPU code for a dynamic
    ``range`` loop cost twice as much a row here, docs/notes.md)."""
    i = int(0)
    if gather != 0:
        while i < rows.shape[0]:
            dst[i] = src[rows[i]]
            i += 1
    else:
        while i < rows.shape[0]:
            dst[rows[i]] = src[i]
            i += 1


@wp.kernel
def copy_columns_kernel(
    src: wp.array(dtype=wp.uint64),  # (C,) data pointers of the source columns
    src_rows: int,  # rows every source column holds
    wide: int,  # columns [0, wide) hold vec4 rows (16 bytes), the others one 4-byte word
    rows: wp.array(dtype=int),  # (n,) rows to take from (gather) or put into (scatter)
    gather: int,  # 1: dst_c[i] = src_c[rows[i]]; 0: dst_c[rows[i]] = src_c[i]
    # Out:
    dst: wp.array(dtype=wp.uint64),  # (C,) data pointers of the destination columns
    dst_rows: int,
):
    """Rows of every column c in another order (bits copied as integers: NaN payloads kept).
    Thread c walks all n rows: meant for the CPU, where a launch runs on one thread anyway
    and a column at a time streams."""
    c = wp.tid()
    if c < wide:
        copy_rows(wp.array(ptr=src[c], shape=(src_rows,), dtype=wp.vec4i),
                  wp.array(ptr=dst[c], shape=(dst_rows,), dtype=wp.vec4i), rows, gather)  # fmt: skip
    else:
        copy_rows(wp.array(ptr=src[c], shape=(src_rows,), dtype=wp.int32),
                  wp.array(ptr=dst[c], shape=(dst_rows,), dtype=wp.int32), rows, gather)  # fmt: skip
