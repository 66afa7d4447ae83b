"""Stand-alone launches of the SPEC §12 collision tests, for tests and benchmarks: vehicles
against objects (kernels/objects.py), one thread a vehicle; pairs of vehicles
(kernels/interact.py), one thread a pair. For objects: the corners come from kernels/evaluate.py's
``vehicle_corners`` (the tables' convention), so the same footprint is tested everywhere.
Kept apart from objects.py so that evaluate.py can import ``first_collision`` without a cycle.
"""

import warp as wp

from .evaluate import vehicle_corners
from .interact import pose, poses_overlap
from .objects import Objects, first_collision_in_box, shrunk_box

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
    first: int,  # 1: the first colliding object (SPEC §12); 0: any (TableOptions.first_object)
    # Out: (V,) int32 first (or any) colliding object (scene index), -1 for none
    out: wp.array(dtype=int),
):
    i = wp.tid()
    fp = vehicle_corners(wp.vec2(cx[i], cz[i]), heading_deg[i], length[i], width[i], 0.0)
    out[i] = first_collision_in_box(objects, shrunk_box(fp, tol), override[i], first)


@wp.kernel
def vehicles_overlap_kernel(
    # In: (V, 2) float32 two vehicles a pair: centres [m], headings [deg], sizes [m]
    cx: wp.array2d(dtype=float),
    cz: wp.array2d(dtype=float),
    heading_deg: wp.array2d(dtype=float),
    length: wp.array2d(dtype=float),
    width: wp.array2d(dtype=float),
    tol: float,
    # Out: (V,) 1 where the pair overlaps by more than touching (SPEC §12 among vehicles)
    out: wp.array(dtype=int),
):
    """The interacting sweep's pair test (``kernels/interact.py`` ``poses_overlap``)."""
    i = wp.tid()
    a = pose(cx[i, 0], cz[i, 0], heading_deg[i, 0])
    b = pose(cx[i, 1], cz[i, 1], heading_deg[i, 1])
    sa = wp.vec2(length[i, 0], width[i, 0])
    sb = wp.vec2(length[i, 1], width[i, 1])
    out[i] = int(poses_overlap(a, sa, b, sb, tol))
