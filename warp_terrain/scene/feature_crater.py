"""The crater feature kind (SPEC §6): its record, file form, kernel packing and mesh share.

A crater is carved into a height grid: its share of the mesh is the refined patches that
replace the coarse cells around it (:func:`crater_patches`, :func:`patch_grid`), made from the
grid surface (``surface_grid.py``) for both its mesh and its lookup tables; its kernel record
``FeatureParams`` with ``kind = FeatureKind.CRATER`` (:meth:`CraterKind.pack`), its kernel
module ``kernels/crater.py``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

from ..enums import FeatureKind
from .fields import check_finite, check_not_negative, check_positive
from .grid import grid_height

#: Default fine cells per crater radius in the refined patches (fine cell <= Rc / 16).
DEFAULT_CRATER_CELLS = 16


@dataclass(frozen=True)
class Crater:
    """A shell crater: a parabolic bowl of ``radius`` and ``depth`` with an optional rim (SPEC §6).

    Attributes:
        cx, cz: centre [m].
        radius: where the bowl meets the ground, Rc [m], > 0.
        depth: depth of the bowl below the ground at the centre, D [m], > 0.
        rim_height: height of the raised lip, hr [m], >= 0 (0: no rim).
        rim_width: radial width of the lip beyond ``radius``, wr [m], >= 0.
    """

    cx: float
    cz: float
    radius: float
    depth: float
    rim_height: float = 0.0
    rim_width: float = 0.0

    kind = "crater"

    def __post_init__(self) -> None:
        for f in fields(self):
            check_finite(self, f.name, getattr(self, f.name))
        check_positive(self, "radius", self.radius)
        check_positive(self, "depth", self.depth)
        for name in ("rim_height", "rim_width"):
            check_not_negative(self, name)
        if self.rim_height > 0 and self.rim_width <= 0:
            raise ValueError("Crater.rim_width must be > 0 m when rim_height > 0")

    def to_dict(self) -> dict:
        return {"kind": "crater", **asdict(self)}

    def footprint_aabb(self) -> tuple[float, float, float, float]:
        """Bounds of the governing disc ``d < radius`` as ``(xmin, zmin, xmax, zmax)`` [m]."""
        r = self.radius
        return self.cx - r, self.cz - r, self.cx + r, self.cz + r

    def offset(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Height offset [m] the crater adds to the base ground at each point (SPEC §6)."""
        d = np.hypot(np.asarray(x, np.float64) - self.cx, np.asarray(z, np.float64) - self.cz)
        out = np.zeros_like(d)
        bowl = d < self.radius
        out[bowl] = -self.depth * (1.0 - (d[bowl] / self.radius) ** 2)
        if self.rim_height > 0:
            rim = (d >= self.radius) & (d <= self.radius + self.rim_width)
            out[rim] = self.rim_height * np.sin(np.pi * (d[rim] - self.radius) / self.rim_width)
        return out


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


def crater_patches(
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


def subdivision(craters: Sequence[Crater], cell: float, crater_cells: int) -> int:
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


def patch_grid(
    heights: np.ndarray,
    cell: float,
    origin: tuple[float, float],
    rect: tuple[int, int, int, int, list[Crater]],
    all_craters: Sequence[Crater],
    crater_cells: int,
    reach: np.ndarray,
) -> np.ndarray:
    """(nz_f, nx_f, 3) float64 world vertices of the fine grid over one patch (its faces:
    ``grid_faces(nz_f, nx_f)``); boundary vertices on the coarse edges, linearly interpolated.
    ``reach``: ``crater_reach(all_craters)``, made once for many patches."""
    ix0, iz0, ix1, iz1, crs = rect
    nz_c, nx_c = heights.shape
    n = subdivision(crs, cell, crater_cells)  # fine cells per coarse cell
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
    return np.stack([X, Y, Z], axis=-1)


class CraterKind:
    """The crater kind's entry in :data:`warp_terrain.scene.kinds.FEATURE_KINDS`."""

    name = "crater"
    record = Crater
    code = FeatureKind.CRATER
    #: Whether the kind stacks surfaces (SPEC §13 levels: ``Scene.has_levels``).
    levels = False
    #: The fields that are heights [m] (checked against the scene's extent).
    height_fields = ("depth", "rim_height")
    #: Vertices of its closed solid: none (its share of the mesh is grid patches).
    solid_vertices = 0

    @staticmethod
    def to_local(f: Crater, origin: tuple[float, float, float]) -> Crater:
        """``f`` with its centre in the local frame of world ``origin``."""
        return dataclasses.replace(f, cx=f.cx - origin[0], cz=f.cz - origin[2])

    @staticmethod
    def resolve(f: Crater, ground: Callable) -> Crater:
        """A crater needs nothing of the base: ``f`` itself."""
        return f

    @staticmethod
    def check_heights(where: str, f: Crater, extent: float, ground: tuple[float, float]) -> None:
        """Nothing beyond :attr:`height_fields`."""

    @staticmethod
    def solid(f: Crater) -> tuple[np.ndarray, np.ndarray] | None:
        """No closed solid: a crater's share of the mesh is its grid patches."""
        return None

    @staticmethod
    def outlines(f: Crater) -> list:
        """What a top view draws, ``(shape, dashed)``: the bowl's circle, then the rim's
        dashed (shapes: circles ``(cx, cz, radius)`` [m])."""
        out = [((f.cx, f.cz, f.radius), False)]
        if f.rim_height > 0:
            out.append(((f.cx, f.cz, f.radius + f.rim_width), True))
        return out

    @staticmethod
    def pack(k: int, f: Crater, p) -> None:
        """Fill the kernels' ``FeatureParams`` ``p`` for feature ``k`` (local frame)."""
        p.radius, p.depth = float(f.radius), float(f.depth)
