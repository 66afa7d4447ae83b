"""Float64 oracle for SPEC §13 (multi-level ground), independent of Warp and its BVH.

Every crossing of the vertical line through each point with every triangle of a small mesh
(brute force, ``P x M``), each classified by the sign of its face normal's y: upward faces are
ground, downward ones roofs' undersides, vertical ones are never crossed by a vertical line.
"""

from __future__ import annotations

import numpy as np


def vertical_hits(vertices, faces, x, z) -> tuple[np.ndarray, np.ndarray]:
    """Heights where the vertical lines through ``(x, z)`` cross each triangle.

    Returns ``(y (P, M) float64, NaN where line p misses triangle m, ny (M,) float64)``, ``ny``
    the y of the unit normal ``(b - a) x (c - a)`` (winding order). Edges count as inside.
    """
    v = np.asarray(vertices, np.float64)
    t = v[np.asarray(faces, np.int64)]  # (M, 3, 3)
    a, b, c = t[:, 0], t[:, 1], t[:, 2]
    n = np.cross(b - a, c - a)
    ny = n[:, 1] / np.linalg.norm(n, axis=1)
    bx, bz = (b - a)[:, 0], (b - a)[:, 2]
    cx, cz = (c - a)[:, 0], (c - a)[:, 2]
    det = bx * cz - bz * cx
    flat = np.abs(det) <= 1e-12 * np.maximum(np.abs(bx * cz), np.abs(bz * cx)) + 1e-300
    det = np.where(flat, 1.0, det)
    px = np.asarray(x, np.float64)[:, None] - a[None, :, 0]
    pz = np.asarray(z, np.float64)[:, None] - a[None, :, 2]
    wb = (px * cz - pz * cx) / det
    wc = (bx * pz - bz * px) / det
    eps = 1e-12
    inside = (wb >= -eps) & (wc >= -eps) & (wb + wc <= 1 + eps) & ~flat[None, :]
    y = a[None, :, 1] + wb * (b - a)[None, :, 1] + wc * (c - a)[None, :, 1]
    return np.where(inside, y, np.nan), ny


def level_height(vertices, faces, x, z, y_from, depth=np.inf) -> np.ndarray:
    """SPEC §13: the highest upward-facing surface at or below ``y_from`` (and at most
    ``depth`` below it) per point; NaN if none."""
    y, ny = vertical_hits(vertices, faces, x, z)
    y_from = np.broadcast_to(np.asarray(y_from, np.float64), np.shape(x))[:, None]
    ok = (ny[None, :] > 0) & (y <= y_from) & (y >= y_from - depth)
    best = np.max(np.where(ok, y, -np.inf), axis=1)
    return np.where(np.isfinite(best), best, np.nan)


def highest(vertices, faces, x, z) -> np.ndarray:
    """SPEC §2: the highest surface of any facing per point (the ray from the top); NaN if none."""
    y, _ = vertical_hits(vertices, faces, x, z)
    best = np.max(np.where(np.isnan(y), -np.inf, y), axis=1)
    return np.where(np.isfinite(best), best, np.nan)


def headroom_hit(vertices, faces, x, z, y_ground, hull_height, skip) -> np.ndarray:
    """SPEC §13: whether any surface (either facing) lies in ``(y_ground + skip, y_ground +
    hull_height)`` over each point."""
    y, _ = vertical_hits(vertices, faces, x, z)
    g = np.broadcast_to(np.asarray(y_ground, np.float64), np.shape(x))[:, None]
    return np.any((y > g + skip) & (y < g + hull_height), axis=1)


def near_edges(vertices, faces, x, z, margin: float) -> np.ndarray:
    """Points within ``margin`` [m] in plan of any triangle edge (where float32 rounding may
    put the vertical line on either side: SPEC §11 sets them aside)."""
    v = np.asarray(vertices, np.float64)[:, [0, 2]]
    f = np.asarray(faces, np.int64)
    e = np.unique(
        np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0
    )
    p0, d = v[e[:, 0]], v[e[:, 1]] - v[e[:, 0]]
    q = np.stack([np.asarray(x, np.float64), np.asarray(z, np.float64)], axis=1)
    rel = q[:, None, :] - p0[None, :, :]
    dd = np.maximum(np.sum(d * d, axis=1), 1e-300)
    s = np.clip(np.sum(rel * d[None], axis=2) / dd[None], 0.0, 1.0)
    dist = np.linalg.norm(rel - s[..., None] * d[None], axis=2)
    return np.any(dist < margin, axis=1)


def near_heights(vertices, faces, x, z, heights, margin: float) -> np.ndarray:
    """Points where some surface crosses the vertical within ``margin`` [m] of ``heights``
    (a decision height: ``y_from``, or a headroom band's end)."""
    y, _ = vertical_hits(vertices, faces, x, z)
    h = np.broadcast_to(np.asarray(heights, np.float64), np.shape(x))[:, None]
    return np.any(np.abs(y - h) < margin, axis=1)
