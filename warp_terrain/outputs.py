"""The per-vehicle outputs of the tables, as one table (:data:`OUTPUTS`): what
:class:`~warp_terrain.Result`, :class:`~warp_terrain.DeviceResult`, the result table's columns
and their units are made from. At the bottom of the import graph (the enums alone), so that the
fleet can refuse a pass-through column named like a result column."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import warp as wp

from .enums import Branch, Status


@dataclass(frozen=True)
class Output:
    """One per-vehicle output of the tables: a row of :data:`OUTPUTS`.

    Attributes:
        name: the field of :class:`Result`, :class:`DeviceResult` and the kernels' ``Outputs``.
        dtype: NumPy scalar type (float32 or int32).
        shape: the shape of one vehicle's value: ``()`` or ``(4,)`` (a corner each).
        unit: ``"m"``, ``"rad"``, or ``None`` for a code or a count (Arrow field metadata).
        doc: what it holds.
        columns: its columns in result tables and files (default: ``(name,)``).
        codes: the enum whose names a table shows instead of the codes (a category column).
    """

    name: str
    dtype: type
    shape: tuple[int, ...]
    unit: str | None
    doc: str
    columns: tuple[str, ...] = ()
    codes: type[IntEnum] | None = None

    @property
    def table_columns(self) -> tuple[str, ...]:
        return self.columns or (self.name,)

    @property
    def warp_dtype(self):
        """The Warp dtype of one vehicle's value (``vec4`` for four float32)."""
        scalar = {np.float32: wp.float32, np.int32: wp.int32}[self.dtype]
        return wp.vec4 if self.shape == (4,) else scalar

    def describe(self) -> str:
        """``(V, 4) float32 [m] ...``: the docstring line of this output."""
        shape = ", ".join(("V", *map(str, self.shape)))
        unit = f" [{self.unit}]" if self.unit else ""
        return f"({shape}{',' if len(self.shape) == 0 else ''}) {np.dtype(self.dtype)}{unit} {self.doc}"


#: The per-vehicle outputs, in order: the one list that :class:`Result`, :class:`DeviceResult`,
#: the result table's columns and units (:data:`RESULT_UNITS`) are made from. The kernels'
#: ``Outputs`` struct (kernels/evaluate.py) has the same fields (tests/test_outputs.py checks).
OUTPUTS: tuple[Output, ...] = (
    Output("heights", np.float32, (4,), "m",
           "corner heights h0..h3 (SPEC §1 ids); the previous pose or NaN where ``status`` "
           "is not OK.", columns=("h0", "h1", "h2", "h3")),
    Output("y", np.float32, (), "m", "centre height (h0+h1+h2+h3)/4."),
    Output("pitch", np.float32, (), "rad", "nose up positive."),
    Output("roll", np.float32, (), "rad", "left side up positive."),
    Output("status", np.int32, (), None, ":class:`Status` codes.", codes=Status),
    Output("branch", np.int32, (), None, ":class:`Branch` codes: which rule and case ran.",
           codes=Branch),
    Output("flags", np.int32, (), None, ":class:`Flags` bits."),
    Output("feature", np.int32, (), None,
           "index of the governing feature in ``scene.features``, -1 for none."),
    Output("rays", np.int32, (), None, "vertical rays cast for the vehicle."),
    Output("object", np.int32, (), None,
           "index of the first object (``scene.objects``) the footprint collides with "
           "(SPEC §12), -1 for none; reported whatever the status."),
)  # fmt: skip
#: Names of :data:`OUTPUTS`, in order.
OUTPUT_FIELDS = tuple(o.name for o in OUTPUTS)

#: Columns of the result table (:meth:`Result.to_pandas`) after the fleet's, with their units
#: (``None``: a code or a count). Parquet files carry them as Arrow field metadata ``unit``.
RESULT_UNITS: dict[str, str | None] = {c: o.unit for o in OUTPUTS for c in o.table_columns}
