"""Monte-Carlo route stepping (SPEC §10): one thread per route, a chunk of steps per launch.

Each thread runs steps ``[step_begin[0], min(step_begin[0] + chunk, steps))`` of its route,
reading and writing the route's :class:`RouteState` (so the host can launch chunk after chunk,
or replay one CUDA graph of ``sweep_kernel`` + ``advance_kernel``). Every step evaluates the
proposed pose with :func:`match_vehicle`, the same function ``evaluate`` runs.

Randomness is counter-based: step ``k`` of the route with id ``r`` draws from
``wp.rand_init(int(wp.rand_init(seed, r)), k)``, a state made fresh from (seed, route id, step)
and never carried between steps or launches. A route's result therefore does not depend on the
other routes in the launch, on the route or step chunking, on CPU threads, or on the machine.

One step (SPEC §10; the choices marked [gap] are this module's):

1. Aim: with waypoints left, ψ_try = direction to the current waypoint; else ψ_try = ψ. After a
   blocked step that turned (block_turn > 0) the turned heading is tried as it is (no aiming),
   so a blocked route side-steps before steering back [gap].
2. Noise: ψ_try += heading_noise · N(0, 1) (seeded).
3. Propose c' = c + v·dt·(cos ψ_try, sin ψ_try) and evaluate it with heading ψ_try.
4. Legal (status OK): accept c, ψ = c', ψ_try and the new pose; distance += v·dt; waypoints
   within ``waypoint_radius`` of c are passed; passing the last one reaches the goal and the
   route stops.
5. Illegal: the previous state is kept whole: centre, pose and the heading *before* this
   step's noise [gap]; the step counts as blocked. With block_turn > 0 the heading then turns
   by U(-block_turn, block_turn) (seeded) before the next try.

Levels (SPEC §13): for a route with ``RouteParams.levels`` set (the host sets it where the
scene has levels or the route gives ``y_ref``: ``warp_terrain.sweep.local``; per route, so a
route's result does not depend on the others), every step's vehicle stands at the route's
last accepted ``y`` (its ``y_ref``); before any accepted pose, the route's own ``y_ref`` (NaN:
the rays from the top). Without it every step reads the route's ``y_ref`` as given (NaN: off,
today's path).
"""

from typing import Any

import warp as wp

from .evaluate import AnyLevels, NoLevels, Vehicle, match_vehicle, match_vehicle_in
from .ground import TableOptions, Terrain
from .morton import MORTON_BITS, morton_code
from .tables import (
    STATUS_BELLY_STRIKE,
    STATUS_COLLISION,
    STATUS_HEADROOM,
    STATUS_OK,
    STATUS_TOO_STEEP,
    angle_mod360,
)

wp.set_module_options({"enable_backward": False})

#: Values recorded per trajectory point, in this order (the last axis of ``traj_out``).
TRAJ_CX = wp.constant(0)
TRAJ_CZ = wp.constant(1)
TRAJ_Y = wp.constant(2)
TRAJ_PITCH = wp.constant(3)
TRAJ_ROLL = wp.constant(4)
TRAJ_VALUES = 5
#: Bytes per recorded trajectory point (``traj_out``'s float32 values + ``traj_blocked_out``'s
#: uint8), the memory check's unit (``SweepOptions.check_record_memory``).
RECORD_BYTES = 4 * TRAJ_VALUES + 1


@wp.struct
class RouteParams:
    """One route's constants (host: ``warp_terrain.sweep.Routes``, broadcast per route).

    Attributes:
        route_id: the route's id; seeds its random stream.
        speed: v [m/s].
        vehicle: the route's vehicle record, every field of ``warp_terrain.vehicle``'s table
            (its ``c`` and ``heading`` unused: :func:`route_vehicle` sets them each step).
        heading_noise: std of the per-step heading change [deg].
        block_turn: half range of the turn after a blocked step [deg]; 0 = no turn.
        waypoint_radius: a waypoint is passed within this distance [m].
        waypoint_count: waypoints of this route (0: noise steering only).
        levels: 1: each step at the last accepted ``y`` (SPEC §13; module doc), 0: not.
    """

    route_id: int
    speed: float
    vehicle: Vehicle
    heading_noise: float
    block_turn: float
    waypoint_radius: float
    waypoint_count: int
    levels: int


@wp.struct
class RouteState:
    """A route's state between launches (and its per-route results at the end).

    Attributes:
        cx, cz: centre [m]. heading: ψ [deg] in [0, 360), the next try's (turned after a
            blocked step). pose_heading: heading of the last accepted pose (the start before
            any) [deg]: the footprint the route occupies (SPEC §12 among routes).
        y, pitch, roll: pose of the last accepted position [m, rad, rad] (NaN before any).
        status: ``Status`` of the last try (the start pose before the first step).
        waypoint: index of the current waypoint. done: 1 once the last waypoint is passed.
        turned: 1 when the last try was blocked and the heading turned.
        distance: path length of accepted steps [m]. blocked: blocked steps.
        steps_taken: steps tried (fewer than ``steps`` once done).
        max_pitch, max_roll: max |pitch|, |roll| over accepted poses (and a legal start) [rad].
        blocked_belly, blocked_steep, blocked_no_ground, blocked_collision, blocked_headroom:
            blocked steps by cause (their ``Status``: BELLY_STRIKE, TOO_STEEP, NO_GROUND — a
            corner off the map or over a hole —, COLLISION — an obstacle or a tree, SPEC §12
            —, HEADROOM — a roof within hull_height, SPEC §13); they sum to ``blocked``. Zero
            from ``RouteState()``.
    """

    cx: float
    cz: float
    heading: float
    pose_heading: float
    y: float
    pitch: float
    roll: float
    status: int
    waypoint: int
    done: int
    turned: int
    distance: float
    blocked: int
    steps_taken: int
    max_pitch: float
    max_roll: float
    blocked_belly: int
    blocked_steep: int
    blocked_no_ground: int
    blocked_collision: int
    blocked_headroom: int


@wp.func
def pass_waypoints(
    waypoints: wp.array2d(dtype=wp.vec2), row: int, count: int, radius: float, c: wp.vec2, k: int
) -> int:
    """Index of the first waypoint from ``k`` on that is farther than ``radius`` from ``c``."""
    j = int(k)
    while j < count:
        if wp.length(waypoints[row, j] - c) > radius:
            return j
        j = j + 1
    return j


@wp.func
def route_vehicle(p: RouteParams, c: wp.vec2, heading: float, y_ref: float) -> Vehicle:
    """The vehicle of route ``p`` (its record, every field) centred at ``c`` [m] with
    ``heading`` [deg] at level ``y_ref`` [m, local] (NaN: the route's own ``y_ref``)."""
    v = p.vehicle
    v.c = c
    v.heading = heading
    if not wp.isnan(y_ref):
        v.y_ref = y_ref
    return v


@wp.kernel
def init_kernel(
    terrain: Terrain,
    options: TableOptions,
    # Routes (length n):
    params: wp.array(dtype=RouteParams),
    start: wp.array(dtype=wp.vec3),  # (cx, cz, heading_deg)
    waypoints: wp.array2d(dtype=wp.vec2),  # (n or 1, W)
    # Out:
    state_out: wp.array(dtype=RouteState),
):
    """Evaluate each route's start pose and pass the waypoints it already sits on."""
    i = wp.tid()
    p = params[i]
    s0 = start[i]
    c = wp.vec2(s0[0], s0[1])
    heading = angle_mod360(s0[2])
    v = route_vehicle(p, c, heading, wp.nan)
    st, branch, feature, angles, obj = match_vehicle(terrain, options, v)
    s = RouteState()
    s.cx = c[0]
    s.cz = c[1]
    s.heading = heading
    s.pose_heading = heading
    s.status = st.status
    s.y = wp.nan
    s.pitch = wp.nan
    s.roll = wp.nan
    s.max_pitch = 0.0
    s.max_roll = 0.0
    if st.status == STATUS_OK:
        s.y = 0.25 * (st.h[0] + st.h[1] + st.h[2] + st.h[3])
        s.pitch = angles[0]
        s.roll = angles[1]
        s.max_pitch = wp.abs(angles[0])
        s.max_roll = wp.abs(angles[1])
    s.waypoint = 0
    s.done = 0
    if p.waypoint_count > 0:
        s.waypoint = pass_waypoints(
            waypoints, i % waypoints.shape[0], p.waypoint_count, p.waypoint_radius, c, 0
        )
        if s.waypoint >= p.waypoint_count:
            s.done = 1
    s.turned = 0
    s.distance = 0.0
    s.blocked = 0
    s.steps_taken = 0
    state_out[i] = s


@wp.struct
class Proposal:
    """One step's proposal of a route (steps 1-3 of the rule), before it is accepted or not.

    Attributes:
        cx, cz: proposed centre c' [m]. heading: ψ_try [deg] in [0, 360).
        status: ``Status`` of the proposal on the terrain, or ``NO_PROPOSAL`` (-1) for a route
            that is done (then cx, cz, heading are its state's).
        y, pitch, roll: the proposed pose [m, rad, rad] (meaningful when status is OK).
        turn: the step's seeded U(-1, 1) draw (the turn after a blocked step).
    """

    cx: float
    cz: float
    heading: float
    status: int
    y: float
    pitch: float
    roll: float
    turn: float


#: ``Proposal.status`` of a route that proposes nothing (done).
NO_PROPOSAL = wp.constant(-1)


@wp.func
def propose_step(
    terrain: Terrain,
    options: TableOptions,
    p: RouteParams,
    s: RouteState,
    waypoints: wp.array2d(dtype=wp.vec2),
    wp_row: int,
    route_key: int,
    k: int,
    step_len: float,
    levels: Any,
) -> Proposal:
    """Steps 1-3 of step ``k`` of a route in state ``s`` (not done): aim, noise, propose
    c' = c + ``step_len``·(cos ψ_try, sin ψ_try) [m] and evaluate it on the terrain
    (``levels``: the launch's ``evaluate.AnyLevels`` or ``NoLevels`` tag)."""
    rng = wp.rand_init(route_key, k)  # fresh per (seed, route, step)
    noise = wp.randn(rng)
    q = Proposal()
    q.turn = wp.randf(rng, -1.0, 1.0)
    # 1. aim
    psi = float(s.heading)
    if s.turned == 0 and s.waypoint < p.waypoint_count:
        d = waypoints[wp_row, s.waypoint] - wp.vec2(s.cx, s.cz)
        psi = wp.degrees(wp.atan2(d[1], d[0]))
    # 2. noise
    psi = angle_mod360(psi + p.heading_noise * noise)
    # 3. propose and evaluate
    rad = wp.radians(psi)
    c_new = wp.vec2(s.cx + step_len * wp.cos(rad), s.cz + step_len * wp.sin(rad))
    level = float(wp.nan)  # SPEC §13: at the last accepted y (NaN before any: own y_ref)
    if p.levels != 0:
        level = s.y
    st, branch, feature, angles, obj = match_vehicle_in(
        levels, terrain, options, route_vehicle(p, c_new, psi, level)
    )
    q.cx = c_new[0]
    q.cz = c_new[1]
    q.heading = psi
    q.status = st.status
    q.y = 0.25 * (st.h[0] + st.h[1] + st.h[2] + st.h[3])
    q.pitch = angles[0]
    q.roll = angles[1]
    return q


@wp.func
def settle_step(
    p: RouteParams,
    s: RouteState,
    q: Proposal,
    status: int,
    waypoints: wp.array2d(dtype=wp.vec2),
    wp_row: int,
    step_len: float,
) -> RouteState:
    """Steps 4-5: the route's state after proposal ``q`` was judged ``status`` (the terrain's,
    or ``COLLISION`` from another route, SPEC §12): accepted when OK, else blocked by cause."""
    s.steps_taken = s.steps_taken + 1
    s.status = status
    if status == STATUS_OK:
        # 4. accept
        s.cx = q.cx
        s.cz = q.cz
        s.heading = q.heading
        s.pose_heading = q.heading
        s.y = q.y
        s.pitch = q.pitch
        s.roll = q.roll
        s.max_pitch = wp.max(s.max_pitch, wp.abs(q.pitch))
        s.max_roll = wp.max(s.max_roll, wp.abs(q.roll))
        s.distance = s.distance + step_len
        s.turned = 0
        if p.waypoint_count > 0:
            s.waypoint = pass_waypoints(
                waypoints, wp_row, p.waypoint_count, p.waypoint_radius, wp.vec2(q.cx, q.cz),
                s.waypoint,
            )  # fmt: skip
            if s.waypoint >= p.waypoint_count:
                s.done = 1
    else:
        # 5. blocked: keep the previous state, optionally turn before the next try
        s.blocked = s.blocked + 1
        if status == STATUS_BELLY_STRIKE:
            s.blocked_belly = s.blocked_belly + 1
        elif status == STATUS_TOO_STEEP:
            s.blocked_steep = s.blocked_steep + 1
        elif status == STATUS_COLLISION:
            s.blocked_collision = s.blocked_collision + 1
        elif status == STATUS_HEADROOM:
            s.blocked_headroom = s.blocked_headroom + 1
        else:
            s.blocked_no_ground = s.blocked_no_ground + 1
        if p.block_turn > 0.0:
            s.heading = angle_mod360(s.heading + p.block_turn * q.turn)
            s.turned = 1
    return s


@wp.func
def record_step(
    traj_out: wp.array3d(dtype=float),
    traj_blocked_out: wp.array2d(dtype=wp.uint8),
    i: int,
    k: int,
    record_every: int,
    s: RouteState,
    was_blocked: int,
):
    """Record route ``i``'s pose after step ``k`` every ``record_every`` steps (0: never)."""
    if record_every > 0:
        if (k + 1) % record_every == 0:
            r = (k + 1) / record_every - 1
            traj_out[i, r, TRAJ_CX] = s.cx
            traj_out[i, r, TRAJ_CZ] = s.cz
            traj_out[i, r, TRAJ_Y] = s.y
            traj_out[i, r, TRAJ_PITCH] = s.pitch
            traj_out[i, r, TRAJ_ROLL] = s.roll
            traj_blocked_out[i, r] = wp.uint8(was_blocked)


@wp.kernel
def sweep_kernel(
    terrain: Terrain,
    options: TableOptions,
    levels: Any,  # evaluate.NoLevels when no route has a level (host: sweep_levels), else AnyLevels
    # Sweep:
    seed: int,
    steps: int,  # total steps of the sweep
    chunk: int,  # steps per launch
    dt: float,  # [s]
    step_begin: wp.array(dtype=int),  # [0]: first step of this launch
    record_every: int,  # 0: no trajectory
    # Routes (length n):
    params: wp.array(dtype=RouteParams),
    waypoints: wp.array2d(dtype=wp.vec2),  # (n or 1, W)
    # State in/out (length n):
    state: wp.array(dtype=RouteState),
    order: wp.array(dtype=int),  # (n,) routes in processing order (route_keys_kernel), or empty
    # Out:
    traj_out: wp.array3d(dtype=float),  # (n, steps // record_every, TRAJ_VALUES), or empty
    traj_blocked_out: wp.array2d(dtype=wp.uint8),  # (n, steps // record_every), or empty
):
    """Routes that never see each other: each thread runs a chunk of steps of its route
    (thread t route ``order[t]``: neighbours on the ground in neighbouring threads)."""
    i = wp.tid()
    if order.shape[0] > 0:
        i = order[i]
    p = params[i]
    s = state[i]
    wp_row = i % waypoints.shape[0]
    route_key = int(wp.rand_init(seed, p.route_id))
    step_len = p.speed * dt
    k0 = step_begin[0]
    k1 = wp.min(k0 + chunk, steps)
    for k in range(k0, k1):
        was_blocked = int(0)
        if s.done == 0:
            q = propose_step(
                terrain, options, p, s, waypoints, wp_row, route_key, k, step_len, levels
            )
            s = settle_step(p, s, q, q.status, waypoints, wp_row, step_len)
            if q.status != STATUS_OK:
                was_blocked = 1
        record_step(traj_out, traj_blocked_out, i, k, record_every, s, was_blocked)
    state[i] = s


for _tag in (NoLevels, AnyLevels):  # both variants in the module from the start: no reload
    wp.overload(sweep_kernel, {"levels": _tag})


#: :func:`route_keys_kernel`'s key of a finished route: past every Morton code, so finished
#: routes gather in the last threads (whole warps with nothing to do).
DONE_KEY = wp.constant(1 << (2 * MORTON_BITS))


@wp.kernel
def route_keys_kernel(
    state: wp.array(dtype=RouteState),
    x0: float,
    z0: float,
    inv_cell: float,
    # Out (length >= 2 * n for radix_sort_pairs):
    keys_out: wp.array(dtype=int),
    order_out: wp.array(dtype=int),
):
    """Route ``i``'s sort key before a chunk of steps: the Morton code of its centre (grid
    cell ``1/inv_cell`` m from ``(x0, z0)``), :data:`DONE_KEY` once done; identity order."""
    i = wp.tid()
    s = state[i]
    key = morton_code(s.cx, s.cz, x0, z0, inv_cell)
    if s.done != 0:
        key = DONE_KEY
    keys_out[i] = key
    order_out[i] = i


@wp.kernel
def advance_kernel(step_begin: wp.array(dtype=int), chunk: int):
    """``step_begin[0] += chunk`` on the device, so one captured graph replays every chunk."""
    step_begin[0] = step_begin[0] + chunk
