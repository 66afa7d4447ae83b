"""Batched vertical rays: the height under each of Q query points (SPEC §2)."""

import warp as wp

from .ground import Terrain, terrain_height

wp.set_module_options({"enable_backward": False})


@wp.kernel
def ray_heights_kernel(
    terrain: Terrain,
    # In:
    x: wp.array(dtype=float),
    z: wp.array(dtype=float),
    order: wp.array(dtype=int),  # processing order (Morton-sorted) or empty for identity
    # Out:
    heights_out: wp.array(dtype=float),
):
    """``heights_out[i] = ray(x[i], z[i])`` [m], NaN on a miss; thread t handles ``order[t]``."""
    t = wp.tid()
    i = t
    if order.shape[0] > 0:
        i = order[t]
    heights_out[i] = terrain_height(terrain, x[i], z[i])
