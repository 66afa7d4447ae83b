"""Arrays handed to the device path (``evaluate_device``, ``ray_heights_device``) and tensors
handed to the host path: ``wp.array``, or anything with ``__dlpack__`` (torch, JAX, CuPy, NumPy).

* :func:`device_array`: zero-copy ``wp.array`` of a device array (initialising Warp first, so
  it works as the first call of a process).
* :func:`as_float32`: that array as float32, cast (and scaled) on its device by one kernel when
  it holds another numeric dtype — a copy, made only then.
* :func:`host_array`: a tensor as a NumPy array (zero-copy on the CPU, else one download), for
  the host path.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np
import warp as wp

from .fleet import FLEET_FIELDS, check_rule, numeric_field, vehicle_field_like
from .kernels.convert import scale_to_float32_kernel
from .vehicle import FIELDS, POSE_FIELDS, VEHICLE_FIELDS
from .warp_init import init as init_warp


def is_scalar(value: Any) -> bool:
    """A Python/NumPy number (or 0-d NumPy array): broadcast as a length-1 column."""
    return isinstance(value, (numbers.Number, np.generic)) or (
        isinstance(value, np.ndarray) and value.ndim == 0
    )


def device_array(name: str, value: Any) -> wp.array:
    """``value`` as a ``wp.array`` without a copy: a ``wp.array`` as is, else through DLPack.

    Raises ``TypeError`` naming ``name`` for anything else.
    """
    if isinstance(value, wp.array):
        return value
    if hasattr(value, "__dlpack__"):
        init_warp()  # wp.from_dlpack needs the runtime (quiet; no-op once initialised)
        return wp.from_dlpack(value)
    raise TypeError(
        f"{name} must be a wp.array, a DLPack tensor (torch, JAX, NumPy) or a number, "
        f"got {type(value).__name__}"
    )


def as_float32(name: str, a: wp.array, scale: float = 1.0) -> wp.array:
    """``a`` (any numeric dtype, any shape) as float32 times ``scale``, on ``a``'s device.

    float32 with ``scale == 1`` is returned as is; anything else is a new array written by
    ``kernels/convert.py`` (strided input is read in place; nothing goes through the host).
    """
    if not (wp.types.type_is_float(a.dtype) or wp.types.type_is_int(a.dtype)):
        raise ValueError(f"{name} must hold numbers, got dtype {wp.types.type_repr(a.dtype)}")
    if a.dtype == wp.float32 and scale == 1.0:
        return a

    flat = a if a.ndim == 1 else a.flatten()  # flatten needs a contiguous array
    out = wp.empty(flat.shape[0], dtype=float, device=a.device)
    wp.launch(
        scale_to_float32_kernel,
        dim=flat.shape[0],
        inputs=[flat, float(np.float32(scale))],
        outputs=[out],
        device=a.device,
    )
    return out if a.ndim == 1 else out.reshape(a.shape)


def host_array(value: Any) -> Any:
    """A tensor (``__dlpack__``) or ``wp.array`` as a NumPy array; anything else unchanged.

    CPU tensors are viewed without a copy; device tensors are downloaded once.
    """
    if isinstance(value, np.ndarray) or not hasattr(value, "__dlpack__"):
        return value
    if isinstance(value, wp.array):
        return value.numpy()
    try:
        return np.from_dlpack(value)
    except (BufferError, RuntimeError, TypeError, ValueError):
        return device_array("array", value).numpy()  # on a GPU: one copy to the host


#: Fields of a device fleet (:func:`evaluate_device`): those of :func:`evaluate`.
DEVICE_FLEET_FIELDS = (*POSE_FIELDS, *FIELDS)


def device_fleet(fleet: Mapping[str, Any]) -> dict[str, wp.array]:
    """The kernels' fleet arrays (``vehicle.KERNEL_FLEET_FIELDS``: the pose, then the vehicle's
    fields in kernel units, ``max_pitch``/``max_roll`` [rad]; float32, length V or 1, one
    device) of a :func:`~warp_terrain.evaluate_device` fleet; a missing optional field is its
    default (a limit: off)."""
    if not isinstance(fleet, Mapping):
        raise TypeError(f"fleet must be a dict of device arrays, got {type(fleet).__name__}")
    unknown = [k for k in fleet if k not in DEVICE_FLEET_FIELDS]
    if unknown:
        hints = {k: vehicle_field_like(k, DEVICE_FLEET_FIELDS) for k in unknown}
        hint = "".join(f"; did you mean {v!r} for {k!r}?" for k, v in hints.items() if v)
        raise ValueError(
            f"fleet has unknown field(s) {unknown}{hint} allowed: {list(DEVICE_FLEET_FIELDS)} "
            "(the limits are in degrees, inf = off)"
        )
    missing = [k for k in FLEET_FIELDS if k not in fleet]
    if missing:
        raise ValueError(f"fleet is missing field(s) {missing}; required: {list(FLEET_FIELDS)}")
    given = {k: device_array(f"fleet field {k!r}", v) for k, v in fleet.items() if not is_scalar(v)}
    if not given:
        raise ValueError("fleet has no array field: the call runs on the device of its arrays")
    dev = next(iter(given.values())).device
    n = max(a.shape[0] for a in given.values())
    arrays = {}
    for k, a in given.items():
        if a.ndim != 1 or a.shape[0] not in (1, n) or a.device != dev:
            raise ValueError(
                f"fleet field {k!r} must be a 1-D array of length {n} or 1 on {dev}, "
                f"got shape {a.shape} on {a.device}"
            )
        scale = FIELDS[k].scale if k in FIELDS else 1.0
        arrays[k] = as_float32(f"fleet field {k!r}", a, scale)
    for k, v in fleet.items():
        if k not in given:  # a number: checked, then one float32 on the device
            a = numeric_field(k, v)
            check_rule(k, a)
            a = FIELDS[k].to_kernel(a) if k in FIELDS else a  # cx, cz come float64: cast
            arrays[k] = wp.array(a, dtype=float, device=dev)
    for f in VEHICLE_FIELDS:  # by the kernels' names; an optional field missing: its default
        if f.name not in arrays:
            a = np.array([f.default], np.float32)
            arrays[f.name] = wp.array(f.to_kernel(a), dtype=float, device=dev)
        arrays[f.kernel] = arrays.pop(f.name)
    return arrays
