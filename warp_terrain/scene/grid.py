"""Height-grid geometry in plain numpy (the bottom of the grid surface and the crater patches).

Heightfield convention: ``heights[iz, ix]`` is the ground at ``x = origin[0] + ix*cell``,
``z = origin[1] + iz*cell`` (rows run along +Z, columns along +X). Every grid cell is split
along its diagonal from ``(ix, iz)`` to ``(ix+1, iz+1)``; :func:`grid_height` evaluates exactly
that piecewise-linear surface, which is what "the base terrain's height" means for a
heightfield scene (SPEC §5 ``y_base``, SPEC §6 ``y_ground``). float64 inside.
"""

from __future__ import annotations

import math

import numpy as np

from ..checks import shown


def check_heights(heights: np.ndarray, name: str = "heights", holes: bool = False) -> np.ndarray:
    """Validate a heightfield: 2-D, real numeric, at least 2x2, finite. Returns float64.

    ``holes``: NaN marks a missing sample (nodata), allowed as long as one grid cell has four
    valid corners; inf is an error either way.
    """
    h = np.asarray(heights)
    if h.dtype == object or not (
        np.issubdtype(h.dtype, np.floating) or np.issubdtype(h.dtype, np.integer)
    ):
        raise TypeError(f"{name} must be a real numeric array, got dtype {h.dtype}")
    if h.dtype == np.bool_:
        raise TypeError(f"{name} must be a real numeric array, got dtype bool")
    if h.ndim != 2:
        raise ValueError(f"{name} must be 2-D (nz, nx), got shape {h.shape}")
    if h.shape[0] < 2 or h.shape[1] < 2:
        raise ValueError(f"{name} needs at least 2x2 samples, got shape {h.shape}")
    h = np.asarray(h, np.float64)
    if holes:
        if np.isinf(h).any():
            raise ValueError(f"{name} contain inf (NaN marks nodata; inf is not allowed)")
        if not valid_cells(h).any():
            raise ValueError(f"{name}: no grid cell has four valid (non-NaN) samples")
    elif not np.isfinite(h).all():
        raise ValueError(f"{name} contain NaN or inf")
    return h


def valid_cells(heights: np.ndarray) -> np.ndarray:
    """(nz-1, nx-1) bool: the grid cells whose four corner samples are all finite."""
    ok = np.isfinite(heights)
    return ok[:-1, :-1] & ok[1:, :-1] & ok[:-1, 1:] & ok[1:, 1:]


def check_positive(name: str, value: object) -> float:
    """A finite number > 0 (not bool), else TypeError/ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {shown(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {shown(value)}")
    if v <= 0:
        raise ValueError(f"{name} must be > 0, got {shown(value)}")
    return v


def check_pair(name: str, value: object) -> tuple[float, float]:
    """A pair of finite numbers ``(x, z)``."""
    if not isinstance(value, (tuple, list, np.ndarray)) or len(value) != 2:
        raise TypeError(f"{name} must be a pair [x, z] of numbers, got {shown(value)}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise TypeError(f"{name} must be a pair [x, z] of numbers, got {shown(value)}")
        if not math.isfinite(float(v)):
            raise ValueError(f"{name} must be finite, got {shown(value)}")
        out.append(float(v))
    return out[0], out[1]


def grid_vertices(heights: np.ndarray, cell: float, origin: tuple[float, float]) -> np.ndarray:
    """(nz*nx, 3) float64 vertices of a heightfield, row-major over ``(iz, ix)``."""
    nz, nx = heights.shape
    xs = origin[0] + cell * np.arange(nx, dtype=np.float64)
    zs = origin[1] + cell * np.arange(nz, dtype=np.float64)
    v = np.empty((nz, nx, 3), np.float64)
    v[..., 0] = xs[None, :]
    v[..., 1] = heights
    v[..., 2] = zs[:, None]
    return v.reshape(-1, 3)


def grid_faces(nz: int, nx: int, keep: np.ndarray | None = None, offset: int = 0) -> np.ndarray:
    """(2*cells, 3) int64 up-facing triangles of an ``nz x nx`` vertex grid.

    ``keep``: optional (nz-1, nx-1) bool mask of the cells to triangulate.
    Cell ``(iz, ix)`` gives ``(a, c, d)`` and ``(a, d, b)`` with ``a=(ix,iz)``, ``b=(ix+1,iz)``,
    ``c=(ix,iz+1)``, ``d=(ix+1,iz+1)``: split along the a-d diagonal.
    """
    iz, ix = np.meshgrid(np.arange(nz - 1), np.arange(nx - 1), indexing="ij")
    if keep is not None:
        iz, ix = iz[keep], ix[keep]
    a = (iz * nx + ix).ravel() + offset
    b, c = a + 1, a + nx
    d = c + 1
    t1 = np.stack([a, c, d], axis=1)
    t2 = np.stack([a, d, b], axis=1)
    return np.stack([t1, t2], axis=1).reshape(-1, 3)


def grid_height(
    heights: np.ndarray, cell: float, origin: tuple[float, float], x: np.ndarray, z: np.ndarray
) -> np.ndarray:
    """The triangulated heightfield's height at ``(x, z)`` (float64; NaN outside the grid)."""
    x = np.asarray(x, np.float64)
    z = np.asarray(z, np.float64)
    nz, nx = heights.shape
    gx = (x - origin[0]) / cell
    gz = (z - origin[1]) / cell
    inside = (gx >= 0) & (gx <= nx - 1) & (gz >= 0) & (gz <= nz - 1)
    ix = np.clip(np.floor(np.where(inside, gx, 0)).astype(np.int64), 0, nx - 2)
    iz = np.clip(np.floor(np.where(inside, gz, 0)).astype(np.int64), 0, nz - 2)
    fx, fz = gx - ix, gz - iz
    h00, h10 = heights[iz, ix], heights[iz, ix + 1]
    h01, h11 = heights[iz + 1, ix], heights[iz + 1, ix + 1]
    upper = h00 + fz * (h01 - h00) + fx * (h11 - h01)  # triangle a, c, d (fz >= fx)
    lower = h00 + fx * (h10 - h00) + fz * (h11 - h10)  # triangle a, d, b (fx > fz)
    return np.where(inside, np.where(fz >= fx, upper, lower), np.nan)
