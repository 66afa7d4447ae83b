"""The vehicle record (#22): one table of a vehicle's fields, the fields of :class:`Vehicle`.

Each field of :class:`Vehicle` made with :func:`vehicle_field` is a row of the table
(:data:`VEHICLE_FIELDS`): its unit, doc, default-tank value, whether a fleet must give it, the
value that means "off", its lower bound, and its name and scale in the kernels. Everything
else reads the rows:

* :class:`warp_terrain.Fleet` (columns, checks, units) and :class:`warp_terrain.sweep.Routes`
  (their vehicle columns and checks);
* the map's vehicle: :class:`Vehicle` itself (``warp_terrain.Vehicle``,
  ``warp_terrain.mobility.Vehicle``);
* the kernels' inputs: ``FleetArrays`` (:data:`KERNEL_FLEET_FIELDS`, filled by
  ``schedules.fleet_arrays``, ``device_arrays.device_fleet``, the evaluator's host paths and
  ``transfer``) and ``RouteParams`` (``sweep/local.py``), converted by
  :meth:`VehicleField.to_kernel` (degrees -> radians).

The kernels' structs (``kernels/evaluate.py`` ``FleetArrays`` and ``Vehicle``,
``kernels/sweep.py`` ``RouteParams``) stay hand-written; tests/test_vehicle.py holds their
fields to the table, in its order.

**Off.** A limit that is off is ``inf`` (:data:`OFF`) on the public API: in a ``Vehicle``, a
``Fleet`` or ``Routes`` column and the kernels (a comparison with ``inf`` never trips).
``None`` given for a limit of a ``Vehicle``, ``Fleet`` or ``Routes`` is read as off (converted
at the edge; ``evaluate``'s fleet-wide ``max_pitch_deg=None`` keeps its meaning "the fleet's
own"); files write an off limit as null (Parquet, JSON), and a null read back is off.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from .checks import shown

#: Degrees to radians as the float32 every host path multiplies by (``np.radians`` of float32
#: rounds alike).
DEG_TO_RAD = np.float32(math.pi / 180.0)
#: The one public spelling of a limit that is off.
OFF = math.inf
#: The "off" of a SPEC §13 level field (``y_ref``, ``reach``, ``hull_height``): NaN, so that
#: a field that is off makes every comparison false in the kernels.
NAN = math.nan
#: The pose fields of a fleet (not the vehicle's: where it stands), in the kernels' order.
POSE_FIELDS = ("cx", "cz", "heading_deg")
#: Their units.
POSE_UNITS = {"cx": "m", "cz": "m", "heading_deg": "deg"}


@dataclass(frozen=True)
class VehicleField:
    """One row of the vehicle table.

    Attributes:
        name: the host name (``Vehicle`` attribute, ``Fleet`` / ``Routes`` column, file
            column), with its unit suffix where the unit is not metres (``max_pitch_deg``).
        unit: host unit (``m``, ``deg``).
        doc: what it is, one line.
        default: the default tank's value (``Routes``, ``warp-terrain sweep`` / ``map``) and,
            for a field a fleet need not give, every fleet's.
        required: a ``Fleet`` and a ``Vehicle`` must give it.
        off: the value that means "off" (``inf`` for a limit), or ``None``: it cannot be off.
        low, strict: the lower bound: ``> low`` (strict) or ``>= low``.
        kernel: its name in the kernels' structs (``FleetArrays``, ``Vehicle``, ``RouteParams``).
        scale: host -> kernel factor (``DEG_TO_RAD``: degrees to radians; ``inf`` stays ``inf``).
        frame: ``"height"`` for a world height (``y_ref``): the host loop's edge moves it to
            the scene's local frame with ``cx`` / ``cz`` (:data:`HEIGHT_FIELDS`,
            ``conversions.to_kernel``); ``None``: not a coordinate.
    """

    name: str
    unit: str
    doc: str
    default: float
    required: bool
    off: float | None
    low: float
    strict: bool
    kernel: str
    scale: float
    frame: str | None = None

    @property
    def rule(self) -> str:
        """The range rule in words: ``must be > 0 deg (inf = off)``."""
        off = "" if self.off is None else f" ({self.off} = off)"
        if self.low == -math.inf:
            return f"any height [{self.unit}]{off}"
        return f"must be {'>' if self.strict else '>='} {self.low:g} {self.unit}{off}"

    def is_off(self, a: np.ndarray) -> np.ndarray:
        """Where ``a`` is this field's "off" value (all False for a field that has none)."""
        if self.off is None:
            return np.zeros(np.shape(a), bool)
        return np.isnan(a) if math.isnan(self.off) else np.asarray(a) == self.off

    def finite(self, a: np.ndarray) -> np.ndarray:
        """Where ``a`` is finite, or off."""
        return np.isfinite(a) | self.is_off(a)

    def holds(self, a: np.ndarray) -> np.ndarray:
        """Where ``a`` keeps the range rule (off counts as kept; one pass over ``a`` unless the
        off value breaks the bound, as NaN does)."""
        ok = (a > self.low) if self.strict else (a >= self.low)
        off = self.off
        off_kept = off is None or off > self.low or (off == self.low and not self.strict)
        return ok if off_kept else ok | self.is_off(a)

    def given(self, value: Any) -> Any:
        """``value`` with ``None`` read as an optional field's default (for a limit: off)."""
        return self.default if value is None and not self.required else value

    def to_kernel(self, a: np.ndarray) -> np.ndarray:
        """Host values (float32) as the kernels take them (the float32 product)."""
        return a if self.scale == 1 else a * np.float32(self.scale)


def vehicle_field(
    unit: str,
    doc: str,
    default: float,
    *,
    required: bool = False,
    off: float | None = None,
    low: float = 0.0,
    strict: bool = False,
    kernel: str | None = None,
    scale: float = 1.0,
    frame: str | None = None,
) -> Any:
    """A :class:`Vehicle` field that is a row of the table (see :class:`VehicleField`); a
    ``required`` field has no default in ``Vehicle(...)``."""
    row = dict(unit=unit, doc=doc, default=default, required=required, off=off, low=low,
               strict=strict, kernel=kernel, scale=scale, frame=frame)  # fmt: skip
    if required:
        return field(metadata={"vehicle": row})
    return field(default=default, metadata={"vehicle": row})


@dataclass(frozen=True)
class Vehicle:
    """One vehicle type (SPEC §1, §9): the vehicle record, whose fields are the table of every
    vehicle field (a mobility map's vehicle; a fleet's or routes' columns are the same fields).

    A limit is off as ``inf`` (the default); ``None`` is read as off. ``name`` is a label for
    pictures and files (default: from the sizes).
    """

    length: float = vehicle_field("m", "hull length along the heading", 7.0, required=True,
                                  strict=True)  # fmt: skip
    width: float = vehicle_field("m", "hull width", 3.5, required=True, strict=True)
    clearance: float = vehicle_field(
        "m", "belly height above the track contact plane", 0.45, required=True
    )
    max_pitch_deg: float = vehicle_field("deg", "pitch limit (SPEC §9, TOO_STEEP)", OFF, off=OFF,
                                         strict=True, kernel="max_pitch", scale=DEG_TO_RAD)  # fmt: skip
    max_roll_deg: float = vehicle_field("deg", "roll limit (SPEC §9, TOO_STEEP)", OFF, off=OFF,
                                        strict=True, kernel="max_roll", scale=DEG_TO_RAD)  # fmt: skip
    override_diameter: float = vehicle_field(
        "m", "pushes over every tree of stem diameter <= this (SPEC §12, COLLISION)", 0.0
    )
    y_ref: float = vehicle_field(
        "m", "level: height of the ground the vehicle stands on, world (SPEC §13; nan = off: "
        "rays from the top)", NAN, off=NAN, low=-math.inf, frame="height",
    )  # fmt: skip
    reach: float = vehicle_field(
        "m", "how far above y_ref the rays start (SPEC §13; nan = length / 2)", NAN, off=NAN,
        strict=True,
    )  # fmt: skip
    hull_height: float = vehicle_field(
        "m", "hull height above the contact plane (SPEC §13 HEADROOM; nan = off)", NAN,
        off=NAN, strict=True,
    )  # fmt: skip
    name: str | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        if self.name is not None and not isinstance(self.name, str):
            raise TypeError(f"vehicle name must be a string, got {shown(self.name)}")
        for f in VEHICLE_FIELDS:
            value = f.given(getattr(self, f.name))
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise TypeError(
                    f"vehicle {self._name_or_sizes()}: field {f.name!r} must be a number "
                    f"[{f.unit}], got {shown(value)}"
                )
            a = np.float64(value)
            if not f.finite(a):
                raise ValueError(
                    f"vehicle {self._name_or_sizes()}: field {f.name!r} must be finite"
                    f"{'' if f.off is None else f' or {f.off} (off)'}, got {shown(value)}"
                )
            if not f.holds(a):
                raise ValueError(
                    f"vehicle {self._name_or_sizes()}: field {f.name!r} {f.rule}, got {shown(value)}"
                )
            object.__setattr__(self, f.name, value)

    def _name_or_sizes(self) -> str:
        try:
            return self.label
        except (TypeError, ValueError):  # a size that is not a number
            return repr(self.name) if self.name else "(unnamed)"

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        return f"{self.length:g} x {self.width:g} m, clearance {self.clearance:g} m"

    def as_dict(self) -> dict[str, Any]:
        """The fields as a file writes them: numbers as Python floats, a limit that is off as
        ``None`` (null)."""
        out = {}
        for k, v in asdict(self).items():
            if k in FIELDS and FIELDS[k].is_off(np.float64(v)):
                v = None
            out[k] = float(v) if isinstance(v, (int, float, np.number)) else v
        return out

    @classmethod
    def from_any(cls, v: Any) -> Vehicle:
        """A :class:`Vehicle`, or a dict of its fields (a null limit is off)."""
        if isinstance(v, Vehicle):
            return v
        if isinstance(v, dict):
            unknown = sorted(set(v) - {f.name for f in fields(cls)})
            if unknown:
                raise ValueError(
                    f"vehicle has unknown field(s) {unknown}; allowed: "
                    f"{[f.name for f in fields(cls)]}"
                )
            return cls(**v)
        raise TypeError(
            f"vehicle must be a warp_terrain.mobility.Vehicle or a dict of its fields "
            f"(length, width, clearance, ...), got {type(v).__name__}"
        )


#: The table: one row per vehicle field, in the order of :class:`Vehicle` and the kernels'
#: structs.
VEHICLE_FIELDS: tuple[VehicleField, ...] = tuple(
    VehicleField(name=f.name, **{**f.metadata["vehicle"],
                                 "kernel": f.metadata["vehicle"]["kernel"] or f.name})
    for f in fields(Vehicle) if "vehicle" in f.metadata
)  # fmt: skip
#: The rows by name.
FIELDS: dict[str, VehicleField] = {f.name: f for f in VEHICLE_FIELDS}
#: Fields a fleet must give, and those it may (their default otherwise).
REQUIRED_FIELDS = tuple(f.name for f in VEHICLE_FIELDS if f.required)
OPTIONAL_FIELDS = tuple(f.name for f in VEHICLE_FIELDS if not f.required)
#: Fields that can be off (today the SPEC §9 limits: off = inf, written as null in files).
OFF_FIELDS = tuple(f.name for f in VEHICLE_FIELDS if f.off is not None)
#: The limits (off = inf): ``max_pitch_deg``, ``max_roll_deg`` [deg], SPEC §9.
LIMIT_FIELDS = tuple(f.name for f in VEHICLE_FIELDS if f.off == OFF)
#: The default tank wherever a vehicle's size is not given (routes, ``warp-terrain sweep`` and
#: ``warp-terrain map``): hull length and width and belly clearance [m].
DEFAULT_TANK: dict[str, float] = {f.name: f.default for f in VEHICLE_FIELDS if f.required}
#: Unit of each fleet column: the pose's, then the vehicle's.
UNITS: dict[str, str] = {**POSE_UNITS, **{f.name: f.unit for f in VEHICLE_FIELDS}}
#: The kernels' ``FleetArrays`` fields, in order: the pose, then each row's kernel name.
KERNEL_FLEET_FIELDS = (*POSE_FIELDS, *(f.kernel for f in VEHICLE_FIELDS))
#: The host field each kernel input is made from (the pose's by their own name).
KERNEL_SOURCES: dict[str, str] = {
    **{k: k for k in POSE_FIELDS},
    **{f.kernel: f.name for f in VEHICLE_FIELDS},
}
#: Kernel inputs that are world heights (``y_ref``): moved to the scene's local frame where
#: ``cx`` / ``cz`` are (``conversions.WORLD_AXIS``; NaN stays NaN).
HEIGHT_FIELDS = tuple(f.kernel for f in VEHICLE_FIELDS if f.frame == "height")
#: The host -> kernel factor of each kernel input that is scaled (degrees -> radians).
KERNEL_SCALES: dict[str, float] = {f.kernel: f.scale for f in VEHICLE_FIELDS if f.scale != 1}

if list(fields(Vehicle))[len(REQUIRED_FIELDS) - 1].name != REQUIRED_FIELDS[-1]:
    raise AssertionError("the required vehicle fields come first (Vehicle's positional order)")


def kernel_columns(column: Callable[[str], np.ndarray]) -> dict[str, np.ndarray]:
    """The kernels' vehicle inputs (``FleetArrays`` / ``RouteParams`` names, kernel units) of
    the host columns ``column(name)`` gives (float32 arrays, or broadcastable); the world
    heights (:data:`HEIGHT_FIELDS`) as given: the host loop's edge moves them
    (``conversions.to_kernel``)."""
    return {f.kernel: f.to_kernel(column(f.name)) for f in VEHICLE_FIELDS}


def fields_doc() -> str:
    """The table as docstring lines: ``name [unit]: doc; rule``."""
    return "\n".join(
        f"        {f.name} [{f.unit}]: {f.doc}; {f.rule}"
        + ("" if f.required else f"; default {f.default}")
        for f in VEHICLE_FIELDS
    )


Vehicle.__doc__ += "\n    Attributes:\n" + fields_doc() + "\n        name: a label.\n"


def with_defaults(values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` (some vehicle fields, maybe ``None``) with every optional field given: a
    missing or ``None`` one is its default (for a limit: off)."""
    out = dict(values)
    for name in OPTIONAL_FIELDS:
        out[name] = FIELDS[name].given(out.get(name))
    return out
