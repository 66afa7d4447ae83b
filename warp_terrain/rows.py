"""Rows of device arrays in another order, on their device (kernels/rows.py): the interacting
sweep's Morton order of routes, the CPU tiles' contiguous copies of their vehicles' columns."""

from __future__ import annotations

import math

import warp as wp

from .kernels.rows import put_rows_kernel, take_rows_2d_kernel, take_rows_kernel


def take_rows(src: wp.array, rows: wp.array, dst: wp.array | None = None) -> wp.array:
    """``src[rows]`` along the first axis on ``rows``' device (``src`` copied there first when
    it lives elsewhere), into ``dst`` when given (same dtype and row shape, ``rows``' length,
    on that device); 1-D arrays of any dtype and 2-D or 3-D arrays (their trailing axes as
    one)."""
    dev = rows.device
    if src.device != dev:
        src = wp.clone(src, device=dev)
    n = rows.shape[0]
    if dst is None:
        dst = wp.empty((n, *src.shape[1:]), dtype=src.dtype, device=dev)
    if src.ndim == 1:
        wp.launch(take_rows_kernel, dim=n, inputs=[src, rows], outputs=[dst], device=dev)
    else:
        cols = math.prod(src.shape[1:])
        flat = (src.reshape((src.shape[0], cols)), rows)
        wp.launch(take_rows_2d_kernel, dim=(n, cols), inputs=flat,
                  outputs=[dst.reshape((n, cols))], device=dev)  # fmt: skip
    return dst


def put_rows(src: wp.array, rows: wp.array, dst: wp.array) -> None:
    """``dst[rows] = src`` along the first axis (1-D arrays of any dtype on one device;
    ``rows`` distinct int32 indices into ``dst``, as long as ``src``): :func:`take_rows`'s
    inverse."""
    wp.launch(put_rows_kernel, dim=rows.shape[0], inputs=[src, rows], outputs=[dst],
              device=rows.device)  # fmt: skip
