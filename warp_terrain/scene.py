"""The scene: a terrain triangle mesh (Y up) plus the parametric features the tables read."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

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
        self.features: list[Feature] = _as_features(features)
        self.name = name
        xz = self.vertices[:, [0, 2]]
        lo, hi = xz.min(axis=0), xz.max(axis=0)
        self.bounds = ((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])))
        self.top = float(self.vertices[:, 1].max()) + 1.0
        # Per-device GPU/CPU objects (wp.Mesh, feature tables); filled lazily by
        # warp_terrain.device_scene and never pickled.
        self._device_cache: dict[Any, Any] = {}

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


def _as_features(features: Sequence[Feature]) -> list[Feature]:
    out = list(features)
    for i, f in enumerate(out):
        if not isinstance(f, (Ridge, Crater)):
            raise TypeError(f"features[{i}] must be a Ridge or Crater, got {type(f).__name__}")
    return out
