"""The feature kinds' one table in the kernels: the dispatch on a feature's kind code.

:func:`feature_contains` (the SPEC §7 footprint test, hence :func:`governing_feature` and
:func:`governing_at`) and :func:`special_table` (the SPEC §5/§6 tables) are the only places the
kernels switch on ``FeatureParams.kind``; each case calls its kind's kernel module
(kernels/ridge.py, kernels/crater.py, kernels/culvert.py). The host's table is
``warp_terrain.scene.kinds``.
The geometry the ground itself reads (a ridge's regions for the heightfield's frusta, a
crater's disc for the other craters' fill) sits below the ground, in kernels/features.py.
"""

from typing import Any

import warp as wp

from .crater import crater_table
from .culvert import culvert_governs
from .features import (
    KIND_CULVERT,
    KIND_RIDGE,
    REGION_OUTSIDE,
    FeatureParams,
    Features,
    cell_feature,
    cell_first,
    crater_inside,
    feature_at,
    features_cell,
    ridge_region,
)
from .ground import Terrain, terrain_features
from .ridge import ridge_table
from .tables import Footprint, start_state

wp.set_module_options({"enable_backward": False})


@wp.func
def feature_contains(f: FeatureParams, x: float, z: float, y_ref: float) -> bool:
    """SPEC §7 footprint test, the one dispatch on the kind code: ridge regions 0-4, crater
    open disc; a culvert (SPEC §13) for a vehicle at level ``y_ref`` [m] (NaN: off)."""
    if f.kind == KIND_RIDGE:
        return ridge_region(f, x, z) != REGION_OUTSIDE
    if f.kind == KIND_CULVERT:
        return culvert_governs(f, x, z, y_ref)
    return crater_inside(f, x, z)


@wp.func
def governing_feature(fs: Features, x: float, z: float, y_ref: float) -> int:
    """SPEC §7: index of the first feature (scene order) whose footprint holds (x, z) for a
    vehicle at level ``y_ref`` [m] (NaN: off; only a culvert reads it), or -1.

    Only the features listed in (x, z)'s grid cell are tested, so the cost does not grow with
    the number of features in the scene.
    """
    if fs.count == 0:
        return -1
    cell = features_cell(fs, x, z)
    if cell < 0:
        return -1
    for j in range(cell_first(fs, cell), cell_first(fs, cell + 1)):
        k = cell_feature(fs, j)
        if feature_contains(feature_at(fs, k), x, z, y_ref):
            return k  # items are ascending: the first hit governs
    return -1


@wp.func
def governing_at(terrain: Terrain, c: wp.vec2, y_ref: float) -> int:
    """SPEC §7: the feature that governs a vehicle centred at ``c`` at level ``y_ref`` [m]
    (NaN: off), or -1."""
    return governing_feature(terrain_features(terrain), c[0], c[1], y_ref)


@wp.func
def special_table(ground: Any, fp: Footprint, heading: float):
    """SPEC §5 or §6 for a vehicle governed by feature ``ground.governing`` (>= 0): the one
    dispatch of the tables on the feature's kind code, to its kind's kernel module
    (kernels/ridge.py, kernels/crater.py; a culvert governs as a ridge, SPEC §13). Returns
    (state, branch)."""
    f = feature_at(terrain_features(ground.terrain), ground.governing)
    if f.kind == KIND_RIDGE or f.kind == KIND_CULVERT:
        return ridge_table(ground, fp, start_state(), f, heading)
    return crater_table(ground, fp, start_state(), f)
