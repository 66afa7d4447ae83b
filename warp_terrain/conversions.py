"""The host loop's edge (#15, #22): host columns as the kernels read them, and back.

Every host loop (:mod:`warp_terrain.executor`) converts its inputs here, once, on the way
in, and its outputs on the way out: world positions and heights [m] (float64) to the
scene's local float32 frame and back (the scene frame's float64 rule), the vehicle's fields
in the kernels' units (the vehicle table's scale: the pitch/roll limits in radians). The
CPU chunks, the CUDA host pipeline's pinned buffers, the sweep's routes and the mobility
map's lattice all call :func:`to_kernel` / :func:`to_host`, so they make the same bits.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .scene import shift_into
from .vehicle import FIELDS, HEIGHT_FIELDS, KERNEL_SOURCES

#: The kernels' fleet input columns (``FleetArrays``) and the host field each is made from
#: (the vehicle table's, :mod:`warp_terrain.vehicle`).
KERNEL_INPUTS = KERNEL_SOURCES

#: Fields in world coordinates [m] and the axis of ``local_origin`` each is shifted by: the
#: pose, the outputs' heights and the vehicle table's world heights (``y_ref``, SPEC §13:
#: NaN, off, stays NaN).
WORLD_AXIS = {"cx": 0, "y": 1, "heights": 1, "cz": 2, **{k: 1 for k in HEIGHT_FIELDS}}


def to_kernel(
    name: str, values: np.ndarray, origin: Sequence[float], out: np.ndarray | None = None
) -> np.ndarray:
    """Host column ``name`` as the kernels read it.

    * ``cx``, ``cz`` [m] (world, any float dtype) and heights ``y`` / ``heights`` / the
      vehicle's ``y_ref`` [m]:
      local float32 ``value - origin[axis]``, subtracted in float64 and rounded once
      (``Scene.to_local`` / ``Scene.height_to_local``'s bits);
    * a vehicle field the kernels read scaled (``max_pitch_deg``, ``max_roll_deg`` [deg]):
      the vehicle table's float32 product (``VehicleField.to_kernel``: ``value *
      DEG_TO_RAD``, ``np.radians``'s bits, and ``evaluate_device``'s);
    * any other field as it is.

    Args:
        origin: the scene's ``local_origin`` ``(x0, y0, z0)`` [m].
        out: where to write the column (e.g. a pinned buffer of the same shape); ``None``: a
            new array, or ``values`` itself where nothing changes.
    """
    if name in WORLD_AXIS:
        return _shifted(values, -float(origin[WORLD_AXIS[name]]), np.float32, out)
    field = FIELDS.get(name)
    if field is not None and field.scale != 1:
        if out is None:
            return field.to_kernel(values)
        return np.multiply(values, np.float32(field.scale), out=out)  # the same product
    if out is None:
        return values
    out[...] = values
    return out


def to_host(
    name: str, values: np.ndarray, origin: Sequence[float], out: np.ndarray | None = None
) -> np.ndarray:
    """A kernel output column back in the host's frame: local ``cx``, ``cz`` [m] -> world
    float64, heights ``y`` / ``heights`` [m] -> world float32 (``value + origin[axis]`` in
    float64: ``Scene.to_world`` / ``Scene.height_to_world``'s bits); anything else as it is.
    ``out`` as for :func:`to_kernel` (it may be ``values`` itself: in place)."""
    if name in WORLD_AXIS:
        dtype = np.float32 if WORLD_AXIS[name] == 1 else np.float64
        return _shifted(values, float(origin[WORLD_AXIS[name]]), dtype, out)
    if out is None:
        return values
    out[...] = values
    return out


def _shifted(a, d: float, dtype, out: np.ndarray | None) -> np.ndarray:
    """``a + d`` computed in float64, rounded once to ``out`` (or to a new contiguous
    ``dtype`` array: ``a`` itself when it already is one and ``d == 0``); with ``out`` and
    ``d == 0`` a plain copy (none when ``out`` is ``a``), so a zero shift never touches a
    value (``-0.0 + 0.0`` would be ``+0.0``)."""
    a = np.asarray(a)
    if out is None:
        if d == 0 and a.dtype == dtype:
            return np.ascontiguousarray(a)
        return shift_into(a, d, np.empty(a.shape, dtype))
    if d != 0:
        return shift_into(a, d, out)
    if out is not a:
        out[...] = a
    return out
