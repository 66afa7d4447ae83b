"""The ridge feature kind (SPEC §5): its record, file form, kernel packing and mesh share.

A ridge is an earth frustum laid on the ground: its share of the mesh is a closed frustum
(:func:`frustum_mesh`), its kernel record ``kernels.features.FeatureParams`` with
``kind = FeatureKind.RIDGE`` (:meth:`RidgeKind.pack`), its kernel module ``kernels/ridge.py``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from ..enums import FeatureKind
from .fields import check_finite, check_not_negative, check_positive
from .footprint import FrustumKind, pack_frustum, rect_aabb, rect_corners


@dataclass(frozen=True)
class Ridge:
    """An earth ridge: a frustum whose flat top is ``top_length`` x ``top_width`` (SPEC §5).

    Attributes:
        cx, cz: centre [m] in the (x, z) ground plane.
        yaw_deg: direction of the long axis x' [deg], measured from +X toward +Z.
        top_length: length of the flat top along x' [m], >= 0.
        top_width: width of the flat top along z' [m], >= 0.
        height: height of the top above ``y_base`` [m], > 0.
        side_run: horizontal run of the long side faces 1, 2 [m], > 0.
        end_run: horizontal run of the end faces 3, 4 [m], > 0.
        y_base: base height [m]; ``None`` means the base terrain's height at the centre.
    """

    cx: float
    cz: float
    yaw_deg: float
    top_length: float
    top_width: float
    height: float
    side_run: float
    end_run: float
    y_base: float | None = None

    kind = "ridge"

    def __post_init__(self) -> None:
        for f in fields(self):
            check_finite(self, f.name, getattr(self, f.name))
        for name in ("height", "side_run", "end_run"):
            check_positive(self, name, getattr(self, name))
        for name in ("top_length", "top_width"):
            check_not_negative(self, name)

    def to_dict(self) -> dict:
        return {"kind": "ridge", **asdict(self)}

    def half_extents(self) -> tuple[float, float]:
        """Half size of the footprint along x' and z' [m]."""
        return self.top_length / 2 + self.end_run, self.top_width / 2 + self.side_run

    def footprint_aabb(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds of the footprint ``(xmin, zmin, xmax, zmax)`` [m]."""
        return rect_aabb(self.cx, self.cz, self.yaw_deg, *self.half_extents())

    def local_uv(self, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, ...]:
        """Local coordinates and normalised face distances (SPEC §5).

        Returns ``(xl, zl, u, v)``, each shaped like ``x``: ``u = (|x'|-Lt/2)/Re``,
        ``v = (|z'|-Wt/2)/Rs``.
        """
        yaw = math.radians(self.yaw_deg)
        dx, dz = np.asarray(x, np.float64) - self.cx, np.asarray(z, np.float64) - self.cz
        xl = dx * math.cos(yaw) + dz * math.sin(yaw)
        zl = -dx * math.sin(yaw) + dz * math.cos(yaw)
        u = (np.abs(xl) - self.top_length / 2) / self.end_run
        v = (np.abs(zl) - self.top_width / 2) / self.side_run
        return xl, zl, u, v

    def region(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """SPEC §5 region code per point: -1 outside, 0 top, 1..4 faces. int32."""
        xl, zl, u, v = self.local_uv(x, z)
        r = np.full(np.shape(u), -1, np.int32)
        inside = (u <= 1) & (v <= 1)
        side = inside & (v >= u) & (v > 0)
        end = inside & (u > v) & (u > 0)
        r[side & (zl > 0)] = 1
        r[side & (zl < 0)] = 2
        r[end & (xl > 0)] = 3
        r[end & (xl < 0)] = 4
        r[inside & (u <= 0) & (v <= 0)] = 0
        return r

    def surface(self, x: np.ndarray, z: np.ndarray, y_base: float) -> np.ndarray:
        """Frustum height [m] per point, NaN outside the footprint (SPEC §5)."""
        _, _, u, v = self.local_uv(x, z)
        y = y_base + self.height * (1.0 - np.maximum(np.maximum(u, v), 0.0))
        return np.where((u <= 1) & (v <= 1), y, np.nan)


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


def ridge_outlines(ridge: Ridge) -> tuple[np.ndarray, np.ndarray]:
    """``(footprint (4, 2), top (4, 2))`` corners in (x, z) [m], counter-clockwise."""
    foot = rect_corners(ridge.cx, ridge.cz, ridge.yaw_deg, *ridge.half_extents())
    top = rect_corners(ridge.cx, ridge.cz, ridge.yaw_deg, ridge.top_length / 2, ridge.top_width / 2)
    return foot, top


class RidgeKind(FrustumKind):
    """The ridge kind's entry in :data:`warp_terrain.scene.kinds.FEATURE_KINDS`."""

    name = "ridge"
    record = Ridge
    code = FeatureKind.RIDGE
    #: Whether the kind stacks surfaces (SPEC §13 levels: ``Scene.has_levels``).
    levels = False
    #: The fields that are heights [m] (checked against the scene's extent).
    height_fields = ("height",)
    #: Vertices of its closed solid (:meth:`solid`), for the size checks.
    solid_vertices = 8

    @staticmethod
    def solid(f: Ridge) -> tuple[np.ndarray, np.ndarray] | None:
        """The ridge's share of the mesh: its closed frustum (``y_base`` resolved)."""
        return frustum_mesh(f, f.y_base)

    @staticmethod
    def outlines(f: Ridge) -> list:
        """What a top view draws, ``(shape, dashed)``: the footprint, then the top dashed
        (shapes: (4, 2) polygons in (x, z) [m])."""
        foot, top = ridge_outlines(f)
        return [(foot, False), (top, True)]

    @staticmethod
    def pack(k: int, f: Ridge, p) -> None:
        """Fill the kernels' ``FeatureParams`` ``p`` for feature ``k`` (local frame)."""
        if f.y_base is None:
            raise ValueError(
                f"features[{k}]: Ridge.y_base is None; build the scene with "
                "Scene.from_heightmap/Scene.load (which resolve it) or give it explicitly"
            )
        pack_frustum(p, f, f.y_base + f.height)
