"""Spatial ordering: 2D Morton codes, so neighbouring threads cast rays at neighbouring points."""

import warp as wp

wp.set_module_options({"enable_backward": False})

MORTON_BITS = 15  # bits per axis; codes fit a non-negative int32 (radix sort keys)


@wp.func
def spread_bits(v: int) -> int:
    """Insert a zero bit between each of the low 15 bits of ``v``."""
    x = v & 0x7FFF
    x = (x | (x << 8)) & 0x00FF00FF
    x = (x | (x << 4)) & 0x0F0F0F0F
    x = (x | (x << 2)) & 0x33333333
    x = (x | (x << 1)) & 0x55555555
    return x


@wp.func
def morton_code(x: float, z: float, x0: float, z0: float, inv_cell: float) -> int:
    fx = wp.clamp((x - x0) * inv_cell, 0.0, 32767.0)
    fz = wp.clamp((z - z0) * inv_cell, 0.0, 32767.0)
    if wp.isnan(fx) or wp.isnan(fz):
        return 0
    return spread_bits(int(fx)) | (spread_bits(int(fz)) << 1)


@wp.kernel
def morton_keys_kernel(
    # In:
    x: wp.array(dtype=float),
    z: wp.array(dtype=float),
    x0: float,
    z0: float,
    inv_cell: float,
    # Out (length >= 2 * n for radix_sort_pairs):
    keys_out: wp.array(dtype=int),
    order_out: wp.array(dtype=int),
):
    """Morton key of point ``i`` (grid cell ``1/inv_cell`` m from ``(x0, z0)``) and identity order."""
    i = wp.tid()
    keys_out[i] = morton_code(x[i], z[i], x0, z0, inv_cell)
    order_out[i] = i


@wp.kernel
def morton_ranks_kernel(
    # In:
    x: wp.array(dtype=float),
    z: wp.array(dtype=float),
    x0: float,
    z0: float,
    inv_cell: float,
    first_index: int,
    # Out:
    ranks_out: wp.array(dtype=wp.int64),
):
    """``key << 32 | (first_index + i)`` of point ``i``: its Morton key, ties broken by index,
    as one int64 a sort orders without a stable algorithm."""
    i = wp.tid()
    key = wp.int64(morton_code(x[i], z[i], x0, z0, inv_cell))
    ranks_out[i] = (key << wp.int64(32)) | wp.int64(first_index + i)
