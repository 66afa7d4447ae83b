"""The culvert feature kind (涵洞, SPEC §13): a road embankment with a rectangular tunnel
through it; its record, file form, kernel packing and mesh share (:class:`CulvertKind`), its
kernel module ``kernels/culvert.py``.

The embankment is a ridge (SPEC §5, :class:`~warp_terrain.Ridge`): centre, yaw of
its long axis x' (the road), flat top ``top_length`` x ``top_width``, ``height``, side and end
runs. The tunnel runs along the cross axis z', ``tunnel_width`` wide (along x') and
``tunnel_height`` high, through the whole embankment; its floor is the base ground, which the
scene's ground mesh carries under the embankment (as under a ridge), so the culvert's own mesh
has no bottom. A vehicle above the roof meets a ridge; one below it meets the floor, the
tunnel's two side walls (obstacles, SPEC §12: :func:`culvert_walls`) and the roof
(headroom).

Everything here is float64 numpy; kernels read the mesh through ``kernels/levels.py``. For
the tables a culvert is a ridge for a vehicle above its roof (its ``FeatureParams`` carry the
embankment's ridge fields and ``roof_height``) and no feature for one below it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from ..checks import shown
from ..enums import FeatureKind
from .fields import check_finite, check_positive
from .footprint import FrustumKind, pack_frustum, rect_aabb, rect_corners

#: Plan thickness [m] of each tunnel-wall footprint of :func:`culvert_walls`: a thin strip on
#: the embankment's side of the wall plane (a vehicle crossing the plane overlaps it).
WALL_THICKNESS = 0.1

#: The mesh's quads (vertex indices of :func:`culvert_mesh`), each wound counter-clockwise
#: seen from outside the embankment's material; split a-b-c, a-c-d.
_QUADS = (
    (0, 3, 2, 1),  # top (up): the road
    (7, 11, 15, 3),  # side +z' (face 1), left of the mouth
    (15, 14, 2, 3),  # side +z', over the mouth
    (10, 6, 2, 14),  # side +z', right of the mouth
    (0, 12, 8, 4),  # side -z' (face 2), left of the mouth
    (0, 1, 13, 12),  # side -z', over the mouth
    (13, 1, 5, 9),  # side -z', right of the mouth
    (2, 6, 5, 1),  # end +x' (face 3)
    (0, 4, 7, 3),  # end -x' (face 4)
    (11, 8, 12, 15),  # tunnel wall x' = -tunnel_width/2 (normal +x', into the tunnel)
    (14, 13, 9, 10),  # tunnel wall x' = +tunnel_width/2 (normal -x')
    (12, 13, 14, 15),  # roof (normal down)
)

#: The two pieces of ground the embankment stands on (normal down, same vertex indices): with
#: them the mesh closes into a watertight solid. Not part of the mesh (the ground is there).
BASE_QUADS = ((4, 8, 11, 7), (9, 5, 6, 10))

#: The fields of :class:`Culvert` that are sizes [m], each > 0.
SIZE_FIELDS = (
    "top_length",
    "top_width",
    "height",
    "side_run",
    "end_run",
    "tunnel_width",
    "tunnel_height",
)


@dataclass(frozen=True)
class Culvert:
    """A road embankment (a SPEC §5 ridge) with a tunnel through it along its cross axis.

    Attributes:
        cx, cz: centre [m] in the (x, z) ground plane.
        yaw_deg: direction of the long axis x' (the road) [deg], from +X toward +Z.
        top_length: length of the flat top (the road) along x' [m], > 0.
        top_width: width of the flat top along z' [m], > 0.
        height: height of the road above the base ground [m], > 0.
        side_run: horizontal run of the side faces (±z') [m], > 0; the tunnel's mouths are
            in these faces.
        end_run: horizontal run of the end faces (±x') [m], > 0.
        tunnel_width: the tunnel's width along x' [m], > 0 and < ``top_length``.
        tunnel_height: the roof's height above the floor [m], > 0 and < ``height``.
        y_base: the floor's height [m]; ``None`` (default) means the base terrain's height at
            the centre (resolved when the scene is built, as a ridge's).
    """

    cx: float
    cz: float
    yaw_deg: float
    top_length: float
    top_width: float
    height: float
    side_run: float
    end_run: float
    tunnel_width: float
    tunnel_height: float
    y_base: float | None = None

    kind = "culvert"

    def __post_init__(self) -> None:
        for f in fields(self):
            check_finite(self, f.name, getattr(self, f.name))
        for name in SIZE_FIELDS:
            check_positive(self, name, getattr(self, name))
        if self.tunnel_width >= self.top_length:
            raise ValueError(
                f"Culvert.tunnel_width must be < top_length ({shown(self.top_length)} m), "
                f"got {shown(self.tunnel_width)}"
            )
        if self.tunnel_height >= self.height:
            raise ValueError(
                f"Culvert.tunnel_height must be < height ({shown(self.height)} m), "
                f"got {shown(self.tunnel_height)}"
            )

    def to_dict(self) -> dict:
        """The scene-file form: ``{"kind": "culvert", <field>: value, ...}`` (``y_base`` left
        out while it is ``None``)."""
        d = asdict(self)
        if d["y_base"] is None:
            del d["y_base"]
        return {"kind": self.kind, **d}

    @classmethod
    def from_dict(cls, d: dict) -> Culvert:
        """A culvert from its scene-file form (``kind`` may be left out; no other keys)."""
        d = dict(d)
        kind = d.pop("kind", cls.kind)
        if kind != cls.kind:
            raise ValueError(f"culvert: kind must be 'culvert', got {shown(kind)}")
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ValueError(f"unknown culvert field(s) {unknown}; allowed: {sorted(names)}")
        missing = [n for n in names if n not in d and n != "y_base"]
        if missing:
            raise ValueError(f"culvert: missing field(s) {missing}")
        return cls(**d)

    def ridge_fields(self) -> dict:
        """The embankment as a SPEC §5 ridge's fields (``Ridge(**c.ridge_fields())``: the
        tables for a vehicle above the roof)."""
        names = ("cx", "cz", "yaw_deg", "top_length", "top_width", "height", "side_run",
                 "end_run", "y_base")  # fmt: skip
        return {n: getattr(self, n) for n in names}

    def half_extents(self) -> tuple[float, float]:
        """Half size of the embankment's footprint along x' and z' [m]."""
        return self.top_length / 2 + self.end_run, self.top_width / 2 + self.side_run

    def footprint_aabb(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds of the embankment's footprint ``(xmin, zmin, xmax, zmax)`` [m]."""
        return rect_aabb(self.cx, self.cz, self.yaw_deg, *self.half_extents())

    def mouth_half_length(self) -> float:
        """Half the roof's length along z' [m]: where the side faces cross the roof's height."""
        return self.top_width / 2 + self.side_run * (1.0 - self.tunnel_height / self.height)


def roof_height(c: Culvert, y_base: float | None = None) -> float:
    """Height [m] of the tunnel roof's underside: ``y_base + tunnel_height`` (``y_base``
    ``None``: the culvert's own, and 0 while that is unresolved: the height above the floor)."""
    if y_base is None:
        y_base = 0.0 if c.y_base is None else c.y_base
    return y_base + c.tunnel_height


def _to_world(c: Culvert, xl: np.ndarray, zl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World (x, z) of local (x', z') (the inverse of SPEC §5's local frame)."""
    yaw = math.radians(c.yaw_deg)
    co, si = math.cos(yaw), math.sin(yaw)
    return c.cx + xl * co - zl * si, c.cz + xl * si + zl * co


def culvert_mesh(c: Culvert, y_base: float) -> tuple[np.ndarray, np.ndarray]:
    """The embankment's surface with the tunnel cut through it (SPEC §13).

    Returns ``(vertices (16, 3) float64, faces (24, 3) int64)``: the top (the road), the end
    faces, the side faces notched by the tunnel's mouths, the tunnel's two walls and its roof,
    each wound so that its normal points out of the material (the roof's down, the walls' into
    the tunnel). There is no bottom: the ground mesh is the tunnel's floor. Vertex layout, in
    local (x', y - y_base, z') with ``a = tunnel_width/2``, ``zr`` = :meth:`Culvert.mouth_half_length`:
    0-3 the top's corners, 4-7 the footprint's, both in the order (-,-), (+,-), (+,+), (-,+)
    of (x', z'); 8-11 the mouths' feet (±a, 0, ±(top_width/2 + side_run)); 12-15 the roof's
    corners (±a, tunnel_height, ±zr), same order. With :data:`BASE_QUADS` the surface closes
    into a watertight solid.
    """
    lt, wt = c.top_length / 2, c.top_width / 2
    lb, wb = lt + c.end_run, wt + c.side_run
    a, zr, th = c.tunnel_width / 2, c.mouth_half_length(), c.tunnel_height
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64)
    loc = np.concatenate([signs * [lt, wt], signs * [lb, wb], signs * [a, wb], signs * [a, zr]])
    ys = np.repeat([c.height, 0.0, 0.0, th], 4)
    v = np.empty((16, 3), np.float64)
    v[:, 0], v[:, 2] = _to_world(c, loc[:, 0], loc[:, 1])
    v[:, 1] = y_base + ys
    return v, quads_to_triangles(_QUADS)


def quads_to_triangles(quads) -> np.ndarray:
    """(2 Q, 3) int64 triangles of quads ``(a, b, c, d)``: a-b-c and a-c-d (same winding)."""
    q = np.asarray(quads, np.int64).reshape(-1, 4)
    return np.stack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1).reshape(-1, 3)


def culvert_walls(c: Culvert, thickness: float = WALL_THICKNESS) -> list[np.ndarray]:
    """The tunnel's two side walls as thin plan footprints (SPEC §12 obstacles).

    Returns two ``(4, 2)`` float64 arrays of world ``(x, z)`` vertices, counter-clockwise in
    (x', z'): strips ``thickness`` [m] wide just outside the tunnel (``a <= |x'| <= a +
    thickness``, ``a = tunnel_width/2``) and as long as the tunnel's floor (``|z'| <=
    top_width/2 + side_run``), each standing :func:`roof_height` high. ``thickness`` must be > 0 and fit in the embankment's material
    beside the tunnel (< ``(top_length - tunnel_width)/2 + end_run``).
    """
    a = c.tunnel_width / 2
    room = c.top_length / 2 + c.end_run - a
    if not (0.0 < thickness < room):
        raise ValueError(
            f"culvert_walls: thickness must be > 0 m and < {room:g} m (the embankment beside "
            f"the tunnel), got {shown(thickness)}"
        )
    wb = c.top_width / 2 + c.side_run
    out = []
    for x0, x1 in ((-a - thickness, -a), (a, a + thickness)):
        xl = np.array([x0, x1, x1, x0], np.float64)
        zl = np.array([-wb, -wb, wb, wb], np.float64)
        x, z = _to_world(c, xl, zl)
        out.append(np.stack([x, z], axis=1))
    return out


def tunnel_outline(c: Culvert) -> np.ndarray:
    """(4, 2) float64 world (x, z) corners of the tunnel's plan (``|x'| <= tunnel_width/2``,
    ``|z'| <= top_width/2 + side_run``: the floor under the embankment), counter-clockwise."""
    return rect_corners(c.cx, c.cz, c.yaw_deg, c.tunnel_width / 2, c.half_extents()[1])


class CulvertKind(FrustumKind):
    """The culvert kind's entry in :data:`warp_terrain.scene.kinds.FEATURE_KINDS`."""

    name = "culvert"
    record = Culvert
    code = FeatureKind.CULVERT
    #: Whether the kind stacks surfaces (SPEC §13 levels: ``Scene.has_levels``).
    levels = True
    #: The fields that are heights [m] (checked against the scene's extent).
    height_fields = ("height",)
    #: Vertices of its mesh share (:func:`culvert_mesh`), for the size checks.
    solid_vertices = 16

    @staticmethod
    def solid(f: Culvert) -> tuple[np.ndarray, np.ndarray] | None:
        """The culvert's share of the mesh: :func:`culvert_mesh` (``y_base`` resolved; open
        at the bottom, the ground mesh is the tunnel's floor)."""
        return culvert_mesh(f, f.y_base)

    @staticmethod
    def outlines(f: Culvert) -> list:
        """What a top view draws, ``(shape, dashed)``: the embankment's footprint, its top
        (the road) dashed, and the tunnel's outline dashed ((4, 2) polygons in (x, z) [m])."""
        foot = rect_corners(f.cx, f.cz, f.yaw_deg, *f.half_extents())
        top = rect_corners(f.cx, f.cz, f.yaw_deg, f.top_length / 2, f.top_width / 2)
        return [(foot, False), (top, True), (tunnel_outline(f), True)]

    @staticmethod
    def pack(k: int, f: Culvert, p) -> None:
        """Fill the kernels' ``FeatureParams`` ``p`` for feature ``k`` (local frame): the
        embankment's ridge fields and the roof's height."""
        if f.y_base is None:
            raise ValueError(
                f"features[{k}]: Culvert.y_base is None; build the scene with "
                "Scene.from_heightmap/Scene.load (which resolve it) or give it explicitly"
            )
        pack_frustum(p, f, f.y_base + f.height)
        p.roof_height = float(roof_height(f))
