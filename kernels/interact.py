"""Vehicles among vehicles (SPEC §12, sweeps with ``interact`` on): one step a launch.

The host (``warp_terrain/sweep/interact.py``) runs each step as

1. :func:`propose_kernel`: every route makes its proposal (``kernels/sweep.py``
   ``propose_step``, the same steps 1-3 as ``sweep_kernel``) and writes its start centre as
   a point for the hash grid;
2. ``wp.HashGrid.build`` over those ``n`` points, cell = ``radius``: the largest footprint
   diagonal plus the longest step (two footprints whose centres are farther apart than the
   diagonal cannot overlap, and a proposal lies within a step of its start);
3. :func:`resolve_kernel`: a proposal collides when its footprint overlaps
   (a) another route's footprint at the start of the step, or (b) the proposal of a route
   that goes first (a lower route id; equal ids: the lower index); a colliding proposal is judged
   ``COLLISION`` (over the table's BELLY_STRIKE / TOO_STEEP, not over NO_GROUND: SPEC §12's
   precedence); then ``settle_step`` (steps 4-5) writes the new state to a second buffer.

Every thread reads only the step's starts and proposals and writes only its own route, so
the result is the same for any thread count or order. A done route proposes nothing
(``NO_PROPOSAL``) and still occupies its start footprint, as does a blocked one. The
footprint a route occupies is that of its last accepted pose (``RouteState.pose_heading``):
the turn after a blocked step only steers the next try, it does not pivot the hull.
"""

import warp as wp

from .evaluate import AnyLevels
from .ground import TableOptions, Terrain
from .objects import Box, boxes_overlap, heading_box
from .sweep import (
    NO_PROPOSAL,
    Proposal,
    RouteParams,
    RouteState,
    propose_step,
    record_step,
    settle_step,
)
from .tables import STATUS_COLLISION, STATUS_NO_GROUND, STATUS_OK

wp.set_module_options({"enable_backward": False})

#: :func:`start_overlap_kernel`'s answer for a route whose start overlaps no other.
NO_ROUTE = wp.constant(-1)


@wp.func
def half_diagonal(p: RouteParams) -> float:
    """Half the diagonal of route ``p``'s footprint [m]: its bounding circle's radius."""
    return 0.5 * wp.sqrt(p.vehicle.length * p.vehicle.length + p.vehicle.width * p.vehicle.width)


@wp.func
def pose(cx: float, cz: float, heading: float) -> wp.vec4:
    """(cx, cz, cos ψ, sin ψ) of centre (cx, cz) [m] and heading ψ [deg]."""
    psi = wp.radians(heading)
    return wp.vec4(cx, cz, wp.cos(psi), wp.sin(psi))


@wp.kernel
def propose_kernel(
    terrain: Terrain,
    options: TableOptions,
    seed: int,
    step: int,  # the step k
    dt: float,  # [s]
    offset: int,  # first route of this launch
    params: wp.array(dtype=RouteParams),  # (n,)
    waypoints: wp.array2d(dtype=wp.vec2),  # (n or 1, W)
    state: wp.array(dtype=RouteState),  # (n,) at the start of the step
    # Out:
    proposals: wp.array(dtype=Proposal),  # (n,)
    points: wp.array(dtype=wp.vec3),  # (n,) (x, 0, z): the starts [m], for the hash grid
    poses: wp.array(dtype=wp.vec4),  # (2 n,) the points' (x, z, cos ψ, sin ψ)
    reach: wp.array(dtype=float),  # (2 n,) the points' reach, see below
):
    """Step 1 of the host loop: route ``offset + tid``'s proposal, its start as a grid point,
    and the poses of both (start at ``i``, proposal at ``n + i``): centre [m], unit forward
    (cos ψ, sin ψ), and reach (half the footprint's diagonal [m]; -1 for the proposal of a
    route that proposes nothing)."""
    i = wp.tid() + offset
    n = params.shape[0]
    p = params[i]
    s = state[i]
    q = Proposal()
    q.cx = s.cx
    q.cz = s.cz
    q.heading = s.heading
    q.status = NO_PROPOSAL
    if s.done == 0:
        route_key = int(wp.rand_init(seed, p.route_id))
        wp_row = i % waypoints.shape[0]
        q = propose_step(terrain, options, p, s, waypoints, wp_row, route_key, step,
                         p.speed * dt, AnyLevels())  # fmt: skip
    proposals[i] = q
    points[i] = wp.vec3(s.cx, 0.0, s.cz)
    poses[i] = pose(s.cx, s.cz, s.pose_heading)  # the occupied footprint
    poses[n + i] = pose(q.cx, q.cz, q.heading)
    reach[i] = half_diagonal(p)
    reach[n + i] = half_diagonal(p)
    if q.status == NO_PROPOSAL:
        reach[n + i] = -1.0


@wp.func
def pose_box(pose: wp.vec4, size: wp.vec2, tol: float) -> Box:
    """The footprint box at ``pose`` (x, z [m], cos ψ, sin ψ) of a vehicle of ``size``
    (length, width) [m], shrunk by ``tol`` [m] (``heading_box``)."""
    return heading_box(wp.vec2(pose[0], pose[1]), wp.vec2(pose[2], pose[3]), size[0], size[1], tol)


@wp.func
def proposal_collides(
    grid: wp.uint64,
    radius: float,
    tol: float,
    poses: wp.array(dtype=wp.vec4),
    reach: wp.array(dtype=float),
    sizes: wp.array(dtype=wp.vec2),
    priority: wp.array(dtype=int),
    i: int,
) -> bool:
    """SPEC §12's one-pass rule for route ``i``'s proposal: does it overlap another route's
    start footprint, or the proposal of a route that goes first (lower ``priority``: a lower
    route id)? Candidates come from the hash grid; those whose bounding circles are apart
    are skipped."""
    n = sizes.shape[0]
    me = poses[n + i]
    my_reach = reach[n + i]
    box = pose_box(me, sizes[i], 0.0)
    box_in = pose_box(me, sizes[i], tol)
    query = wp.hash_grid_query(grid, wp.vec3(me[0], 0.0, me[1]), radius)
    j = int(0)
    hit = bool(False)
    while wp.hash_grid_query_next(query, j):
        if j != i:
            # (a) route j's footprint at the start of the step
            o = poses[j]
            d = wp.vec2(o[0] - me[0], o[1] - me[1])
            if wp.length(d) < my_reach + reach[j]:
                size = sizes[j]
                if boxes_overlap(box, box_in, pose_box(o, size, 0.0), pose_box(o, size, tol)):
                    hit = True
                    break
            # (b) its proposal, if it goes first (none from a done route: reach -1)
            if reach[n + j] >= 0.0 and priority[j] < priority[i]:
                o = poses[n + j]
                d = wp.vec2(o[0] - me[0], o[1] - me[1])
                if wp.length(d) < my_reach + reach[n + j]:
                    size = sizes[j]
                    if boxes_overlap(box, box_in, pose_box(o, size, 0.0), pose_box(o, size, tol)):
                        hit = True
                        break
    return hit


@wp.kernel
def resolve_kernel(
    grid: wp.uint64,
    radius: float,  # [m] the largest footprint diagonal + the longest step
    tol: float,  # [m] the tables' tol
    step: int,
    dt: float,  # [s]
    record_every: int,  # 0: no trajectory
    offset: int,
    params: wp.array(dtype=RouteParams),
    waypoints: wp.array2d(dtype=wp.vec2),
    state: wp.array(dtype=RouteState),  # (n,) at the start of the step (read only)
    proposals: wp.array(dtype=Proposal),
    poses: wp.array(dtype=wp.vec4),  # (2 n,) from propose_kernel
    reach: wp.array(dtype=float),  # (2 n,) from propose_kernel
    sizes: wp.array(dtype=wp.vec2),  # (n,) (length, width) [m]
    priority: wp.array(dtype=int),  # (n,) rank by (route id, index): lower goes first
    # Out:
    state_out: wp.array(dtype=RouteState),  # (n,) after the step
    traj_out: wp.array3d(dtype=float),
    traj_blocked_out: wp.array2d(dtype=wp.uint8),
):
    """Step 3 of the host loop: judge route ``offset + tid``'s proposal, then settle it."""
    i = wp.tid() + offset
    p = params[i]
    s = state[i]
    q = proposals[i]
    was_blocked = int(0)
    if q.status != NO_PROPOSAL:
        status = q.status
        # SPEC §12 precedence: NO_GROUND, then COLLISION, then the table's statuses
        if status != STATUS_NO_GROUND:
            if proposal_collides(grid, radius, tol, poses, reach, sizes, priority, i):
                status = STATUS_COLLISION
        s = settle_step(p, s, q, status, waypoints, i % waypoints.shape[0], p.speed * dt)
        if status != STATUS_OK:
            was_blocked = 1
    record_step(traj_out, traj_blocked_out, i, step, record_every, s, was_blocked)
    state_out[i] = s


@wp.func
def poses_overlap(a: wp.vec4, size_a: wp.vec2, b: wp.vec4, size_b: wp.vec2, tol: float) -> bool:
    """Do two vehicles at poses ``a`` and ``b`` (:func:`pose`) of sizes (length, width) [m]
    overlap by more than touching (``boxes_overlap``, ``tol`` [m])?"""
    return boxes_overlap(
        pose_box(a, size_a, 0.0), pose_box(a, size_a, tol),
        pose_box(b, size_b, 0.0), pose_box(b, size_b, tol),
    )  # fmt: skip


@wp.kernel
def start_points_kernel(
    offset: int,  # first route of this launch
    state: wp.array(dtype=RouteState),  # (n,) the start states (init_kernel)
    # Out:
    points: wp.array(dtype=wp.vec3),  # (n,) (x, 0, z): the start centres [m], for the hash grid
):
    """The hash grid's points of :func:`start_overlap_kernel`: route ``offset + tid``'s start."""
    i = wp.tid() + offset
    points[i] = wp.vec3(state[i].cx, 0.0, state[i].cz)


@wp.kernel
def start_overlap_kernel(
    grid: wp.uint64,  # over the n start centres
    radius: float,
    tol: float,
    offset: int,  # first route of this launch
    sizes: wp.array(dtype=wp.vec2),  # (n,) (length, width) [m]
    state: wp.array(dtype=RouteState),  # (n,) the start states (init_kernel)
    # Out:
    other: wp.array(dtype=int),  # (n,) lowest index of a route whose start overlaps, or -1
):
    """Routes whose start footprints overlap (refused by the host: vehicles that start
    inside each other could never separate under the one-pass rule)."""
    i = wp.tid() + offset
    s = state[i]
    me = pose(s.cx, s.cz, s.pose_heading)
    query = wp.hash_grid_query(grid, wp.vec3(s.cx, 0.0, s.cz), radius)
    j = int(0)
    best = int(NO_ROUTE)
    while wp.hash_grid_query_next(query, j):
        if j != i and (best < 0 or j < best):
            t = state[j]
            if poses_overlap(me, sizes[i], pose(t.cx, t.cz, t.pose_heading), sizes[j], tol):
                best = j
    other[i] = best
