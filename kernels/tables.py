"""The decision tables of SPEC §4-§6, one ``wp.func`` per rule or case.

Read next to docs/spec.md: each function names its SPEC section and numbers its steps.
Corner ids (SPEC §1): 0 front-left, 1 front-right, 2 rear-left, 3 rear-right. With ids as
bits, a corner's track neighbour is ``k ^ 2`` (0<->2, 1<->3), its edge neighbour ``k ^ 1``
(0<->1, 2<->3) and its diagonal ``3 - k``.

A table reads the vehicle's :class:`Footprint` (corner positions and corner-ray heights
``g``) and returns a new :class:`TableState` (heights, status, flags, rays cast). A table
that finds an illegal position sets ``status`` and returns at once (SPEC §3 "stop").
"""

import warp as wp

from ..enums import Branch, Flags, Status
from .ground import Ground, ground_height

wp.set_module_options({"enable_backward": False})

# Outcome codes: warp_terrain/enums.py is their one definition (SPEC §8).
STATUS_OK = wp.constant(int(Status.OK))
STATUS_BELLY_STRIKE = wp.constant(int(Status.BELLY_STRIKE))
STATUS_NO_GROUND = wp.constant(int(Status.NO_GROUND))
STATUS_TOO_STEEP = wp.constant(int(Status.TOO_STEEP))
FLAG_UNRESOLVED = wp.constant(int(Flags.UNRESOLVED))

BRANCH_NORMAL = wp.constant(int(Branch.NORMAL))
BRANCH_RIDGE_TOP_FLAT = wp.constant(int(Branch.RIDGE_TOP_FLAT))
BRANCH_RIDGE_TOP_ALONG = wp.constant(int(Branch.RIDGE_TOP_ALONG))
BRANCH_RIDGE_A = wp.constant(int(Branch.RIDGE_A))
BRANCH_RIDGE_B = wp.constant(int(Branch.RIDGE_B))
BRANCH_RIDGE_C = wp.constant(int(Branch.RIDGE_C))
BRANCH_RIDGE_D = wp.constant(int(Branch.RIDGE_D))
BRANCH_CRATER_ALL_IN = wp.constant(int(Branch.CRATER_ALL_IN))
BRANCH_CRATER_IN_0 = wp.constant(int(Branch.CRATER_IN_0))
BRANCH_CRATER_IN_1 = wp.constant(int(Branch.CRATER_IN_1))
BRANCH_CRATER_IN_2_SAME_TRACK = wp.constant(int(Branch.CRATER_IN_2_SAME_TRACK))
BRANCH_CRATER_IN_2_OTHER = wp.constant(int(Branch.CRATER_IN_2_OTHER))
BRANCH_CRATER_IN_3 = wp.constant(int(Branch.CRATER_IN_3))

# Corner ids (SPEC §1) and the tracks, by the corner of each track at the front.
FRONT_LEFT = wp.constant(0)
FRONT_RIGHT = wp.constant(1)
REAR_LEFT = wp.constant(2)
REAR_RIGHT = wp.constant(3)
LEFT_TRACK = wp.constant(0)  # {0, 2}
RIGHT_TRACK = wp.constant(1)  # {1, 3}


@wp.struct
class Footprint:
    """A vehicle's corners on the ground plane.

    Attributes:
        px, pz: corner x and z [m], ids as SPEC §1.
        g: ground height under each corner [m] (the four corner rays, never NaN in a table).
        clearance: belly height above the track contact plane [m].
    """

    px: wp.vec4
    pz: wp.vec4
    g: wp.vec4
    clearance: float


@wp.struct
class TableState:
    """What a table has decided so far.

    Attributes:
        h: corner heights h0..h3 [m].
        status: ``STATUS_*`` code; anything but OK is an illegal position.
        flags: ``FLAG_*`` bits.
        rays: vertical rays cast for this vehicle (4 corner rays + K per pair sampled).
    """

    h: wp.vec4
    status: int
    flags: int
    rays: int


@wp.func
def corner(fp: Footprint, k: int) -> wp.vec2:
    return wp.vec2(fp.px[k], fp.pz[k])


@wp.func
def compute_corner(h: wp.vec4, k: int) -> wp.vec4:
    """SPEC §1 "compute point k": solve h0 + h3 = h1 + h2 for h_k from the other three."""
    r = h
    r[k] = h[k ^ 1] + h[k ^ 2] - h[3 - k]
    return r


@wp.func
def set_height(h: wp.vec4, k: int, value: float) -> wp.vec4:
    r = h
    r[k] = value
    return r


@wp.func
def below_terrain(ground: Ground, fp: Footprint, h: wp.vec4, k: int) -> bool:
    """SPEC §2: corner k's computed height is below the terrain (h < ray(p) - tol)."""
    return h[k] < fp.g[k] - ground.options.tol


@wp.func
def pair_index(a: int, b: int) -> int:
    """Row block of corner pair {a, b}: edges {0,1} -> 0, {2,3} -> 1; tracks {0,2} -> 2, {1,3} -> 3."""
    if (a ^ b) == 1:
        return a >> 1
    return 2 + (a & 1)


@wp.func
def pair_sample_point(fp: Footprint, pair: int, j: int, samples: int) -> wp.vec2:
    """Sample j (1..K) of ``pair`` (:func:`pair_index`), counted from its lower corner id.

    Both ways of walking a pair (a -> b, b -> a) read these same points, so a sample cast
    ahead of the tables (kernels/pipeline.py) and one cast inside them are the same ray.
    """
    lo = 2 * pair
    hi = lo + 1
    if pair >= 2:
        lo = pair - 2
        hi = lo + 2
    s = float(j) / float(samples + 1)
    return corner(fp, lo) + s * (corner(fp, hi) - corner(fp, lo))


@wp.func
def sample_height(ground: Ground, fp: Footprint, a: int, b: int, k: int) -> float:
    """Ground height of SPEC §3 sample k (1..K) from corner a toward b; NaN on a miss."""
    j = k
    if a > b:
        j = ground.options.samples + 1 - k
    pair = pair_index(a, b)
    if ground.sample_row >= 0:  # cast ahead (kernels/pipeline.py)
        return ground.sample_heights[ground.sample_row, pair * ground.options.samples + j - 1]
    p = pair_sample_point(fp, pair, j, ground.options.samples)
    return ground_height(ground, p[0], p[1])


@wp.func
def obstruction(ground: Ground, fp: Footprint, a: int, b: int, ha: float, hb: float):
    """SPEC §3 ``obstruction(a, b)`` between corners a, b with heights ``ha``, ``hb``.

    Returns ``(o, pivot_hb)``: the obstruction height ``o = max_k(g_k - l_k)`` [m] and the
    height ``max_k[ha + (g_k - ha)/s_k]`` that pivot-raising b about a needs [m]; both are
    ``-inf`` when no sample hits the terrain.
    """
    o = float(-wp.inf)
    pivot_hb = float(-wp.inf)
    k_plus_1 = float(ground.options.samples + 1)
    for k in range(1, ground.options.samples + 1):
        s = float(k) / k_plus_1
        g = sample_height(ground, fp, a, b, k)
        if not wp.isnan(g):
            o = wp.max(o, g - (ha + s * (hb - ha)))
            pivot_hb = wp.max(pivot_hb, ha + (g - ha) / s)
    return o, pivot_hb


@wp.func(inline=False)
def sample_pair(ground: Ground, fp: Footprint, st: TableState, a: int, b: int):
    """SPEC §3 obstruction(a, b) with the current heights; returns (state, o, pivot height of b about a).

    Kept out of line (CUDA ``__noinline__``): the tables call it from nine places, and each
    inlined copy of its K rays and their SPEC §6 crater fills made ptxas spill (sm_90, Warp
    1.20: evaluate_kernel 255 registers + 1440 B stack inlined, 180 + 1024 B out of line; one
    call's K rays dwarf its cost). benchmarks/README.md: ``registers``.
    """
    o, pivot_hb = obstruction(ground, fp, a, b, st.h[a], st.h[b])
    out = st
    out.rays = st.rays + ground.options.samples
    return out, o, pivot_hb


@wp.func
def lift_if_obstructed(ground: Ground, fp: Footprint, st: TableState, a: int, b: int) -> TableState:
    """SPEC §3 "if obstruction(a, b): lift a and b" by the obstruction height o."""
    out, o, pivot_hb = sample_pair(ground, fp, st, a, b)
    if o > ground.options.tol:
        h = out.h
        h[a] = h[a] + o
        h[b] = h[b] + o
        out.h = h
    return out


@wp.func
def pivot_if_obstructed(
    ground: Ground, fp: Footprint, st: TableState, fixed: int, moving: int
) -> TableState:
    """SPEC §3 "if obstruction: pivot-raise ``moving`` about ``fixed``"."""
    out, o, pivot_h = sample_pair(ground, fp, st, fixed, moving)
    if o > ground.options.tol:
        out.h = set_height(out.h, moving, wp.max(out.h[moving], pivot_h))
    return out


@wp.func
def strike_test(ground: Ground, fp: Footprint, st: TableState, a: int, b: int) -> TableState:
    """SPEC §3 strike test on edge pair (a, b): an obstruction above the clearance is illegal."""
    out, o, pivot_hb = sample_pair(ground, fp, st, a, b)
    if o > fp.clearance:
        out.status = STATUS_BELLY_STRIKE
    return out


@wp.func
def obstructed(ground: Ground, fp: Footprint, st: TableState, a: int, b: int):
    """(state, whether the pair a-b has an obstruction: o > tol)."""
    out, o, pivot_hb = sample_pair(ground, fp, st, a, b)
    return out, o > ground.options.tol


# ---------------------------------------------------------------------------------------------
# SPEC §4 normal terrain
# ---------------------------------------------------------------------------------------------


@wp.func
def settle(fp: Footprint, st: TableState) -> TableState:
    """SPEC §4 settle rule: keep the high diagonal, the higher of the other pair, compute the 4th."""
    g = fp.g
    h = g
    if g[0] + g[3] >= g[1] + g[2]:  # high diagonal {0, 3}
        if g[1] >= g[2]:  # keep 1 (tie: keep 1), compute 2
            h = compute_corner(h, 2)
        else:
            h = compute_corner(h, 1)
    else:  # high diagonal {1, 2}
        if g[0] >= g[3]:  # keep 0 (tie: keep 0), compute 3
            h = compute_corner(h, 3)
        else:
            h = compute_corner(h, 0)
    out = st
    out.h = h
    return out


# ---------------------------------------------------------------------------------------------
# SPEC §5 earth ridge
# ---------------------------------------------------------------------------------------------


@wp.func
def angle_mod360(a: float) -> float:
    """``a mod 360`` in [0, 360) [deg]."""
    r = a - 360.0 * wp.floor(a / 360.0)
    if r >= 360.0:
        r = r - 360.0
    if r < 0.0:
        r = r + 360.0
    return r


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
    ground: Ground,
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
    ground: Ground,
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


# ---------------------------------------------------------------------------------------------
# SPEC §6 shell crater
# ---------------------------------------------------------------------------------------------


@wp.func
def crater_all_inside(ground: Ground, fp: Footprint, st: TableState) -> TableState:
    """SPEC §6.2: all four corners inside the rim."""
    g = fp.g
    # a. T = the corner with the highest ground (tie: lowest id); keep the three lower points.
    t = int(0)
    for k in range(1, 4):
        if g[k] > g[t]:
            t = k
    out = st
    # b. compute T.
    out.h = compute_corner(g, t)
    # c. if T is below the terrain: h_T = g_T, and compute instead the neighbour of T
    #    (track or edge) with the higher ground (tie: the track neighbour).
    if below_terrain(ground, fp, out.h, t):
        track = t ^ 2
        edge = t ^ 1
        other = edge
        if g[track] >= g[edge]:
            other = track
        out.h = compute_corner(g, other)
    return out


@wp.func
def crater_one_inside(ground: Ground, fp: Footprint, st: TableState, v: int) -> TableState:
    """SPEC §6.3, |I| = 1 with corner v inside (v takes its ray height)."""
    out = st
    out.h = fp.g
    # 1. m = v's track neighbour by ray; if obstruction(v, m): pivot-raise m about v.
    out = pivot_if_obstructed(ground, fp, out, v, v ^ 2)
    # 2. n = v's edge neighbour by ray; strike test on (v, n).
    out = strike_test(ground, fp, out, v, v ^ 1)
    if out.status != STATUS_OK:
        return out
    # 3. compute the remaining corner (v's diagonal).
    out.h = compute_corner(out.h, 3 - v)
    return out


@wp.func
def crater_two_same_track_try(ground: Ground, fp: Footprint, st: TableState, o: int) -> TableState:
    """One try of SPEC §6.3 |I| = 2 same track, starting at outside corner o."""
    out = st
    # 1. h_o by ray; strike test on (o, its edge neighbour, inside).
    out.h = set_height(out.h, o, fp.g[o])
    out = strike_test(ground, fp, out, o, o ^ 1)
    if out.status != STATUS_OK:
        return out
    # 2. compute the remaining corner q (o's track neighbour).
    out.h = compute_corner(out.h, o ^ 2)
    return out


@wp.func
def crater_two_same_track(ground: Ground, fp: Footprint, st: TableState, o: int) -> TableState:
    """SPEC §6.3 |I| = 2 on one track; ``o`` is the lower-id outside corner."""
    out = st
    out.h = fp.g  # inside corners take ray heights
    out = crater_two_same_track_try(ground, fp, out, o)
    if out.status != STATUS_OK:
        return out
    q = o ^ 2
    if below_terrain(ground, fp, out.h, q):
        # 2. q below the terrain: start again at 1 with q.
        out = crater_two_same_track_try(ground, fp, out, q)
        if out.status != STATUS_OK:
            return out
        if below_terrain(ground, fp, out.h, o):  # second failure: keep it, flag [gap]
            out.flags = out.flags | FLAG_UNRESOLVED
    return out


@wp.func
def crater_two_other_try(ground: Ground, fp: Footprint, st: TableState, o: int, q: int):
    """One try of SPEC §6.3 |I| = 2 not on one track: ray at outside corner o, compute q.

    Returns (state, whether q then has an obstruction with its track neighbour).
    """
    out = st
    # 1. h_o by ray; if obstruction(t, o), t its (inside) track neighbour: pivot-raise o about t.
    out.h = set_height(out.h, o, fp.g[o])
    out = pivot_if_obstructed(ground, fp, out, o ^ 2, o)
    # 2. compute the remaining corner q; does it have an obstruction with its track neighbour?
    out.h = compute_corner(out.h, q)
    out, fails = obstructed(ground, fp, out, q ^ 2, q)
    return out, fails


@wp.func
def crater_two_other(ground: Ground, fp: Footprint, st: TableState, o: int, q: int) -> TableState:
    """SPEC §6.3 |I| = 2 front pair, rear pair or diagonal; outside corners o < q."""
    out = st
    out.h = fp.g  # inside corners take ray heights
    out, fails = crater_two_other_try(ground, fp, out, o, q)
    if fails:
        # 2. obstruction(q's track neighbour, q): start again at 1 with q.
        out, fails_again = crater_two_other_try(ground, fp, out, q, o)
        if fails_again:  # second failure: keep the second try, flag [gap]
            out.flags = out.flags | FLAG_UNRESOLVED
    return out


@wp.func
def crater_three_inside(ground: Ground, fp: Footprint, st: TableState, p: int) -> TableState:
    """SPEC §6.3 |I| = 3 with P = ``p`` outside, S its track and X its edge neighbour."""
    s = p ^ 2
    x = p ^ 1
    out = st
    # 1. the three inside corners by ray; 2. compute P.
    out.h = compute_corner(fp.g, p)
    # 3. if obstruction(S, P): if h_S < h_X raise P and X by the amount pivot-raising P about
    #    S needs; otherwise lift P and S.
    out, o, pivot_hp = sample_pair(ground, fp, out, s, p)
    if o > ground.options.tol:
        h = out.h
        if h[s] < h[x]:
            raise_by = wp.max(pivot_hp - h[p], 0.0)
            h[p] = h[p] + raise_by
            h[x] = h[x] + raise_by
        else:
            h[p] = h[p] + o
            h[s] = h[s] + o
        out.h = h
    return out
