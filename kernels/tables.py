"""The decision tables' common parts (SPEC §1-§4), one ``wp.func`` per rule or step; each
feature kind's table (SPEC §5 kernels/ridge.py, §6 kernels/crater.py) is built from them.

Read next to docs/spec.md: each function names its SPEC section and numbers its steps.
Corner ids (SPEC §1): 0 front-left, 1 front-right, 2 rear-left, 3 rear-right. With ids as
bits, a corner's track neighbour is ``k ^ 2`` (0<->2, 1<->3), its edge neighbour ``k ^ 1``
(0<->1, 2<->3) and its diagonal ``3 - k``.

A table reads the vehicle's :class:`Footprint` (corner positions and corner-ray heights
``g``) and returns a new :class:`TableState` (heights, status, flags, rays cast). A table
that finds an illegal position sets ``status`` and returns at once (SPEC §3 "stop").
"""

from typing import Any

import warp as wp

from ..enums import Branch, Flags, Status
from .ground import ground_height

wp.set_module_options({"enable_backward": False})

# Outcome codes: warp_terrain/enums.py is their one definition (SPEC §8).
STATUS_OK = wp.constant(int(Status.OK))
STATUS_BELLY_STRIKE = wp.constant(int(Status.BELLY_STRIKE))
STATUS_NO_GROUND = wp.constant(int(Status.NO_GROUND))
STATUS_TOO_STEEP = wp.constant(int(Status.TOO_STEEP))
STATUS_COLLISION = wp.constant(int(Status.COLLISION))
STATUS_HEADROOM = wp.constant(int(Status.HEADROOM))
FLAG_UNRESOLVED = wp.constant(int(Flags.UNRESOLVED))

BRANCH_NORMAL = wp.constant(int(Branch.NORMAL))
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
def below_terrain(ground: Any, fp: Footprint, h: wp.vec4, k: int) -> bool:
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
def sample_height(ground: Any, fp: Footprint, a: int, b: int, k: int) -> float:
    """Ground height of SPEC §3 sample k (1..K) from corner a toward b; NaN on a miss."""
    j = k
    if a > b:
        j = ground.options.samples + 1 - k
    pair = pair_index(a, b)
    if ground.samples != wp.uint64(0):  # cast ahead (kernels/pipeline.py)
        row = wp.array(ptr=ground.samples, shape=(4 * ground.options.samples,), dtype=float)
        return row[pair * ground.options.samples + j - 1]
    p = pair_sample_point(fp, pair, j, ground.options.samples)
    return ground_height(ground, p[0], p[1])


@wp.func
def obstruction(ground: Any, fp: Footprint, a: int, b: int, ha: float, hb: float):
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
def sample_pair(ground: Any, fp: Footprint, st: TableState, a: int, b: int):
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
def lift_if_obstructed(ground: Any, fp: Footprint, st: TableState, a: int, b: int) -> TableState:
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
    ground: Any, fp: Footprint, st: TableState, fixed: int, moving: int
) -> TableState:
    """SPEC §3 "if obstruction: pivot-raise ``moving`` about ``fixed``"."""
    out, o, pivot_h = sample_pair(ground, fp, st, fixed, moving)
    if o > ground.options.tol:
        out.h = set_height(out.h, moving, wp.max(out.h[moving], pivot_h))
    return out


@wp.func
def strike_test(ground: Any, fp: Footprint, st: TableState, a: int, b: int) -> TableState:
    """SPEC §3 strike test on edge pair (a, b): an obstruction above the clearance is illegal."""
    out, o, pivot_hb = sample_pair(ground, fp, st, a, b)
    if o > fp.clearance:
        out.status = STATUS_BELLY_STRIKE
    return out


@wp.func
def obstructed(ground: Any, fp: Footprint, st: TableState, a: int, b: int):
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
def start_state() -> TableState:
    st = TableState()
    st.h = wp.vec4(0.0)
    st.status = STATUS_OK
    st.flags = 0
    st.rays = 4  # the corner rays
    return st
