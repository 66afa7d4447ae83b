"""The culvert feature kind in the kernels (SPEC §13): when a culvert governs a vehicle.

A culvert is an embankment shaped as a ridge (SPEC §5) with a tunnel through it. Its record
fills the ridge fields of ``FeatureParams`` (its embankment) and ``roof_height`` (the tunnel's
roof, local [m]); host: ``warp_terrain.scene.feature_culvert``. For a vehicle above the roof it
governs as a ridge (kernels/kinds.py runs the ridge table); below it, it does not govern: the
vehicle is on ordinary ground (the tunnel's floor, read by the level rays of kernels/levels.py).
"""

import warp as wp

from .features import REGION_OUTSIDE, FeatureParams, ridge_region

wp.set_module_options({"enable_backward": False})


@wp.func
def culvert_governs(f: FeatureParams, x: float, z: float, y_ref: float) -> bool:
    """SPEC §7 footprint test of a culvert for a vehicle centred at (x, z) [m] at level
    ``y_ref`` [m]: inside the embankment's footprint (ridge regions 0-4) and not below the roof
    (``y_ref`` NaN, off, or ``y_ref >= roof_height``)."""
    if y_ref < f.roof_height:
        return False
    return ridge_region(f, x, z) != REGION_OUTSIDE
