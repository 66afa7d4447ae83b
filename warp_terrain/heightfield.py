"""Heightfield terrain for the kernels: a heightfield scene's surface as grids (no BVH).

A scene built from a height grid (``Scene.from_heightmap``, the TOML flat / noise /
heightmap / dem bases) keeps that grid (``scene.heightfield``). Its mesh is the grid's
triangulated cells, fine patches around the craters and the ridge frusta
(``terrain.heightfield_arrays``); :func:`heightfield_struct` gives the kernels the same surface
as a ``kernels.heightfield.Heightfield``: the coarse heights, the same patches with the same
fine heights, and the ridges from the feature table. ``kernels/heightfield.py`` then reads a
vertical ray's height in O(1) instead of traversing a BVH.

Which one a scene uses: ``scene.ray_backend`` (:data:`~warp_terrain.scene_model.RAY_BACKENDS`,
:func:`~warp_terrain.scene_model.uses_heightfield`).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import terrain
from .features import Crater, Ridge
from .kernels.heightfield import Heightfield, Patch

# the backend choice lives with the scene model (which imports nothing of this module);
# RAY_BACKENDS, describe and uses_heightfield are importable from here as before
from .scene_model import RAY_BACKENDS, describe, local32, uses_heightfield  # noqa: F401


def heightfield_struct(scene, device, feature_grid_builder):
    """``(struct, arrays)``: the kernels' ``Heightfield`` of a heightfield scene on ``device``,
    in the scene's local float32 frame — coarse heights (nodata NaN), crater patches with the
    mesh's fine heights, every grid's vertex coordinates as the mesh has them, a grid over the
    patches (``feature_grid_builder(boxes, device)``) and the ridge frusta's vertices — and
    the device arrays it points at, which the caller must keep alive."""
    heights, cell, origin = scene.heightfield
    x0, y0, z0 = scene.local_origin
    nz, nx = heights.shape
    features = scene.features  # world coordinates, ridge y_base resolved
    craters = [f for f in features if isinstance(f, Crater)]
    _, rects = terrain.heightfield_size(
        heights.shape, cell, origin, features, scene.crater_cells, cap=False
    )
    # the coarse axes exactly as terrain.grid_vertices places them, then rounded like the mesh
    axes = [
        local32(origin[0] + cell * np.arange(nx), x0),
        local32(origin[1] + cell * np.arange(nz), z0),
    ]
    used = nx + nz
    patches, fine, boxes, offset = [], [], [], 0
    reach = terrain.crater_reach(craters)
    for rect in rects:
        ix0, iz0, ix1, iz1, _ = rect
        v, _ = terrain._patch_mesh(heights, cell, origin, rect, craters, scene.crater_cells, reach)
        n = terrain._subdivision(rect[4], cell, scene.crater_cells)
        nx_f, nz_f = n * (ix1 - ix0) + 1, n * (iz1 - iz0) + 1
        grid = v.reshape(nz_f, nx_f, 3)
        p = Patch()
        p.ix0, p.iz0, p.ix1, p.iz1 = ix0, iz0, ix1, iz1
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
        "ridge_vertices": wp.array(ridge_vertices(scene), dtype=wp.vec3, device=device),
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


def ridge_vertices(scene) -> np.ndarray:
    """(8 F, 3) float32: the frustum vertices of feature k at rows ``8 k ..`` in the scene's
    local frame, rounded to float32 exactly as the mesh's (zeros for craters)."""
    out = np.zeros((8 * len(scene.features), 3), np.float32)
    origin = np.asarray(scene.local_origin)
    for k, f in enumerate(scene.features):
        if isinstance(f, Ridge):
            v, _ = terrain.frustum_mesh(f, f.y_base)
            out[8 * k : 8 * k + 8] = local32(v, origin)
    return out
