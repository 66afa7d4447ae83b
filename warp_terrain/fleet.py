"""A fleet of vehicle configurations as a struct of arrays (SPEC §1)."""

from __future__ import annotations

import csv
import difflib
import os
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .checks import shown
from .executor import part_bounds, worker_pool
from .gis import AZIMUTH_FIELD, heading_from_azimuth
from .outputs import RESULT_UNITS
from .vehicle import (
    DEFAULT_TANK,  # noqa: F401 (the one default tank, imported from here too)
    FIELDS,
    LIMIT_FIELDS,  # noqa: F401 (the SPEC §9 limits, imported from here too)
    NAN,
    OFF,
    OFF_FIELDS,
    OPTIONAL_FIELDS,
    POSE_FIELDS,
    REQUIRED_FIELDS,
    UNITS,
    VEHICLE_FIELDS,
    with_defaults,
)

#: The fields every fleet has: the pose, then the vehicle's required fields (``vehicle.py``).
FLEET_FIELDS = (*POSE_FIELDS, *REQUIRED_FIELDS)
#: World positions stay float64 (UTM-size coordinates); scenes convert them to their local
#: float32 frame (``Scene.to_local``, #15). Every other field is float32.
POSITION_FIELDS = ("cx", "cz")
#: Fields this long or longer are checked on worker threads (NumPy releases the GIL).
PARALLEL_CHECK_MIN = 1 << 17


@dataclass(frozen=True)
class Fleet:
    """V tank configurations; each field has shape (V,) or (1,) (shared by all).

    Attributes:
        cx, cz: hull footprint centre [m], world coordinates, float64.
        heading_deg: heading ψ [deg], from +X toward +Z.
        length: hull length along the heading [m], > 0.
        width: hull width [m], > 0.
        clearance: belly height above the track contact plane [m], >= 0.
        max_pitch_deg, max_roll_deg: trafficability limits [deg] (SPEC §9); inf = off (``None``
            is read as off).
        override_diameter: trees of stem diameter <= this are pushed over [m], >= 0
            (SPEC §12; default 0: every tree collides).
        y_ref: level [m, world]: the height of the ground the vehicle stands on; its rays read
            the highest upward-facing surface at or below ``y_ref + reach`` (SPEC §13); NaN =
            off (rays from the top).
        reach: [m], > 0; NaN = ``length / 2``.
        hull_height: hull height above the contact plane [m], > 0 (SPEC §13 ``HEADROOM``);
            NaN = off.
        extra: other columns (ids, labels: any dtype, shape (V,) or (1,)), carried through
            to result tables and files unchanged.

    ``azimuth_deg=`` (a column ``azimuth_deg`` for :meth:`from_any`) gives the heading as an
    azimuth instead [deg, clockwise from north]: ``heading_deg = azimuth_deg - 90``
    (:mod:`warp_terrain.gis`); pass ``heading_deg=None`` with it. Both given is an error.
    """

    cx: np.ndarray
    cz: np.ndarray
    heading_deg: np.ndarray
    length: np.ndarray
    width: np.ndarray
    clearance: np.ndarray
    max_pitch_deg: np.ndarray
    max_roll_deg: np.ndarray
    override_diameter: np.ndarray
    y_ref: np.ndarray
    reach: np.ndarray
    hull_height: np.ndarray
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __init__(
        self,
        cx: Any,
        cz: Any,
        heading_deg: Any,
        length: Any,
        width: Any,
        clearance: Any,
        max_pitch_deg: Any = OFF,
        max_roll_deg: Any = OFF,
        override_diameter: Any = 0.0,
        y_ref: Any = NAN,
        reach: Any = NAN,
        hull_height: Any = NAN,
        *,
        extra: Mapping[str, Any] | None = None,
        azimuth_deg: Any = None,
    ) -> None:
        given = locals()  # the fields by the table's names (vehicle.py)
        values = {k: given[k] for k in (*POSE_FIELDS, *FIELDS)}
        values["azimuth_deg"] = azimuth_deg
        self._set_fields(resolve_azimuth(values), 1)
        self._set_extra(extra or {})

    def _set_fields(self, values: dict[str, Any], workers: int) -> None:
        """Convert and check every field, then set them. Long fields are checked in ranges on
        up to ``workers`` threads (the exact error, should a range fail, comes from the
        whole-field check)."""
        values = with_defaults(values)  # a missing or None optional field: its default (off)
        arrays = {name: numeric_column(name, v, workers=workers) for name, v in values.items()}
        sizes = {name: len(a) for name, a in arrays.items() if len(a) != 1}
        if len(set(sizes.values())) > 1:
            raise ValueError(
                "fleet fields have mismatched lengths "
                + ", ".join(f"{k}={n}" for k, n in sizes.items())
                + " (each must have the fleet's length or length 1)"
            )
        n = max(sizes.values(), default=1)
        if workers > 1 and n >= PARALLEL_CHECK_MIN:
            ranges = part_bounds(n, workers)
            tasks = [(k, a[lo:hi]) for k, a in arrays.items() for lo, hi in
                     (ranges if len(a) > 1 else [(0, 1)])]  # fmt: skip
            valid = all(worker_pool(workers).map(lambda t: field_valid(*t), tasks))
        else:
            valid = all(field_valid(k, a) for k, a in arrays.items())
        if not valid:  # name the field, the rule and the first bad vehicle
            for name, a in arrays.items():
                check_finite(name, a)
                check_rule(name, a)
        for name, a in arrays.items():
            object.__setattr__(self, name, a)

    def _set_extra(self, extra: Mapping[str, Any]) -> None:
        """Check and set the pass-through columns: 1-D, the fleet's length (or 1), and not
        named like a result column."""
        n = len(self)
        columns = {}
        for name, value in extra.items():
            a = np.asarray(value)
            a = a.reshape(1) if a.ndim == 0 else a
            if a.ndim != 1 or len(a) not in (1, n):
                raise ValueError(
                    f"fleet column {name!r} must be 1-D of the fleet's length {n} (or 1), "
                    f"got shape {a.shape}"
                )
            if name in RESULT_UNITS or name in UNITS:
                raise ValueError(
                    f"fleet column {name!r} has the name of a result or vehicle column"
                )
            columns[str(name)] = a
        object.__setattr__(self, "extra", columns)

    def __len__(self) -> int:
        return max(len(getattr(self, name)) for name in UNITS)

    @classmethod
    def from_any(cls, fleet: Any, workers: int = 1) -> Fleet:
        """A Fleet from a Fleet, a mapping of columns, or a pandas DataFrame; long columns are
        checked on up to ``workers`` threads."""
        if isinstance(fleet, Fleet):
            return fleet
        if hasattr(fleet, "columns") and hasattr(fleet, "to_numpy"):  # DataFrame
            # an empty (null) limit is off, as result files write it (``Result.to_pandas``)
            fleet = {
                c: fleet[c].to_numpy(np.float64, na_value=FIELDS[c].off)
                if c in OFF_FIELDS
                else fleet[c].to_numpy()
                for c in fleet.columns
            }
        if not isinstance(fleet, Mapping):
            raise TypeError(
                f"fleet must be a Fleet, a dict of columns or a DataFrame, got {type(fleet).__name__}"
            )
        if AZIMUTH_FIELD in fleet:  # the heading as an azimuth (resolve_azimuth)
            fleet = resolve_azimuth(dict(fleet))
        extra = {k: v for k, v in fleet.items() if k not in UNITS}
        for name in extra:  # a misspelt vehicle field would silently be ignored
            near = vehicle_field_like(name)
            if near:
                raise ValueError(
                    f"fleet column {name!r} is not a vehicle field; did you mean {near!r} "
                    f"[{UNITS[near]}]? (other columns, such as ids or labels, are carried "
                    f"through; vehicle fields: {list(UNITS)})"
                )
        missing = [k for k in FLEET_FIELDS if k not in fleet]
        if missing:
            raise ValueError(
                f"fleet is missing column(s) {missing}; required: {list(FLEET_FIELDS)} "
                f"({AZIMUTH_FIELD!r} may stand for 'heading_deg')"
            )
        values = {k: fleet[k] for k in FLEET_FIELDS + OPTIONAL_FIELDS if k in fleet}
        built = cls.__new__(cls)
        built._set_fields(values, workers)
        built._set_extra(extra)
        return built

    def field(self, name: str, start: int, stop: int) -> np.ndarray:
        """Vehicles [start, stop) of field ``name``, or the shared length-1 value."""
        a = getattr(self, name)
        return a if len(a) == 1 else a[start:stop]

    def to_dict(self) -> dict[str, np.ndarray]:
        """Columns broadcast to the fleet's length: the ``extra`` ones, then the vehicle's."""
        n = len(self)
        cols = {**self.extra, **{name: getattr(self, name) for name in UNITS}}
        return {k: np.broadcast_to(v, (n,)) for k, v in cols.items()}


def _stem(name: str) -> str:
    """A field name without its limit prefix and unit suffix: ``max_pitch_deg`` -> ``pitch``."""
    name = name.lower().strip().replace(" ", "_").replace("-", "_")
    for suffix in ("_deg", "_degrees", "_rad", "_radians", "_m"):
        name = name.removesuffix(suffix)
    return name.removeprefix("max_")


def vehicle_field_like(name: Any, fields: Any = UNITS) -> str | None:
    """The vehicle field (of ``fields``) a column name that is none looks like: a close
    spelling (``heding_deg``), or the same name without its unit or limit prefix (``heading``,
    ``pitch``, ``max_roll``, ``heading_rad``); ``None`` for names like nothing (``id``)."""
    key = str(name).lower()
    near = difflib.get_close_matches(key, list(fields), n=1, cutoff=0.75)
    if near:
        return near[0]
    same = [f for f in fields if _stem(f) == _stem(key)]
    return same[0] if same else None


def read_fleet_table(path: str | os.PathLike):
    """A fleet table file (``.csv``, or ``.parquet`` / ``.pq``) as a pandas DataFrame, for
    :meth:`Fleet.from_any`.

    A CSV row with more or fewer fields than its header is refused with its line number (pandas
    would take a longer first row's extra fields as an index and shift every column, so a
    length became a width without a word). Raises FileNotFoundError for a missing file and
    ValueError, naming the file, for one that cannot be read as a table.
    """
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"fleet file {str(path)!r} does not exist or is not a file")
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq"):
        raise ValueError(f"fleet file must be .csv or .parquet, got {shown(path.name)}")
    try:
        if suffix != ".csv":
            return pd.read_parquet(path)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", pd.errors.ParserWarning)
            table = pd.read_csv(path, index_col=False)
        if caught or table.isna().to_numpy().any():
            _check_csv_rows(path)  # say which line is ragged, if one is
        return table
    except pd.errors.EmptyDataError:
        raise ValueError(f"fleet file {str(path)!r} is empty (no header row)") from None
    except pd.errors.ParserError:
        _check_csv_rows(path)
        raise
    except Exception as e:  # pyarrow's errors (not a Parquet file, ...), bad bytes, I/O
        if str(path) in str(e):  # ours, from _check_csv_rows
            raise
        raise ValueError(f"fleet file {str(path)!r} cannot be read: {e}") from None


def _check_csv_rows(path: Path) -> None:
    """ValueError at the first CSV row whose field count differs from the header's."""
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, [])
        for row in reader:
            if row and len(row) != len(header):
                raise ValueError(
                    f"fleet file {str(path)!r} line {reader.line_num} has {len(row)} fields, "
                    f"the header has {len(header)} ({','.join(header)})"
                )


def corner_points(cx, cz, heading_deg, length, width) -> np.ndarray:
    """SPEC §1 corner positions (x, z) [m], ids 0 front-left, 1 front-right, 2 rear-left,
    3 rear-right: (V, 4, 2) float64 from (V,) or broadcastable inputs (heading in degrees)."""
    cx, cz, heading_deg, length, width = np.broadcast_arrays(
        *(np.asarray(a, np.float64) for a in (cx, cz, heading_deg, length, width))
    )
    psi = np.radians(heading_deg)
    fwd = np.stack([np.cos(psi), np.sin(psi)], -1)
    right = np.stack([-np.sin(psi), np.cos(psi)], -1)
    c = np.stack([cx, cz], -1)
    hl, hw = (length / 2)[..., None], (width / 2)[..., None]
    return np.stack(
        [c + hl * fwd - hw * right, c + hl * fwd + hw * right,
         c - hl * fwd - hw * right, c - hl * fwd + hw * right], -2,
    )  # fmt: skip


def numeric_field(
    name: str, value: Any, owner: str = "fleet", off_ok: tuple[str, ...] = OFF_FIELDS
) -> np.ndarray:
    """A scalar or 1-D numeric column as contiguous float32 (float64 for ``POSITION_FIELDS``),
    length >= 1, all finite.

    ``owner`` ("fleet", "route") names the container in errors; fields in ``off_ok`` may be
    their "off" value (+inf for a limit).
    """
    a = numeric_column(name, value, owner)
    check_finite(name, a, owner, off_ok)
    return a


def numeric_column(name: str, value: Any, owner: str = "fleet", workers: int = 1) -> np.ndarray:
    """:func:`numeric_field` without the finiteness check: shape, dtype, length >= 1; a long
    column that needs converting is converted in ranges on up to ``workers`` threads."""
    a = np.asarray(value)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ValueError(f"{owner} field {name!r} must be a scalar or 1-D, got shape {a.shape}")
    if a.dtype == object or not (
        np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)
    ):
        raise TypeError(f"{owner} field {name!r} must be numeric, got dtype {a.dtype}")
    if len(a) == 0:
        raise ValueError(f"{owner} field {name!r} is empty")
    dtype = np.float64 if name in POSITION_FIELDS else np.float32
    if a.dtype == dtype and a.flags.c_contiguous:
        return a
    if workers <= 1 or len(a) < PARALLEL_CHECK_MIN:
        return np.ascontiguousarray(a, dtype)
    out = np.empty(len(a), dtype)
    list(worker_pool(workers).map(lambda r: np.copyto(out[r[0]:r[1]], a[r[0]:r[1]],
                                                      casting="unsafe"),
                                  part_bounds(len(a), workers)))  # fmt: skip
    return out


def finite_ok(name: str, a: np.ndarray, off_ok: tuple[str, ...] = OFF_FIELDS) -> np.ndarray:
    """Where ``a`` is finite (or off, for the fields of ``off_ok``)."""
    if name in off_ok:
        return FIELDS[name].finite(a)
    return np.isfinite(a)


def check_finite(
    name: str, a: np.ndarray, owner: str = "fleet", off_ok: tuple[str, ...] = OFF_FIELDS
) -> None:
    check_field(name, a, finite_ok(name, a, off_ok), "must be finite (no NaN or inf)", owner)


#: The range rule of each vehicle field (the table's, SPEC §1, §9): where it holds, and what
#: it says; the pose fields have none beyond being finite.
FIELD_RULES: dict[str, tuple[Callable[[np.ndarray], np.ndarray], str]] = {
    f.name: (f.holds, f.rule) for f in VEHICLE_FIELDS
}


def check_rule(name: str, a: np.ndarray) -> None:
    """ValueError where field ``name`` breaks its :data:`FIELD_RULES` rule."""
    if name in FIELD_RULES:
        holds, what = FIELD_RULES[name]
        check_field(name, a, holds(a), what)


def field_valid(name: str, a: np.ndarray) -> bool:
    """Whether every value of fleet field ``name`` (or a range of it) is finite and keeps its
    rule: the fast check (no index of the first bad value)."""
    if not finite_ok(name, a).all():
        return False
    return name not in FIELD_RULES or bool(FIELD_RULES[name][0](a).all())


def check_field(name: str, a: np.ndarray, ok: np.ndarray, what: str, owner: str = "fleet") -> None:
    """Raise ValueError naming the field, the rule and the first offending entry."""
    if not np.all(ok):
        bad = np.flatnonzero(~np.asarray(ok))
        item = "vehicle" if owner == "fleet" else owner
        raise ValueError(
            f"{owner} field {name!r} {what}: {len(bad)} bad value(s), first {item} "
            f"{int(bad[0])} = {shown(a[bad[0]])}"
        )


def resolve_azimuth(values: dict[str, Any], owner: str = "fleet") -> dict[str, Any]:
    """``values`` (a fleet's or routes' fields) with an :data:`AZIMUTH_FIELD` entry replaced
    by the ``heading_deg`` it means; a ``None`` entry counts as absent. ValueError when both
    are given (``owner`` names the container), or when the azimuth is not finite."""
    az = values.pop(AZIMUTH_FIELD, None)
    if az is None:
        return values
    if values.get("heading_deg") is not None:
        raise ValueError(
            f"{owner} has both 'heading_deg' and '{AZIMUTH_FIELD}': give one (azimuth_deg = "
            "heading_deg + 90, clockwise from north; heading_deg from +X toward +Z, SPEC §1)"
        )
    a = numeric_column(AZIMUTH_FIELD, az, owner)
    check_finite(AZIMUTH_FIELD, a, owner, off_ok=())
    values["heading_deg"] = heading_from_azimuth(a)
    return values
