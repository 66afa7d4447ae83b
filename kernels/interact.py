"""Vehicles among vehicles (SPEC §12, sweeps with ``interact`` on): one step a launch.

The host (``warp_terrain/sweep/interact.py``) runs each step as

1. :func:`propose_kernel`: every route makes its proposal (``kernels/sweep.py``
   ``propose_step``, the same steps 1-3 as ``sweep_kernel``) and writes two points for the
   hash grid: its start centre at ``i`` and its proposed centre at ``n + i``;
2. ``wp.HashGrid.build`` over those ``2 n`` points, cell = ``radius`` (the largest footprint
   diagonal: two footprints whose centres are farther apart cannot overlap);
3. :func:`resolve_kernel`: a terrain-legal proposal collides when its footprint overlaps
   (a) another route's footprint at the start of the step, or (b) the proposal of another
   route of lower priority (route id, then index); a colliding proposal is judged
   ``COLLISION``; then ``settle_step`` (steps 4-5) writes the new state to a second buffer.

Every thread reads only the step's starts and proposals and writes only its own route, so
the result is the same for any thread count or order. A done route proposes nothing
(``NO_PROPOSAL``) and still occupies its start footprint, as does a blocked one.
"""

import warp as wp

from .evaluate import vehicle_corners
from .ground import TableOptions, Terrain
from .objects import footprints_overlap
from .sweep import (
    NO_PROPOSAL,
    Proposal,
    RouteParams,
    RouteState,
    propose_step,
    record_step,
    settle_step,
)
from .tables import STATUS_COLLISION, STATUS_OK, Footprint

wp.set_module_options({"enable_backward": False})

#: :func:`start_overlap_kernel`'s answer for a route whose start overlaps no other.
NO_ROUTE = wp.constant(-1)


@wp.func
def route_footprint(p: RouteParams, cx: float, cz: float, heading: float) -> Footprint:
    """Route ``p``'s footprint at centre (cx, cz) [m] and ``heading`` [deg] (SPEC §1)."""
    return vehicle_corners(wp.vec2(cx, cz), heading, p.vehicle.length, p.vehicle.width, 0.0)


@wp.func
def yields_to(params: wp.array(dtype=RouteParams), i: int, j: int) -> bool:
    """Does route ``i`` yield to route ``j``: a lower route id, or the same id earlier?"""
    ri = params[i].route_id
    rj = params[j].route_id
    return rj < ri or (rj == ri and j < i)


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
    points: wp.array(dtype=wp.vec3),  # (2 n,) (x, 0, z): starts, then proposals [m]
):
    """Step 1 of the host loop: route ``offset + tid``'s proposal and its two grid points."""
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
        q = propose_step(terrain, options, p, s, waypoints, wp_row, route_key, step, p.speed * dt)
    proposals[i] = q
    points[i] = wp.vec3(s.cx, 0.0, s.cz)
    points[n + i] = wp.vec3(q.cx, 0.0, q.cz)


@wp.func
def proposal_collides(
    grid: wp.uint64,
    radius: float,
    tol: float,
    params: wp.array(dtype=RouteParams),
    state: wp.array(dtype=RouteState),
    proposals: wp.array(dtype=Proposal),
    i: int,
) -> bool:
    """SPEC §12's one-pass rule for route ``i``'s proposal: does it overlap another route's
    start footprint, or the proposal of a route it yields to (:func:`yields_to`)?"""
    n = params.shape[0]
    q = proposals[i]
    fp = route_footprint(params[i], q.cx, q.cz, q.heading)
    query = wp.hash_grid_query(grid, wp.vec3(q.cx, 0.0, q.cz), radius)
    j = int(0)
    hit = bool(False)
    while wp.hash_grid_query_next(query, j):
        if not hit:
            r = j
            if r >= n:
                r = j - n
            if r != i:
                if j < n:
                    s = state[r]
                    hit = footprints_overlap(
                        fp, route_footprint(params[r], s.cx, s.cz, s.heading), tol
                    )
                else:
                    o = proposals[r]
                    if o.status != NO_PROPOSAL and yields_to(params, i, r):
                        hit = footprints_overlap(
                            fp, route_footprint(params[r], o.cx, o.cz, o.heading), tol
                        )
    return hit


@wp.kernel
def resolve_kernel(
    grid: wp.uint64,
    radius: float,  # [m] the largest footprint diagonal
    tol: float,  # [m] the tables' tol
    step: int,
    dt: float,  # [s]
    record_every: int,  # 0: no trajectory
    offset: int,
    params: wp.array(dtype=RouteParams),
    waypoints: wp.array2d(dtype=wp.vec2),
    state: wp.array(dtype=RouteState),  # (n,) at the start of the step (read only)
    proposals: wp.array(dtype=Proposal),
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
        if status == STATUS_OK:
            if proposal_collides(grid, radius, tol, params, state, proposals, i):
                status = STATUS_COLLISION
        s = settle_step(p, s, q, status, waypoints, i % waypoints.shape[0], p.speed * dt)
        if status != STATUS_OK:
            was_blocked = 1
    record_step(traj_out, traj_blocked_out, i, step, record_every, s, was_blocked)
    state_out[i] = s


@wp.kernel
def start_overlap_kernel(
    grid: wp.uint64,  # over the n start centres
    radius: float,
    tol: float,
    params: wp.array(dtype=RouteParams),
    state: wp.array(dtype=RouteState),  # (n,) the start states (init_kernel)
    # Out:
    other: wp.array(dtype=int),  # (n,) lowest index of a route whose start overlaps, or -1
):
    """Routes whose start footprints overlap (refused by the host: vehicles that start
    inside each other could never separate under the one-pass rule)."""
    i = wp.tid()
    s = state[i]
    fp = route_footprint(params[i], s.cx, s.cz, s.heading)
    query = wp.hash_grid_query(grid, wp.vec3(s.cx, 0.0, s.cz), radius)
    j = int(0)
    best = int(NO_ROUTE)
    while wp.hash_grid_query_next(query, j):
        if j != i and (best < 0 or j < best):
            t = state[j]
            if footprints_overlap(fp, route_footprint(params[j], t.cx, t.cz, t.heading), tol):
                best = j
    other[i] = best
