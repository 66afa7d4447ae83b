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
