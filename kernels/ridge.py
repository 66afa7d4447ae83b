"""The ridge kind's kernels: the SPEC §5 table (its cases a-d and the top face).

A ridge's footprint geometry (``ridge_region``, ``ridge_face_angle``) sits with the feature
records in kernels/features.py, below the ground (the heightfield's frusta and the footprint
test read it); this module is the table above the ground, which ``kinds.special_table``
dispatches to by the feature's kind code. Host side: warp_terrain/scene/feature_ridge.py.
"""

from typing import Any

import warp as wp

from ..enums import Branch
from .features import REGION_TOP, FeatureParams, ridge_face_angle, ridge_region
from .tables import (
    FRONT_LEFT,
    FRONT_RIGHT,
    LEFT_TRACK,
    REAR_LEFT,
    REAR_RIGHT,
    RIGHT_TRACK,
    STATUS_OK,
    Footprint,
    TableState,
    angle_mod360,
    below_terrain,
    compute_corner,
    lift_if_obstructed,
    pivot_if_obstructed,
    set_height,
    settle,
    strike_test,
)

wp.set_module_options({"enable_backward": False})

# Branch codes: warp_terrain/enums.py is their one definition (SPEC §8).
BRANCH_RIDGE_TOP_FLAT = wp.constant(int(Branch.RIDGE_TOP_FLAT))
BRANCH_RIDGE_TOP_ALONG = wp.constant(int(Branch.RIDGE_TOP_ALONG))
BRANCH_RIDGE_A = wp.constant(int(Branch.RIDGE_A))
BRANCH_RIDGE_B = wp.constant(int(Branch.RIDGE_B))
BRANCH_RIDGE_C = wp.constant(int(Branch.RIDGE_C))
BRANCH_RIDGE_D = wp.constant(int(Branch.RIDGE_D))


@wp.func
def within_45(face_deg: float, heading_deg: float) -> bool:
    """Case d's half-open sector: (a - ψ) mod 360 in [0, 45) ∪ [315, 360)."""
    r = angle_mod360(face_deg - heading_deg)
    return r < 45.0 or r >= 315.0


@wp.func
def ridge_case(face_deg: float, heading_deg: float) -> int:
    """SPEC §5 sector of r = (a - ψ) mod 360: returns BRANCH_RIDGE_A..D."""
    r = angle_mod360(face_deg - heading_deg)
    if r >= 225.0 and r < 315.0:
        return BRANCH_RIDGE_A
    if r >= 45.0 and r < 135.0:
        return BRANCH_RIDGE_B
    if r >= 135.0 and r < 225.0:
        return BRANCH_RIDGE_C
    return BRANCH_RIDGE_D


@wp.func
def ridge_side_case(
    ground: Any,
    fp: Footprint,
    st: TableState,
    region: wp.vec4i,
    face: int,
    up_front: int,
    up_rear: int,
    low_front: int,
    low_rear: int,
) -> TableState:
    """SPEC §5 cases a and b (b is a mirrored left<->right).

    Case a: uphill track (up_front, up_rear) = (1, 3), low track (0, 2).
    Case b: uphill track (0, 2), low track (1, 3).
    """
    out = st
    # 1. uphill track by ray; 3. low front corner by ray (all corner rays are cast up front).
    out.h = fp.g
    # 2. if the uphill pair straddles faces and is obstructed: raise its points not on face k.
    if region[up_front] != region[up_rear]:
        front_off = region[up_front] != face
        rear_off = region[up_rear] != face
        if front_off and rear_off:  # both: lift both [gap]
            out = lift_if_obstructed(ground, fp, out, up_front, up_rear)
        elif front_off:  # one: pivot-raise it about the other
            out = pivot_if_obstructed(ground, fp, out, up_rear, up_front)
        else:
            out = pivot_if_obstructed(ground, fp, out, up_front, up_rear)
    # 4. compute the low rear corner.
    out.h = compute_corner(out.h, low_rear)
    # 5. if it is below the terrain: take its ray height and compute the low front corner.
    if below_terrain(ground, fp, out.h, low_rear):
        out.h = compute_corner(set_height(out.h, low_rear, fp.g[low_rear]), low_front)
    # 6. if the low track straddles faces and is obstructed: lift both its corners.
    if region[low_front] != region[low_rear]:
        out = lift_if_obstructed(ground, fp, out, low_front, low_rear)
    return out


@wp.func
def ridge_edge_case(
    ground: Any,
    fp: Footprint,
    st: TableState,
    region: wp.vec4i,
    up_a: int,
    up_b: int,
    ray_k: int,
    computed_k: int,
    first_track: int,
    second_track: int,
) -> TableState:
    """SPEC §5 cases c and d: one edge pair (up_a, up_b) faces uphill.

    Case c: up edge front (0, 1), ray 2, compute 3, lift tracks left then right, strike rear.
    Case d: up edge rear (2, 3), ray 0, compute 1, lift tracks right then left, strike front.
    ``first_track``/``second_track`` are a corner of each track (0: left {0,2}, 1: right {1,3}).
    """
    out = st
    # 1. the uphill edge by ray (all corner rays are cast up front).
    out.h = fp.g
    # 2. if the uphill edge straddles faces: strike test on it.
    if region[up_a] != region[up_b]:
        out = strike_test(ground, fp, out, up_a, up_b)
        if out.status != STATUS_OK:
            return out
    # 3. ray_k by ray (already in h); 4. compute computed_k.
    out.h = compute_corner(out.h, computed_k)
    # 5. if it is below the terrain: take its ray height, compute ray_k instead.
    if below_terrain(ground, fp, out.h, computed_k):
        out.h = compute_corner(set_height(out.h, computed_k, fp.g[computed_k]), ray_k)
    # 6., 7. lift each track that has an obstruction, in the case's order.
    out = lift_if_obstructed(ground, fp, out, first_track, first_track + 2)
    out = lift_if_obstructed(ground, fp, out, second_track, second_track + 2)
    # 8. strike test on the downhill edge.
    down_a = ray_k & 2  # 0 for the front edge, 2 for the rear edge
    out = strike_test(ground, fp, out, down_a, down_a + 1)
    return out


@wp.func
def ridge_table(ground: Any, fp: Footprint, st: TableState, f: FeatureParams, heading_deg: float):
    """SPEC §5: the ridge table for a vehicle whose centre is on ridge ``f``.
    Returns (state, branch)."""
    region = wp.vec4i(
        ridge_region(f, fp.px[0], fp.pz[0]),
        ridge_region(f, fp.px[1], fp.pz[1]),
        ridge_region(f, fp.px[2], fp.pz[2]),
        ridge_region(f, fp.px[3], fp.pz[3]),
    )
    cx = 0.25 * (fp.px[0] + fp.px[1] + fp.px[2] + fp.px[3])
    cz = 0.25 * (fp.pz[0] + fp.pz[1] + fp.pz[2] + fp.pz[3])
    face = ridge_region(f, cx, cz)
    out = st
    if face == REGION_TOP:
        # Top face: along the ridge (within 45° of face 3 or 4): rays + settle [gap];
        # otherwise all four at the top height.
        if within_45(ridge_face_angle(f, 3), heading_deg) or within_45(
            ridge_face_angle(f, 4), heading_deg
        ):
            return settle(fp, out), BRANCH_RIDGE_TOP_ALONG
        out.h = wp.vec4(f.top_height)
        return out, BRANCH_RIDGE_TOP_FLAT
    branch = ridge_case(ridge_face_angle(f, face), heading_deg)
    # ridge_side_case(..., uphill track front, rear, downhill track front, rear)
    if branch == BRANCH_RIDGE_A:  # right track {1, 3} uphill
        return ridge_side_case(
            ground, fp, out, region, face, FRONT_RIGHT, REAR_RIGHT, FRONT_LEFT, REAR_LEFT
        ), branch
    if branch == BRANCH_RIDGE_B:  # left track {0, 2} uphill
        return ridge_side_case(
            ground, fp, out, region, face, FRONT_LEFT, REAR_LEFT, FRONT_RIGHT, REAR_RIGHT
        ), branch
    # ridge_edge_case(..., uphill edge left, right, downhill corner by ray, downhill corner
    # computed, track lifted first, track lifted second)
    if branch == BRANCH_RIDGE_C:  # front edge {0, 1} uphill; ray 2, compute 3
        return ridge_edge_case(
            ground, fp, out, region, FRONT_LEFT, FRONT_RIGHT, REAR_LEFT, REAR_RIGHT,
            LEFT_TRACK, RIGHT_TRACK,
        ), branch  # fmt: skip
    # case d: rear edge {2, 3} uphill; ray 0, compute 1
    return ridge_edge_case(
        ground, fp, out, region, REAR_LEFT, REAR_RIGHT, FRONT_LEFT, FRONT_RIGHT,
        RIGHT_TRACK, LEFT_TRACK,
    ), branch  # fmt: skip
