"""The scene model: a surface (a triangle mesh, Y up, and for height-grid scenes the grid it was
made from), the parametric features the tables read and their frame, in one world frame.

This module holds the state and the checks every scene obeys; below it sit the frame
(``frame.py``), the surface kinds (``surface_mesh.py``, ``surface_grid.py``) and the feature
kinds (``kinds.py`` and its ``feature_*.py``). It imports neither the builders (``build.py``)
nor the files (``io.py``): the public :class:`warp_terrain.Scene` (the package face,
``scene/__init__.py``) is a subclass above both whose ``load``, ``from_heightmap``,
``save_toml``, ... are their entry points.

World and local coordinates: every scene has a float64 world origin ``local_origin``
(``scene.frame``, a :class:`~warp_terrain.scene.frame.Frame`); the mesh is stored in float32
*local* coordinates (``vertex = world - local_origin``), which is what the kernels and device
arrays see. Everything public takes and returns world coordinates, converted in float64 by
the frame (:meth:`SceneModel.to_local` / :meth:`SceneModel.to_world` and the height pair), so a
DEM in UTM coordinates (x ~ 5e5 m, z ~ -4e6 m) keeps millimetres.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
from collections.abc import Iterator, Sequence
from typing import Any, TypeVar

import numpy as np

from ..gis import crs_label
from . import kinds, limits, surface_grid, surface_mesh
from . import objects as scene_objects
from .feature_crater import DEFAULT_CRATER_CELLS
from .frame import Frame, OriginSpec, check_precision, local32
from .kinds import Feature
from .surface_mesh import as_faces, as_vertices, check_not_degenerate

#: The surface kinds, by ``scene.surface``: each module owns its bounds, digest, description
#: and its one host -> device step (``to_device``).
SURFACE_KINDS = {"mesh": surface_mesh, "grid": surface_grid}


class SceneModel:
    """A terrain mesh and its special-terrain features; frozen once made (its attributes are
    read-only; :meth:`with_ray_backend` makes a copy answering rays another way).

    World attributes (what users read and pass; float64 where it matters):
        local_origin: ``(x0, y0, z0)`` world position [m] of the local frame's origin.
        bounds: ``((xmin, zmin), (xmax, zmax))`` of the mesh's ground footprint [m], world.
        features: list of ``Ridge`` / ``Crater`` in governing order (SPEC §7), world.
        objects: the obstacles and trees (SPEC §12) as one
            :class:`~warp_terrain.objects.ObjectsHost`, world, scene order (what ``object``
            indices count; iterating it gives the records); empty for none. Set by the
            builders' ``objects=`` and :meth:`with_objects`.
        object_file: the scene file's ``objects`` table its first objects were read from
            (path absolute), or ``None``.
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
        world = as_vertices(vertices)
        faces = as_faces(faces, len(world))
        check_not_degenerate(world, faces)
        self._faces = faces
        self._vertices = self._setup(world, features, name, local_origin)
        object.__setattr__(self, "_frozen", True)

    #: Set once a scene is made: its attributes are read-only after (:func:`building`).
    _frozen = False

    def __setattr__(self, name: str, value: Any) -> None:
        if self._frozen:
            raise AttributeError(
                f"scene {self.name!r} is frozen: {name!r} cannot be set; make a new scene "
                "(Scene.from_* / Scene.load, or scene.with_ray_backend(...))"
            )
        object.__setattr__(self, name, value)

    def _setup(self, world: np.ndarray, features, name: str, local_origin: OriginSpec):
        """Everything but the mesh arrays, from the world points whose min and max are those
        of the mesh's vertices (the vertices themselves, or a mesh-less scene's extent);
        returns those points in float32 local coordinates."""
        self.features: list[Feature] = kinds.as_features(features)
        self.name = name
        self.frame = Frame.for_points(name, world, local_origin)
        self.local_origin = self.frame.origin
        local = local32(world, self.local_origin)
        check_precision(name, world, local, self.local_origin)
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
        self.crater_cells: int = DEFAULT_CRATER_CELLS
        self.crs: str | None = None
        self.transform: tuple[float, float, float, float, float, float] | None = None
        self.crs_unit_m: float = 1.0
        self.objects = scene_objects.NO_OBJECTS
        self.object_file: dict | None = None
        #: How rays are answered (:data:`RAY_BACKENDS`): "auto" = the
        #: heightfield lookup where the scene has a height grid, else the mesh's BVH.
        self.ray_backend: str = "auto"
        return local

    def with_ray_backend(self, backend: str) -> SceneModel:
        """This scene answering rays by ``backend`` ("auto", "heightfield" or "mesh"): a
        copy sharing the arrays, with device objects of its own."""
        other = copy.copy(self)
        with building(other):
            other._device_cache = {}
            other.ray_backend = backend
        uses_heightfield(other)  # the one check of the backend: say now what is wrong
        return other

    def with_objects(self, objects: Any) -> SceneModel:
        """This scene with ``objects`` (records or an ``ObjectsHost``, world coordinates; they
        replace the scene's own): a copy sharing the surface, with device objects of its own.
        ValueError naming the first object outside the scene's bounds."""
        other = copy.copy(self)
        with building(other):
            other._device_cache = {}
            other.object_file = None
            set_objects(other, objects)
        return other

    @property
    def rays(self) -> str:
        """How this scene answers vertical rays (for ``print(scene)`` and the CLI)."""
        return describe(self)

    # -- world <-> local: the one place coordinates change frame -------------------------------

    def to_local(self, x: Any, z: Any) -> tuple[np.ndarray, np.ndarray]:
        """World ``(x, z)`` [m] (any float dtype, same shapes) -> local float32 arrays, the
        subtraction done in float64 (:meth:`Frame.to_local`)."""
        return self.frame.to_local(x, z)

    def to_world(self, x: Any, z: Any) -> tuple[np.ndarray, np.ndarray]:
        """Local ``(x, z)`` [m] -> world float64 arrays (:meth:`Frame.to_world`)."""
        return self.frame.to_world(x, z)

    def height_to_local(self, y: Any) -> np.ndarray:
        """World heights [m] -> local float32 (``y - y0`` in float64); NaN stays NaN."""
        return self.frame.height_to_local(y)

    def height_to_world(self, y: Any) -> np.ndarray:
        """Local heights [m] -> world float32 (``y + y0`` in float64; a height float32 holds
        to 1 mm up to 16 km); NaN stays NaN."""
        return self.frame.height_to_world(y)

    @property
    def local_bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``bounds`` in local coordinates (for Morton order and tiles of local arrays)."""
        return self.frame.bounds_to_local(self.bounds)

    @property
    def local_features(self) -> list[Feature]:
        """``features`` with ``cx``, ``cz`` and a ridge's ``y_base`` in local coordinates (what
        the device feature tables hold)."""
        return kinds.to_local(self.features, self.local_origin)

    #: A surface kind's builder names its kind here (:data:`SURFACE_KINDS`); ``None``: the
    #: mesh's or, for a height-grid scene, the grid's.
    _surface: str | None = None

    @property
    def surface(self) -> str:
        """The surface kind (:data:`SURFACE_KINDS`): ``"grid"`` for a height-grid scene (its
        mesh, if any, made from the grid), ``"mesh"`` for a mesh, or a builder's own."""
        if self._surface is not None:
            return self._surface
        return "mesh" if self.heightfield is None else "grid"

    #: SPEC §13: whether the scene's base mesh has overhangs (a downward face above an upward
    #: one: a bridge deck, an overhanging rock; :func:`surface_mesh.has_overhangs`), set by
    #: the mesh builders (``from_mesh``, ``from_arrays``); a height grid has none.
    overhangs: bool = False

    @property
    def culverts(self) -> list:
        """The scene's culverts (SPEC §13), in governing order."""
        return [f for f in self.features if kinds.kind_of(f).levels]

    @property
    def has_levels(self) -> bool:
        """SPEC §13: does the scene stack surfaces (a culvert, or a base mesh with overhangs)?
        Such a scene answers rays from its mesh, and sweeps pass each route's last accepted
        ``y`` as its ``y_ref`` (docs/notes.md "Levels and culverts")."""
        return self.overhangs or bool(self.culverts)

    @property
    def provenance(self) -> dict | None:
        """Where the scene came from: the ``[terrain]`` table it was loaded from (paths
        absolute), or ``None`` for a scene built in code; with objects, also ``"objects"``:
        their counts by kind, the file they were read from (if any) and their sha256."""
        if len(self.objects) == 0:
            return self.terrain
        h = hashlib.sha256()
        scene_objects.update_digest(h, self.objects)
        objects = {**scene_objects.counts(self.objects), "sha256": h.hexdigest()}
        if self.object_file is not None:
            objects["file"] = self.object_file["path"]
        return {**(self.terrain or {}), "objects": objects}

    def update_digest(self, h: Any) -> None:
        """Feed what the scene's rays read of its surface to the hashlib object ``h``: its mesh
        (:func:`surface_mesh.update_digest`) or, for a scene without one, its grid
        (:func:`surface_grid.update_digest`)."""
        if self.has_mesh:
            surface_mesh.update_digest(h, self._vertices, self._faces)
        else:
            surface_grid.update_digest(h, self)

    @property
    def has_mesh(self) -> bool:
        """Does this scene hold its triangle mesh? A heightfield scene too large for one
        (:data:`~warp_terrain.scene.limits.MAX_VERTICES`) answers rays from its grid alone."""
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

    @property
    def objects_text(self) -> str:
        """``"12 obstacles, 300 trees"`` or ``"no objects"`` (``scene show``, ``print``)."""
        return scene_objects.describe(self.objects)

    def _no_mesh(self) -> str:
        h, _, _ = self.heightfield
        return (
            f"scene {self.name!r} has no triangle mesh: its {h.shape[1]} x {h.shape[0]} grid "
            f"makes more than warp_terrain.scene.limits.MAX_VERTICES = {limits.MAX_VERTICES:,} "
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
        if len(self.objects):
            extra += f", {self.objects_text}"
        return (
            f"Scene({self.name!r}, {mesh}, {len(self.features)} features, x [{x0:.10g}, "
            f"{x1:.10g}] z [{z0:.10g}, {z1:.10g}] m{extra}, rays: {self.rays})"
        )


@contextlib.contextmanager
def building(scene: SceneModel) -> Iterator[SceneModel]:
    """The builders' and readers' window to finish a scene they made (its grid, crater
    refinement, georeference, ``[terrain]`` table, a surface kind's name): ``scene``'s
    attributes can be set inside, and it is frozen again after."""
    object.__setattr__(scene, "_frozen", False)
    try:
        yield scene
    finally:
        object.__setattr__(scene, "_frozen", True)


def set_objects(scene: SceneModel, objects: Any, where: str = "objects") -> None:
    """Give ``scene`` (inside :func:`building`) its ``objects`` (what
    :func:`~warp_terrain.scene.objects.as_objects` takes), refusing one outside its bounds."""
    host = scene_objects.as_objects(objects)
    scene_objects.check_inside(host, scene.bounds, where)
    scene.objects = host


#: A scene class (``SceneModel`` or a subclass: :class:`warp_terrain.Scene`), what the builders
#: and readers make (their ``cls`` argument).
S = TypeVar("S", bound=SceneModel)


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
    if has_grid and scene.has_levels:  # SPEC §13: a height grid holds one surface a point
        if backend == "heightfield":
            raise ValueError(
                f"scene {scene.name!r} has levels (a culvert: several surfaces over one point) "
                "and a height grid holds one surface per point: ray_backend='heightfield' "
                "cannot answer it; use 'auto' or 'mesh'"
            )
        return False
    return has_grid and backend != "mesh"


def describe(scene: SceneModel) -> str:
    """One line on how ``scene`` answers rays, for ``print(scene)`` and the CLI."""
    return ray_surface(scene).describe(scene)


def ray_surface(scene: SceneModel):
    """The :data:`SURFACE_KINDS` module that answers ``scene``'s rays (``scene.ray_backend``):
    the grid's lookup tables, the mesh's BVH ("mesh", and "auto" on a mesh) or the scene's
    own surface kind ("auto")."""
    if uses_heightfield(scene):
        return SURFACE_KINDS["grid"]
    if scene.ray_backend == "mesh" or scene.surface == "grid":
        return SURFACE_KINDS["mesh"]
    return SURFACE_KINDS[scene.surface]
