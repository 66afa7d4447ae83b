"""The scene model: a terrain surface (a triangle mesh, Y up, and for height-grid scenes the
grid it was made from) plus the parametric features the tables read, in one world frame.

This module holds the state, the frame and the checks every scene obeys; it imports neither
the builders (``scene_build.py``) nor the files (``scene_file.py``): the public
:class:`warp_terrain.Scene` (``scene.py``) is a subclass above both whose ``load``,
``from_heightmap``, ``save_toml``, ... are their entry points.

World and local coordinates: every scene has a float64 world origin ``local_origin``; the mesh
is stored in float32 *local* coordinates (``vertex = world - local_origin``), which is what the
kernels and device arrays see. Everything public takes and returns world coordinates,
converted in float64 by :meth:`SceneModel.to_local` / :meth:`SceneModel.to_world` (and the
height pair), so a DEM in UTM coordinates (x ~ 5e5 m, z ~ -4e6 m) keeps millimetres.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import warnings
from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np

from . import terrain
from .checks import shown
from .features import Crater, Feature, Ridge
from .gis import crs_label

#: Largest float32 rounding error [m] of a local vertex coordinate before a Scene warns.
FLOAT32_TOLERANCE = 1e-3
#: ``local_origin="auto"`` rounds the centre of the mesh's bounding box to this step [m].
AUTO_ORIGIN_STEP = 1000.0

#: Largest world coordinate or height [m] a scene takes (float64: exact to ~1e-8 m there; every
#: projected CRS fits, UTM northings reach 1e7 m): beyond it, a file's units or nodata value
#: are wrong (a 1e300 m height grid made ``y = inf`` with status OK, issue #23).
MAX_WORLD_COORDINATE = 1e8
#: Largest local (``world - local_origin``) coordinate or height [m] a scene takes: the kernels'
#: float32 hold it to 1 m and square it without overflow (the precision warning, above
#: ``FLOAT32_TOLERANCE``, comes far earlier).
MAX_LOCAL_COORDINATE = 1e7

#: A local origin: ``"auto"`` or world ``(x0, y0, z0)`` [m].
OriginSpec = str | Sequence[float]


class CoordinatePrecisionWarning(UserWarning):
    """A scene's local coordinates are too large for float32 to hold to ``FLOAT32_TOLERANCE``."""


class SceneModel:
    """A terrain mesh and its special-terrain features.

    World attributes (what users read and pass; float64 where it matters):
        local_origin: ``(x0, y0, z0)`` world position [m] of the local frame's origin.
        bounds: ``((xmin, zmin), (xmax, zmax))`` of the mesh's ground footprint [m], world.
        features: list of ``Ridge`` / ``Crater`` in governing order (SPEC §7), world.
        heightfield: ``(heights (nz, nx) float64, cell [m], (origin_x, origin_z) [m])`` of the
            base ground before any feature, for heightfield scenes (NaN = nodata); else ``None``.
        crs: a DEM scene's coordinate reference system (``"EPSG:32633"``, or WKT when it has
            no EPSG code), or ``None``. World ``x`` is the easting, ``z`` the *negated*
            northing (right-handed, Y up; SPEC §1), ``y`` the raster's height.
        transform: a DEM scene's affine pixel -> map transform ``(a, 0, c, 0, e, f)`` of its
            height grid (north-up, ``a > 0 > e``, in the CRS's units; after any resampling:
            ``heightfield``'s sample (r, q) sits at the centre of pixel (r, q)), or ``None``.
        crs_unit_m: metres per unit of the CRS (1.0; 0.3048006096... for US survey feet):
            world x = easting x crs_unit_m, z = -northing x crs_unit_m.
        name: a label (the bundled scene's name or the file stem), for pictures and tables.
        terrain: the ``[terrain]`` table the scene was loaded from (paths absolute), or ``None``.
        crater_cells: fine cells per crater radius used by the crater refinement.

    Local attributes (what kernels see; see :meth:`to_local`):
        vertices: (N, 3) float32 vertex positions [m], ``world - local_origin``, Y up.
        faces: (M, 3) int32 triangle vertex indices.
        top: origin height of every vertical ray [m], local: highest vertex + 1 m (SPEC §2).
        local_bounds, local_features: ``bounds`` and ``features`` in local coordinates.

    Args:
        vertices: (N, 3) float, world positions [m], Y up.
        faces: (M, 3) int.
        features: ``Ridge`` / ``Crater`` in governing order, world coordinates.
        local_origin: ``"auto"`` (default): per axis 0 where float32 holds the world
            coordinates to ``FLOAT32_TOLERANCE``, else the centre of the mesh's bounding box
            rounded to ``AUTO_ORIGIN_STEP``; or a world point ``(x0, y0, z0)``. A
            :class:`CoordinatePrecisionWarning` says when the local coordinates still lose
            more than ``FLOAT32_TOLERANCE`` (an origin far from the terrain, or a terrain more
            than ~32 km across).
    """

    def __init__(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        features: Sequence[Feature] = (),
        name: str = "scene",
        *,
        local_origin: OriginSpec = "auto",
    ) -> None:
        world = _as_vertices(vertices)
        faces = _as_faces(faces, len(world))
        _check_not_degenerate(world, faces)
        self._faces = faces
        self._vertices = self._setup(world, features, name, local_origin)

    def _setup(self, world: np.ndarray, features, name: str, local_origin: OriginSpec):
        """Everything but the mesh arrays, from the world points whose min and max are those
        of the mesh's vertices (the vertices themselves, or a mesh-less scene's extent);
        returns those points in float32 local coordinates."""
        self.features: list[Feature] = as_features(features)
        self.name = name
        check_coordinates(name, world)
        self.local_origin = resolve_origin(local_origin, world)
        check_coordinates(name, world, self.local_origin)
        local = local32(world, self.local_origin)
        _check_precision(name, world, local, self.local_origin)
        xz = world[:, [0, 2]]
        lo, hi = xz.min(axis=0), xz.max(axis=0)
        self.bounds = ((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])))
        #: (lowest, highest) vertex height [m], local.
        self.y_range = (float(local[:, 1].min()), float(local[:, 1].max()))
        self.top = self.y_range[1] + 1.0
        # Per-device GPU/CPU objects (wp.Mesh, feature tables); filled lazily by
        # warp_terrain.device_scene and never pickled.
        self._device_cache: dict[Any, Any] = {}
        self.heightfield: tuple[np.ndarray, float, tuple[float, float]] | None = None
        self.terrain: dict | None = None
        self.crater_cells: int = terrain.DEFAULT_CRATER_CELLS
        self.crs: str | None = None
        self.transform: tuple[float, float, float, float, float, float] | None = None
        self.crs_unit_m: float = 1.0
        #: How rays are answered (:data:`RAY_BACKENDS`): "auto" = the
        #: heightfield lookup where the scene has a height grid, else the mesh's BVH.
        self.ray_backend: str = "auto"
        return local

    def with_ray_backend(self, backend: str) -> SceneModel:
        """This scene answering rays by ``backend`` ("auto", "heightfield" or "mesh"): a
        copy sharing the arrays, with device objects of its own."""
        other = copy.copy(self)
        other._device_cache = {}
        other.ray_backend = backend
        uses_heightfield(other)  # the one check of the backend: say now what is wrong
        return other

    @property
    def rays(self) -> str:
        """How this scene answers vertical rays (for ``print(scene)`` and the CLI)."""
        return describe(self)

    # -- world <-> local: the one place coordinates change frame -------------------------------

    def to_local(self, x: Any, z: Any) -> tuple[np.ndarray, np.ndarray]:
        """World ``(x, z)`` [m] (any float dtype, same shapes) -> local float32 arrays, the
        subtraction done in float64."""
        x0, _, z0 = self.local_origin
        return _shifted(x, -x0, np.float32), _shifted(z, -z0, np.float32)

    def to_world(self, x: Any, z: Any) -> tuple[np.ndarray, np.ndarray]:
        """Local ``(x, z)`` [m] -> world float64 arrays."""
        x0, _, z0 = self.local_origin
        return _shifted(x, x0, np.float64), _shifted(z, z0, np.float64)

    def height_to_local(self, y: Any) -> np.ndarray:
        """World heights [m] -> local float32 (``y - y0`` in float64); NaN stays NaN."""
        return _shifted(y, -self.local_origin[1], np.float32)

    def height_to_world(self, y: Any) -> np.ndarray:
        """Local heights [m] -> world float32 (``y + y0`` in float64; a height float32 holds
        to 1 mm up to 16 km); NaN stays NaN."""
        return _shifted(y, self.local_origin[1], np.float32)

    @property
    def local_bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``bounds`` in local coordinates (for Morton order and tiles of local arrays)."""
        x0, _, z0 = self.local_origin
        (a, b), (c, d) = self.bounds
        return (a - x0, b - z0), (c - x0, d - z0)

    @property
    def local_features(self) -> list[Feature]:
        """``features`` with ``cx``, ``cz`` and a ridge's ``y_base`` in local coordinates (what
        the device feature tables hold)."""
        x0, y0, z0 = self.local_origin
        if x0 == 0 and y0 == 0 and z0 == 0:
            return list(self.features)
        out = []
        for f in self.features:
            kw: dict[str, float] = {"cx": f.cx - x0, "cz": f.cz - z0}
            if isinstance(f, Ridge) and f.y_base is not None:
                kw["y_base"] = f.y_base - y0
            out.append(dataclasses.replace(f, **kw))
        return out

    @property
    def has_mesh(self) -> bool:
        """Does this scene hold its triangle mesh? A heightfield scene too large for one
        (:data:`~warp_terrain.terrain.MAX_VERTICES`) answers rays from its grid alone."""
        return self._vertices is not None

    @property
    def vertices(self) -> np.ndarray:
        """(N, 3) float32 vertex positions [m], ``world - local_origin`` (see :attr:`has_mesh`)."""
        if self._vertices is None:
            raise ValueError(self._no_mesh())
        return self._vertices

    @property
    def faces(self) -> np.ndarray:
        """(M, 3) int32 triangle vertex indices (see :attr:`has_mesh`)."""
        if self._faces is None:
            raise ValueError(self._no_mesh())
        return self._faces

    @property
    def size_text(self) -> str:
        """``"2,229,964 triangles"``, or for a scene without a mesh its grid's size."""
        if self.has_mesh:
            return f"{len(self._faces):,} triangles"
        h, _, _ = self.heightfield
        return f"a {h.shape[1]:,} x {h.shape[0]:,} grid (no mesh)"

    def _no_mesh(self) -> str:
        h, _, _ = self.heightfield
        return (
            f"scene {self.name!r} has no triangle mesh: its {h.shape[1]} x {h.shape[0]} grid "
            f"makes more than warp_terrain.terrain.MAX_VERTICES = {terrain.MAX_VERTICES:,} "
            "vertices, so it answers rays from the grid alone (the heightfield lookup, which "
            "gives the same heights); raise that limit (about 100 bytes a vertex) to build it"
        )

    def world_vertices(self) -> np.ndarray:
        """(N, 3) float64 vertex positions in world coordinates [m]."""
        return self.vertices.astype(np.float64) + np.asarray(self.local_origin)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_device_cache"] = {}
        return state

    def __repr__(self) -> str:
        (x0, z0), (x1, z1) = self.bounds
        extra = ""
        if any(self.local_origin):
            extra += ", local origin ({:.9g}, {:.9g}, {:.9g})".format(*self.local_origin)
        if self.crs is not None:
            extra += f", crs {crs_label(self.crs)}"
        mesh = (
            f"{len(self.vertices)} vertices, {len(self.faces)} triangles" if self.has_mesh
            else "no mesh"
        )  # fmt: skip
        return (
            f"Scene({self.name!r}, {mesh}, {len(self.features)} features, x [{x0:.10g}, "
            f"{x1:.10g}] z [{z0:.10g}, {z1:.10g}] m{extra}, rays: {self.rays})"
        )


#: A scene class (``SceneModel`` or a subclass: :class:`warp_terrain.Scene`), what the builders
#: and readers make (their ``cls`` argument).
S = TypeVar("S", bound=SceneModel)


def validate_mesh(vertices: Any, faces: Any) -> tuple[np.ndarray, np.ndarray]:
    """Checked ``(vertices (N, 3) float64, faces (M, 3) int32)`` of a world mesh (the checks
    :class:`SceneModel` makes), without building one."""
    v = _as_vertices(vertices)
    f = _as_faces(faces, len(v))
    _check_not_degenerate(v, f)
    return v, f


def resolve_origin(spec: OriginSpec, world: np.ndarray) -> tuple[float, float, float]:
    """The world origin ``(x0, y0, z0)`` for ``local_origin=spec`` of (N, 3) float64 ``world``
    vertices (see :class:`SceneModel`)."""
    if isinstance(spec, str):
        if spec != "auto":
            raise ValueError(f'local_origin must be "auto" or (x0, y0, z0) [m], got {shown(spec)}')
        lo, hi = world.min(axis=0), world.max(axis=0)
        out = []
        for a, b in zip(lo.tolist(), hi.tolist(), strict=True):
            if float32_error(max(abs(a), abs(b))) <= FLOAT32_TOLERANCE:
                out.append(0.0)
            else:
                out.append(round((a + b) / 2 / AUTO_ORIGIN_STEP) * AUTO_ORIGIN_STEP)
        return out[0], out[1], out[2]
    try:
        vals = [float(c) for c in spec]
    except (TypeError, ValueError):
        raise TypeError(
            f'local_origin must be "auto" or (x0, y0, z0) [m], got {shown(spec)}'
        ) from None
    if len(vals) != 3 or any(isinstance(c, bool) for c in spec):
        raise TypeError(f'local_origin must be "auto" or (x0, y0, z0) [m], got {shown(spec)}')
    if not all(math.isfinite(c) for c in vals):
        raise ValueError(f"local_origin must be finite, got {shown(spec)}")
    return vals[0], vals[1], vals[2]


#: Axis labels of (N, 3) points in messages, heights first (the usual culprit).
_AXES = ((1, "height y"), (0, "x"), (2, "z"))


def check_coordinates(name: str, world: np.ndarray, origin: Any = None) -> None:
    """ValueError when (N, 3) ``world`` points [m] reach beyond :data:`MAX_WORLD_COORDINATE`
    or, with ``origin``, lie beyond :data:`MAX_LOCAL_COORDINATE` of it (heights first)."""
    lo, hi = world.min(axis=0), world.max(axis=0)
    for axis, label in _AXES:
        worst = max(abs(float(lo[axis])), abs(float(hi[axis])))
        if origin is None and worst > MAX_WORLD_COORDINATE:
            raise ValueError(
                f"scene {name!r}: {label} reaches {worst:.6g} m, beyond the "
                f"+-{MAX_WORLD_COORDINATE:g} m warp_terrain takes (warp_terrain.scene."
                "MAX_WORLD_COORDINATE); check the terrain's units and nodata value"
            )
        if origin is None:
            continue
        far = max(abs(float(lo[axis]) - origin[axis]), abs(float(hi[axis]) - origin[axis]))
        if far > MAX_LOCAL_COORDINATE:
            raise ValueError(
                f"scene {name!r}: {label} reaches {far:.6g} m from the local origin "
                "({:.9g}, {:.9g}, {:.9g}), beyond the ".format(*origin)
                + f"+-{MAX_LOCAL_COORDINATE:g} m the float32 kernels take (warp_terrain.scene."
                'MAX_LOCAL_COORDINATE); use local_origin="auto" or a point near the terrain, '
                "or cut the terrain into tiles"
            )


def float32_error(magnitude: float) -> float:
    """Largest float32 rounding error [m] of a coordinate of this magnitude (half a step)."""
    return float(np.spacing(np.float32(min(magnitude, 3e38)))) / 2


def local32(world: Any, origin: Any) -> np.ndarray:
    """float32 ``world - origin`` (``origin`` a number or broadcast, e.g. (3,) for vertices),
    subtracted in float64 and rounded once: the mesh's own vertices, and every heightfield
    coordinate and height made to match them."""
    world = np.asarray(world)
    return shift_into(world, -np.asarray(origin, np.float64), np.empty(world.shape, np.float32))


def _shifted(a: Any, d: float, dtype: type) -> np.ndarray:
    """``a + d`` computed in float64, as a contiguous ``dtype`` array (``a`` itself when it
    already is one and ``d == 0``)."""
    a = np.asarray(a)
    if d == 0 and a.dtype == dtype:
        return np.ascontiguousarray(a)
    return shift_into(a, d, np.empty(a.shape, dtype))


def shift_into(a: Any, d: float, out: np.ndarray) -> np.ndarray:
    """``out[...] = a + d``, the sum in float64 and rounded once to ``out``'s dtype: every
    world <-> local conversion of coordinates and heights (:class:`SceneModel`'s methods, the CUDA
    host pipeline's fills and copy-outs) makes the same bits."""
    np.add(a, d, out=out, dtype=np.float64, casting="same_kind")
    return out


def _check_precision(name: str, world: np.ndarray, local: np.ndarray, origin) -> None:
    """CoordinatePrecisionWarning when float32 local coordinates lose > FLOAT32_TOLERANCE."""
    biggest = float(np.abs(local).max())
    err = float32_error(biggest)
    if err <= FLOAT32_TOLERANCE:
        return
    auto = resolve_origin("auto", world)
    span = float((world.max(axis=0) - world.min(axis=0)).max())
    if float32_error(span / 2 + AUTO_ORIGIN_STEP) > FLOAT32_TOLERANCE:
        fix = (
            f"the terrain is {span:.4g} m across, too large for float32 from any origin; "
            "cut it into tiles"
        )
    else:
        fix = 'pass local_origin="auto" (here ({:.9g}, {:.9g}, {:.9g})) or a world point near the terrain'.format(
            *auto
        )
    warnings.warn(
        f"scene {name!r}: local coordinates up to {biggest:.4g} m (local origin "
        "({:.9g}, {:.9g}, {:.9g})) round to float32 with errors up to ".format(*origin)
        + f"{err:.3g} m, more than {FLOAT32_TOLERANCE:g} m; {fix}",
        CoordinatePrecisionWarning,
        stacklevel=3,
    )


def _as_vertices(vertices: np.ndarray) -> np.ndarray:
    """(N, 3) float64 world vertices, checked."""
    v = np.asarray(vertices)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (N, 3), got {v.shape}")
    if len(v) < 3:
        raise ValueError(f"vertices: a mesh needs at least 3 vertices, got {len(v)}")
    if not np.issubdtype(v.dtype, np.number):
        raise TypeError(f"vertices must be numeric, got dtype {v.dtype}")
    v = np.ascontiguousarray(v, np.float64)
    if not np.isfinite(v).all():
        raise ValueError("vertices contain NaN or inf")
    return v


def _as_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    f = np.asarray(faces)
    if f.ndim == 1 and f.size % 3 == 0:
        f = f.reshape(-1, 3)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (M, 3), got {f.shape}")
    if len(f) == 0:
        raise ValueError("faces: the mesh has no triangles")
    if not np.issubdtype(f.dtype, np.integer):
        raise TypeError(f"faces must be integer indices, got dtype {f.dtype}")
    if f.min() < 0 or f.max() >= n_vertices:
        raise ValueError(f"faces index vertices outside [0, {n_vertices - 1}]")
    f = np.ascontiguousarray(f, np.int32)
    return f


def _check_not_degenerate(v: np.ndarray, f: np.ndarray) -> None:
    """ValueError when every triangle has zero area seen from above (no ground to hit)."""
    p0, p1, p2 = (v[f[:, k]][:, [0, 2]].astype(np.float64) for k in range(3))
    a, b = p1 - p0, p2 - p0
    area2 = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    if not (area2 > 1e-12).any():
        raise ValueError(
            f"degenerate mesh: all {len(f)} triangles have zero area in the xz plane "
            "(no ground for a vertical ray; is the file Z-up? use up = 'z')"
        )


def as_features(features: Sequence[Feature]) -> list[Feature]:
    if isinstance(features, (Ridge, Crater, str, bytes, dict)):
        raise TypeError(
            f"features must be a sequence of Ridge/Crater, got {type(features).__name__}"
        )
    out = list(features)
    for i, f in enumerate(out):
        if not isinstance(f, (Ridge, Crater)):
            raise TypeError(f"features[{i}] must be a Ridge or Crater, got {type(f).__name__}")
    return out


#: ``scene.ray_backend`` values: "auto" (a heightfield where the scene has one, else the
#: mesh's BVH), "heightfield", "mesh".
RAY_BACKENDS = ("auto", "heightfield", "mesh")


def uses_heightfield(scene: SceneModel) -> bool:
    """Does ``scene`` answer rays from its heightfield (``scene.ray_backend``)?"""
    backend = getattr(scene, "ray_backend", "auto")
    if backend not in RAY_BACKENDS:
        raise ValueError(f"scene.ray_backend must be one of {RAY_BACKENDS}, got {backend!r}")
    has_grid = getattr(scene, "heightfield", None) is not None
    if backend == "heightfield" and not has_grid:
        raise ValueError(
            f"scene {scene.name!r} has no heightfield (it was built from a mesh): "
            "ray_backend='heightfield' needs a height-grid scene; use 'auto' or 'mesh'"
        )
    if backend == "mesh" and not scene.has_mesh:
        raise ValueError(scene._no_mesh() + "; ray_backend='mesh' needs the mesh")
    return has_grid and backend != "mesh"


def describe(scene: SceneModel) -> str:
    """One line on how ``scene`` answers rays, for ``print(scene)`` and the CLI."""
    if uses_heightfield(scene):
        h, cell, _ = scene.heightfield
        return f"heightfield lookup ({h.shape[1]} x {h.shape[0]} grid, {cell:g} m cells)"
    return "BVH over the triangle mesh"
