"""The world <-> local frame of a scene: the float64 -> float32 rules, in one place.

Every scene has a float64 world origin (``Frame.origin``, the scene's ``local_origin``); its
mesh and every table the kernels read are float32 *local* coordinates (``world - origin``),
subtracted in float64 and rounded once (:func:`local32`, :func:`shift_into`). Everything public
takes and returns world coordinates, so a DEM in UTM coordinates (x ~ 5e5 m, z ~ -4e6 m) keeps
millimetres. This module sits at the bottom of the scene package: it imports nothing of it.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..checks import shown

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


@dataclass(frozen=True)
class Frame:
    """A scene's local frame: world ``origin`` ``(x0, y0, z0)`` [m], float64.

    Its methods are the only world <-> local conversions of coordinates and heights: the
    subtraction (or addition) in float64, rounded once to float32 (local) or float64 (world).
    """

    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def to_local(self, x: Any, z: Any) -> tuple[np.ndarray, np.ndarray]:
        """World ``(x, z)`` [m] (any float dtype, same shapes) -> local float32 arrays, the
        subtraction done in float64."""
        x0, _, z0 = self.origin
        return _shifted(x, -x0, np.float32), _shifted(z, -z0, np.float32)

    def to_world(self, x: Any, z: Any) -> tuple[np.ndarray, np.ndarray]:
        """Local ``(x, z)`` [m] -> world float64 arrays."""
        x0, _, z0 = self.origin
        return _shifted(x, x0, np.float64), _shifted(z, z0, np.float64)

    def height_to_local(self, y: Any) -> np.ndarray:
        """World heights [m] -> local float32 (``y - y0`` in float64); NaN stays NaN."""
        return _shifted(y, -self.origin[1], np.float32)

    def height_to_world(self, y: Any) -> np.ndarray:
        """Local heights [m] -> world float32 (``y + y0`` in float64; a height float32 holds
        to 1 mm up to 16 km); NaN stays NaN."""
        return _shifted(y, self.origin[1], np.float32)

    def points_to_local(self, world: Any) -> np.ndarray:
        """(..., 3) world points [m] -> float32 local points (the mesh's vertices)."""
        return local32(world, np.asarray(self.origin, np.float64))

    def bounds_to_local(self, bounds: tuple) -> tuple[tuple[float, float], tuple[float, float]]:
        """World ``((xmin, zmin), (xmax, zmax))`` [m] -> the same in local coordinates."""
        x0, _, z0 = self.origin
        (a, b), (c, d) = bounds
        return (a - x0, b - z0), (c - x0, d - z0)

    @property
    def plan_origin(self) -> tuple[float, float]:
        """``(x0, z0)`` [m]: what world plan coordinates lose to become local ones (the
        offset objects are packed with, ``objects.pack(offset=)``)."""
        return self.origin[0], self.origin[2]

    @property
    def is_identity(self) -> bool:
        """Is the local frame the world frame (origin ``(0, 0, 0)``)?"""
        return not any(self.origin)

    @classmethod
    def for_points(cls, name: str, world: np.ndarray, spec: OriginSpec = "auto") -> Frame:
        """The frame of a scene whose (N, 3) float64 ``world`` points span its extent, with
        ``local_origin=spec``: ValueError beyond the coordinate limits, a
        :class:`CoordinatePrecisionWarning` when float32 loses more than the tolerance."""
        check_coordinates(name, world)
        frame = cls(resolve_origin(spec, world))
        check_coordinates(name, world, frame.origin)
        return frame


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


def check_precision(name: str, world: np.ndarray, local: np.ndarray, origin) -> None:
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
