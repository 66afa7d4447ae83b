"""The terrain-matching kernel: one thread per vehicle runs SPEC §1-§9 and §12 (see
kernels/tables.py; the collision test: kernels/objects.py).

Vehicle fields are struct-of-arrays; a field of length 1 is shared by the whole fleet and read
as ``field[i % field.shape[0]]``. Thread ``t`` handles vehicle ``order[t]`` (a Morton order of
the centres, so neighbouring threads cast neighbouring rays) and writes that vehicle's slot,
so results come back in input order.

:func:`evaluate_kernel` does everything in one launch (the CPU default); kernels/pipeline.py
splits the same functions into passes that keep a GPU busy (the CUDA default).
"""

from typing import Any

import warp as wp

from .ground import (
    Ground,
    LevelGround,
    TableOptions,
    Terrain,
    ground_height,
    level_ground,
    on_a_level,
    terrain_has_roofs,
    terrain_headroom_hit,
    vehicle_ground,
)
from .kinds import governing_at, special_table
from .objects import NO_OBJECT, Box, Walls, collision_at, shrunk_box
from .tables import (
    BRANCH_NORMAL,
    STATUS_BELLY_STRIKE,
    STATUS_COLLISION,
    STATUS_HEADROOM,
    STATUS_NO_GROUND,
    STATUS_OK,
    STATUS_TOO_STEEP,
    Footprint,
    TableState,
    pair_sample_point,
    sample_height,
    settle,
    start_state,
)

wp.set_module_options({"enable_backward": False})


@wp.func
def broadcast(field: wp.array(dtype=float), i: int) -> float:
    """A per-vehicle field, or one value for the whole fleet (length 1)."""
    return field[i % field.shape[0]]


@wp.struct
class FleetArrays:
    """The fleet as struct-of-arrays: float32 fields of length V, or 1 (shared by all).

    Attributes:
        cx, cz: centre [m]; heading_deg [deg]; length, width, clearance [m];
        max_pitch, max_roll: SPEC §9 limits [rad] (inf: off).
        override_diameter: SPEC §12 trees of stem diameter <= this are pushed over [m].
        y_ref: SPEC §13 level [m, local] (NaN: off); reach [m] (NaN: length / 2);
        hull_height [m] (NaN: off).
    """

    cx: wp.array(dtype=float)
    cz: wp.array(dtype=float)
    heading_deg: wp.array(dtype=float)
    length: wp.array(dtype=float)
    width: wp.array(dtype=float)
    clearance: wp.array(dtype=float)
    max_pitch: wp.array(dtype=float)
    max_roll: wp.array(dtype=float)
    override_diameter: wp.array(dtype=float)
    y_ref: wp.array(dtype=float)
    reach: wp.array(dtype=float)
    hull_height: wp.array(dtype=float)


@wp.struct
class Vehicle:
    """One vehicle's fields (see :class:`FleetArrays`); ``c`` is the centre (x, z) [m]."""

    c: wp.vec2
    heading: float
    length: float
    width: float
    clearance: float
    max_pitch: float
    max_roll: float
    override_diameter: float
    y_ref: float
    reach: float
    hull_height: float


@wp.func
def vehicle_at(fleet: FleetArrays, i: int) -> Vehicle:
    """Vehicle i of the fleet (a length-1 field gives every vehicle its one value)."""
    v = Vehicle()
    v.c = wp.vec2(broadcast(fleet.cx, i), broadcast(fleet.cz, i))
    v.heading = broadcast(fleet.heading_deg, i)
    v.length = broadcast(fleet.length, i)
    v.width = broadcast(fleet.width, i)
    v.clearance = broadcast(fleet.clearance, i)
    v.max_pitch = broadcast(fleet.max_pitch, i)
    v.max_roll = broadcast(fleet.max_roll, i)
    v.override_diameter = broadcast(fleet.override_diameter, i)
    v.y_ref = broadcast(fleet.y_ref, i)
    v.reach = broadcast(fleet.reach, i)
    v.hull_height = broadcast(fleet.hull_height, i)
    return v


@wp.func
def vehicle_y_from(v: Vehicle) -> float:
    """SPEC §13: where vehicle ``v``'s rays start, ``y_ref + reach`` [m] (``reach`` NaN:
    ``length / 2``); NaN when ``y_ref`` is off (every ray from the top, SPEC §2)."""
    reach = v.reach
    if wp.isnan(reach):
        reach = 0.5 * v.length
    return v.y_ref + reach


@wp.func
def ground_of(terrain: Terrain, options: TableOptions, feature: int, v: Vehicle) -> Ground:
    """The ground vehicle ``v`` governed by ``feature`` (-1: none) reads: §6 (other craters
    filled back) from its level (§13)."""
    return vehicle_ground(terrain, options, feature, vehicle_y_from(v), v.hull_height)


@wp.func
def vehicle_index(order: wp.array(dtype=int), t: int) -> int:
    """Input index of the vehicle at processing position t (identity when ``order`` is empty)."""
    if order.shape[0] > 0:
        return order[t]
    return t


@wp.func
def hull_strikes(ground: Any, fp: Footprint, h: wp.vec4, grid: int) -> bool:
    """SPEC §9 hull check: does the ground rise more than the clearance above the contact plane
    anywhere on a ``grid`` x ``grid`` lattice under the hull (parameters i/(grid+1))?"""
    for i in range(1, grid + 1):
        a = float(i) / float(grid + 1)  # rear (0) -> front (1)
        for j in range(1, grid + 1):
            b = float(j) / float(grid + 1)  # left (0) -> right (1)
            # bilinear in the corners: 0 (a=1, b=0), 1 (1, 1), 2 (0, 0), 3 (0, 1)
            w0 = a * (1.0 - b)
            w1 = a * b
            w2 = (1.0 - a) * (1.0 - b)
            w3 = (1.0 - a) * b
            x = w0 * fp.px[0] + w1 * fp.px[1] + w2 * fp.px[2] + w3 * fp.px[3]
            z = w0 * fp.pz[0] + w1 * fp.pz[1] + w2 * fp.pz[2] + w3 * fp.pz[3]
            plane = w0 * h[0] + w1 * h[1] + w2 * h[2] + w3 * h[3]
            g = ground_height(ground, x, z)
            if not wp.isnan(g):
                if g - plane > fp.clearance:
                    return True
    return False


@wp.func
def roof_over(ground: LevelGround, x: float, z: float, g: float, plane: float) -> bool:
    """SPEC §13 roof strike at (x, z) [m] with ground ``g`` and contact-plane height ``plane``
    [m]: a surface in the band ``(g + s, max(g, plane) + H)`` (docs/notes.md "Spec")."""
    if wp.isnan(g):
        return False
    reach_up = wp.max(g, plane) - g + ground.hull_height
    return terrain_headroom_hit(ground.terrain, x, z, g, reach_up, ground.options.tol)


@wp.func(inline=False)
def headroom_strikes(ground: LevelGround, fp: Footprint, h: wp.vec4) -> bool:
    """SPEC §13 headroom test on the table's heights ``h``: a roof within ``hull_height`` over
    a corner, over one of the K samples of each of the four sides (pairs of
    ``tables.pair_index``), or over a §9 hull-check point when ``hull_grid`` > 0. Nothing is
    cast on a terrain without roofs (``ground.terrain_has_roofs``). Out of line, as
    ``ground.level_ray``: only a vehicle with a ``hull_height`` calls it."""
    if not terrain_has_roofs(ground.terrain):
        return False
    for k in range(4):
        if roof_over(ground, fp.px[k], fp.pz[k], fp.g[k], h[k]):
            return True
    samples = ground.options.samples
    for pair in range(4):
        lo = 2 * pair
        hi = lo + 1
        if pair >= 2:
            lo = pair - 2
            hi = lo + 2
        for j in range(1, samples + 1):
            p = pair_sample_point(fp, pair, j, samples)
            s = float(j) / float(samples + 1)
            line = h[lo] + s * (h[hi] - h[lo])
            if roof_over(ground, p[0], p[1], sample_height(ground, fp, lo, hi, j), line):
                return True
    grid = ground.options.hull_grid
    for i in range(1, grid + 1):
        a = float(i) / float(grid + 1)
        for j in range(1, grid + 1):
            b = float(j) / float(grid + 1)
            w0 = a * (1.0 - b)
            w1 = a * b
            w2 = (1.0 - a) * (1.0 - b)
            w3 = (1.0 - a) * b
            x = w0 * fp.px[0] + w1 * fp.px[1] + w2 * fp.px[2] + w3 * fp.px[3]
            z = w0 * fp.pz[0] + w1 * fp.pz[1] + w2 * fp.pz[2] + w3 * fp.pz[3]
            plane = w0 * h[0] + w1 * h[1] + w2 * h[2] + w3 * h[3]
            if roof_over(ground, x, z, ground_height(ground, x, z), plane):
                return True
    return False


@wp.func
def headroom_applies(status: int) -> bool:
    """Whether the headroom test may still set HEADROOM: SPEC §13's precedence NO_GROUND >
    COLLISION > HEADROOM > BELLY_STRIKE > TOO_STEEP."""
    return status == STATUS_OK or status == STATUS_BELLY_STRIKE or status == STATUS_TOO_STEEP


@wp.func
def pitch_roll(h: wp.vec4, length: float, width: float) -> wp.vec2:
    """SPEC §8: pitch (nose up +) and roll (left side up +) [rad]."""
    pitch = wp.atan2(0.5 * ((h[0] + h[1]) - (h[2] + h[3])), length)
    roll = wp.atan2(0.5 * ((h[0] + h[2]) - (h[1] + h[3])), width)
    return wp.vec2(pitch, roll)


@wp.func
def vehicle_corners(
    c: wp.vec2, heading: float, length: float, width: float, clearance: float
) -> Footprint:
    """SPEC §1 corners of the hull footprint (centre ``c`` [m], heading [deg], sizes [m]).

    The corner-ray heights ``g`` are left at zero: see :func:`cast_corner_rays`.
    """
    psi = wp.radians(heading)
    fwd = wp.vec2(wp.cos(psi), wp.sin(psi))
    right = wp.vec2(-fwd[1], fwd[0])
    half_l = 0.5 * length
    half_w = 0.5 * width
    p0 = c + half_l * fwd - half_w * right
    p1 = c + half_l * fwd + half_w * right
    p2 = c - half_l * fwd - half_w * right
    p3 = c - half_l * fwd + half_w * right
    fp = Footprint()
    fp.px = wp.vec4(p0[0], p1[0], p2[0], p3[0])
    fp.pz = wp.vec4(p0[1], p1[1], p2[1], p3[1])
    fp.g = wp.vec4(0.0)
    fp.clearance = clearance
    return fp


@wp.func
def cast_corner_rays(ground: Any, fp: Footprint) -> Footprint:
    """SPEC §2 the four corner rays, as the vehicle sees the ground (§6; NaN: a miss)."""
    out = fp
    out.g = wp.vec4(
        ground_height(ground, fp.px[0], fp.pz[0]),
        ground_height(ground, fp.px[1], fp.pz[1]),
        ground_height(ground, fp.px[2], fp.pz[2]),
        ground_height(ground, fp.px[3], fp.pz[3]),
    )
    return out


@wp.func
def vehicle_footprint(
    ground: Any, c: wp.vec2, heading: float, length: float, width: float, clearance: float
) -> Footprint:
    """SPEC §1 corners of the hull footprint and SPEC §2 the four corner rays (NaN: a miss)."""
    return cast_corner_rays(ground, vehicle_corners(c, heading, length, width, clearance))


@wp.func
def missed_ground(fp: Footprint) -> bool:
    """SPEC §2: a corner ray missed the terrain."""
    return wp.isnan(fp.g[0]) or wp.isnan(fp.g[1]) or wp.isnan(fp.g[2]) or wp.isnan(fp.g[3])


@wp.func
def runs_special_table(feature: int, g: wp.vec4) -> bool:
    """Does a §5/§6 table run: a feature governs the vehicle (SPEC §7) and all four corner
    rays hit (a §2 NO_GROUND vehicle runs no table)?"""
    return feature >= 0 and not (
        wp.isnan(g[0]) or wp.isnan(g[1]) or wp.isnan(g[2]) or wp.isnan(g[3])
    )


@wp.func
def normal_table(fp: Footprint) -> TableState:
    """A vehicle no table of §5/§6 runs for: SPEC §2 NO_GROUND, else the §4 settle rule."""
    st = start_state()
    if missed_ground(fp):  # §2: NO_GROUND before any table runs
        st.status = STATUS_NO_GROUND
    else:  # §4 normal terrain
        st = settle(fp, st)
    return st


@wp.func
def colliding_object(ground: Any, b: Box, override_diameter: float) -> int:
    """SPEC §12: the first object (scene order) the footprint, shrunk by ``tol`` into box
    ``b``, collides with, or -1 (also for a scene without objects: one comparison); any
    colliding one where the launch wants only the status (``TableOptions.first_object`` 0)."""
    if ground.terrain.objects == wp.uint64(0):
        return NO_OBJECT
    return collision_at(ground.terrain.objects, b, override_diameter, ground.options.first_object)


@wp.func
def colliding_wall(ground: Ground, b: Box, y_ref: float) -> int:
    """No wall for a vehicle without ``y_ref`` (a plain ground): it is on the road, not in a
    tunnel, and its code holds no second out-of-line collision scan."""
    return NO_OBJECT


@wp.func
def colliding_wall(ground: LevelGround, b: Box, y_ref: float) -> int:  # noqa: F811 (a Warp overload)
    """SPEC §13: a culvert's tunnel walls are obstacles (§12) for a vehicle whose level
    ``y_ref`` [m] is below the culvert's roof (not for one with ``y_ref`` off or above it, on
    the road): the first wall the footprint (shrunk by ``tol`` into box ``b``) collides with,
    as its ``object`` number (after the scene's objects: ``Walls.first``), or -1.
    Culverts whose walls overlap in plan: only the first wall met is weighed."""
    if ground.terrain.walls == wp.uint64(0) or wp.isnan(y_ref):
        return NO_OBJECT
    walls = wp.array(ptr=ground.terrain.walls, shape=(1,), dtype=Walls)[0]
    w = collision_at(walls.objects, b, 0.0, 1)  # the first wall: its roof decides
    if w < 0:
        return NO_OBJECT
    roof = wp.array(ptr=walls.roofs, shape=(w + 1,), dtype=float)[w]
    if y_ref < roof:
        return walls.first + w
    return NO_OBJECT


@wp.func
def headroom_step(ground: Ground, fp: Footprint, st: TableState) -> TableState:
    """No headroom test for a vehicle without ``hull_height`` or ``y_ref`` (a plain ground)."""
    return st


@wp.func
def headroom_step(ground: LevelGround, fp: Footprint, st: TableState) -> TableState:  # noqa: F811 (a Warp overload)
    """SPEC §13: ``HEADROOM`` where a roof lies within ``hull_height`` over the table's heights,
    for a status it outranks."""
    out = st
    if not wp.isnan(ground.hull_height):
        if headroom_applies(out.status):  # (nested: the cast only where it may count)
            if headroom_strikes(ground, fp, out.h):
                out.status = STATUS_HEADROOM
    return out


@wp.func
def legality_extensions(ground: Any, fp: Footprint, st: TableState, v: Vehicle):
    """What follows the table, in SPEC §12's and §13's precedence (NO_GROUND, COLLISION,
    HEADROOM, the table's BELLY_STRIKE, TOO_STEEP): the collision test (§12), the headroom
    test when ``hull_height`` is given (§13), then on a position still legal the §9 hull
    check and the pitch/roll limits.

    Returns ``(state, angles, object)``: ``angles = (pitch, roll)`` [rad] of the state's
    heights, ``object`` the first colliding object (-1: none), whatever the status.
    """
    out = st
    box = shrunk_box(fp, ground.options.tol)
    obj = colliding_object(ground, box, v.override_diameter)
    if obj < 0:  # §13: a culvert's walls, below its roof
        obj = colliding_wall(ground, box, v.y_ref)
    if obj >= 0 and out.status != STATUS_NO_GROUND:
        out.status = STATUS_COLLISION
    out = headroom_step(ground, fp, out)  # §13 (a vehicle on a level only)
    hull_grid = ground.options.hull_grid
    if out.status == STATUS_OK and hull_grid > 0:
        out.rays = out.rays + hull_grid * hull_grid
        if hull_strikes(ground, fp, out.h, hull_grid):
            out.status = STATUS_BELLY_STRIKE
    angles = pitch_roll(out.h, v.length, v.width)
    if out.status == STATUS_OK:
        if wp.abs(angles[0]) > v.max_pitch or wp.abs(angles[1]) > v.max_roll:
            out.status = STATUS_TOO_STEEP
    return out, angles, obj


@wp.func
def match_vehicle(terrain: Terrain, options: TableOptions, v: Vehicle):
    """SPEC §1-§9 for one vehicle.

    Returns ``(state, branch, feature, angles, object)``: the final state, the table's
    ``BRANCH_*`` code, the governing feature (-1: none), ``angles = (pitch, roll)`` [rad] of
    the state's heights and the first colliding object (SPEC §12, -1: none); the caller
    applies SPEC §8's previous-pose rule.
    """
    feature = governing_at(terrain, v.c, v.y_ref)  # §7 (a culvert: §13)
    ground = ground_of(terrain, options, feature, v)  # §6: other craters filled back; §13
    if on_a_level(ground.y_from, ground.hull_height):
        st, branch, angles, obj = match_on_level(level_ground(ground), v)
    else:
        st, branch, angles, obj = match_on(ground, v)
    return st, branch, feature, angles, obj


@wp.struct
class AnyLevels:
    """Tag (a :func:`match_vehicle_in` argument) of a launch whose vehicles may stand on a
    level or test their headroom (SPEC §13): each vehicle is tested (:func:`match_vehicle`)."""

    unused: int


@wp.struct
class NoLevels:
    """Tag of a launch none of whose vehicles has ``y_ref`` or ``hull_height`` (SPEC §13 off,
    the host's promise): every vehicle takes the plain path, and the launch's kernel holds no
    out-of-line level call (its address-taken results doubled the GPU sweep kernel's local
    memory traffic: docs/notes.md "Registers")."""

    unused: int


@wp.func
def match_vehicle_in(levels: AnyLevels, terrain: Terrain, options: TableOptions, v: Vehicle):
    """:func:`match_vehicle` (the tag picks the kernel's variant at compile time)."""
    return match_vehicle(terrain, options, v)


@wp.func
def match_vehicle_in(levels: NoLevels, terrain: Terrain, options: TableOptions, v: Vehicle):  # noqa: F811 (a Warp overload)
    """:func:`match_vehicle` of a vehicle without ``y_ref`` and ``hull_height``: its plain path
    alone (what :func:`match_vehicle` runs for it)."""
    feature = governing_at(terrain, v.c, v.y_ref)  # §7
    st, branch, angles, obj = match_on(ground_of(terrain, options, feature, v), v)
    return st, branch, feature, angles, obj


@wp.func
def match_on(ground: Any, v: Vehicle):
    """:func:`match_vehicle` on the vehicle's ground: ``(state, branch, angles, object)``."""
    fp = vehicle_footprint(ground, v.c, v.heading, v.length, v.width, v.clearance)  # §1, §2
    branch = BRANCH_NORMAL
    if runs_special_table(ground.governing, fp.g):  # §5, §6
        st, branch = special_table(ground, fp, v.heading)
    else:  # §2 NO_GROUND or §4 normal terrain
        st = normal_table(fp)
    st, angles, obj = legality_extensions(ground, fp, st, v)  # §12, §9
    return st, branch, angles, obj


@wp.func(inline=False)
def match_on_level(ground: LevelGround, v: Vehicle):
    """:func:`match_on` for a vehicle on a level (SPEC §13), out of line: the level casts
    and the headroom test stay out of the plain path's registers."""
    return match_on(ground, v)


@wp.struct
class Outputs:
    """Per-vehicle results, each array of length V, written at the vehicle's input index.

    Attributes (host: ``warp_terrain.evaluate.DeviceResult``; meaning: ``Result``):
        heights: vec4 corner heights [m]; y, pitch, roll: float32 [m, rad, rad];
        status, branch, flags, feature, rays, object: int32.
    """

    heights: wp.array(dtype=wp.vec4)
    y: wp.array(dtype=float)
    pitch: wp.array(dtype=float)
    roll: wp.array(dtype=float)
    status: wp.array(dtype=int)
    branch: wp.array(dtype=int)
    flags: wp.array(dtype=int)
    feature: wp.array(dtype=int)
    rays: wp.array(dtype=int)
    object: wp.array(dtype=int)


@wp.func
def store_result(
    i: int,
    st: TableState,
    branch: int,
    feature: int,
    obj: int,
    angles: wp.vec2,
    length: float,
    width: float,
    previous: wp.array(dtype=wp.vec4),
    out: Outputs,
):
    """SPEC §8 outputs of vehicle i; an illegal position reports the previous pose, or NaN."""
    h = st.h
    pose_angles = angles
    if st.status != STATUS_OK:
        h = wp.vec4(wp.nan)
        if previous.shape[0] > 0:
            h = previous[i]
        pose_angles = pitch_roll(h, length, width)
    out.heights[i] = h
    out.y[i] = 0.25 * (h[0] + h[1] + h[2] + h[3])
    out.pitch[i] = pose_angles[0]
    out.roll[i] = pose_angles[1]
    out.status[i] = st.status
    out.branch[i] = branch
    out.flags[i] = st.flags
    out.feature[i] = feature
    out.rays[i] = st.rays
    out.object[i] = obj


@wp.kernel
def evaluate_kernel(
    terrain: Terrain,
    options: TableOptions,
    # Vehicles:
    fleet: FleetArrays,
    previous: wp.array(dtype=wp.vec4),  # (V,) previous heights, or empty
    order: wp.array(dtype=int),  # processing order, or empty for identity
    # Out:
    out: Outputs,
):
    """SPEC §1-§9 for every vehicle, one thread each (thread t handles vehicle ``order[t]``)."""
    i = vehicle_index(order, wp.tid())
    v = vehicle_at(fleet, i)
    st, branch, feature, angles, obj = match_vehicle(terrain, options, v)
    store_result(i, st, branch, feature, obj, angles, v.length, v.width, previous, out)
