"""The mesh surface kind: a scene's ground as a triangle mesh (Y up), answered by a BVH.

Owns the mesh's checks (:func:`validate_mesh`), its digest and description, its one host ->
device step (:func:`to_device`: a ``wp.Mesh`` of the scene's float32 local vertices) and the
float64 numpy ray over a mesh (:class:`DownRays`: a mesh base's ridge ``y_base`` and
resampling, and the tests' oracle).
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import warp as wp

from ..kernels.ground import TERRAIN_MESH


def validate_mesh(vertices: Any, faces: Any) -> tuple[np.ndarray, np.ndarray]:
    """Checked ``(vertices (N, 3) float64, faces (M, 3) int32)`` of a world mesh (the checks
    every scene's mesh passes), without building one."""
    v = as_vertices(vertices)
    f = as_faces(faces, len(v))
    check_not_degenerate(v, f)
    return v, f


def as_vertices(vertices: np.ndarray) -> np.ndarray:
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


def as_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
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


def check_not_degenerate(v: np.ndarray, f: np.ndarray) -> None:
    """ValueError when every triangle has zero area seen from above (no ground to hit)."""
    p0, p1, p2 = (v[f[:, k]][:, [0, 2]].astype(np.float64) for k in range(3))
    a, b = p1 - p0, p2 - p0
    area2 = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    if not (area2 > 1e-12).any():
        raise ValueError(
            f"degenerate mesh: all {len(f)} triangles have zero area in the xz plane "
            "(no ground for a vertical ray; is the file Z-up? use up = 'z')"
        )


def update_digest(h: Any, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Feed a mesh surface to the hashlib object ``h``: each array's dtype and shape, then its
    C-order bytes (the surface part of ``result.scene_sha256``)."""
    for a in (vertices, faces):
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())


def digest(vertices: np.ndarray, faces: np.ndarray) -> str:
    """sha256 hex of a mesh surface (:func:`update_digest`)."""
    h = hashlib.sha256()
    update_digest(h, vertices, faces)
    return h.hexdigest()


def describe(scene) -> str:
    """How a scene answering rays from its mesh does so, for ``print(scene)`` and the CLI."""
    return "BVH over the triangle mesh"


def device_key(bvh: str) -> str:
    """What tells this surface's device objects apart on one device: the BVH constructor."""
    return bvh


def to_device(scene, device, bvh: str, feature_grid_builder=None) -> tuple:
    """The host -> device step of a mesh surface, ``(kind, mesh, pointer, arrays)`` as the
    kernels' ``Terrain`` takes it: ``TERRAIN_MESH``, a ``wp.Mesh`` (BVH by constructor
    ``bvh``) over the scene's float32 local vertices and int32 faces on ``device``, no
    pointer (0) and no other arrays."""
    points = wp.array(scene.vertices, dtype=wp.vec3, device=device)
    indices = wp.array(scene.faces.ravel(), dtype=wp.int32, device=device)
    mesh = wp.Mesh(points=points, indices=indices, bvh_constructor=bvh)
    return TERRAIN_MESH, mesh, 0, {}


class DownRays:
    """Float64 vertical rays (SPEC §2) in numpy against a fixed mesh; build once, query often.

    Triangles are grouped by size (powers of two of their xz extent) and each group is
    bucketed on its own sparse xz grid (bucket = the group's size), so fine crater patches
    and large ridge faces both cost a few tests per point. Tests are closed barycentric tests
    (edge-inclusive, 1e-9 slack) so shared edges never leak; triangles of zero xz area
    (vertical walls) are ignored. Independent of Warp: a mesh base's heights, and the oracle
    for the scene builder's tests.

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


#: Faces whose unit normal has |y| below this are vertical (neither upward nor downward).
FACING_EPS = 1e-6
#: How far [m] an upward face must lie below a downward one for :func:`has_overhangs` to call
#: it a level (faces closer are coincident: a closed solid's bottom on the ground).
OVERHANG_GAP = 1e-3


def has_overhangs(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """SPEC §13: does the mesh stack surfaces: a downward-facing face (a roof's underside, unit
    normal y < 0 by the winding) with an upward-facing one more than :data:`OVERHANG_GAP`
    below its centre? (A bridge deck over a river bed: yes; a sheet of terrain, or a closed
    solid standing on the ground, a ridge frustum's bottom on flat ground: no.)

    Cheap: one pass over the normals, and when there are downward faces, one float64 ray per
    downward face against the upward faces (:class:`DownRays` with heights negated gives the
    *lowest* upward surface under each centre).
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    ny = n[:, 1] / np.maximum(np.linalg.norm(n, axis=1), 1e-300)
    down, up = ny < -FACING_EPS, ny > FACING_EPS
    if not down.any() or not up.any():
        return False
    centre = (p0[down] + p1[down] + p2[down]) / 3.0
    flipped = v * [1.0, -1.0, 1.0]
    lowest_up = -DownRays(flipped, f[up]).heights(centre[:, 0], centre[:, 2])
    return bool(np.any(lowest_up < centre[:, 1] - OVERHANG_GAP))


def raycast_down(vertices: np.ndarray, faces: np.ndarray, x: np.ndarray, z: np.ndarray):
    """One-shot :class:`DownRays`: the highest surface at each ``(x, z)``, NaN on a miss."""
    return DownRays(vertices, faces).heights(x, z)
