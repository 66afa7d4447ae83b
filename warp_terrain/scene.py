"""The scene: a terrain triangle mesh (Y up) plus the parametric features the tables read.

Build one from arrays (:meth:`Scene.from_arrays`, mesh used as given), from a heightfield
(:meth:`Scene.from_heightmap`: ridges laid as frusta, craters carved with local refinement), from
a base mesh (:meth:`Scene.from_mesh`: ridges only), or from a TOML scene file / bundled scene
name (:meth:`Scene.load`, format in ``docs/scene_format.md``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import terrain
from .features import Crater, Feature, Ridge


class Scene:
    """A terrain mesh and its special-terrain features.

    Attributes:
        vertices: (N, 3) float32, vertex positions [m], Y up.
        faces: (M, 3) int32, triangle vertex indices.
        features: list of ``Ridge`` / ``Crater`` in governing order (SPEC §7).
        bounds: ``((xmin, zmin), (xmax, zmax))`` of the mesh's ground footprint [m].
        top: origin height of every vertical ray [m]: highest vertex + 1 m (SPEC §2).
        name: a label (the bundled scene's name or the file stem), for pictures and tables.
        heightfield: ``(heights (nz, nx) float64, cell [m], (origin_x, origin_z) [m])`` of the
            base ground before any feature, for heightfield scenes; ``None`` otherwise.
        terrain: the ``[terrain]`` table the scene was loaded from (paths absolute), or ``None``.
        crater_cells: fine cells per crater radius used by the crater refinement.
    """

    def __init__(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        features: Sequence[Feature] = (),
        name: str = "scene",
    ) -> None:
        self.vertices = _as_vertices(vertices)
        self.faces = _as_faces(faces, len(self.vertices))
        _check_not_degenerate(self.vertices, self.faces)
        self.features: list[Feature] = _as_features(features)
        self.name = name
        xz = self.vertices[:, [0, 2]]
        lo, hi = xz.min(axis=0), xz.max(axis=0)
        self.bounds = ((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])))
        self.top = float(self.vertices[:, 1].max()) + 1.0
        # Per-device GPU/CPU objects (wp.Mesh, feature tables); filled lazily by
        # warp_terrain.device_scene and never pickled.
        self._device_cache: dict[Any, Any] = {}
        self.heightfield: tuple[np.ndarray, float, tuple[float, float]] | None = None
        self.terrain: dict | None = None
        self.crater_cells: int = terrain.DEFAULT_CRATER_CELLS

    @classmethod
    def from_arrays(
        cls,
        vertices: np.ndarray,
        faces: np.ndarray,
        features: Sequence[Feature] = (),
        name: str = "scene",
    ) -> Scene:
        """A scene from a mesh used as given; ``features`` are metadata for the tables."""
        return cls(vertices, faces, features, name=name)

    @classmethod
    def from_heightmap(
        cls,
        heights: np.ndarray,
        cell: float,
        origin: tuple[float, float] = (0.0, 0.0),
        features: Sequence[Feature] = (),
        *,
        name: str = "heightmap",
        crater_cells: int = terrain.DEFAULT_CRATER_CELLS,
    ) -> Scene:
        """A scene from a base heightfield with ridges laid on and craters carved in.

        Parameters
        ----------
        heights : (nz, nx) float
            Base ground: ``heights[iz, ix]`` at ``x = origin[0] + ix*cell``,
            ``z = origin[1] + iz*cell``; each cell is split along its (ix, iz)-(ix+1, iz+1)
            diagonal.
        cell : float
            Grid spacing [m], > 0.
        origin : (2,) float
            ``(x, z)`` of ``heights[0, 0]`` [m].
        features : sequence of Ridge / Crater
            In governing order (SPEC §7). Each footprint must lie inside the grid.
            Ridges are appended as closed frusta (SPEC §5); ``y_base=None`` becomes the base
            ground's height at the centre. Craters (SPEC §6) replace the coarse cells of a square
            (crater + rim + one cell) with a fine grid of cell <= ``Rc / crater_cells`` (and
            <= ``2 wr / crater_cells`` with a rim) whose edge vertices lie on the coarse edges.
        crater_cells : int
            Fine cells per crater radius, >= 1.
        """
        h = terrain.check_heights(heights)
        cell = terrain.check_positive("cell", cell)
        origin = terrain.check_pair("origin", origin)
        if isinstance(crater_cells, bool) or not isinstance(crater_cells, (int, np.integer)):
            raise TypeError(f"crater_cells must be an integer, got {crater_cells!r}")
        if crater_cells < 1:
            raise ValueError(f"crater_cells must be >= 1, got {crater_cells!r}")
        feats = _as_features(features)
        v, f, feats = terrain.heightfield_arrays(h, cell, origin, feats, crater_cells=crater_cells)
        scene = cls(v, f, feats, name=name)
        scene.heightfield = (h, cell, origin)
        scene.crater_cells = int(crater_cells)
        return scene

    @classmethod
    def from_mesh(
        cls,
        vertices: np.ndarray,
        faces: np.ndarray,
        features: Sequence[Feature] = (),
        *,
        name: str = "mesh",
    ) -> Scene:
        """A scene from a base terrain mesh (Y up) with ridges appended as frusta (SPEC §5).

        Craters cannot be carved into an arbitrary mesh: pass a heightfield
        (:meth:`from_heightmap`), or resample the mesh first (``resample`` in a scene file).
        ``y_base=None`` becomes the base mesh's highest surface at the ridge centre.
        """
        base = cls(vertices, faces, (), name=name)  # validates the base mesh
        feats = _as_features(features)
        for i, ft in enumerate(feats):
            if isinstance(ft, Crater):
                raise ValueError(
                    f"features[{i}]: craters need a heightfield base (flat, noise, heightmap, "
                    "or a mesh with 'resample = CELL'); a mesh base takes ridges only"
                )
        terrain.check_inside(feats, base.bounds)
        v64 = base.vertices.astype(np.float64)
        feats = terrain.resolve_ridges(
            feats, lambda x, z: terrain.raycast_down(v64, base.faces, x, z)
        )
        v, f = terrain.append_ridges(v64, base.faces.astype(np.int64), feats)
        return cls(v, f, feats, name=name)

    @classmethod
    def load(cls, path_or_name: str | os.PathLike) -> Scene:
        """A scene from a TOML scene file path or a bundled scene name (``warp_terrain.scenes``).

        See ``docs/scene_format.md``. Unknown names raise ``FileNotFoundError`` listing the
        bundled scenes; bad content raises ``ValueError``/``TypeError`` naming the field.
        """
        from .scene_file import load_scene

        return load_scene(path_or_name)

    def to_toml(self, path: str | os.PathLike | None = None) -> str:
        """The scene as TOML text (terrain table + features in order), see ``save_toml``."""
        from .scene_file import scene_to_toml

        return scene_to_toml(self, path)

    def save_toml(self, path: str | os.PathLike) -> None:
        """Write a scene file that :meth:`load` turns back into this scene.

        A scene loaded from a file re-uses its ``[terrain]`` table (paths made relative to the
        new file); a ``from_heightmap`` scene writes its heights to ``<stem>.npz`` beside it.
        Scenes built ``from_arrays``/``from_mesh`` without a file have no recorded base: ValueError.
        """
        from .scene_file import save_scene

        save_scene(self, path)

    def export(self, path: str | os.PathLike) -> None:
        """Write the mesh in any format trimesh writes, chosen by the extension (Y up)."""
        import trimesh

        mesh = trimesh.Trimesh(self.vertices, self.faces, process=False)
        ext = os.path.splitext(os.fspath(path))[1].lower().lstrip(".")
        if not ext:
            raise ValueError(f"export path {os.fspath(path)!r} needs an extension (obj, ply, ...)")
        from trimesh.exchange.export import _mesh_exporters

        if ext not in _mesh_exporters:
            raise ValueError(
                f"export: unsupported mesh format {ext!r}; trimesh writes "
                f"{', '.join(sorted(_mesh_exporters))}"
            )
        mesh.export(os.fspath(path), file_type=ext)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_device_cache"] = {}
        return state

    def __repr__(self) -> str:
        (x0, z0), (x1, z1) = self.bounds
        return (
            f"Scene({self.name!r}, {len(self.vertices)} vertices, {len(self.faces)} triangles, "
            f"{len(self.features)} features, x [{x0:g}, {x1:g}] z [{z0:g}, {z1:g}] m)"
        )


def _as_vertices(vertices: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (N, 3), got {v.shape}")
    if len(v) < 3:
        raise ValueError(f"vertices: a mesh needs at least 3 vertices, got {len(v)}")
    if not np.issubdtype(v.dtype, np.number):
        raise TypeError(f"vertices must be numeric, got dtype {v.dtype}")
    v = np.ascontiguousarray(v, np.float32)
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


def _as_features(features: Sequence[Feature]) -> list[Feature]:
    if isinstance(features, (Ridge, Crater, str, bytes, dict)):
        raise TypeError(
            f"features must be a sequence of Ridge/Crater, got {type(features).__name__}"
        )
    out = list(features)
    for i, f in enumerate(out):
        if not isinstance(f, (Ridge, Crater)):
            raise TypeError(f"features[{i}] must be a Ridge or Crater, got {type(f).__name__}")
    return out
