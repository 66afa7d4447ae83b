"""Rows of an array in another order on the device: ``dst[i] = src[rows[i]]``.

The interacting sweep (``warp_terrain/sweep/interact.py``) keeps its routes in the Morton order
of their starts on the device; these gathers put the caller's rows into that order and the
results back, without a round trip through host memory (a structured NumPy gather of 100 k
route states cost ~4 ms of host time against the whole GPU step loop's ~5 ms).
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
def put_rows_kernel(
    src: wp.array(dtype=Any),  # (n,) any dtype, structs included
    rows: wp.array(dtype=int),  # (n,) distinct indices into dst
    # Out:
    dst: wp.array(dtype=Any),  # (m,) src's dtype
):
    """``dst[rows[i]] = src[i]`` (the inverse of :func:`take_rows_kernel`)."""
    i = wp.tid()
    dst[rows[i]] = src[i]


#: The dtypes of the evaluator's columns (fleet float32, outputs int32 and float32, heights
#: vec4): their variants are in the module from its first load, so CPU tile threads launching
#: them concurrently never create one (``Evaluator._warm_up`` loads the module first).
COLUMN_DTYPES = (float, int, wp.vec4)
for _dtype in COLUMN_DTYPES:
    _column = wp.array(dtype=_dtype)
    wp.overload(take_rows_kernel, {"src": _column, "rows": wp.array(dtype=int), "dst": _column})
    wp.overload(put_rows_kernel, {"src": _column, "rows": wp.array(dtype=int), "dst": _column})
