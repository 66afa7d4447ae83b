"""Multi-level ground (SPEC §13): the ground at or below a height, and a roof over a point.

A vertical ray from the scene's top (SPEC §2, ``ground.terrain_height``) finds only the
highest surface. Where surfaces are stacked (a bridge deck over a river bed, an embankment
over a culvert's floor, an overhang), a vehicle reads the ground of *its* level instead:

* :func:`level_height` -- the highest **upward-facing** surface (face normal y > 0) at or
  below ``y_from`` (``y_ref + reach``): cast down from ``y_from``; a face hit from below its
  front (a roof's underside, normal y <= 0) is never ground, so the cast goes on from just
  below it.
* :func:`headroom_hit` -- any surface in the band over a point's ground that the hull fills:
  an upward cast from just above the ground.

:func:`~.ground.terrain_level_height` and :func:`~.ground.terrain_headroom_hit`
(kernels/ground.py, which imports this module) are what the ground lookup calls per ray: the
same on a scene's ``Terrain``, off (SPEC §2 unchanged) when the vehicle's field is NaN.

The two mesh functions take the terrain's ``wp.Mesh`` id and cast as ``terrain_height`` does: straight down or
up along Y, ``t`` in metres (unit direction), a hit height ``origin - t`` (down) or
``origin + t`` (up), local (scene-origin) coordinates in float32. The same source serves CPU
and CUDA.

**The nudge** (:func:`level_nudge`). A cast that resumes below a roof hit at height ``y``
must not hit the same face again. In float32 the hit height carries an error of a few ulp
of the larger of ``|y|`` and the ray length (``ulp(1e4 m)`` is 0.98 mm), and so does the
resumed origin once rounded to float32. ``level_nudge(y) = 1 mm + 8 * 2^-23 * |y|`` (1 mm
near the origin, 10.5 mm at 1e4 m) exceeds that error by a margin at every magnitude up to
~1e4 m, yet is far thinner than any real slab. An upward face within the nudge below the
roof (coincident with it: a closed solid standing on flat ground, such as a ridge frustum's
bottom lying on the grid) would be skipped by the resumed cast, so it is looked for first
among the faces whose bounds cross the nudge band (:func:`upward_face_near`).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

#: Most roof undersides one :func:`level_height` cast passes before it gives up (NaN): each
#: is one downward-facing surface between ``y_from`` and the ground.
LEVEL_STEPS = wp.constant(16)

#: float32 machine epsilon, 2^-23.
FLOAT32_EPS = wp.constant(1.1920929e-07)

#: The nudge's absolute part [m] (see the module docstring).
NUDGE_M = wp.constant(1.0e-3)


@wp.func
def level_nudge(y: float) -> float:
    """How far below a roof hit at height ``y`` [m] a resumed cast starts [m] (module doc)."""
    return NUDGE_M + 8.0 * FLOAT32_EPS * wp.abs(y)


@wp.func
def face_height_at(mesh: wp.uint64, face: int, x: float, z: float) -> float:
    """Height [m] at which the vertical line through (x, z) crosses triangle ``face``; NaN if
    it passes outside the triangle (edges included) or the triangle is vertical."""
    a = wp.mesh_get_point(mesh, face * 3 + 0)
    b = wp.mesh_get_point(mesh, face * 3 + 1)
    c = wp.mesh_get_point(mesh, face * 3 + 2)
    # plan barycentrics relative to a (keeps float32 error relative to the triangle's size)
    bx = b[0] - a[0]
    bz = b[2] - a[2]
    cx = c[0] - a[0]
    cz = c[2] - a[2]
    px = x - a[0]
    pz = z - a[2]
    det = bx * cz - bz * cx
    scale = wp.max(wp.abs(bx * cz), wp.abs(bz * cx))
    if wp.abs(det) <= 1.0e-6 * scale or det == 0.0:
        return wp.nan
    wb = (px * cz - pz * cx) / det
    wc = (bx * pz - bz * px) / det
    eps = float(1.0e-6)
    if wb < -eps or wc < -eps or wb + wc > 1.0 + eps:
        return wp.nan
    return a[1] + wb * (b[1] - a[1]) + wc * (c[1] - a[1])


@wp.func
def upward_face_near(mesh: wp.uint64, x: float, z: float, y_low: float, y_high: float) -> float:
    """The highest upward-facing surface under (x, z) with height in [y_low, y_high] [m], or
    NaN: every face whose bounds cross that vertical segment is tested exactly."""
    best = float(wp.nan)
    q = wp.mesh_query_aabb(mesh, wp.vec3(x, y_low, z), wp.vec3(x, y_high, z))
    face = int(0)
    while wp.mesh_query_next(q, face):
        if wp.mesh_eval_face_normal(mesh, face)[1] > 0.0:
            y = face_height_at(mesh, face, x, z)
            if y >= y_low and y <= y_high:
                if wp.isnan(best) or y > best:
                    best = y
    return best


@wp.func
def level_height(mesh: wp.uint64, x: float, z: float, y_from: float, depth: float) -> float:
    """SPEC §13: height [m] of the highest upward-facing surface under (x, z) at or below
    ``y_from`` [m] and at most ``depth`` [m] below it; NaN if there is none.

    Casts down from ``(x, y_from, z)``. A hit face whose normal has y <= 0 (a roof's
    underside, or a vertical face met edge-on) is not ground: an upward face coincident with
    it is taken if there is one, else the cast resumes :func:`level_nudge` below the hit, at
    most ``LEVEL_STEPS`` times. With ``y_from`` = ``Terrain.top`` and ``depth`` =
    ``Terrain.depth`` on a one-level mesh this is ``ground.terrain_height``.
    """
    y0 = y_from
    remaining = depth
    for _step in range(LEVEL_STEPS):
        q = wp.mesh_query_ray(mesh, wp.vec3(x, y0, z), wp.vec3(0.0, -1.0, 0.0), remaining)
        if not q.result:
            return wp.nan
        y_hit = y0 - q.t
        if q.normal[1] > 0.0:
            return y_hit
        nudge = level_nudge(y_hit)
        up = upward_face_near(mesh, x, z, y_hit - nudge, wp.min(y_hit + nudge, y0))
        if not wp.isnan(up):
            return up
        remaining = remaining - q.t - nudge
        if remaining <= 0.0:
            return wp.nan
        y0 = y_hit - nudge
    return wp.nan


@wp.func
def headroom_hit(
    mesh: wp.uint64, x: float, z: float, y_ground: float, hull_height: float, tol: float
) -> bool:
    """SPEC §13: whether any surface (either facing) lies over (x, z) in the band
    ``(y_ground + skip, y_ground + hull_height)`` [m], ``skip = max(tol, level_nudge)``.

    The upward cast starts ``skip`` above the ground: the ground's own face (hit at t = 0 give
    or take float32 noise) and a face coincident with it are the ground, not a roof. Heights
    within float32 noise of the band's ends may go either way (SPEC §11). A ``hull_height``
    of at most ``skip`` (or NaN) finds nothing. SPEC §13's band at a point whose contact plane
    is at ``h`` for a hull ``H`` high: ``hull_height = max(y_ground, h) - y_ground + H``.
    """
    skip = wp.max(tol, level_nudge(y_ground))
    if not (hull_height > skip):
        return False
    q = wp.mesh_query_ray(
        mesh, wp.vec3(x, y_ground + skip, z), wp.vec3(0.0, 1.0, 0.0), hull_height - skip
    )
    return q.result
