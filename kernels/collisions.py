"""A stand-alone launch of the SPEC §12 collision test (kernels/objects.py), one thread a
vehicle, for tests and benchmarks: the corners come from kernels/evaluate.py's
``vehicle_corners`` (the tables' convention), so the same footprint is tested everywhere.
Kept apart from objects.py so that evaluate.py can import ``first_collision`` without a cycle.
"""

import warp as wp

from .evaluate import vehicle_corners
from .objects import Objects, first_collision

wp.set_module_options({"enable_backward": False})


@wp.kernel
def collisions_kernel(
    # Model:
    objects: Objects,
    # In: (V,) float32 centres [m], headings [deg], sizes [m], override diameters [m]
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    override: wp.array(dtype=float),
    tol: float,
    # Out: (V,) int32 first colliding object (scene index), -1 for none
    out: wp.array(dtype=int),
):
    i = wp.tid()
    fp = vehicle_corners(wp.vec2(cx[i], cz[i]), heading_deg[i], length[i], width[i], 0.0)
    out[i] = first_collision(objects, fp, override[i], tol)
