"""Vertical rays on a heightfield terrain without a BVH (SPEC §2): an O(1) grid lookup.

A heightfield scene's mesh (warp_terrain/terrain.py ``heightfield_arrays``) is a regular grid
of triangulated cells, fine grids ("patches") replacing the cells around craters, and ridge
frusta laid on top. A vertical ray returns the highest surface, so its height is read here
exactly as the mesh gives it, without casting:

* the cell (or the patch's fine cell) under the point, split along its (ix, iz)-(ix+1, iz+1)
  diagonal as ``scene.grid.grid_faces`` splits it: triangle (a, c, d) where ``fz >= fx``, else
  (a, d, b); a cell with a nodata corner has no triangles (a miss);
* the max with the ridge frusta (SPEC §5) over the point: the face of the point's region,
  from the mesh's own triangles of that face (the same float32 vertices, so the same heights
  where rounding the vertices far from the origin tilts a face by tens of micrometres).

Outside the grid the ray misses (NaN). Host: ``warp_terrain/heightfield.py``.
"""

import warp as wp

from .features import (
    KIND_RIDGE,
    REGION_OUTSIDE,
    REGION_TOP,
    FeatureParams,
    cell_feature,
    cell_first,
    feature_at,
    features_at,
    features_cell,
    grid_cell,
    ridge_region,
)

wp.set_module_options({"enable_backward": False})


@wp.struct
class Patch:
    """A fine grid replacing the coarse cells ``[ix0, ix1) x [iz0, iz1)`` (around craters).

    Attributes:
        ix0, iz0, ix1, iz1: the coarse cells it replaces.
        nx, nz: its vertices along x and z.
        x_first, z_first: where its vertex x and z coordinates start in ``axis_coords``.
        x0, z0: its first vertex [m]; inv_cell: 1 / its (nominal) cell size [1/m].
        offset: its first height in ``patch_heights`` (row-major, nx a row).
    """

    ix0: int
    iz0: int
    ix1: int
    iz1: int
    nx: int
    nz: int
    x_first: int
    z_first: int
    x0: float
    z0: float
    inv_cell: float
    offset: int


@wp.struct
class Heightfield:
    """A heightfield terrain (zero sizes for a mesh terrain).

    The grids are rectilinear: vertex (ix, iz) lies at ``(xs[ix], zs[iz])``, the float32
    coordinates the mesh has there (``axis_coords``: the coarse xs, then zs, then each
    patch's), so a lookup interpolates between the very vertices the BVH would hit.

    The arrays travel as device pointers with their sizes (``*_ptr``; the host keeps the
    arrays: ``warp_terrain/heightfield.py``) and are rebuilt where they are read
    (:func:`coarse_heights` ...): a struct of a few words, not of seven array headers, is what
    every table function copies (with array fields the table kernels spilled ~1 KB more).

    Attributes:
        heights_ptr: (nz, nx) float32 vertex heights [m] of the coarse grid, NaN = nodata.
        nx, nz: the coarse grid's vertices along x and z.
        x0, z0: its first vertex [m]; inv_cell: 1 / cell [1/m].
        axis_ptr: float32 vertex coordinates along each grid axis [m] (coarse x at ``0``,
            coarse z at ``nx``, a patch's at its ``x_first`` / ``z_first``); axis_count.
        patches_ptr: the :class:`Patch` es (patch_count); patch_heights_ptr: their vertex
            heights, row-major each (patch_height_count).
        grid_*: a uniform grid over the patches' boxes, as a ``FeatureGrid`` (CSR
            ``grid_offsets_ptr`` (grid_nx grid_nz + 1) / ``grid_items_ptr`` (grid_item_count)
            of patch indices; origin, 1 / cell, cells along x and z).
        ridge_vertices_ptr: (8 F,) vec3, the frustum vertices of feature k at ``8 k ..`` (as
            ``scene.feature_ridge.frustum_mesh`` orders them: top 0-3, bottom 4-7; unused for craters).
    """

    heights_ptr: wp.uint64
    nx: int
    nz: int
    x0: float
    z0: float
    inv_cell: float
    axis_ptr: wp.uint64
    axis_count: int
    patches_ptr: wp.uint64
    patch_count: int
    patch_heights_ptr: wp.uint64
    patch_height_count: int
    grid_offsets_ptr: wp.uint64
    grid_items_ptr: wp.uint64
    grid_item_count: int
    grid_x0: float
    grid_z0: float
    grid_inv_cell: float
    grid_nx: int
    grid_nz: int
    ridge_vertices_ptr: wp.uint64
    ridge_vertex_count: int


@wp.func
def coarse_heights(hf: Heightfield):
    return wp.array(ptr=hf.heights_ptr, shape=(hf.nz, hf.nx), dtype=float)


@wp.func
def axis_coords(hf: Heightfield):
    return wp.array(ptr=hf.axis_ptr, shape=(hf.axis_count,), dtype=float)


@wp.func
def patch_heights(hf: Heightfield):
    return wp.array(ptr=hf.patch_heights_ptr, shape=(hf.patch_height_count,), dtype=float)


@wp.func
def ridge_vertices(hf: Heightfield):
    return wp.array(ptr=hf.ridge_vertices_ptr, shape=(hf.ridge_vertex_count,), dtype=wp.vec3)


@wp.func
def patch_cell(hf: Heightfield, x: float, z: float) -> int:
    """The patch-grid cell of (x, z), or -1 off it."""
    return grid_cell(hf.grid_x0, hf.grid_z0, hf.grid_inv_cell, hf.grid_nx, hf.grid_nz, x, z)


@wp.func
def patch_at(hf: Heightfield, k: int) -> Patch:
    patches = wp.array(ptr=hf.patches_ptr, shape=(hf.patch_count,), dtype=Patch)
    return patches[k]


@wp.func
def axis_cell(
    coords: wp.array(dtype=float), first: int, count: int, x0: float, inv_cell: float, x: float
) -> int:
    """Index i (0 .. count - 2) of the grid interval holding x along one axis whose vertex
    coordinates are ``coords[first : first + count]`` (nearly uniform from x0, step
    1 / inv_cell): the uniform guess, corrected by one where rounding moved a vertex."""
    i = wp.clamp(int(wp.floor((x - x0) * inv_cell)), 0, count - 2)
    if i > 0 and x < coords[first + i]:
        i = i - 1
    elif i < count - 2 and x > coords[first + i + 1]:
        i = i + 1
    return i


@wp.func
def axis_fraction(coords: wp.array(dtype=float), first: int, i: int, x: float) -> float:
    """Where x lies between vertices i and i + 1 of an axis (0 at i, 1 at i + 1)."""
    a = coords[first + i]
    return (x - a) / (coords[first + i + 1] - a)


@wp.func
def cell_height(h00: float, h10: float, h01: float, h11: float, fx: float, fz: float) -> float:
    """Height in a grid cell at fractions (fx, fz) of its corners h(ix+i, iz+j) = hij,
    triangulated along the a-d diagonal like the mesh (``scene.grid.grid_faces``)."""
    if fz >= fx:  # triangle (a, c, d)
        return h00 + fz * (h01 - h00) + fx * (h11 - h01)
    return h00 + fx * (h10 - h00) + fz * (h11 - h10)  # triangle (a, d, b)


@wp.func
def patch_height(hf: Heightfield, p: Patch, x: float, z: float) -> float:
    """Height of the fine patch ``p`` at (x, z) (inside its box)."""
    c = axis_coords(hf)
    ix = axis_cell(c, p.x_first, p.nx, p.x0, p.inv_cell, x)
    iz = axis_cell(c, p.z_first, p.nz, p.z0, p.inv_cell, z)
    fx = axis_fraction(c, p.x_first, ix, x)
    fz = axis_fraction(c, p.z_first, iz, z)
    k = p.offset + iz * p.nx + ix
    h = patch_heights(hf)
    return cell_height(h[k], h[k + 1], h[k + p.nx], h[k + p.nx + 1], fx, fz)


@wp.func
def plane_height(a: wp.vec3, b: wp.vec3, c: wp.vec3, x: float, z: float) -> float:
    """Height over (x, z) of the plane through a, b, c; -inf if the triangle has no xz area."""
    e1x = b[0] - a[0]
    e1z = b[2] - a[2]
    e2x = c[0] - a[0]
    e2z = c[2] - a[2]
    dx = x - a[0]
    dz = z - a[2]
    det = e1x * e2z - e2x * e1z
    if wp.abs(det) <= 1.0e-12 * (e1x * e1x + e1z * e1z + e2x * e2x + e2z * e2z):
        return -wp.inf  # no xz area (a frustum with a top of zero length or width)
    l1 = (dx * e2z - e2x * dz) / det
    l2 = (e1x * dz - dx * e1z) / det
    return a[1] + l1 * (b[1] - a[1]) + l2 * (c[1] - a[1])


@wp.func
def frustum_height(hf: Heightfield, f: FeatureParams, k: int, x: float, z: float) -> float:
    """Height of ridge k's frustum over (x, z) [m], -inf off its footprint: the face of the
    point's SPEC §5 region read from the mesh's own vertices: the top's height on the top,
    else the face's triangle (``scene.feature_ridge.frustum_mesh``: quad a, b, c, d -> triangles a-b-c
    and a-c-d) on the point's side of the a-c diagonal."""
    region = ridge_region(f, x, z)
    if region == REGION_OUTSIDE:
        return -wp.inf
    r = ridge_vertices(hf)
    if region == REGION_TOP:  # flat: the top vertices' height (also for a top of no area)
        return r[8 * k][1]
    a = int(0)
    b = int(0)
    c = int(0)
    d = int(0)
    if region == 1:
        a, b, c, d = 3, 7, 6, 2
    elif region == 2:
        a, b, c, d = 1, 5, 4, 0
    elif region == 3:
        a, b, c, d = 2, 6, 5, 1
    elif region == 4:
        a, b, c, d = 0, 4, 7, 3
    va = r[8 * k + a]
    vc = r[8 * k + c]
    # which side of the diagonal a-c: the sign of (c - a) x (p - a), against b's
    side_p = (vc[0] - va[0]) * (z - va[2]) - (vc[2] - va[2]) * (x - va[0])
    vb = r[8 * k + b]
    side_b = (vc[0] - va[0]) * (vb[2] - va[2]) - (vc[2] - va[2]) * (vb[0] - va[0])
    h_abc = plane_height(va, vb, vc, x, z)
    h_acd = plane_height(va, vc, r[8 * k + d], x, z)
    if side_p * side_b >= 0.0 and h_abc > -wp.inf:
        return h_abc
    if h_acd > -wp.inf:
        return h_acd
    return h_abc  # the other triangle has no area: this face is one triangle


@wp.func
def coarse_height(hf: Heightfield, ix: int, iz: int, x: float, z: float) -> float:
    """Height of coarse cell (ix, iz) at (x, z); NaN if a corner is nodata (no triangles)."""
    nx = hf.nx
    c = axis_coords(hf)
    heights = coarse_heights(hf)
    h00 = heights[iz, ix]
    h10 = heights[iz, ix + 1]
    h01 = heights[iz + 1, ix]
    h11 = heights[iz + 1, ix + 1]
    if wp.isnan(h00 + h10 + h01 + h11):
        return wp.nan
    return cell_height(h00, h10, h01, h11, axis_fraction(c, 0, ix, x), axis_fraction(c, nx, iz, z))


@wp.func
def heightfield_height(
    hf: Heightfield,
    features_ptr: wp.uint64,
    x: float,
    z: float,
) -> float:
    """SPEC §2 ``ray(p)`` on a heightfield terrain: the highest surface under (x, z) [m],
    NaN on a miss (outside the grid, or a nodata cell). ``features_ptr``: the scene's
    :class:`~.features.Features` (``Terrain.features``), read only for the ridge frusta."""
    nz = hf.nz
    nx = hf.nx
    c = axis_coords(hf)
    if not (x >= c[0] and x <= c[nx - 1] and z >= c[nx] and z <= c[nx + nz - 1]):
        return wp.nan  # off the grid (or NaN)
    ix = axis_cell(c, 0, nx, hf.x0, hf.inv_cell, x)
    iz = axis_cell(c, nx, nz, hf.z0, hf.inv_cell, z)
    h = float(wp.nan)
    in_patch = bool(False)
    cell = patch_cell(hf, x, z)
    if cell >= 0:
        offsets = wp.array(ptr=hf.grid_offsets_ptr, shape=(hf.grid_nx * hf.grid_nz + 1,), dtype=int)
        items = wp.array(ptr=hf.grid_items_ptr, shape=(hf.grid_item_count,), dtype=int)
        for j in range(offsets[cell], offsets[cell + 1]):
            p = patch_at(hf, items[j])
            if ix >= p.ix0 and ix < p.ix1 and iz >= p.iz0 and iz < p.iz1:
                h = patch_height(hf, p, x, z)
                in_patch = True
    if not in_patch:
        h = coarse_height(hf, ix, iz, x, z)
        if wp.isnan(h):  # a nodata cell: on its edge, a valid neighbour's triangles still hit
            # x (or z) exactly on the cell's first vertex also lies on the cell before: try
            # the cells to the left, below and diagonally (t = 1, 2, 3), one call site
            on_x = axis_fraction(c, 0, ix, x) <= 0.0 and ix > 0
            on_z = axis_fraction(c, nx, iz, z) <= 0.0 and iz > 0
            tries = int(0)
            if on_x or on_z:
                tries = 3
            for t in range(1, 1 + tries):
                jx = ix - (t & 1)
                jz = iz - ((t >> 1) & 1)
                if (jx == ix or on_x) and (jz == iz or on_z):
                    g = coarse_height(hf, jx, jz, x, z)
                    if not wp.isnan(g):
                        h = g
    # ridge frusta (SPEC §5): the ray meets the higher of the ground and the ridge's faces
    fs = features_at(features_ptr)
    fcell = features_cell(fs, x, z)
    if fcell >= 0 and not wp.isnan(h):
        for j in range(cell_first(fs, fcell), cell_first(fs, fcell + 1)):
            k = cell_feature(fs, j)
            f = feature_at(fs, k)
            if f.kind == KIND_RIDGE:
                h = wp.max(h, frustum_height(hf, f, k, x, z))
    return h
