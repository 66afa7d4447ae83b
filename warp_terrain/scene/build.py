"""The scene builders: a scene from mesh arrays, from a height grid (ridges laid as frusta,
craters carved with local refinement) or from a base mesh (ridges only).

Each takes the class to build as its first argument, ``cls`` (a
:class:`~warp_terrain.scene.model.SceneModel` subclass: :class:`warp_terrain.Scene`, whose
``from_arrays``, ``from_heightmap`` and ``from_mesh`` they are), so nothing here imports the
public face. They sit above the model; the meshes are made by the surface and feature kinds
(``surface_grid.py``, ``kinds.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..checks import shown
from . import kinds, limits, surface_grid
from .feature_crater import DEFAULT_CRATER_CELLS, Crater
from .frame import OriginSpec
from .grid import check_heights, check_pair, check_positive
from .kinds import Feature, as_features
from .model import S, building, set_objects
from .surface_mesh import has_overhangs, raycast_down, validate_mesh


def from_arrays(
    cls: type[S],
    vertices: np.ndarray,
    faces: np.ndarray,
    features: Sequence[Feature] = (),
    name: str = "scene",
    *,
    local_origin: OriginSpec = "auto",
    objects: Any = None,
) -> S:
    """A scene from a mesh used as given (world coordinates); ``features`` are metadata for
    the tables. ``local_origin``: see :class:`~warp_terrain.Scene`; ``objects``: see
    :func:`with_objects`. A mesh with overhangs (SPEC §13,
    :func:`~.surface_mesh.has_overhangs`) answers rays by level."""
    scene = cls(vertices, faces, features, name=name, local_origin=local_origin)
    return with_objects(_with_overhangs(scene, scene.world_vertices(), scene.faces), objects)


def _with_overhangs(scene: S, vertices: np.ndarray, faces: np.ndarray) -> S:
    """``scene`` with ``overhangs`` set from its base mesh (world ``vertices``, ``faces``)."""
    with building(scene):
        scene.overhangs = has_overhangs(vertices, faces)
    return scene


def with_objects(scene: S, objects: Any) -> S:
    """``scene`` given its ``objects`` (SPEC §12): a sequence of ``Obstacle`` / ``Tree``
    records or an ``ObjectsHost`` (world coordinates, scene order; ``None``: none), every
    footprint inside the scene's bounds (ValueError naming the first that is not)."""
    with building(scene):
        set_objects(scene, objects)
    return scene


def from_heightmap(
    cls: type[S],
    heights: np.ndarray,
    cell: float,
    origin: tuple[float, float] = (0.0, 0.0),
    features: Sequence[Feature] = (),
    *,
    name: str = "heightmap",
    crater_cells: int = DEFAULT_CRATER_CELLS,
    holes: bool = False,
    local_origin: OriginSpec = "auto",
    objects: Any = None,
) -> S:
    """A scene from a base heightfield with ridges laid on and craters carved in.

    Parameters
    ----------
    heights : (nz, nx) float
        Base ground: ``heights[iz, ix]`` at ``x = origin[0] + ix*cell``,
        ``z = origin[1] + iz*cell``; each cell is split along its (ix, iz)-(ix+1, iz+1)
        diagonal.
    cell : float
        Grid spacing [m], > 0.
    origin : (2,) float
        ``(x, z)`` of ``heights[0, 0]`` [m].
    features : sequence of Ridge / Crater
        In governing order (SPEC §7). Each footprint must lie inside the grid.
        Ridges are appended as closed frusta (SPEC §5); ``y_base=None`` becomes the base
        ground's height at the centre. Craters (SPEC §6) replace the coarse cells of a square
        (crater + rim + one cell) with a fine grid of cell <= ``Rc / crater_cells`` (and
        <= ``2 wr / crater_cells`` with a rim) whose edge vertices lie on the coarse edges.
    crater_cells : int
        Fine cells per crater radius, >= 1.
    holes : bool
        NaN heights are nodata: a cell with a NaN corner gets no triangles (rays there
        miss: ``NO_GROUND``); features may not touch them. Default: NaN is an error.
    local_origin : "auto" or (3,) float
        World origin of the local frame (see :class:`~warp_terrain.Scene`).
    objects : sequence of Obstacle / Tree, or ObjectsHost
        The scene's objects (SPEC §12), world coordinates, inside the grid (see
        :func:`with_objects`).

    The mesh size (grid, crater patches, ridges) is checked against
    ``warp_terrain.scene.limits.MAX_VERTICES`` and feature heights against the scene's extent
    before anything is built (``ValueError`` saying the numbers).
    """
    h = check_heights(heights, holes=holes)
    cell = check_positive("cell", cell)
    origin = check_pair("origin", origin)
    if isinstance(crater_cells, bool) or not isinstance(crater_cells, (int, np.integer)):
        raise TypeError(f"crater_cells must be an integer, got {shown(crater_cells)}")
    if crater_cells < 1:
        raise ValueError(f"crater_cells must be >= 1, got {shown(crater_cells)}")
    feats = as_features(features)
    size, _ = surface_grid.heightfield_size(h.shape, cell, origin, feats, crater_cells, cap=False)
    if size <= limits.MAX_VERTICES:
        v, f, feats = surface_grid.heightfield_arrays(
            h, cell, origin, feats, crater_cells=crater_cells
        )
        scene = cls(v, f, feats, name=name, local_origin=local_origin)
    else:  # too large for a mesh: the heightfield lookup alone (#16)
        scene = _grid_only(cls, h, cell, origin, feats, crater_cells, name, local_origin)
    with building(scene):
        scene.heightfield = (h, cell, origin)
        scene.crater_cells = int(crater_cells)
    return with_objects(scene, objects)


def _grid_only(cls: type[S], h, cell, origin, features, crater_cells, name, local_origin) -> S:
    """A heightfield scene without its triangle mesh (:attr:`has_mesh` False): the same
    checks and extent as the mesh would have, nothing built but the crater patches'
    extent."""
    nz, nx = h.shape
    culverts = [i for i, f in enumerate(features) if kinds.kind_of(f).levels]
    if culverts:
        raise ValueError(
            f"{name}: features[{culverts[0]}] is a culvert, whose levels (SPEC §13) need the "
            f"scene's mesh, but the {nx} x {nz} grid is too large for one "
            f"(warp_terrain.scene.limits.MAX_VERTICES = {limits.MAX_VERTICES:,}); use a "
            "coarser cell or a smaller grid"
        )
    if nz * nx > limits.MAX_GRID_VERTICES:
        raise ValueError(
            f"{name}: a {nx} x {nz} grid is more than warp_terrain.scene.limits."
            f"MAX_GRID_VERTICES = {limits.MAX_GRID_VERTICES:,} vertices; use a coarser cell"
        )
    feats, rects, valid = surface_grid.heightfield_prepare(
        h, cell, origin, features, crater_cells=crater_cells, where=name, cap=False
    )
    extent = surface_grid.heightfield_extent(h, cell, origin, feats, rects, valid, crater_cells)
    scene = cls.__new__(cls)
    with building(scene):
        scene._setup(extent, feats, name, local_origin)
        scene._vertices = scene._faces = None
    return scene


def from_mesh(
    cls: type[S],
    vertices: np.ndarray,
    faces: np.ndarray,
    features: Sequence[Feature] = (),
    *,
    name: str = "mesh",
    local_origin: OriginSpec = "auto",
    objects: Any = None,
) -> S:
    """A scene from a base terrain mesh (Y up, world) with ridges appended as frusta (SPEC §5)
    and ``objects`` (SPEC §12, see :func:`with_objects`).

    Craters cannot be carved into an arbitrary mesh: pass a heightfield
    (:meth:`from_heightmap`), or resample the mesh first (``resample`` in a scene file).
    ``y_base=None`` becomes the base mesh's highest surface at the ridge centre.
    """
    v, f = validate_mesh(vertices, faces)
    feats = as_features(features)
    for i, ft in enumerate(feats):
        if isinstance(ft, Crater):
            raise ValueError(
                f"features[{i}]: craters need a heightfield base (flat, noise, heightmap, "
                "dem, or a mesh with 'resample = CELL'); a mesh base takes ridges only"
            )
    lo, hi = v[:, [0, 2]].min(axis=0), v[:, [0, 2]].max(axis=0)
    bounds = ((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])))
    kinds.check_inside(feats, bounds)
    kinds.check_feature_heights(feats, bounds, (float(v[:, 1].min()), float(v[:, 1].max())))
    n_solid = kinds.solid_vertex_count(feats)
    limits.check_vertex_count(
        name, len(v) + n_solid,
        f"base mesh {len(v):,}, feature solids (ridge frusta) {n_solid:,}",
        "simplify or crop the mesh",
    )  # fmt: skip
    feats = kinds.resolve(feats, lambda x, z: raycast_down(v, f, x, z))
    base_v, base_f = v, f
    v, f = kinds.append_solids(v, f.astype(np.int64), feats)
    scene = cls(v, f, feats, name=name, local_origin=local_origin)
    # overhangs: the base's, not the features' solids
    return with_objects(_with_overhangs(scene, base_v, base_f), objects)
