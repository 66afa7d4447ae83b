"""Vertical rays against the terrain mesh (SPEC §2).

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
        sample_heights: (S, 4 K) ground heights at the obstruction samples, cast ahead by
            ``kernels/pipeline.py`` (row layout: ``tables.pair_sample_point``); unused when
            ``sample_row < 0``.
        sample_row: this vehicle's row of ``sample_heights``, or -1: cast the samples here.
    """

    mesh: wp.uint64
    top: float
    depth: float
    tol: float
    samples: int
    sample_heights: wp.array2d(dtype=float)
    sample_row: int


@wp.func
def make_ground(mesh: wp.uint64, top: float, depth: float, tol: float, samples: int) -> Ground:
    g = Ground()
    g.mesh = mesh
    g.top = top
    g.depth = depth
    g.tol = tol
    g.samples = samples
    g.sample_row = -1
    return g


@wp.func
def with_sample_heights(
    ground: Ground, sample_heights: wp.array2d(dtype=float), row: int
) -> Ground:
    """``ground`` reading this vehicle's obstruction samples from row ``row`` (-1: cast them)."""
    g = ground
    g.sample_heights = sample_heights
    g.sample_row = row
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
