"""Objects of SPEC §12: obstacles (polygon prisms) and trees (discs), one at a time or in columns.

:class:`Obstacle` and :class:`Tree` are the user's records (frozen, checked when made, the
scene file's ``[[object]]`` tables through :meth:`to_dict` / :func:`object_from_dict`).
:class:`ObjectsHost` holds many objects as float64 columns in scene order, checked in a few
vectorised passes (a million objects in about a second), and is what ``pack`` builds the
device tables from. Every rule of §12 is written once, in the ``*_problem`` functions below,
which both forms call.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import Any, ClassVar

import numpy as np

from ..checks import record_from_table, shown

#: Rings of one vertex count whose edge pairs are tested together (bounds the temporaries).
_PAIRS_PER_CHUNK = 1 << 21


class ObjectKind(IntEnum):
    """What an object is (SPEC §12)."""

    OBSTACLE = 0
    TREE = 1


def _number(owner: str, name: str, value: Any, *, optional: bool = False) -> float:
    """``value`` as a float, or a one-line TypeError naming ``owner.name``."""
    if value is None and optional:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{owner}.{name} must be a number, got {shown(value)}")
    return float(value)


def _vertices(owner: str, footprint: Any) -> np.ndarray:
    """A footprint as an (n, 2) float64 array of (x, z) [m], or a TypeError naming it."""
    try:
        xz = np.asarray(footprint, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(
            f"{owner}.footprint must be a sequence of (x, z) pairs, got {shown(footprint)}"
        ) from None
    if xz.ndim != 2 or xz.shape[1] != 2:
        raise TypeError(
            f"{owner}.footprint must be a sequence of (x, z) pairs, got shape {xz.shape}"
        )
    return xz


# --------------------------------------------------------------------------------------------
# The rules (vectorised; each returns the first offending object and what is wrong)
# --------------------------------------------------------------------------------------------

Problem = tuple[int, str]  # (index among the objects checked, what is wrong and what to do)


def _first(bad: np.ndarray, text) -> list[Problem]:
    """The first True of ``bad`` as a problem ``(index, text(index))``, or none."""
    if not bad.any():
        return []
    first = int(np.argmax(bad))
    return [(first, text(first))]


def normalised_rings(start: np.ndarray, xz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rings without repeated vertices: a vertex equal to the one after it in its ring
    (cyclically, so a closing vertex equal to the first) is dropped.

    Args:
        start: (P + 1,) int64 ring starts into ``xz``.
        xz: (V, 2) float64 vertices [m].

    Returns:
        ``(start, xz)`` of the kept vertices, same layout.
    """
    if len(xz) == 0:
        return start, xz
    counts = np.diff(start)
    ring = np.repeat(np.arange(len(counts)), counts)
    keep = np.any(xz != xz[_next_vertex(start)], axis=1)
    new_counts = np.bincount(ring[keep], minlength=len(counts))
    return np.concatenate([[0], np.cumsum(new_counts)]).astype(np.int64), xz[keep]


def _next_vertex(start: np.ndarray) -> np.ndarray:
    """(V,) index of every vertex's successor in its ring (the last vertex's is the first)."""
    counts = np.diff(start)
    nxt = np.arange(int(start[-1])) + 1
    nxt[start[1:][counts > 0] - 1] = start[:-1][counts > 0]
    return nxt


def signed_areas(start: np.ndarray, xz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shoelace area [m²] of every ring (> 0 counter-clockwise in (x, z)) and the largest
    |cross product| of its fan from the first vertex [m²] (0 only when all its vertices are
    collinear); two (P,) float64."""
    counts = np.diff(start)
    area, spread = np.zeros(len(counts)), np.zeros(len(counts))
    if len(xz) == 0:
        return area, spread
    ring = np.repeat(np.arange(len(counts)), counts)
    rel = xz - xz[start[:-1]][ring]  # relative to the ring's first vertex: exact for big x, z
    nxt = _next_vertex(start)
    cross = rel[:, 0] * rel[nxt, 1] - rel[nxt, 0] * rel[:, 1]
    np.add.at(area, ring, 0.5 * cross)
    np.maximum.at(spread, ring, np.abs(cross))
    return area, spread


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
        c[..., 0] - a[..., 0]
    )


def _on_segment(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return np.all((p >= lo) & (p <= hi), axis=-1)


def segments_meet(p1, p2, p3, p4) -> np.ndarray:
    """Do the closed segments p1p2 and p3p4 share a point? Arrays (..., 2) -> (...) bool."""
    d1, d2 = _orient(p3, p4, p1), _orient(p3, p4, p2)
    d3, d4 = _orient(p1, p2, p3), _orient(p1, p2, p4)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    touch = (
        ((d1 == 0) & _on_segment(p3, p4, p1))
        | ((d2 == 0) & _on_segment(p3, p4, p2))
        | ((d3 == 0) & _on_segment(p1, p2, p3))
        | ((d4 == 0) & _on_segment(p1, p2, p4))
    )
    return proper | touch


def _crossing_edges(rings: np.ndarray) -> np.ndarray:
    """(m, n, 2) rings -> (m,) the first pair ``i * n + j`` of edges that meet where they must
    not (non-adjacent edges sharing a point, or adjacent edges folding back), or -1."""
    m, n, _ = rings.shape
    a, b = rings, np.roll(rings, -1, axis=1)  # edge i: a[i] -> b[i]
    e = b - a
    nxt = np.roll(e, -1, axis=1)
    fold = (e[..., 0] * nxt[..., 1] - e[..., 1] * nxt[..., 0] == 0) & (np.sum(e * nxt, -1) < 0)
    i, j = np.triu_indices(n, 2)
    keep = ~((i == 0) & (j == n - 1))  # edges n-1 and 0 are adjacent
    i, j = i[keep], j[keep]
    out = np.where(fold.any(1), np.argmax(fold, 1) * n + (np.argmax(fold, 1) + 1) % n, -1)
    if len(i):
        meet = segments_meet(a[:, i], b[:, i], a[:, j], b[:, j])
        first = np.argmax(meet, axis=1)
        cross = np.where(meet.any(1), i[first] * n + j[first], -1)
        out = np.where(out >= 0, out, cross)
    return out


def self_intersections(start: np.ndarray, xz: np.ndarray) -> np.ndarray:
    """For every ring of >= 3 vertices, the first pair of its edges that meet where a simple
    polygon's do not, as ``i * n + j`` (edge k runs from vertex k to k + 1), or -1; (P,) int64.
    Rings of one vertex count are tested together, so the cost is O(sum of n²) in numpy."""
    counts = np.diff(start)
    out = np.full(len(counts), -1, np.int64)
    for n in np.unique(counts[counts >= 3]):
        which = np.flatnonzero(counts == n)
        idx = start[:-1][which][:, None] + np.arange(n)
        rings = xz[idx] - xz[idx[:, :1]]  # relative to the first vertex
        step = max(1, _PAIRS_PER_CHUNK // max(1, n * n // 2))
        for k in range(0, len(which), step):
            out[which[k : k + step]] = _crossing_edges(rings[k : k + step])
    return out


def obstacle_problems(
    start: np.ndarray, xz: np.ndarray, height: np.ndarray, y_base: np.ndarray
) -> list[Problem]:
    """The §12 obstacle rules over P obstacles; problems found (one a rule, its first object).

    Args:
        start: (P + 1,) ring starts; xz: (V, 2) float64 vertices [m] (as given, not
            normalised); height: (P,) [m]; y_base: (P,) [m], NaN for "none".
    """
    counts = np.diff(start)
    ring = np.repeat(np.arange(len(counts)), counts)
    bad_vertex = ~np.isfinite(xz).all(axis=1)
    problems = _first(
        np.bincount(ring[bad_vertex], minlength=len(counts)) > 0,
        lambda i: "footprint has a NaN or infinite coordinate; give finite (x, z) in metres",
    )
    problems += _first(
        ~(np.isfinite(height) & (height > 0)),
        lambda i: f"height must be a finite number > 0 m, got {shown(height[i])}",
    )
    problems += _first(
        np.isinf(y_base), lambda i: f"y_base must be finite or None, got {shown(y_base[i])}"
    )
    clean = np.where(bad_vertex[:, None], 0.0, xz)
    start, clean = normalised_rings(start, clean)
    counts = np.diff(start)
    problems += _first(
        counts < 3,
        lambda i: f"footprint has {counts[i]} distinct vertices; give at least 3",
    )
    _, spread = signed_areas(start, clean)
    lo = np.full((len(counts), 2), np.inf)
    hi = np.full((len(counts), 2), -np.inf)
    ring = np.repeat(np.arange(len(counts)), counts)
    np.minimum.at(lo, ring, clean)
    np.maximum.at(hi, ring, clean)
    scale = np.where(counts > 0, np.sum((hi - lo) ** 2, axis=1), 0.0)
    problems += _first(
        (counts >= 3) & (spread <= 1e-12 * scale),
        lambda i: "footprint has zero area (its vertices are collinear); give a polygon",
    )
    pair = self_intersections(start, clean)
    problems += _first(
        pair >= 0,
        lambda i: (
            f"footprint is self-intersecting (edges {pair[i] // counts[i]} and "
            f"{pair[i] % counts[i]} meet); give a simple polygon (shapely.make_valid splits one)"
        ),
    )
    return problems


def tree_problems(xz: np.ndarray, stem_diameter: np.ndarray, height: np.ndarray) -> list[Problem]:
    """The §12 tree rules over T trees: (T, 2) centres [m], (T,) stem diameters [m], (T,)
    heights [m] (NaN for "none")."""
    problems = _first(
        ~np.isfinite(xz).all(axis=1),
        lambda i: f"centre must be finite, got {shown(tuple(xz[i].tolist()))}",
    )
    problems += _first(
        ~(np.isfinite(stem_diameter) & (stem_diameter > 0)),
        lambda i: f"stem_diameter must be a finite number > 0 m, got {shown(stem_diameter[i])}",
    )
    problems += _first(
        ~(np.isnan(height) | (np.isfinite(height) & (height > 0))),
        lambda i: f"height must be a finite number > 0 m or None, got {shown(height[i])}",
    )
    return problems


def _raise_first(problems: list[Problem], label) -> None:
    """Raise the problem of the lowest index as a ValueError ``"{label(index)}: {text}"``."""
    if problems:
        index, text = min(problems, key=lambda p: p[0])
        raise ValueError(f"{label(index)}: {text}")


# --------------------------------------------------------------------------------------------
# Records
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Obstacle:
    """A building, wall, bunker or rock: a vertical prism on a simple polygon (SPEC §12).

    Attributes:
        footprint: the polygon's vertices ``((x, z), ...)`` [m], >= 3 distinct, either winding,
            not self-intersecting, area > 0. A vertex equal to the one before it (a closing
            vertex repeating the first, as GIS rings have) is dropped.
        height: height above the base [m], > 0.
        y_base: base height [m]; ``None``: the terrain under it.
    """

    footprint: tuple[tuple[float, float], ...]
    height: float
    y_base: float | None = None

    kind: ClassVar[str] = "obstacle"

    def __post_init__(self) -> None:
        xz = _vertices("Obstacle", self.footprint)
        h = _number("Obstacle", "height", self.height)
        y = _number("Obstacle", "y_base", self.y_base, optional=True)
        if self.y_base is not None and not math.isfinite(y):
            raise ValueError(f"Obstacle.y_base must be finite or None, got {shown(self.y_base)}")
        start = np.array([0, len(xz)], np.int64)
        _raise_first(
            obstacle_problems(start, xz, np.array([h]), np.array([y])), lambda i: "Obstacle"
        )
        _, kept = normalised_rings(start, xz)
        object.__setattr__(self, "footprint", tuple(map(tuple, kept.tolist())))
        object.__setattr__(self, "height", h)
        object.__setattr__(self, "y_base", None if self.y_base is None else y)

    def to_dict(self) -> dict:
        """The scene file's ``[[object]]`` table (``y_base`` only when set)."""
        d: dict[str, Any] = {
            "kind": self.kind,
            "footprint": [list(v) for v in self.footprint],
            "height": self.height,
        }
        if self.y_base is not None:
            d["y_base"] = self.y_base
        return d

    def shifted(self, dx: float, dz: float) -> Obstacle:
        """This obstacle moved by ``(-dx, -dz)`` [m]: world -> local for a local origin at
        ``(dx, dz)`` (the base height is the caller's to shift)."""
        return Obstacle([(x - dx, z - dz) for x, z in self.footprint], self.height, self.y_base)


@dataclass(frozen=True)
class Tree:
    """A tree: a disc of diameter ``stem_diameter`` at ``(cx, cz)`` (SPEC §12). A vehicle with
    ``override_diameter`` >= ``stem_diameter`` pushes it over.

    Attributes:
        cx, cz: centre [m].
        stem_diameter: stem (disc) diameter [m], > 0.
        height: tree height [m], > 0, or ``None`` (unknown; drawing only).
    """

    cx: float
    cz: float
    stem_diameter: float
    height: float | None = None

    kind: ClassVar[str] = "tree"

    def __post_init__(self) -> None:
        values = {
            f.name: _number("Tree", f.name, getattr(self, f.name), optional=f.name == "height")
            for f in fields(self)
        }
        if self.height is not None and math.isnan(values["height"]):
            raise ValueError("Tree.height must be a finite number > 0 m or None, got nan")
        _raise_first(
            tree_problems(
                np.array([[values["cx"], values["cz"]]]),
                np.array([values["stem_diameter"]]),
                np.array([values["height"]]),
            ),
            lambda i: "Tree",
        )
        for name, v in values.items():
            object.__setattr__(self, name, None if getattr(self, name) is None else v)

    def to_dict(self) -> dict:
        """The scene file's ``[[object]]`` table (``height`` only when set)."""
        d: dict[str, Any] = {"kind": self.kind, "cx": self.cx, "cz": self.cz}
        d["stem_diameter"] = self.stem_diameter
        if self.height is not None:
            d["height"] = self.height
        return d

    def shifted(self, dx: float, dz: float) -> Tree:
        """This tree moved by ``(-dx, -dz)`` [m] (world -> local, as :meth:`Obstacle.shifted`)."""
        return Tree(self.cx - dx, self.cz - dz, self.stem_diameter, self.height)


Object = Obstacle | Tree
KINDS: dict[str, type] = {"obstacle": Obstacle, "tree": Tree}


def object_from_dict(d: Mapping[str, Any]) -> Object:
    """An object from a scene file's ``[[object]]`` table (``kind = "obstacle"`` or ``"tree"``)."""
    d = dict(d)
    kind = d.pop("kind", None)
    cls = KINDS.get(kind)
    if cls is None:
        raise ValueError(f"object kind must be 'obstacle' or 'tree', got {shown(kind)}")
    return record_from_table(cls, kind, d)


def objects_from_dicts(rows: Iterable[Mapping[str, Any]], where: str = "object") -> list[Object]:
    """Objects from ``[[object]]`` tables; an error names the table by ``where[index]``."""
    out = []
    for i, row in enumerate(rows):
        try:
            out.append(object_from_dict(row))
        except (TypeError, ValueError) as e:
            raise type(e)(f"{where}[{i}]: {e}") from None
    return out


def shifted(objects: Iterable[Object], offset: tuple[float, float]) -> list[Object]:
    """Objects moved by ``-offset`` = ``(-dx, -dz)`` [m]: world -> local coordinates."""
    dx, dz = offset
    return [o.shifted(dx, dz) for o in objects]


# --------------------------------------------------------------------------------------------
# Columns
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObjectsHost:
    """N objects in scene order as float64 columns (P obstacles, T trees, N = P + T).

    Attributes:
        kind: (N,) int8 :class:`ObjectKind` of each object, in scene order.
        ring_start: (P + 1,) int64 starts of the obstacles' rings in ``ring_xz``.
        ring_xz: (V, 2) float64 polygon vertices (x, z) [m], no repeated vertex.
        height: (P,) float64 obstacle heights [m]; y_base: (P,) float64 [m], NaN: none.
        tree_xz: (T, 2) float64 tree centres [m].
        stem_diameter: (T,) float64 [m]; tree_height: (T,) float64 [m], NaN: none.

    The k-th obstacle (tree) is the k-th object of kind OBSTACLE (TREE) in ``kind``.
    """

    kind: np.ndarray
    ring_start: np.ndarray
    ring_xz: np.ndarray
    height: np.ndarray
    y_base: np.ndarray
    tree_xz: np.ndarray
    stem_diameter: np.ndarray
    tree_height: np.ndarray

    @classmethod
    def from_objects(cls, objects: Sequence[Object]) -> ObjectsHost:
        """Columns of checked records (a list of :class:`Obstacle` / :class:`Tree`)."""
        for i, o in enumerate(objects):
            if not isinstance(o, (Obstacle, Tree)):
                raise TypeError(f"objects[{i}] must be an Obstacle or a Tree, got {shown(o)}")
        obstacles = [o for o in objects if isinstance(o, Obstacle)]
        trees = [o for o in objects if isinstance(o, Tree)]
        counts = [len(o.footprint) for o in obstacles]
        ring_xz = np.array([v for o in obstacles for v in o.footprint], np.float64)
        return cls(
            kind=np.array([isinstance(o, Tree) for o in objects], np.int8),
            ring_start=np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int64),
            ring_xz=ring_xz.reshape(-1, 2),
            height=np.array([o.height for o in obstacles], np.float64),
            y_base=np.array([np.nan if o.y_base is None else o.y_base for o in obstacles]),
            tree_xz=np.array([(t.cx, t.cz) for t in trees], np.float64).reshape(-1, 2),
            stem_diameter=np.array([t.stem_diameter for t in trees], np.float64),
            tree_height=np.array([np.nan if t.height is None else t.height for t in trees]),
        )

    @classmethod
    def from_arrays(
        cls,
        ring_start: Any = (0,),
        ring_xz: Any = (),
        height: Any = (),
        tree_xz: Any = (),
        stem_diameter: Any = (),
        *,
        y_base: Any = None,
        tree_height: Any = None,
        kind: Any = None,
        name: Callable[[int], str] | None = None,
    ) -> ObjectsHost:
        """Columns from arrays, checked in vectorised passes; an error names the first bad
        object (lowest scene index ``i``) as ``name(i)``, default ``objects[i]``, and its kind.
        ``kind`` defaults to the obstacles first, then the trees; ``y_base`` / ``tree_height``
        to none (NaN)."""
        start = np.asarray(ring_start, np.int64)
        xz = np.asarray(ring_xz, np.float64).reshape(-1, 2)
        h = np.asarray(height, np.float64).reshape(-1)
        p = len(start) - 1
        if len(h) != p or start[0] != 0 or start[-1] != len(xz) or np.any(np.diff(start) < 0):
            raise ValueError(
                f"ring_start must be {p + 1} non-decreasing offsets from 0 to {len(xz)} "
                f"(one ring per height), got {len(start)} ending at {int(start[-1])}"
            )
        yb = np.full(p, np.nan) if y_base is None else np.asarray(y_base, np.float64)
        txz = np.asarray(tree_xz, np.float64).reshape(-1, 2)
        stem = np.asarray(stem_diameter, np.float64).reshape(-1)
        th = np.full(len(txz), np.nan) if tree_height is None else np.asarray(tree_height, float)
        if len(stem) != len(txz) or len(th) != len(txz) or len(yb) != p:
            raise ValueError(
                f"{len(txz)} tree centres need as many stem_diameter and tree_height values "
                f"(got {len(stem)}, {len(th)}); {p} obstacles as many y_base (got {len(yb)})"
            )
        if kind is None:
            kind = np.concatenate([np.zeros(p, np.int8), np.ones(len(txz), np.int8)])
        kind = np.asarray(kind, np.int8)
        if np.count_nonzero(kind == ObjectKind.OBSTACLE) != p or len(kind) != p + len(txz):
            raise ValueError(f"kind must hold {p} obstacles (0) and {len(txz)} trees (1)")
        obstacle_ids, tree_ids = np.flatnonzero(kind == 0), np.flatnonzero(kind == 1)
        name = name or (lambda i: f"objects[{i}]")
        problems = [(int(obstacle_ids[i]), t) for i, t in obstacle_problems(start, xz, h, yb)]
        problems += [(int(tree_ids[i]), t) for i, t in tree_problems(txz, stem, th)]
        _raise_first(problems, lambda i: f"{name(i)} ({ObjectKind(kind[i]).name.lower()})")
        start, xz = normalised_rings(start, xz)
        return cls(kind, start, xz, h, yb, txz, stem, th)

    def __len__(self) -> int:
        return len(self.kind)

    def __iter__(self) -> Iterator[Object]:
        return iter(self.objects())

    def shifted(self, offset: tuple[float, float]) -> ObjectsHost:
        """These objects moved by ``-offset`` = ``(-dx, -dz)`` [m]: world -> local."""
        d = np.asarray(offset, np.float64)
        return ObjectsHost(
            self.kind,
            self.ring_start,
            self.ring_xz - d,
            self.height,
            self.y_base,
            self.tree_xz - d,
            self.stem_diameter,
            self.tree_height,
        )

    def objects(self) -> list[Object]:
        """The records again, in scene order."""
        obstacles = iter(
            Obstacle(
                self.ring_xz[a:b].tolist(),
                float(h),
                None if math.isnan(y) else float(y),
            )
            for a, b, h, y in zip(
                self.ring_start[:-1], self.ring_start[1:], self.height, self.y_base, strict=True
            )
        )
        trees = iter(
            Tree(float(x), float(z), float(s), None if math.isnan(h) else float(h))
            for (x, z), s, h in zip(self.tree_xz, self.stem_diameter, self.tree_height, strict=True)
        )
        return [next(trees) if k == ObjectKind.TREE else next(obstacles) for k in self.kind]
