"""Pure-numpy terrain builders: heightfield grids, crater refinement, ridge frusta, a numpy ray.

Everything here works on plain arrays (float64 inside, float32 ``(N, 3)`` vertices and int32
``(M, 3)`` faces at the boundary) and knows nothing about ``Scene``; ``Scene.from_heightmap``
and ``Scene.from_mesh`` call these.

Heightfield convention: ``heights[iz, ix]`` is the ground at ``x = origin[0] + ix*cell``,
``z = origin[1] + iz*cell`` (rows run along +Z, columns along +X). Every grid cell is split
along its diagonal from ``(ix, iz)`` to ``(ix+1, iz+1)``; :func:`grid_height` evaluates exactly
that piecewise-linear surface, which is what "the base terrain's height" means for a
heightfield scene (SPEC §5 ``y_base``, SPEC §6 ``y_ground``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence

import numpy as np

from .checks import shown
from .features import Crater, Ridge

#: Default fine cells per crater radius in the refined patches (fine cell <= Rc / 16).
DEFAULT_CRATER_CELLS = 16

#: Most vertices a built scene mesh may have (grid + crater patches + ridge frusta), for every
#: base (flat, noise, heightmap, dem, mesh); checked from the sizes alone, before anything is
#: allocated. Building takes about 100 bytes of host memory a vertex; raise it if you have that.
MAX_VERTICES = 40_000_000

#: Most grid vertices a heightfield scene may have when its mesh is not built (a scene whose
#: mesh would exceed :data:`MAX_VERTICES` answers rays from its grid alone, #16): a 16385 x
#: 16385 DEM fits. The grid is held as float64 on the host and float32 on each device (12
#: bytes a vertex, ~20 more while it is checked); the kernels index it with int32.
MAX_GRID_VERTICES = 300_000_000

#: Bytes of host memory a vertex costs while a scene is built (float64 + float32 vertices,
#: int64 + int32 faces, the BVH), for the size messages.
BUILD_BYTES_PER_VERTEX = 100


def check_vertex_count(where: str, count: int, detail: str, advice: str) -> None:
    """ValueError when a mesh of ``count`` vertices would exceed :data:`MAX_VERTICES`.

    ``detail`` says where the vertices come from, ``advice`` how to make fewer.
    """
    if count > MAX_VERTICES:
        gib = count * BUILD_BYTES_PER_VERTEX / 2**30
        raise ValueError(
            f"{where}: scene too large: the mesh would have {count:,} vertices ({detail}), more than "
            f"warp_terrain.terrain.MAX_VERTICES = {MAX_VERTICES:,} (building it would take about "
            f"{gib:,.1f} GiB); {advice}, or raise that limit if the memory is there"
        )


# ----------------------------------------------------------------------------- heightfields


def check_heights(heights: np.ndarray, name: str = "heights", holes: bool = False) -> np.ndarray:
    """Validate a heightfield: 2-D, real numeric, at least 2x2, finite. Returns float64.

    ``holes``: NaN marks a missing sample (nodata), allowed as long as one grid cell has four
    valid corners; inf is an error either way.
    """
    h = np.asarray(heights)
    if h.dtype == object or not (
        np.issubdtype(h.dtype, np.floating) or np.issubdtype(h.dtype, np.integer)
    ):
        raise TypeError(f"{name} must be a real numeric array, got dtype {h.dtype}")
    if h.dtype == np.bool_:
        raise TypeError(f"{name} must be a real numeric array, got dtype bool")
    if h.ndim != 2:
        raise ValueError(f"{name} must be 2-D (nz, nx), got shape {h.shape}")
    if h.shape[0] < 2 or h.shape[1] < 2:
        raise ValueError(f"{name} needs at least 2x2 samples, got shape {h.shape}")
    h = np.asarray(h, np.float64)
    if holes:
        if np.isinf(h).any():
            raise ValueError(f"{name} contain inf (NaN marks nodata; inf is not allowed)")
        if not valid_cells(h).any():
            raise ValueError(f"{name}: no grid cell has four valid (non-NaN) samples")
    elif not np.isfinite(h).all():
        raise ValueError(f"{name} contain NaN or inf")
    return h


def valid_cells(heights: np.ndarray) -> np.ndarray:
    """(nz-1, nx-1) bool: the grid cells whose four corner samples are all finite."""
    ok = np.isfinite(heights)
    return ok[:-1, :-1] & ok[1:, :-1] & ok[:-1, 1:] & ok[1:, 1:]


def check_positive(name: str, value: object) -> float:
    """A finite number > 0 (not bool), else TypeError/ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {shown(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {shown(value)}")
    if v <= 0:
        raise ValueError(f"{name} must be > 0, got {shown(value)}")
    return v


def check_pair(name: str, value: object) -> tuple[float, float]:
    """A pair of finite numbers ``(x, z)``."""
    if not isinstance(value, (tuple, list, np.ndarray)) or len(value) != 2:
        raise TypeError(f"{name} must be a pair [x, z] of numbers, got {shown(value)}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise TypeError(f"{name} must be a pair [x, z] of numbers, got {shown(value)}")
        if not math.isfinite(float(v)):
            raise ValueError(f"{name} must be finite, got {shown(value)}")
        out.append(float(v))
    return out[0], out[1]


def grid_vertices(heights: np.ndarray, cell: float, origin: tuple[float, float]) -> np.ndarray:
    """(nz*nx, 3) float64 vertices of a heightfield, row-major over ``(iz, ix)``."""
    nz, nx = heights.shape
    xs = origin[0] + cell * np.arange(nx, dtype=np.float64)
    zs = origin[1] + cell * np.arange(nz, dtype=np.float64)
    v = np.empty((nz, nx, 3), np.float64)
    v[..., 0] = xs[None, :]
    v[..., 1] = heights
    v[..., 2] = zs[:, None]
    return v.reshape(-1, 3)


def grid_faces(nz: int, nx: int, keep: np.ndarray | None = None, offset: int = 0) -> np.ndarray:
    """(2*cells, 3) int64 up-facing triangles of an ``nz x nx`` vertex grid.

    ``keep``: optional (nz-1, nx-1) bool mask of the cells to triangulate.
    Cell ``(iz, ix)`` gives ``(a, c, d)`` and ``(a, d, b)`` with ``a=(ix,iz)``, ``b=(ix+1,iz)``,
    ``c=(ix,iz+1)``, ``d=(ix+1,iz+1)``: split along the a-d diagonal.
    """
    iz, ix = np.meshgrid(np.arange(nz - 1), np.arange(nx - 1), indexing="ij")
    if keep is not None:
        iz, ix = iz[keep], ix[keep]
    a = (iz * nx + ix).ravel() + offset
    b, c = a + 1, a + nx
    d = c + 1
    t1 = np.stack([a, c, d], axis=1)
    t2 = np.stack([a, d, b], axis=1)
    return np.stack([t1, t2], axis=1).reshape(-1, 3)


def grid_height(
    heights: np.ndarray, cell: float, origin: tuple[float, float], x: np.ndarray, z: np.ndarray
) -> np.ndarray:
    """The triangulated heightfield's height at ``(x, z)`` (float64; NaN outside the grid)."""
    x = np.asarray(x, np.float64)
    z = np.asarray(z, np.float64)
    nz, nx = heights.shape
    gx = (x - origin[0]) / cell
    gz = (z - origin[1]) / cell
    inside = (gx >= 0) & (gx <= nx - 1) & (gz >= 0) & (gz <= nz - 1)
    ix = np.clip(np.floor(np.where(inside, gx, 0)).astype(np.int64), 0, nx - 2)
    iz = np.clip(np.floor(np.where(inside, gz, 0)).astype(np.int64), 0, nz - 2)
    fx, fz = gx - ix, gz - iz
    h00, h10 = heights[iz, ix], heights[iz, ix + 1]
    h01, h11 = heights[iz + 1, ix], heights[iz + 1, ix + 1]
    upper = h00 + fz * (h01 - h00) + fx * (h11 - h01)  # triangle a, c, d (fz >= fx)
    lower = h00 + fx * (h10 - h00) + fz * (h11 - h10)  # triangle a, d, b (fx > fz)
    return np.where(inside, np.where(fz >= fx, upper, lower), np.nan)


def flat_heights(nz: int, nx: int, height: float = 0.0) -> np.ndarray:
    """A constant heightfield."""
    return np.full((nz, nx), float(height), np.float64)


def noise_heights(
    nz: int,
    nx: int,
    cell: float,
    origin: tuple[float, float],
    *,
    amplitude: float,
    wavelength: float,
    seed: int,
    height: float = 0.0,
) -> np.ndarray:
    """Deterministic rolling ground: a seeded sum of plane waves, ``|h - height| <= amplitude``.

    Three octaves (wavelength, /2, /4; weights 1, 1/2, 1/4) of four waves each, with random
    directions, phases and wavelengths jittered by x[0.8, 1.25]. Only numpy's ``default_rng(seed)``
    is used, so the result is the same on every machine.
    """
    rng = np.random.default_rng(int(seed))
    xs = origin[0] + cell * np.arange(nx, dtype=np.float64)
    zs = origin[1] + cell * np.arange(nz, dtype=np.float64)
    h = np.zeros((nz, nx), np.float64)
    total = 0.0
    for octave in range(3):
        weight = 0.5**octave
        for _ in range(4):
            theta = rng.uniform(0, 2 * np.pi)
            lam = wavelength / 2**octave * rng.uniform(0.8, 1.25)
            phase = rng.uniform(0, 2 * np.pi)
            k = 2 * np.pi / lam
            # sin(a + b) separably: an outer product instead of a full (nz, nx) argument.
            ax = k * np.cos(theta) * xs
            az = k * np.sin(theta) * zs + phase
            h += weight * (np.outer(np.cos(az), np.sin(ax)) + np.outer(np.sin(az), np.cos(ax)))
            total += weight
    return height + amplitude * h / total


# ----------------------------------------------------------------------------- ridges


def frustum_mesh(ridge: Ridge, y_base: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed frustum for a ridge (SPEC §5): top, four planar faces, bottom at ``y_base``.

    Returns ``(vertices (8, 3) float64, faces (K, 3) int64)``; triangles of zero area (a top of
    zero length or width) are dropped. Faces 1-4 are exactly SPEC's regions 1-4.
    """
    lt, wt = ridge.top_length / 2, ridge.top_width / 2
    lb, wb = lt + ridge.end_run, wt + ridge.side_run
    yaw = math.radians(ridge.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    # local (x', z') corners, counter-clockwise seen from above: (-,-), (+,-), (+,+), (-,+)
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64)
    top = signs * [lt, wt]
    bot = signs * [lb, wb]
    loc = np.concatenate([top, bot])  # 0..3 top, 4..7 bottom
    # x = cx + x' cos - z' sin ; z = cz + x' sin + z' cos  (inverse of SPEC's local frame)
    v = np.empty((8, 3), np.float64)
    v[:, 0] = ridge.cx + loc[:, 0] * c - loc[:, 1] * s
    v[:, 2] = ridge.cz + loc[:, 0] * s + loc[:, 1] * c
    v[:4, 1] = y_base + ridge.height
    v[4:, 1] = y_base
    quads = [
        (0, 3, 2, 1),  # top (up)
        (3, 7, 6, 2),  # face 1, +z'
        (1, 5, 4, 0),  # face 2, -z'
        (2, 6, 5, 1),  # face 3, +x'
        (0, 4, 7, 3),  # face 4, -x'
        (4, 5, 6, 7),  # bottom (down)
    ]
    tris = []
    for a, b, cc, d in quads:
        tris += [(a, b, cc), (a, cc, d)]
    f = np.array(tris, np.int64)
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return v, f[area > 1e-12]


# ----------------------------------------------------------------------------- craters


def crater_offsets(craters: Sequence[Crater], x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Sum of the craters' SPEC §6 offsets at ``(x, z)`` (float64)."""
    out = np.zeros(np.shape(x), np.float64)
    for cr in craters:
        out += cr.offset(x, z)
    return out


def fine_cell(craters: Sequence[Crater], cell: float, crater_cells: int) -> float:
    """Target fine cell [m] for a patch: <= Rc / crater_cells and <= 2 wr / crater_cells."""
    sizes = [cell] + [cr.radius / crater_cells for cr in craters]
    sizes += [2 * cr.rim_width / crater_cells for cr in craters if cr.rim_height > 0]
    return min(sizes)


def _crater_patches(
    craters: Sequence[Crater], cell: float, origin: tuple[float, float], nz: int, nx: int
) -> list[tuple[int, int, int, int, list[Crater]]]:
    """Rectangles of coarse cells ``(ix0, iz0, ix1, iz1, craters)`` to refine, merged so that no
    two share a cell (touching along an edge is fine: both interpolate that edge linearly)."""
    rects = []
    for cr in craters:
        r = cr.radius + cr.rim_width + cell
        ix0 = max(int(math.floor((cr.cx - r - origin[0]) / cell)), 0)
        iz0 = max(int(math.floor((cr.cz - r - origin[1]) / cell)), 0)
        ix1 = min(int(math.ceil((cr.cx + r - origin[0]) / cell)), nx - 1)
        iz1 = min(int(math.ceil((cr.cz + r - origin[1]) / cell)), nz - 1)
        rects.append([ix0, iz0, ix1, iz1, [cr]])
    return _merge_overlapping(rects)


def _merge_overlapping(rects: list[list]) -> list[tuple[int, int, int, int, list[Crater]]]:
    """Merge rectangles ``[ix0, iz0, ix1, iz1, craters]`` that overlap in area into their
    bounding rectangle, until none overlap. Each round finds every overlapping pair by a sweep
    along x and merges connected groups at once (O(R log R) a round, not O(R^2) Python steps);
    the result is the unique coarsest-needed grouping, ordered by each group's first rectangle,
    as merging pair by pair would give."""
    while True:
        n = len(rects)
        box = np.array([r[:4] for r in rects], np.int64).reshape(-1, 4)
        order = np.argsort(box[:, 0], kind="stable")
        x0_sorted = box[order, 0]
        parent = np.arange(n)

        def root(i: int, parent: np.ndarray = parent) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        merged = False
        for pos in range(n):
            i = order[pos]
            end = int(np.searchsorted(x0_sorted, box[i, 2], side="left"))
            cand = order[pos + 1 : end]  # x0 in [x0_i, x1_i)
            if len(cand) == 0:
                continue
            c = box[cand]
            hit = cand[(c[:, 1] < box[i, 3]) & (box[i, 1] < c[:, 3]) & (box[i, 0] < c[:, 2])]
            for j in hit:
                a, b = root(int(i)), root(int(j))
                if a != b:
                    parent[max(a, b)] = min(a, b)
                    merged = True
        if not merged:
            return [tuple(r) for r in rects]
        groups: dict[int, list] = {}
        for k in range(n):  # ascending: each group keeps its first rectangle's place
            g = groups.setdefault(root(k), [])
            g.append(k)
        rects = [
            [
                int(box[g, 0].min()),
                int(box[g, 1].min()),
                int(box[g, 2].max()),
                int(box[g, 3].max()),
                [cr for k in g for cr in rects[k][4]],
            ]
            for g in groups.values()
        ]


def _subdivision(craters: Sequence[Crater], cell: float, crater_cells: int) -> int:
    """Fine cells per coarse cell of a patch holding ``craters`` (a Python int, any size)."""
    ratio = cell / fine_cell(craters, cell, crater_cells)
    return max(1, int(math.ceil(min(ratio, 1e30) - 1e-9)))


def crater_reach(craters: Sequence[Crater]) -> np.ndarray:
    """(4, C) float64 x_lo, x_hi, z_lo, z_hi [m] each crater's rim reaches (centre +- radius +
    rim width), in the order of ``craters``."""
    if not craters:
        return np.zeros((4, 0))
    cx, cz, r, w = np.array([(c.cx, c.cz, c.radius, c.rim_width) for c in craters], np.float64).T
    return np.stack([cx - r - w, cx + r + w, cz - r - w, cz + r + w])


def _patch_mesh(
    heights: np.ndarray,
    cell: float,
    origin: tuple[float, float],
    rect: tuple[int, int, int, int, list[Crater]],
    all_craters: Sequence[Crater],
    crater_cells: int,
    reach: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Fine grid over one patch; boundary vertices on the coarse edges, linearly interpolated.
    ``reach``: ``crater_reach(all_craters)``, made once for many patches."""
    ix0, iz0, ix1, iz1, crs = rect
    nz_c, nx_c = heights.shape
    n = _subdivision(crs, cell, crater_cells)  # fine cells per coarse cell
    nx_f, nz_f = n * (ix1 - ix0) + 1, n * (iz1 - iz0) + 1
    xs = origin[0] + cell * (ix0 + np.arange(nx_f) / n)
    zs = origin[1] + cell * (iz0 + np.arange(nz_f) / n)
    xs[::n] = origin[0] + cell * np.arange(ix0, ix1 + 1)  # bit-equal to the coarse vertices
    zs[::n] = origin[1] + cell * np.arange(iz0, iz1 + 1)
    X, Z = np.meshgrid(xs, zs)
    base = grid_height(heights, cell, origin, X, Z)
    # craters that reach this patch (a neighbour's rim may, though its centre lies elsewhere)
    x_lo, x_hi, z_lo, z_hi = reach
    hit = (x_hi >= xs[0]) & (x_lo <= xs[-1]) & (z_hi >= zs[0]) & (z_lo <= zs[-1])
    near = [all_craters[k] for k in np.flatnonzero(hit)]
    Y = base + crater_offsets(near, X, Z)
    # Patch boundary on interior coarse edges: the coarse surface (linear along each edge),
    # which is `base` there; edges on the terrain's outer boundary keep the exact value.
    if ix0 > 0:
        Y[:, 0] = base[:, 0]
    if ix1 < nx_c - 1:
        Y[:, -1] = base[:, -1]
    if iz0 > 0:
        Y[0, :] = base[0, :]
    if iz1 < nz_c - 1:
        Y[-1, :] = base[-1, :]
    v = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    return v, grid_faces(nz_f, nx_f)


# ----------------------------------------------------------------------------- scene arrays


def check_inside(features: Sequence[Ridge | Crater], bounds, tol: float = 1e-9) -> None:
    """ValueError unless every feature's footprint lies inside ``bounds`` ((x0, z0), (x1, z1))."""
    (x0, z0), (x1, z1) = bounds
    for i, f in enumerate(features):
        a = f.footprint_aabb()
        if a[0] < x0 - tol or a[1] < z0 - tol or a[2] > x1 + tol or a[3] > z1 + tol:
            raise ValueError(
                f"features[{i}] ({f.kind} at cx={f.cx:g}, cz={f.cz:g}): footprint "
                f"x [{a[0]:g}, {a[2]:g}] z [{a[1]:g}, {a[3]:g}] is not inside the terrain "
                f"bounds x [{x0:g}, {x1:g}] z [{z0:g}, {z1:g}]"
            )


def check_feature_heights(
    features: Sequence[Ridge | Crater], bounds, ground_range: tuple[float, float]
) -> None:
    """ValueError when a feature's heights are absurd against the scene's extent.

    With ``E`` the larger side of ``bounds`` and ``[g0, g1]`` the base ground's height range
    (``ground_range``): a ridge's ``height``, a crater's ``depth`` and ``rim_height`` must be
    <= E, and an explicit ridge ``y_base`` must keep the frustum within ``[g0 - E, g1 + E]``.
    (A ridge 1e20 m high would put every ray's origin so high that float32 loses the ground.)
    """
    (x0, z0), (x1, z1) = bounds
    extent = max(x1 - x0, z1 - z0)
    g0, g1 = ground_range
    for i, f in enumerate(features):
        where = f"features[{i}] ({f.kind} at cx={f.cx:g}, cz={f.cz:g})"
        names = ("height",) if isinstance(f, Ridge) else ("depth", "rim_height")
        for name in names:
            h = getattr(f, name)
            if h > extent:
                raise ValueError(
                    f"{where}: {name} {h:g} m is more than the scene's extent ({extent:g} m, "
                    f"the larger side of its bounds); feature heights must be <= {extent:g} m"
                )
        if isinstance(f, Ridge) and f.y_base is not None:
            lo, hi = g0 - extent, g1 + extent
            if f.y_base < lo or f.y_base + f.height > hi:
                raise ValueError(
                    f"{where}: y_base {f.y_base:g} m puts the ridge at [{f.y_base:g}, "
                    f"{f.y_base + f.height:g}] m, outside [{lo:g}, {hi:g}] m (the ground's "
                    f"heights [{g0:g}, {g1:g}] m widened by the scene's extent {extent:g} m)"
                )


def heightfield_size(
    shape: tuple[int, int],
    cell: float,
    origin: tuple[float, float],
    features: Sequence[Ridge | Crater],
    crater_cells: int = DEFAULT_CRATER_CELLS,
    where: str = "scene",
    cap: bool = True,
) -> tuple[int, list[tuple[int, int, int, int, list[Crater]]]]:
    """Vertices the heightfield scene's mesh will have, from sizes alone (nothing allocated),
    and its crater patches; with ``cap``, ValueError (see :func:`check_vertex_count`) above the
    mesh cap."""
    nz, nx = shape
    craters = [f for f in features if isinstance(f, Crater)]
    n_ridges = sum(isinstance(f, Ridge) for f in features)
    rects = _crater_patches(craters, cell, origin, nz, nx)
    sizes = []
    for ix0, iz0, ix1, iz1, crs in rects:
        n = _subdivision(crs, cell, crater_cells)
        sizes.append(((n * (ix1 - ix0) + 1) * (n * (iz1 - iz0) + 1), n, crs))
    patch_total = sum(c for c, _, _ in sizes)
    total = nz * nx + patch_total + 8 * n_ridges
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
    if n_ridges:
        detail += f"; {n_ridges} ridge(s): {8 * n_ridges:,}"
    if cap:
        check_vertex_count(where, total, detail, advice)
    elif patch_total + 8 * n_ridges > MAX_VERTICES:  # patches are built even without a mesh
        check_vertex_count(where, patch_total + 8 * n_ridges, detail, advice)
    return total, rects


def resolve_ridges(features, ground) -> list:
    """Features with every ridge's ``y_base=None`` replaced by ``ground(cx, cz)``."""
    out = []
    for f in features:
        if isinstance(f, Ridge) and f.y_base is None:
            y = float(np.asarray(ground(np.array([f.cx]), np.array([f.cz])))[0])
            if not math.isfinite(y):
                raise ValueError(f"ridge at ({f.cx:g}, {f.cz:g}): no base terrain at its centre")
            f = dataclasses.replace(f, y_base=y)
        out.append(f)
    return out


def append_ridges(vertices: np.ndarray, faces: np.ndarray, features) -> tuple:
    """Append a frustum per ridge (``y_base`` must be resolved) to a float64 mesh."""
    vs, fs, n = [vertices], [faces], len(vertices)
    for f in features:
        if isinstance(f, Ridge):
            v, t = frustum_mesh(f, f.y_base)
            vs.append(v)
            fs.append(t + n)
            n += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def heightfield_arrays(
    heights: np.ndarray,
    cell: float,
    origin: tuple[float, float],
    features: Sequence[Ridge | Crater],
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
    :data:`MAX_VERTICES` before anything is allocated.
    """
    nz, nx = heights.shape
    features, rects, valid = heightfield_prepare(
        heights, cell, origin, features, crater_cells=crater_cells, where=where
    )
    holes = not valid.all()
    craters = [f for f in features if isinstance(f, Crater)]
    keep = valid.copy()
    for ix0, iz0, ix1, iz1, _ in rects:
        keep[iz0:iz1, ix0:ix1] = False
    vs = [grid_vertices(np.nan_to_num(heights) if holes else heights, cell, origin)]
    fs = [grid_faces(nz, nx, keep)]
    n = len(vs[0])
    reach = crater_reach(craters)
    for rect in rects:
        v, f = _patch_mesh(heights, cell, origin, rect, craters, crater_cells, reach)
        vs.append(v)
        fs.append(f + n)
        n += len(v)
    v, f = append_ridges(np.concatenate(vs), np.concatenate(fs), features)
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
    features: Sequence[Ridge | Crater],
    *,
    crater_cells: int = DEFAULT_CRATER_CELLS,
    where: str = "scene",
    cap: bool = True,
) -> tuple[list, list, np.ndarray]:
    """The checks of a heightfield scene and what its mesh (or its heightfield lookup) is made
    of, nothing built: ``(features with ridge y_base resolved, crater patches, valid cells)``.
    ``cap``: the mesh's vertex cap (:data:`MAX_VERTICES`); without it only the patches are
    capped (a scene that never builds its mesh, :meth:`Scene.from_heightmap`)."""
    nz, nx = heights.shape
    bounds = (
        (origin[0], origin[1]),
        (origin[0] + cell * (nx - 1), origin[1] + cell * (nz - 1)),
    )
    check_inside(features, bounds)
    warn_overlaps(features, where)
    valid = valid_cells(heights)
    ground = (float(np.nanmin(heights)), float(np.nanmax(heights)))
    check_feature_heights(features, bounds, ground)
    _, rects = heightfield_size(heights.shape, cell, origin, features, crater_cells, where, cap)
    if not valid.all():
        _check_no_holes_under(features, valid, cell, origin, rects)
    features = resolve_ridges(features, lambda x, z: grid_height(heights, cell, origin, x, z))
    return features, rects, valid


class FeatureOverlapWarning(UserWarning):
    """A ridge's footprint overlaps a crater's disc (SPEC §6 allows it; see :func:`warn_overlaps`)."""


def warn_overlaps(features: Sequence[Ridge | Crater], where: str = "scene") -> None:
    """FeatureOverlapWarning naming the ridges whose footprint overlaps a crater's disc: SPEC §6
    fills a crater's bowl back, under whatever the ray hits, for every vehicle the crater does
    not govern, so a ridge laid over the disc is lifted with it there ("scenes should not
    overlap the two")."""
    ridges = [(i, f) for i, f in enumerate(features) if isinstance(f, Ridge)]
    craters = [(j, f) for j, f in enumerate(features) if isinstance(f, Crater)]
    if not ridges or not craters:
        return
    c = np.array([[f.cx, f.cz, f.radius] for _, f in craters], np.float64)
    pairs = []
    for i, r in ridges:
        yaw = math.radians(r.yaw_deg)
        dx, dz = c[:, 0] - r.cx, c[:, 1] - r.cz
        xl = dx * math.cos(yaw) + dz * math.sin(yaw)
        zl = -dx * math.sin(yaw) + dz * math.cos(yaw)
        hx, hz = r.top_length / 2 + r.end_run, r.top_width / 2 + r.side_run
        gap2 = np.maximum(np.abs(xl) - hx, 0) ** 2 + np.maximum(np.abs(zl) - hz, 0) ** 2
        pairs += [(i, craters[k][0]) for k in np.flatnonzero(gap2 < c[:, 2] ** 2)]
    if pairs:
        shown = ", ".join(f"features[{i}] over features[{j}]" for i, j in pairs[:5])
        more = f" and {len(pairs) - 5} more" if len(pairs) > 5 else ""
        warnings.warn(
            f"{where}: {len(pairs)} ridge footprint(s) overlap a crater's disc ({shown}{more}): "
            "for the vehicles a crater does not govern, SPEC §6 fills its bowl back under the "
            "ridge too, lifting the ridge there; move them apart unless that is meant",
            FeatureOverlapWarning,
            stacklevel=4,
        )


def heightfield_extent(
    heights: np.ndarray, cell: float, origin: tuple[float, float], features, rects, valid,
    crater_cells: int,
) -> np.ndarray:  # fmt: skip
    """(2, 3) float64 world ``[min, max]`` of the vertices the scene's mesh would have (used
    grid vertices, crater patches, ridge frusta), without building it."""
    craters = [f for f in features if isinstance(f, Crater)]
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
    reach = crater_reach(craters)
    for rect in rects:
        v, _ = _patch_mesh(heights, cell, origin, rect, craters, crater_cells, reach)
        lo[1], hi[1] = min(lo[1], float(v[:, 1].min())), max(hi[1], float(v[:, 1].max()))
    for f in features:
        if isinstance(f, Ridge):
            lo[1] = min(lo[1], f.y_base)
            hi[1] = max(hi[1], f.y_base + f.height)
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


# ----------------------------------------------------------------------------- numpy ray


class DownRays:
    """Float64 vertical rays (SPEC §2) in numpy against a fixed mesh; build once, query often.

    Triangles are grouped by size (powers of two of their xz extent) and each group is
    bucketed on its own sparse xz grid (bucket = the group's size), so fine crater patches
    and large ridge faces both cost a few tests per point. Tests are closed barycentric tests
    (edge-inclusive, 1e-9 slack) so shared edges never leak; triangles of zero xz area
    (vertical walls) are ignored. Independent of Warp: the oracle for the scene builder's tests.

    Parameters
    ----------
    vertices : (N, 3) float
    faces : (M, 3) int
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        v = np.asarray(vertices, np.float64)
        f = np.asarray(faces, np.int64).reshape(-1, 3)
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        det = (p1[:, 0] - p0[:, 0]) * (p2[:, 2] - p0[:, 2]) - (p2[:, 0] - p0[:, 0]) * (
            p1[:, 2] - p0[:, 2]
        )
        ok = np.abs(det) > 1e-14
        # per triangle: x0, z0, y0, dx1, dz1, dy1, dx2, dz2, dy2, det
        self._tri = np.stack(
            [
                p0[ok, 0], p0[ok, 2], p0[ok, 1],
                p1[ok, 0] - p0[ok, 0], p1[ok, 2] - p0[ok, 2], p1[ok, 1] - p0[ok, 1],
                p2[ok, 0] - p0[ok, 0], p2[ok, 2] - p0[ok, 2], p2[ok, 1] - p0[ok, 1],
                det[ok],
            ],
            axis=1,
        )  # fmt: skip
        self._levels = []
        if not ok.any():
            return
        lo = np.minimum(np.minimum(p0, p1), p2)[ok][:, [0, 2]]
        hi = np.maximum(np.maximum(p0, p1), p2)[ok][:, [0, 2]]
        self._g0 = lo.min(axis=0)
        ext = np.maximum((hi - lo).max(axis=1), 1e-6)
        level = np.ceil(np.log2(ext)).astype(np.int64)
        for lev in np.unique(level):
            idx = np.nonzero(level == lev)[0]
            size = 2.0 ** float(lev)
            b_lo = np.floor((lo[idx] - self._g0) / size).astype(np.int64)
            b_hi = np.floor((hi[idx] - self._g0) / size).astype(np.int64)
            w = b_hi[:, 0] - b_lo[:, 0] + 1
            cnt = w * (b_hi[:, 1] - b_lo[:, 1] + 1)
            rep = np.repeat(np.arange(len(idx)), cnt)
            k = np.arange(len(rep)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            key = _key(b_lo[rep, 0] + k % w[rep], b_lo[rep, 1] + k // w[rep])
            order = np.argsort(key, kind="stable")
            keys, starts = np.unique(key[order], return_index=True)
            starts = np.append(starts, len(order))
            self._levels.append((size, keys, starts, idx[rep[order]]))

    def heights(self, x: np.ndarray, z: np.ndarray, *, chunk: int = 1 << 18) -> np.ndarray:
        """The highest surface at each ``(x, z)`` [m] (broadcast shape), NaN on a miss."""
        x = np.asarray(x, np.float64)
        z = np.asarray(z, np.float64)
        shape = np.broadcast_shapes(x.shape, z.shape)
        x, z = np.broadcast_to(x, shape).ravel(), np.broadcast_to(z, shape).ravel()
        out = np.full(x.shape, -np.inf)
        eps = 1e-9
        for s in range(0, len(x), chunk):
            qx, qz, seg = x[s : s + chunk], z[s : s + chunk], out[s : s + chunk]
            for size, keys, starts, tris in self._levels:
                qkey = _key(
                    np.floor((qx - self._g0[0]) / size).astype(np.int64),
                    np.floor((qz - self._g0[1]) / size).astype(np.int64),
                )
                pos = np.minimum(np.searchsorted(keys, qkey), len(keys) - 1)
                found = keys[pos] == qkey
                a = starts[pos]
                c = np.where(found, starts[pos + 1] - a, 0)
                q = np.repeat(np.arange(len(qx)), c)
                t = self._tri[
                    tris[np.repeat(a, c) + np.arange(len(q)) - np.repeat(np.cumsum(c) - c, c)]
                ]
                px, pz = qx[q] - t[:, 0], qz[q] - t[:, 1]
                l1 = (px * t[:, 7] - t[:, 6] * pz) / t[:, 9]
                l2 = (t[:, 3] * pz - px * t[:, 4]) / t[:, 9]
                hit = (l1 >= -eps) & (l2 >= -eps) & (l1 + l2 <= 1 + eps)
                y = t[:, 2] + l1 * t[:, 5] + l2 * t[:, 8]
                np.maximum.at(seg, q[hit], y[hit])
        out[~np.isfinite(out)] = np.nan
        return out.reshape(shape)


def _key(bx: np.ndarray, bz: np.ndarray) -> np.ndarray:
    """One int64 per bucket (bx, bz may be negative for queries outside the mesh)."""
    return (bz + (1 << 30)) * (1 << 31) + (bx + (1 << 30))


def raycast_down(vertices: np.ndarray, faces: np.ndarray, x: np.ndarray, z: np.ndarray):
    """One-shot :class:`DownRays`: the highest surface at each ``(x, z)``, NaN on a miss."""
    return DownRays(vertices, faces).heights(x, z)


# ----------------------------------------------------------------------------- scattering


def scatter_features(
    bounds: tuple[tuple[float, float], tuple[float, float]],
    n_ridges: int,
    n_craters: int,
    *,
    seed: int = 0,
    margin: float = 10.0,
    gap: float = 5.0,
    yaws: Sequence[float] = (0, 15, 30, 45, 60, 90, 120, 135, 150),
    max_tries: int = 100_000,
) -> list[Ridge | Crater]:
    """Deterministically place non-overlapping ridges then craters inside ``bounds``.

    Footprints (their bounding circles, rims included, plus ``gap``) never overlap and stay
    ``margin`` inside the bounds. Ridges: top 10-40 x 2-5 m, height 0.8-2.5 m, runs 2-8 m,
    yaws from ``yaws``, ``y_base=None``. Craters: radius 2-7 m, depth 0.15-0.35 Rc, every second
    one with a rim (0.1-0.4 m high, 0.8-2 m wide). Used to write ``scenes/proving_ground.toml``.
    """
    rng = np.random.default_rng(seed)
    (x0, z0), (x1, z1) = bounds
    placed: list[tuple[float, float, float]] = []  # (x, z, radius)
    out: list[Ridge | Crater] = []

    def fits(x: float, z: float, r: float) -> bool:
        if x - r < x0 + margin or x + r > x1 - margin or z - r < z0 + margin or z + r > z1 - margin:
            return False
        return all(math.hypot(x - px, z - pz) > r + pr + gap for px, pz, pr in placed)

    def r3(v: float) -> float:
        return round(float(v), 3)

    tries = 0
    while len(out) < n_ridges + n_craters:
        tries += 1
        if tries > max_tries:
            raise ValueError(f"scatter_features: could not place {n_ridges + n_craters} features")
        x, z = rng.uniform(x0, x1), rng.uniform(z0, z1)
        if len(out) < n_ridges:
            i = len(out)
            f = Ridge(
                cx=r3(x),
                cz=r3(z),
                yaw_deg=float(yaws[i % len(yaws)]),
                top_length=r3(rng.uniform(10, 40)),
                top_width=r3(rng.uniform(2, 5)),
                height=r3(rng.uniform(0.8, 2.5)),
                side_run=r3(rng.uniform(2, 5)),
                end_run=r3(rng.uniform(3, 8)),
            )
            hx, hz = f.half_extents()
            r = math.hypot(hx, hz)
        else:
            i = len(out) - n_ridges
            rc = rng.uniform(2, 7)
            rim = i % 2 == 1
            f = Crater(
                cx=r3(x),
                cz=r3(z),
                radius=r3(rc),
                depth=r3(rc * rng.uniform(0.15, 0.35)),
                rim_height=r3(rng.uniform(0.1, 0.4)) if rim else 0.0,
                rim_width=r3(rng.uniform(0.8, 2.0)) if rim else 0.0,
            )
            r = f.radius + f.rim_width
        if fits(f.cx, f.cz, r):
            placed.append((f.cx, f.cz, r))
            out.append(f)
    return out
