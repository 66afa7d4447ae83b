"""Rows of an array in another order on the device: ``dst[i] = src[rows[i]]``.

The interacting sweep (``warp_terrain/sweep/interact.py``) keeps its routes in the Morton order
of their starts on the device; these gathers put the caller's rows into that order and the
results back, without a round trip through host memory (a structured NumPy gather of 100 k
route states cost ~4 ms of host time against the whole GPU step loop's ~5 ms). A CPU tile
(``warp_terrain/evaluator.py``) copies all its vehicles' columns in one launch each way
(``take_columns_kernel`` / ``put_columns_kernel``): on the CPU every launch is a GIL hand-off.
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


@wp.kernel
def take_columns_kernel(
    src: wp.array(dtype=wp.uint64),  # (C,) data pointers of the source columns
    src_rows: int,  # rows of each source column
    wide: int,  # columns [0, wide) hold vec4 rows (16 bytes), the others one 4-byte word
    rows: wp.array(dtype=int),  # (n,) source rows to take
    # Out:
    dst: wp.array(dtype=wp.uint64),  # (C,) data pointers of the destinations (>= n rows)
    dst_rows: int,
):
    """For every column c: ``dst_c[i] = src_c[rows[i]]`` (bits copied as integers: NaN
    payloads kept). Thread c walks all n rows: meant for the CPU, where a launch runs on one
    thread anyway and a column at a time streams."""
    c = wp.tid()
    if c < wide:
        s4 = wp.array(ptr=src[c], shape=(src_rows,), dtype=wp.vec4i)
        d4 = wp.array(ptr=dst[c], shape=(dst_rows,), dtype=wp.vec4i)
        i = int(0)
        while i < rows.shape[0]:
            d4[i] = s4[rows[i]]
            i += 1
    else:
        s = wp.array(ptr=src[c], shape=(src_rows,), dtype=wp.int32)
        d = wp.array(ptr=dst[c], shape=(dst_rows,), dtype=wp.int32)
        i = int(0)
        while i < rows.shape[0]:
            d[i] = s[rows[i]]
            i += 1


@wp.kernel
def put_columns_kernel(
    src: wp.array(dtype=wp.uint64),  # (C,) data pointers of the source columns (>= n rows)
    src_rows: int,
    wide: int,  # columns [0, wide) hold vec4 rows, the others one 4-byte word
    rows: wp.array(dtype=int),  # (n,) distinct destination rows
    # Out:
    dst: wp.array(dtype=wp.uint64),  # (C,) data pointers of the destinations
    dst_rows: int,
):
    """For every column c: ``dst_c[rows[i]] = src_c[i]`` (:func:`take_columns_kernel`'s
    inverse; thread c walks all n rows)."""
    c = wp.tid()
    if c < wide:
        s4 = wp.array(ptr=src[c], shape=(src_rows,), dtype=wp.vec4i)
        d4 = wp.array(ptr=dst[c], shape=(dst_rows,), dtype=wp.vec4i)
        i = int(0)
        while i < rows.shape[0]:
            d4[rows[i]] = s4[i]
            i += 1
    else:
        s = wp.array(ptr=src[c], shape=(src_rows,), dtype=wp.int32)
        d = wp.array(ptr=dst[c], shape=(dst_rows,), dtype=wp.int32)
        i = int(0)
        while i < rows.shape[0]:
            d[rows[i]] = s[i]
            i += 1
