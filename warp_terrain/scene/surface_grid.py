"""The grid surface kind: a scene's ground as a height grid, the one source of its mesh and of
its lookup tables.

A scene built from a height grid (``Scene.from_heightmap``, the TOML flat / noise / heightmap /
dem bases) keeps that grid (``scene.heightfield``). Its refined crater patches are made once
here (:func:`grid_patches`), and both encodings of the surface are made from them: the triangle
mesh (:func:`heightfield_arrays`: grid cells, the patches, the features' solids) and the
kernels' ``kernels.heightfield.Heightfield`` (:func:`to_device`: the coarse heights, the same
patches with the same fine heights, the ridges' frusta), which answers a vertical ray in O(1)
instead of traversing a BVH. Which one a scene uses: ``scene.ray_backend``
(:data:`~warp_terrain.scene.model.RAY_BACKENDS`).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..kernels.ground import TERRAIN_HEIGHTFIELD
from ..kernels.heightfield import Heightfield, Patch
from . import kinds, limits
from .feature_crater import (
    DEFAULT_CRATER_CELLS,
    Crater,
    crater_patches,
    crater_reach,
    patch_grid,
    subdivision,
)
from .frame import local32
from .grid import grid_faces, grid_height, grid_vertices, valid_cells
from .kinds import Feature
from .limits import check_vertex_count


@dataclass(frozen=True)
class GridPatch:
    """One refined patch of a grid surface: the coarse cells ``[ix0, ix1) x [iz0, iz1)``
    replaced by ``n`` fine cells per coarse cell, with its (nz_f, nx_f, 3) float64 world
    ``vertices`` (the mesh's and the lookup tables' alike)."""

    ix0: int
    iz0: int
    ix1: int
    iz1: int
    n: int
    vertices: np.ndarray


def grid_patches(heights, cell, origin, features, crater_cells, rects) -> Iterator[GridPatch]:
    """The refined patches of a grid surface, in ``rects`` order (``rects`` from
    :func:`heightfield_size`; ``features`` world, the craters among them carved in)."""
    craters = [f for f in features if isinstance(f, Crater)]
    reach = crater_reach(craters)
    for rect in rects:
        ix0, iz0, ix1, iz1, crs = rect
        v = patch_grid(heights, cell, origin, rect, craters, crater_cells, reach)
        yield GridPatch(ix0, iz0, ix1, iz1, subdivision(crs, cell, crater_cells), v)


def update_digest(h, scene) -> None:
    """Feed a grid surface's source (what both its mesh and its lookup tables are made of) to
    the hashlib object ``h``: its cell and origin, the heights' dtype and shape, their C-order
    bytes (the surface part of ``result.scene_sha256`` for a scene without a mesh)."""
    heights, cell, origin = scene.heightfield
    h.update(repr((cell, origin)).encode())
    h.update(str((heights.dtype.str, heights.shape)).encode())
    h.update(np.ascontiguousarray(heights).tobytes())


def digest(scene) -> str:
    """sha256 hex of a grid surface (:func:`update_digest`)."""
    h = hashlib.sha256()
    update_digest(h, scene)
    return h.hexdigest()


def describe(scene) -> str:
    """How a scene answering rays from its grid does so, for ``print(scene)`` and the CLI."""
    h, cell, _ = scene.heightfield
    return f"heightfield lookup ({h.shape[1]} x {h.shape[0]} grid, {cell:g} m cells)"


def heightfield_arrays(
    heights: np.ndarray,
    cell: float,
    origin: tuple[float, float],
    features: Sequence[Feature],
    *,
    crater_cells: int = DEFAULT_CRATER_CELLS,
    where: str = "scene",
) -> tuple[np.ndarray, np.ndarray, list]:
    """Build the mesh of a heightfield scene: ground, refined crater patches, ridge frusta.

    Returns ``(vertices (N, 3) float64, faces (M, 3) int64, features)`` with ridge ``y_base``
    resolved. Craters are carved into fine patches that replace the coarse cells of a square
    (crater + rim + one cell); ridges are appended as closed frusta.

    Samples that are NaN (nodata, see :func:`check_heights` ``holes``) leave holes: a cell
    gets triangles only when its four corners are valid, vertices no triangle uses are
    dropped, and a feature may not touch a hole. The size is checked against
    :data:`~warp_terrain.scene.limits.MAX_VERTICES` before anything is allocated.
    """
    nz, nx = heights.shape
    features, rects, valid = heightfield_prepare(
        heights, cell, origin, features, crater_cells=crater_cells, where=where
    )
    holes = not valid.all()
    keep = valid.copy()
    for ix0, iz0, ix1, iz1, _ in rects:
        keep[iz0:iz1, ix0:ix1] = False
    vs = [grid_vertices(np.nan_to_num(heights) if holes else heights, cell, origin)]
    fs = [grid_faces(nz, nx, keep)]
    n = len(vs[0])
    for p in grid_patches(heights, cell, origin, features, crater_cells, rects):
        nz_f, nx_f, _ = p.vertices.shape
        vs.append(p.vertices.reshape(-1, 3))
        fs.append(grid_faces(nz_f, nx_f) + n)
        n += nz_f * nx_f
    v, f = kinds.append_solids(np.concatenate(vs), np.concatenate(fs), features)
    if holes:  # drop the vertices of nodata samples (unused), so bounds and top ignore them
        used = np.zeros(len(v), bool)
        used[f.ravel()] = True
        remap = np.cumsum(used) - 1
        v, f = v[used], remap[f]
    return v, f, features


def heightfield_prepare(
    heights: np.ndarray,
    cell: float,
    origin: tuple[float, float],
    features: Sequence[Feature],
    *,
    crater_cells: int = DEFAULT_CRATER_CELLS,
    where: str = "scene",
    cap: bool = True,
) -> tuple[list, list, np.ndarray]:
    """The checks of a heightfield scene and what its mesh (or its heightfield lookup) is made
    of, nothing built: ``(features with ridge y_base resolved, crater patches, valid cells)``.
    ``cap``: the mesh's vertex cap (:data:`~warp_terrain.scene.limits.MAX_VERTICES`); without
    it only the patches are capped (a scene that never builds its mesh,
    :meth:`Scene.from_heightmap`)."""
    nz, nx = heights.shape
    bounds = (
        (origin[0], origin[1]),
        (origin[0] + cell * (nx - 1), origin[1] + cell * (nz - 1)),
    )
    kinds.check_inside(features, bounds)
    kinds.warn_overlaps(features, where)
    valid = valid_cells(heights)
    ground = (float(np.nanmin(heights)), float(np.nanmax(heights)))
    kinds.check_feature_heights(features, bounds, ground)
    _, rects = heightfield_size(heights.shape, cell, origin, features, crater_cells, where, cap)
    if not valid.all():
        _check_no_holes_under(features, valid, cell, origin, rects)
    features = kinds.resolve(features, lambda x, z: grid_height(heights, cell, origin, x, z))
    return features, rects, valid


def heightfield_extent(
    heights: np.ndarray, cell: float, origin: tuple[float, float], features, rects, valid,
    crater_cells: int,
) -> np.ndarray:  # fmt: skip
    """(2, 3) float64 world ``[min, max]`` of the vertices the scene's mesh would have (used
    grid vertices, crater patches, ridge frusta), without building it."""
    rows = np.flatnonzero(valid.any(axis=1))
    cols = np.flatnonzero(valid.any(axis=0))
    if valid.all():
        y_lo, y_hi = float(heights.min()), float(heights.max())
    else:  # the corners of valid cells only (the mesh drops the others)
        used = np.zeros(heights.shape, bool)
        used[:-1, :-1] |= valid
        used[1:, :-1] |= valid
        used[:-1, 1:] |= valid
        used[1:, 1:] |= valid
        y_lo = float(np.where(used, heights, np.inf).min())
        y_hi = float(np.where(used, heights, -np.inf).max())
    lo = [origin[0] + cell * cols[0], y_lo, origin[1] + cell * rows[0]]
    hi = [origin[0] + cell * (cols[-1] + 1), y_hi, origin[1] + cell * (rows[-1] + 1)]
    for p in grid_patches(heights, cell, origin, features, crater_cells, rects):
        v = p.vertices[..., 1]
        lo[1], hi[1] = min(lo[1], float(v.min())), max(hi[1], float(v.max()))
    for f in features:
        solid = kinds.kind_of(f).solid(f)
        if solid is not None:
            lo[1] = min(lo[1], float(solid[0][:, 1].min()))
            hi[1] = max(hi[1], float(solid[0][:, 1].max()))
    return np.array([lo, hi], np.float64)


def _check_no_holes_under(features, valid: np.ndarray, cell: float, origin, rects) -> None:
    """ValueError naming the first feature whose footprint (or crater patch) touches a nodata
    cell."""
    for ix0, iz0, ix1, iz1, crs in rects:
        if not valid[iz0:iz1, ix0:ix1].all():
            k = next(i for i, f in enumerate(features) if f is crs[0])
            raise ValueError(
                f"features[{k}] (crater at cx={crs[0].cx:g}, cz={crs[0].cz:g}): its refined "
                "patch (crater, rim and one cell around) touches nodata samples of the terrain "
                "(holes); move it onto valid ground"
            )
    nz1, nx1 = valid.shape
    for i, ft in enumerate(features):
        a = ft.footprint_aabb()
        ix0 = max(int(math.floor((a[0] - origin[0]) / cell)), 0)
        iz0 = max(int(math.floor((a[1] - origin[1]) / cell)), 0)
        ix1 = min(int(math.ceil((a[2] - origin[0]) / cell)), nx1)
        iz1 = min(int(math.ceil((a[3] - origin[1]) / cell)), nz1)
        if not valid[iz0:iz1, ix0:ix1].all():
            raise ValueError(
                f"features[{i}] ({ft.kind} at cx={ft.cx:g}, cz={ft.cz:g}): its footprint "
                "touches nodata samples of the terrain (holes); move it onto valid ground"
            )


def heightfield_size(
    shape: tuple[int, int],
    cell: float,
    origin: tuple[float, float],
    features: Sequence[Feature],
    crater_cells: int = DEFAULT_CRATER_CELLS,
    where: str = "scene",
    cap: bool = True,
) -> tuple[int, list[tuple[int, int, int, int, list[Crater]]]]:
    """Vertices the heightfield scene's mesh will have, from sizes alone (nothing allocated),
    and its crater patches; with ``cap``, ValueError (see :func:`check_vertex_count`) above the
    mesh cap."""
    nz, nx = shape
    craters = [f for f in features if isinstance(f, Crater)]
    n_solid = kinds.solid_vertex_count(features)
    rects = crater_patches(craters, cell, origin, nz, nx)
    sizes = []
    for ix0, iz0, ix1, iz1, crs in rects:
        n = subdivision(crs, cell, crater_cells)
        sizes.append(((n * (ix1 - ix0) + 1) * (n * (iz1 - iz0) + 1), n, crs))
    patch_total = sum(c for c, _, _ in sizes)
    total = nz * nx + patch_total + n_solid
    detail = f"a {nx} x {nz} grid: {nz * nx:,}"
    advice = "use a coarser cell"
    if sizes:
        count, n, crs = max(sizes, key=lambda t: t[0])
        small = min(crs, key=lambda cr: cr.radius)
        k = next(i for i, f in enumerate(features) if f is small)
        detail += (
            f"; {len(rects)} crater patch(es): {patch_total:,}, the largest {count:,} with "
            f"{n:,} fine cells per {cell:g} m cell for features[{k}] (crater radius "
            f"{small.radius:g} m, fine cell <= radius / crater_cells = {crater_cells})"
        )
        advice += ", a smaller crater_cells, larger craters or fewer of them"
    if n_solid:
        detail += f"; feature solids (ridge frusta): {n_solid:,}"
    if cap:
        check_vertex_count(where, total, detail, advice)
    elif patch_total + n_solid > limits.MAX_VERTICES:  # patches are built even without a mesh
        check_vertex_count(where, patch_total + n_solid, detail, advice)
    return total, rects


def device_key(bvh: str) -> str:
    """What tells this surface's device objects apart on one device: one set, no BVH."""
    return "heightfield"


def to_device(scene, device, bvh: str, feature_grid_builder) -> tuple:
    """The host -> device step of a grid surface, ``(kind, mesh, pointer, arrays)`` as the
    kernels' ``Terrain`` takes it: ``TERRAIN_HEIGHTFIELD``, no BVH (``None``), the device
    pointer to its one ``Heightfield`` (:func:`heightfield_tables`) and the arrays to keep
    alive (``bvh`` is unused)."""
    hf, arrays = heightfield_tables(scene, device, feature_grid_builder)
    arrays["header"] = wp.array([hf], dtype=Heightfield, device=device)
    return TERRAIN_HEIGHTFIELD, None, arrays["header"].ptr, arrays


def heightfield_tables(scene, device, feature_grid_builder):
    """``(struct, arrays)``: the kernels' ``Heightfield`` of a heightfield scene on ``device``,
    in the scene's local float32 frame — coarse heights (nodata NaN), crater patches with the
    mesh's fine heights, every grid's vertex coordinates as the mesh has them, a grid over the
    patches (``feature_grid_builder(boxes, device)``) and the ridge frusta's vertices — and
    the device arrays it points at, which the caller must keep alive."""
    heights, cell, origin = scene.heightfield
    x0, y0, z0 = scene.local_origin
    nz, nx = heights.shape
    features = scene.features  # world coordinates, ridge y_base resolved
    _, rects = heightfield_size(
        heights.shape, cell, origin, features, scene.crater_cells, cap=False
    )
    # the coarse axes exactly as grid_vertices places them, then rounded like the mesh
    axes = [
        local32(origin[0] + cell * np.arange(nx), x0),
        local32(origin[1] + cell * np.arange(nz), z0),
    ]
    used = nx + nz
    patches, fine, boxes, offset = [], [], [], 0
    for gp in grid_patches(heights, cell, origin, features, scene.crater_cells, rects):
        grid, n = gp.vertices, gp.n
        nz_f, nx_f, _ = grid.shape
        p = Patch()
        p.ix0, p.iz0, p.ix1, p.iz1 = gp.ix0, gp.iz0, gp.ix1, gp.iz1
        p.nx, p.nz, p.offset = nx_f, nz_f, offset
        p.x_first, p.z_first = used, used + nx_f
        axes += [local32(grid[0, :, 0], x0), local32(grid[:, 0, 2], z0)]
        used += nx_f + nz_f
        p.x0, p.z0 = float(axes[-2][0]), float(axes[-1][0])
        p.inv_cell = float(n / cell)
        patches.append(p)
        fine.append(local32(grid[:, :, 1].ravel(), y0))
        offset += nx_f * nz_f
        boxes.append((p.x0, p.z0, float(axes[-2][-1]), float(axes[-1][-1])))
    arrays = {
        "heights": wp.array(local32(heights, y0), dtype=float, device=device),
        "axis": wp.array(np.concatenate(axes), dtype=float, device=device),
        "patches": wp.array(patches, dtype=Patch, device=device),
        "patch_heights": wp.array(
            np.concatenate(fine) if fine else np.zeros(0, np.float32), dtype=float, device=device
        ),
        "ridge_vertices": wp.array(solid_vertices(scene), dtype=wp.vec3, device=device),
    }
    hf = Heightfield()
    hf.nz, hf.nx = heights.shape
    hf.x0, hf.z0 = float(axes[0][0]), float(axes[1][0])
    hf.inv_cell = float(1.0 / cell)
    grid = feature_grid_builder(np.array(boxes, np.float64).reshape(-1, 4), device)
    _point_at(hf, arrays, grid)
    return hf, arrays


def _point_at(hf, arrays: dict, grid) -> None:
    """Set the struct's pointers and sizes to ``arrays`` and the patch ``grid`` (a
    ``FeatureGrid``, whose arrays join ``arrays``: the caller keeps them alive)."""
    arrays["grid_offsets"], arrays["grid_items"] = grid.offsets, grid.items
    hf.grid_offsets_ptr = grid.offsets.ptr or 0
    hf.grid_items_ptr, hf.grid_item_count = grid.items.ptr or 0, grid.items.shape[0]
    hf.grid_x0, hf.grid_z0, hf.grid_inv_cell = grid.x0, grid.z0, grid.inv_cell
    hf.grid_nx, hf.grid_nz = grid.nx, grid.nz
    hf.heights_ptr = arrays["heights"].ptr or 0
    hf.axis_ptr, hf.axis_count = arrays["axis"].ptr or 0, arrays["axis"].shape[0]
    hf.patches_ptr, hf.patch_count = arrays["patches"].ptr or 0, arrays["patches"].shape[0]
    hf.patch_heights_ptr = arrays["patch_heights"].ptr or 0
    hf.patch_height_count = arrays["patch_heights"].shape[0]
    hf.ridge_vertices_ptr = arrays["ridge_vertices"].ptr or 0
    hf.ridge_vertex_count = arrays["ridge_vertices"].shape[0]


def solid_vertices(scene) -> np.ndarray:
    """(8 F, 3) float32: the closed solid's vertices of feature k (a ridge's frustum,
    ``frustum_mesh`` order) at rows ``8 k ..`` in the scene's local frame, rounded to float32
    exactly as the mesh's (zeros for a feature without one: craters)."""
    out = np.zeros((8 * len(scene.features), 3), np.float32)
    origin = np.asarray(scene.local_origin)
    for k, f in enumerate(scene.features):
        solid = kinds.kind_of(f).solid(f)
        if solid is not None:
            out[8 * k : 8 * k + 8] = local32(solid[0], origin)
    return out
