"""Objects -> device (SPEC §12): convex pieces, discs and one uniform grid, built in numpy.

:func:`decompose` cuts every obstacle into counter-clockwise convex pieces of at most
:data:`MAX_PIECE_VERTICES` vertices: a convex ring of that size is its own piece, a larger
convex one is fanned into chunks, a concave one is ear-clipped into triangles
(``mapbox_earcut``, a dependency of trimesh). :func:`build_grid` lists, per cell, the shapes
(pieces, then discs) whose box overlaps it, by cell and then object index, without a Python
loop over shapes; :func:`cell_items` gives each grid entry its circle (a tree's disc, a
piece's padded bounding circle: :func:`piece_circles`) and object, the records the kernels'
scan reads. :func:`pack` puts the lot into the kernels' :class:`Objects` struct.
Measured here (2 cores): 900 k trees + 100 k 4-8 vertex buildings pack in about 2 s (docs/notes.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from ..kernels.features import FeatureGrid
from ..kernels.objects import CellItem, Objects
from .records import ObjectKind, ObjectsHost, signed_areas

#: The most vertices of a convex piece (a piece's test costs O(its vertices)).
MAX_PIECE_VERTICES = 8
#: The most grid cells (offsets: 4 bytes a cell).
MAX_GRID_CELLS = 1 << 24


@dataclass(frozen=True)
class Pieces:
    """Convex pieces of P obstacles: ``start`` (K + 1,) int64 into ``xz`` (float64, (M, 2),
    counter-clockwise [m]); ``obstacle`` (K,) int64, the obstacle each piece comes from."""

    start: np.ndarray
    xz: np.ndarray
    obstacle: np.ndarray


def _counter_clockwise(start: np.ndarray, xz: np.ndarray) -> np.ndarray:
    """``xz`` with every clockwise ring reversed in place of its vertices."""
    area, _ = signed_areas(start, xz)
    counts = np.diff(start)
    ring = np.repeat(np.arange(len(counts)), counts)
    idx = np.arange(len(xz))
    flip = (area < 0)[ring]
    idx[flip] = (start[:-1] + start[1:] - 1)[ring[flip]] - idx[flip]
    return xz[idx]


def _convex(start: np.ndarray, xz: np.ndarray) -> np.ndarray:
    """(P,) bool: is each counter-clockwise ring convex (no right turn)?"""
    counts = np.diff(start)
    ring = np.repeat(np.arange(len(counts)), counts)
    nxt = np.arange(len(xz)) + 1
    nxt[start[1:] - 1] = start[:-1]
    e = xz[nxt] - xz
    e_next = e[nxt]
    turn = e[:, 0] * e_next[:, 1] - e[:, 1] * e_next[:, 0]
    right = np.bincount(ring[turn < 0], minlength=len(counts))
    return right == 0


def _fan_chunks(ring: np.ndarray) -> list[np.ndarray]:
    """A convex ring (n, 2) as fan chunks of <= MAX_PIECE_VERTICES vertices sharing vertex 0."""
    step = MAX_PIECE_VERTICES - 2
    return [
        np.vstack([ring[:1], ring[i : min(i + step + 1, len(ring))]])
        for i in range(1, len(ring) - 1, step)
    ]


def _ear_clip(xz: np.ndarray, start: np.ndarray, rings: np.ndarray) -> tuple[np.ndarray, ...]:
    """``rings`` (simple, concave) ear-clipped: ``(triangles (t, 3, 2), obstacle (t,))``."""
    import mapbox_earcut

    index, owner = [], []
    for k in rings:
        a, b = int(start[k]), int(start[k + 1])
        tri = mapbox_earcut.triangulate_float64(xz[a:b], np.array([b - a], np.uint32))
        index.append(tri.astype(np.int64) + a)
        owner.append(len(tri) // 3)
    if not index:
        return np.zeros((0, 3, 2)), np.zeros(0, np.int64)
    owner = np.repeat(rings, owner)
    index = np.concatenate(index)
    t = xz[index].reshape(-1, 3, 2)
    cross = (t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1]) - (t[:, 1, 1] - t[:, 0, 1]) * (
        t[:, 2, 0] - t[:, 0, 0]
    )
    keep = cross != 0  # zero-area ears have no interior
    t, owner, cw = t[keep], owner[keep], cross[keep] < 0
    t[cw] = t[cw][:, ::-1]
    return t, owner


def decompose(host: ObjectsHost) -> Pieces:
    """Every obstacle of ``host`` as counter-clockwise convex pieces (vectorised but for one
    ``mapbox_earcut`` call a concave ring and the fan of a convex ring of more than
    MAX_PIECE_VERTICES vertices)."""
    start = host.ring_start
    xz = _counter_clockwise(start, host.ring_xz)
    counts = np.diff(start)
    convex = _convex(start, xz)
    whole = convex & (counts <= MAX_PIECE_VERTICES)
    # the whole rings keep their vertices; the others are cut
    keep = whole[np.repeat(np.arange(len(counts)), counts)]
    parts_xz, parts_n, parts_of = [xz[keep]], [counts[whole]], [np.flatnonzero(whole)]
    for k in np.flatnonzero(convex & ~whole):
        chunks = _fan_chunks(xz[start[k] : start[k + 1]])
        parts_xz += chunks
        parts_n.append(np.array([len(c) for c in chunks]))
        parts_of.append(np.full(len(chunks), k))
    tri, tri_of = _ear_clip(xz, start, np.flatnonzero(~convex))
    parts_xz.append(tri.reshape(-1, 2))
    parts_n.append(np.full(len(tri), 3))
    parts_of.append(tri_of)
    n = np.concatenate(parts_n).astype(np.int64)
    obstacle = np.concatenate(parts_of).astype(np.int64)
    piece_xz = np.concatenate(parts_xz).reshape(-1, 2)
    # pieces in obstacle order: stable sort of pieces by obstacle, vertices regrouped
    piece_start = np.concatenate([[0], np.cumsum(n)])
    order = np.argsort(obstacle, kind="stable")
    n_sorted = n[order]
    new_start = np.concatenate([[0], np.cumsum(n_sorted)])
    src = np.repeat(piece_start[:-1][order] - new_start[:-1], n_sorted) + np.arange(new_start[-1])
    return Pieces(new_start.astype(np.int64), piece_xz[src], obstacle[order])


def shape_boxes(pieces: Pieces, discs: np.ndarray) -> np.ndarray:
    """(K + D, 4) float64 boxes ``(xmin, zmin, xmax, zmax)`` [m] of the pieces, then the
    discs ``(cx, cz, r)``."""
    boxes = np.empty((len(pieces.obstacle) + len(discs), 4))
    k = len(pieces.obstacle)
    if k:
        s = pieces.start[:-1]
        for axis in (0, 1):
            boxes[:k, axis] = np.minimum.reduceat(pieces.xz[:, axis], s)
            boxes[:k, axis + 2] = np.maximum.reduceat(pieces.xz[:, axis], s)
    boxes[k:, :2] = discs[:, :2] - discs[:, 2:3]
    boxes[k:, 2:] = discs[:, :2] + discs[:, 2:3]
    return boxes


def grid_cell_size(boxes: np.ndarray, extent: np.ndarray) -> float:
    """The grid's cell [m]: the larger of the root-mean-square box side (large shapes then
    cover a few cells, not hundreds) and the side that gives one shape a cell on average over
    ``extent``; no finer than MAX_GRID_CELLS cells in all."""
    sides = np.maximum(boxes[:, 2:] - boxes[:, :2], 0.0).max(axis=1)
    area = float(extent[0] * extent[1])
    cell = max(float(np.sqrt(np.mean(sides**2))), (area / len(boxes)) ** 0.5, 1e-3)
    return max(cell, (area / MAX_GRID_CELLS) ** 0.5, float(extent.max()) / (1 << 15))


def build_grid(boxes: np.ndarray, shape_object: np.ndarray, cell: float | None = None):
    """CSR lists of the shapes overlapping each cell of a uniform grid, vectorised.

    Args:
        boxes: (S, 4) float64 shape boxes ``(xmin, zmin, xmax, zmax)`` [m] (local).
        shape_object: (S,) int64 object (scene index) of each shape: the order in a cell.
        cell: cell size [m]; default :func:`grid_cell_size`.

    Returns:
        ``(offsets (nx*nz + 1,) int32, items (E,) int32, x0, z0, cell, nx, nz)``; cell
        ``iz * nx + ix`` lists ``items[offsets[c]:offsets[c + 1]]`` by ascending object.
    """
    if len(boxes) == 0:
        return np.zeros(2, np.int32), np.zeros(0, np.int32), 0.0, 0.0, 1.0, 1, 1
    # pad the boxes so a kernel's float32 cell index never misses a shape's cell
    pad = 1e-5 * float(np.abs(boxes).max()) + 1e-3
    boxes = boxes + np.array([-pad, -pad, pad, pad])
    lo, hi = boxes[:, :2].min(axis=0), boxes[:, 2:].max(axis=0)
    extent = np.maximum(hi - lo, 1e-6)
    cell = grid_cell_size(boxes, extent) if cell is None else float(cell)
    nx, nz = (np.floor(extent / cell).astype(np.int64) + 1).tolist()
    first = np.floor((boxes[:, :2] - lo) / cell).astype(np.int64)
    last = np.minimum(np.floor((boxes[:, 2:] - lo) / cell).astype(np.int64), [nx - 1, nz - 1])
    w = last[:, 0] - first[:, 0] + 1
    per = w * (last[:, 1] - first[:, 1] + 1)  # cells a shape covers
    shape = np.repeat(np.arange(len(boxes)), per)
    local = np.arange(len(shape)) - np.repeat(np.cumsum(per) - per, per)
    ix = first[shape, 0] + local % w[shape]
    iz = first[shape, 1] + local // w[shape]
    cells = iz * nx + ix
    order = np.argsort(cells * (int(shape_object.max()) + 1) + shape_object[shape])
    items = shape[order].astype(np.int32)
    counts = np.bincount(cells, minlength=nx * nz)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return offsets, items, float(lo[0]), float(lo[1]), cell, int(nx), int(nz)


def piece_circles(pieces: Pieces) -> np.ndarray:
    """(K, 3) float64 circles ``(cx, cz, r)`` [m] around the pieces' float32 vertices (as the
    kernels see them): centre the float32 centre of the piece's box, radius its farthest
    vertex plus a pad past float32 rounding (1 mm + 4e-5 of the largest coordinate: a few
    hundred float32 steps), so that a piece the separating-axes test (float32) finds meeting
    a box always has its circle meeting that box too."""
    k = len(pieces.obstacle)
    if k == 0:
        return np.zeros((0, 3))
    xz = pieces.xz.astype(np.float32).astype(np.float64)
    s = pieces.start[:-1]
    lo = np.stack([np.minimum.reduceat(xz[:, a], s) for a in (0, 1)], axis=1)
    hi = np.stack([np.maximum.reduceat(xz[:, a], s) for a in (0, 1)], axis=1)
    centre = (0.5 * (lo + hi)).astype(np.float32).astype(np.float64)
    counts = np.diff(pieces.start)
    d = np.hypot(*(xz - np.repeat(centre, counts, axis=0)).T)
    pad = 1e-3 + 4e-5 * float(np.abs(xz).max())
    return np.column_stack([centre, np.maximum.reduceat(d, s) + pad])


def cell_items(packed: PackedObjects) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The :class:`~warp_terrain.kernels.objects.CellItem` fields of every grid entry, in
    ``grid.items`` order: ``(circles (E, 3) float32 (x, z, r), objects (E,) int32, pieces (E,)
    int32)``; a tree's circle is its disc (``r > 0``), a piece's :func:`piece_circles`' with
    ``r < 0``; ``pieces`` the piece index (-1: a disc)."""
    items = packed.grid[1].astype(np.int64)
    k = len(packed.piece_object)
    circle = np.concatenate([piece_circles(packed.pieces), packed.discs.reshape(-1, 3)])
    circle[:k, 2] *= -1.0
    shape_object = np.concatenate([packed.piece_object, packed.disc_object])
    piece = np.where(items < k, items, -1)
    return (
        circle[items].astype(np.float32),
        shape_object[items].astype(np.int32),
        piece.astype(np.int32),
    )


@dataclass(frozen=True)
class PackedObjects:
    """The host arrays of :class:`Objects` (float64 local coordinates until :func:`to_device`).

    Attributes:
        pieces: the obstacles' convex pieces; piece_object: (K,) int64 their objects.
        discs: (D, 3) float64 tree discs (cx, cz, r); disc_object: (D,) int64 their objects.
        kind: (N,) int8 :class:`ObjectKind` per object.
        grid: :func:`build_grid`'s tuple.
    """

    pieces: Pieces
    piece_object: np.ndarray
    discs: np.ndarray
    disc_object: np.ndarray
    kind: np.ndarray
    grid: tuple

    def to_device(self, device) -> Objects:
        """The kernels' :class:`Objects` struct on ``device`` (float32 local coordinates)."""
        offsets, items, x0, z0, cell, nx, nz = self.grid
        g = FeatureGrid()
        g.offsets = wp.array(offsets, dtype=wp.int32, device=device)
        g.items = wp.array(items, dtype=wp.int32, device=device)
        g.x0, g.z0, g.inv_cell, g.nx, g.nz = x0, z0, 1.0 / cell, nx, nz
        o = Objects()
        o.piece_start = wp.array(self.pieces.start.astype(np.int32), dtype=wp.int32, device=device)
        o.piece_xz = wp.array(self.pieces.xz.astype(np.float32), dtype=wp.vec2, device=device)
        o.discs = wp.array(self.discs.astype(np.float32), dtype=wp.vec3, device=device)
        shape_object = np.concatenate([self.piece_object, self.disc_object]).astype(np.int32)
        o.shape_object = wp.array(shape_object, dtype=wp.int32, device=device)
        o.object_kind = wp.array(self.kind.astype(np.int32), dtype=wp.int32, device=device)
        o.piece_count = len(self.piece_object)
        o.grid = g
        circles, objects, pieces = cell_items(self)
        rec = np.zeros(len(objects), dtype=CellItem.numpy_dtype())
        rec["x"], rec["z"], rec["r"], rec["object"] = (
            circles.T[0],
            circles.T[1],
            circles.T[2],
            objects,
        )
        o.cell_items = wp.array(rec, dtype=CellItem, device=device)
        o.item_piece = wp.array(pieces, dtype=wp.int32, device=device)
        return o


def pack_host(
    host: ObjectsHost, offset: tuple[float, float] = (0.0, 0.0), cell: float | None = None
) -> PackedObjects:
    """Decompose and grid ``host``'s objects, moved by ``-offset`` (world -> local) [m]."""
    if np.any(np.asarray(offset, np.float64) != 0.0):
        host = host.shifted(offset)
    obstacle_ids = np.flatnonzero(host.kind == ObjectKind.OBSTACLE)
    tree_ids = np.flatnonzero(host.kind == ObjectKind.TREE)
    pieces = decompose(host)
    piece_object = obstacle_ids[pieces.obstacle]
    discs = np.column_stack([host.tree_xz, 0.5 * host.stem_diameter]).reshape(-1, 3)
    shape_object = np.concatenate([piece_object, tree_ids]).astype(np.int64)
    grid = build_grid(shape_boxes(pieces, discs), shape_object, cell)
    return PackedObjects(pieces, piece_object, discs, tree_ids, host.kind, grid)


def pack(
    host: ObjectsHost,
    device,
    offset: tuple[float, float] = (0.0, 0.0),
    cell: float | None = None,
) -> Objects:
    """``host``'s objects as the kernels' :class:`Objects` on ``device`` (once per scene and
    device), moved by ``-offset`` [m] into the scene's local frame."""
    return pack_host(host, offset, cell).to_device(device)
