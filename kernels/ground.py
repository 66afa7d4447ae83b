"""Vertical rays and obstruction sampling against the terrain mesh (SPEC §2, §3).

Every height in warp_terrain comes from :func:`ray_height`: a ray cast straight down from
``top`` (the scene's highest point + 1 m) against the terrain's ``wp.Mesh`` BVH.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.struct
class Ground:
    """What a kernel needs to cast vertical rays; built inside kernels from scalar arguments.

    Attributes:
        mesh: ``wp.Mesh.id`` of the terrain.
        top: ray origin height [m] (SPEC §2: highest point + 1 m).
        depth: ray length [m]: from ``top`` to 1 m below the lowest point.
        tol: height tolerance [m] of every comparison (SPEC §2, default 1e-4).
        samples: K, obstruction samples per corner pair (SPEC §3, default 16).
    """

    mesh: wp.uint64
    top: float
    depth: float
    tol: float
    samples: int


@wp.func
def make_ground(mesh: wp.uint64, top: float, depth: float, tol: float, samples: int) -> Ground:
    g = Ground()
    g.mesh = mesh
    g.top = top
    g.depth = depth
    g.tol = tol
    g.samples = samples
    return g


@wp.func
def ray_height(ground: Ground, x: float, z: float) -> float:
    """SPEC §2 ``ray(p)``: height [m] of the highest surface under (x, z); NaN on a miss."""
    q = wp.mesh_query_ray(
        ground.mesh, wp.vec3(x, ground.top, z), wp.vec3(0.0, -1.0, 0.0), ground.depth
    )
    if q.result:
        return ground.top - q.t
    return wp.nan


@wp.func
def obstruction(ground: Ground, pa: wp.vec2, pb: wp.vec2, ha: float, hb: float):
    """SPEC §3 ``obstruction(a, b)`` between corners at ``pa``, ``pb`` with heights ``ha``, ``hb``.

    Returns ``(o, pivot_hb)``: the obstruction height ``o = max_k(g_k - l_k)`` [m] and the
    height ``max_k[ha + (g_k - ha)/s_k]`` that pivot-raising b about a needs [m]; both are
    ``-inf`` when no sample hits the terrain.
    """
    o = float(-wp.inf)
    pivot_hb = float(-wp.inf)
    k_plus_1 = float(ground.samples + 1)
    for k in range(1, ground.samples + 1):
        s = float(k) / k_plus_1
        p = pa + s * (pb - pa)
        g = ray_height(ground, p[0], p[1])
        if not wp.isnan(g):
            o = wp.max(o, g - (ha + s * (hb - ha)))
            pivot_hb = wp.max(pivot_hb, ha + (g - ha) / s)
    return o, pivot_hb
