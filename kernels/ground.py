"""The ground under a point, as a vehicle sees it (SPEC §2, §6, §13).

Every height in warp_terrain comes from a vertical ray cast straight down from ``top`` (the
scene's highest point + 1 m) against the terrain's ``wp.Mesh`` BVH: :func:`terrain_height` is
that ray alone (``ray_heights``), :func:`ground_height` the ray as one vehicle sees it — from
the vehicle's level when it has one (SPEC §13, :func:`terrain_level_height`; kernels/levels.py),
the craters that do not govern the vehicle filled back (SPEC §6) — which every corner ray,
obstruction sample and hull sample of the tables reads.
"""

from typing import Any

import warp as wp

from .features import (
    KIND_CRATER,
    Features,
    cell_feature,
    cell_first,
    feature_at,
    features_at,
    features_cell,
)
from .heightfield import Heightfield, heightfield_height
from .levels import headroom_hit, level_height

wp.set_module_options({"enable_backward": False})


#: How a terrain answers a vertical ray: a BVH over its triangle mesh, or a heightfield
#: lookup (the same surface, kernels/heightfield.py).
TERRAIN_MESH = wp.constant(0)
TERRAIN_HEIGHTFIELD = wp.constant(1)


@wp.struct
class Terrain:
    """Everything a ray needs, built once per scene and device (host: ``device_scene``).

    Attributes:
        kind: ``TERRAIN_MESH`` or ``TERRAIN_HEIGHTFIELD``.
        mesh: ``wp.Mesh.id`` of the terrain (``TERRAIN_MESH``).
        top: ray origin height [m] (SPEC §2: highest point + 1 m).
        depth: ray length [m]: from ``top`` to 1 m below the lowest point.
        heightfield: device pointer to the one :class:`~.heightfield.Heightfield` of a
            ``TERRAIN_HEIGHTFIELD`` terrain (0 otherwise): a pointer, so this struct, which
            every table function copies, stays a few words.
        features: device pointer to the scene's one :class:`~.features.Features` (its
            ridges and craters in governing order and their grid, SPEC §7; read with
            :func:`terrain_features`): a pointer, as ``heightfield`` is, not their three
            array headers (~170 B that every out-of-line call copied).
        objects: device pointer to the scene's one ``kernels.objects.Objects`` (SPEC §12;
            host: ``device_scene``), 0 for a scene without objects: a pointer, as
            ``heightfield`` is, so this struct stays a few words and a scene without objects
            pays one comparison per vehicle.
        roofs: 1 when a surface may lie over the ground (SPEC §13: ``Scene.has_levels``, a
            culvert or a mesh with overhangs), else 0: the headroom test is skipped.
        walls: device pointer to the one ``kernels.objects.Walls`` of the culverts' tunnel
            walls (SPEC §13: obstacles, §12, for a vehicle below the roof), 0 for none.

    The 4-byte fields come first, then the 8-byte pointers: 56 B without padding (and
    :class:`Ground`, which every out-of-line call copies, 96 B).
    """

    kind: int
    roofs: int
    top: float
    depth: float
    mesh: wp.uint64
    heightfield: wp.uint64
    features: wp.uint64
    objects: wp.uint64
    walls: wp.uint64


@wp.struct
class TableOptions:
    """The options of the tables, shared by every vehicle of a launch.

    Attributes:
        tol: height tolerance [m] of every comparison (SPEC §2, default 1e-4).
        samples: K, obstruction samples per corner pair (SPEC §3, default 16).
        hull_grid: SPEC §9 hull check lattice size (0: off).
        first_object: 1: the collision test finds the first colliding object in scene order
            (SPEC §12's ``object``); 0: any one, its scan ending at the first hit (a sweep
            counts only the status). Host: ``options.TableOptions.first_object``.
    """

    tol: float
    samples: int
    hull_grid: int
    first_object: int


@wp.struct
class Ground:
    """The ground as one vehicle's tables read it.

    Attributes:
        terrain: the scene (:class:`Terrain`).
        samples: device pointer to this vehicle's 4 K obstruction-sample heights (float32
            [m], cast ahead by ``kernels/pipeline.py``; layout ``tables.pair_sample_point``),
            or 0: cast the samples here. A pointer, not the (S, 4 K) array and a row: every
            out-of-line call copies this struct (docs/notes.md "Registers").
        options: the table options (:class:`TableOptions`).
        governing: the feature that governs the vehicle (SPEC §7), or -1; every other
            crater is filled back (SPEC §6).
        y_from: SPEC §13 where the vehicle's rays start, ``y_ref + reach`` [m, local]; NaN:
            ``y_ref`` off, every ray from ``terrain.top`` (SPEC §2).
        hull_height: SPEC §13 H [m]; NaN: no headroom test.
    """

    terrain: Terrain
    samples: wp.uint64
    options: TableOptions
    governing: int
    y_from: float
    hull_height: float


@wp.struct
class LevelGround:
    """:class:`Ground` of a vehicle with ``y_ref`` or ``hull_height`` given (SPEC §13): the same
    fields, another type. The table functions take either (``ground: Any``: Warp compiles
    them once per type), and only this one's :func:`ground_height` casts from the level and
    only its ``evaluate.headroom_step`` tests the roof, so a vehicle without levels runs
    code without them (their out-of-line calls made the table kernels spill: docs/notes.md
    "Registers")."""

    terrain: Terrain
    samples: wp.uint64
    options: TableOptions
    governing: int
    y_from: float
    hull_height: float


@wp.func
def on_a_level(y_from: float, hull_height: float) -> bool:
    """Does a vehicle read the ground as a :class:`LevelGround` (``y_ref`` or ``hull_height``
    given, SPEC §13)?"""
    return not (wp.isnan(y_from) and wp.isnan(hull_height))


@wp.func
def level_ground(ground: Ground) -> LevelGround:
    """``ground`` as a :class:`LevelGround` (the same fields)."""
    g = LevelGround()
    g.terrain = ground.terrain
    g.options = ground.options
    g.governing = ground.governing
    g.samples = ground.samples
    g.y_from = ground.y_from
    g.hull_height = ground.hull_height
    return g


@wp.func
def vehicle_ground(
    terrain: Terrain, options: TableOptions, governing: int, y_from: float, hull_height: float
) -> Ground:
    """The ground of a vehicle governed by feature ``governing`` (-1: none) whose rays start
    at ``y_from`` [m] (NaN: at the top) with a hull ``hull_height`` high [m] (NaN: off)."""
    g = Ground()
    g.terrain = terrain
    g.options = options
    g.governing = governing
    g.samples = wp.uint64(0)
    g.y_from = y_from
    g.hull_height = hull_height
    return g


@wp.func
def with_samples(ground: Any, samples: wp.uint64):
    """``ground`` reading this vehicle's obstruction samples at ``samples`` (a device pointer
    to its 4 K float32 heights, :attr:`Ground.samples`; 0: cast them)."""
    g = ground
    g.samples = samples
    return g


@wp.func
def terrain_features(terrain: Terrain) -> Features:
    """The scene's features and their grid (:attr:`Terrain.features`)."""
    return features_at(terrain.features)


@wp.func
def terrain_height(terrain: Terrain, x: float, z: float) -> float:
    """SPEC §2 ``ray(p)``: height [m] of the highest surface under (x, z); NaN on a miss."""
    if terrain.kind == TERRAIN_HEIGHTFIELD:
        hf = wp.array(ptr=terrain.heightfield, shape=(1,), dtype=Heightfield)[0]
        return heightfield_height(hf, terrain.features, x, z)
    q = wp.mesh_query_ray(
        terrain.mesh, wp.vec3(x, terrain.top, z), wp.vec3(0.0, -1.0, 0.0), terrain.depth
    )
    if q.result:
        return terrain.top - q.t
    return wp.nan


@wp.func
def terrain_level_height(terrain: Terrain, x: float, z: float, y_from: float) -> float:
    """SPEC §13 ``ray(p)`` of a vehicle whose rays start at ``y_from = y_ref + reach`` [m].

    ``y_from`` NaN (``y_ref`` off): ``terrain_height``, the ray from ``Terrain.top`` (SPEC §2).
    Else, on a mesh terrain, :func:`level_height` from ``min(y_from, top)`` down to the
    terrain's bottom (``top - depth``). A heightfield terrain holds one surface per point:
    its height where that is at or below ``y_from``, else NaN (what the mesh of a single
    sheet answers).
    """
    if wp.isnan(y_from):
        return terrain_height(terrain, x, z)
    return level_ray(terrain, x, z, y_from)


@wp.func(inline=False)
def level_ray(terrain: Terrain, x: float, z: float, y_from: float) -> float:
    """:func:`terrain_level_height` with ``y_from`` given. Kept out of line (CUDA
    ``__noinline__``): inlined into every ray of the tables, its cast loop slowed the path with
    ``y_ref`` off too (proving_ground on the heightfield, CPU: ~0.7 x; docs/notes.md)."""
    if terrain.kind == TERRAIN_HEIGHTFIELD:
        h = terrain_height(terrain, x, z)
        if h <= y_from:
            return h
        return wp.nan
    y0 = wp.min(y_from, terrain.top)
    return level_height(terrain.mesh, x, z, y0, y0 - (terrain.top - terrain.depth))


@wp.func
def terrain_has_roofs(terrain: Terrain) -> bool:
    """SPEC §13: may a surface lie over the ground? Not on a heightfield terrain (one surface
    per point) nor on a mesh without levels (``Terrain.roofs`` 0: one sheet, ridge frusta
    standing on it), where the headroom test costs nothing."""
    return terrain.kind != TERRAIN_HEIGHTFIELD and terrain.roofs != 0


@wp.func
def terrain_headroom_hit(
    terrain: Terrain, x: float, z: float, y_ground: float, hull_height: float, tol: float
) -> bool:
    """SPEC §13 roof strike over (x, z): :func:`headroom_hit` on a terrain with roofs
    (:func:`terrain_has_roofs`). False when ``hull_height`` or ``y_ground`` is NaN (off, or no
    ground) and on a terrain without roofs."""
    if wp.isnan(hull_height) or wp.isnan(y_ground) or not terrain_has_roofs(terrain):
        return False
    return headroom_hit(terrain.mesh, x, z, y_ground, hull_height, tol)


@wp.func
def crater_fill(terrain: Terrain, governing: int, x: float, z: float) -> float:
    """SPEC §6 "a crater affects only the vehicles it governs": the height [m] that fills
    back, at (x, z), the bowl of every crater whose open disc holds the point, except feature
    ``governing``: the sum of ``D (1 - (d/Rc)^2)``. Zero outside every disc.

    Only the features listed in the point's feature-grid cell are tested.
    """
    fill = float(0.0)
    fs = terrain_features(terrain)
    cell = features_cell(fs, x, z)
    if cell < 0:
        return fill
    for j in range(cell_first(fs, cell), cell_first(fs, cell + 1)):
        k = cell_feature(fs, j)
        if k != governing:
            f = feature_at(fs, k)
            if f.kind == KIND_CRATER:
                dx = x - f.cx
                dz = z - f.cz
                d2 = dx * dx + dz * dz
                r2 = f.radius * f.radius
                if d2 < r2:
                    fill += f.depth * (1.0 - d2 / r2)
    return fill


@wp.func
def ground_height(ground: Ground, x: float, z: float) -> float:
    """The ground under (x, z) as the vehicle sees it [m]: SPEC §2 ``ray(p)`` from the top plus
    the SPEC §6 fill of the craters that do not govern it; NaN on a miss."""
    return terrain_height(ground.terrain, x, z) + crater_fill(
        ground.terrain, ground.governing, x, z
    )


@wp.func
def ground_height(ground: LevelGround, x: float, z: float) -> float:  # noqa: F811 (a Warp overload)
    """:func:`ground_height` of a vehicle on a level: SPEC §2 ``ray(p)`` from its level (SPEC
    §13, when ``ground.y_from`` is not NaN) plus the SPEC §6 fill."""
    return terrain_level_height(ground.terrain, x, z, ground.y_from) + crater_fill(
        ground.terrain, ground.governing, x, z
    )
