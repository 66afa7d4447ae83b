"""Batched vertical rays: the height under each of Q query points (SPEC §2)."""

import warp as wp

from .ground import make_ground, ray_height

wp.set_module_options({"enable_backward": False})


@wp.kernel
def ray_heights_kernel(
    # Terrain:
    mesh: wp.uint64,
    top: float,
    depth: float,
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
    ground = make_ground(mesh, top, depth, 0.0, 0)
    heights_out[i] = ray_height(ground, x[i], z[i])
