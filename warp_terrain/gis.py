"""Frames for GIS users: easting/northing, azimuth and GeoParquet (the one place of each rule).

The scene's frame is right-handed with Y up (SPEC §1); on a georeferenced scene (one with a
``crs``: a DEM) world ``x`` is the easting and ``z`` the *negated* northing, in metres;
easting and northing are in the CRS's own linear unit (``scene.crs_unit_m`` metres each:
1 for UTM, 0.3048006 for US survey feet)::

    easting = x / crs_unit_m        northing = -z / crs_unit_m

A heading ψ (SPEC §1: the direction ``(cos ψ, sin ψ)`` in ``(x, z)``, from +X toward +Z) is
therefore, in ``(easting, northing)``, the direction ``(cos ψ, -sin ψ)``; an azimuth α
(degrees clockwise from north) is the direction ``(sin α, cos α)``. Hence::

    azimuth_deg = (heading_deg + 90) mod 360        heading_deg = azimuth_deg - 90

(heading 0 = +X = east = azimuth 90; heading -90 = -Z = north = azimuth 0; heading 90 = +Z =
south = azimuth 180). The relation is the frame's, so ``azimuth_deg`` is accepted on input for
any scene; tables show it (and easting/northing) only on georeferenced scenes.

GeoParquet (https://geoparquet.org, version :data:`GEOPARQUET_VERSION`): a ``geometry`` column
of WKB (ISO, little-endian) and the ``geo`` file metadata with the CRS as PROJJSON (made by
rasterio from the scene's ``crs``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The input column / argument that gives a heading as an azimuth [deg, clockwise from north].
AZIMUTH_FIELD = "azimuth_deg"
#: Columns a result table gains on a georeferenced scene (per position: see the tables).
GIS_UNITS: dict[str, str] = {"easting": "m", "northing": "m", AZIMUTH_FIELD: "deg"}
#: The GeoParquet version written, and the name of the geometry column.
GEOPARQUET_VERSION = "1.1.0"
GEOMETRY_COLUMN = "geometry"
#: WKB geometry type codes (ISO, 2D).
WKB_POINT, WKB_LINESTRING = 1, 2


def azimuth_from_heading(heading_deg: Any) -> np.ndarray:
    """Azimuth [deg, clockwise from north, in [0, 360)] of headings ψ [deg] (SPEC §1 frame
    on a georeferenced scene): ``(ψ + 90) mod 360``, computed in float64, float32 out."""
    a = np.mod(np.asarray(heading_deg, np.float64) + 90.0, 360.0).astype(np.float32)
    a[a >= 360.0] = 0.0  # a float64 just below 360 that rounds up in float32
    return a


def heading_from_azimuth(azimuth_deg: Any) -> np.ndarray:
    """Heading ψ [deg] (SPEC §1) of azimuths [deg, clockwise from north]: ``azimuth - 90``,
    computed in float64, float32 out (as every heading is)."""
    return (np.asarray(azimuth_deg, np.float64) - 90.0).astype(np.float32)


def easting_northing(x: Any, z: Any, unit_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """World ``(x, z)`` [m] -> ``(easting, northing)`` in CRS units of ``unit_m`` metres
    (:func:`crs_unit_of`), float64: ``(x, -z) / unit_m``."""
    x, z = np.asarray(x, np.float64), np.asarray(z, np.float64)
    if unit_m == 1.0:
        return x, -z
    return x / unit_m, -z / unit_m


def crs_unit_of(source: Any) -> float:
    """Metres per CRS unit of a scene (``crs_unit_m``) or a result (``provenance``
    ``crs_unit_m``, written only when it is not 1); 1.0 when neither says."""
    unit = getattr(source, "crs_unit_m", None)
    if unit is None:
        unit = (getattr(source, "provenance", None) or {}).get("crs_unit_m", 1.0)
    return float(unit)


def unit_label(unit_m: float) -> str:
    """The unit of easting/northing in a CRS of ``unit_m`` metres a unit: ``"m"``, or e.g.
    ``"0.3048006 m"`` (US survey feet), as table metadata and picture axes write it."""
    return "m" if unit_m == 1.0 else f"{unit_m:.7g} m"


def gis_units(unit_m: float, prefix: str = "") -> dict[str, str]:
    """:data:`GIS_UNITS` of the columns ``{prefix}easting`` ... in a CRS of ``unit_m``."""
    units = {**GIS_UNITS, "easting": unit_label(unit_m), "northing": unit_label(unit_m)}
    return {f"{prefix}{k}": u for k, u in units.items()}


def gis_columns(
    prefix: str, x: Any, z: Any, heading_deg: Any, unit_m: float = 1.0
) -> dict[str, np.ndarray]:
    """The georeferenced columns of one position: ``{prefix}easting``, ``{prefix}northing``
    (float64, CRS units of ``unit_m`` metres: metres for UTM) and ``{prefix}azimuth_deg``
    [deg] (float32)."""
    e, n = easting_northing(x, z, unit_m)
    return {
        f"{prefix}easting": e,
        f"{prefix}northing": n,
        f"{prefix}{AZIMUTH_FIELD}": azimuth_from_heading(heading_deg),
    }


def check_free(columns: Any, new: Any, where: str) -> None:
    """ValueError when a table's ``columns`` already hold one of the ``new`` GIS columns (a
    fleet's pass-through column named ``easting``, say)."""
    clash = [c for c in new if c in set(columns)]
    if clash:
        raise ValueError(
            f"{where}: column(s) {clash} are written by warp_terrain on a georeferenced scene; "
            "rename those pass-through columns"
        )


def wkb_points(x: Any, y: Any):
    """A pyarrow binary array of ISO WKB 2D points (little-endian, 21 bytes each) at
    ``(x, y)`` (float64, same length)."""
    x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
    rec = np.empty(len(x), np.dtype([("order", "u1"), ("type", "<u4"), ("x", "<f8"), ("y", "<f8")]))
    rec["order"], rec["type"], rec["x"], rec["y"] = 1, WKB_POINT, x, y
    return _binary(rec.tobytes(), np.arange(len(x) + 1, dtype=np.int64) * rec.itemsize)


def wkb_linestrings(x: np.ndarray, y: np.ndarray):
    """A pyarrow binary array of ISO WKB 2D line strings, one per row of (R, P) float64
    ``x``, ``y`` (P >= 2 vertices each)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    r, p = x.shape
    head = np.empty(r, np.dtype([("order", "u1"), ("type", "<u4"), ("n", "<u4")]))
    head["order"], head["type"], head["n"] = 1, WKB_LINESTRING, p
    body = np.stack([x, y], axis=-1).astype("<f8").reshape(r, 2 * p)
    rows = np.concatenate([head.view(np.uint8).reshape(r, head.itemsize),
                           body.view(np.uint8).reshape(r, 16 * p)], axis=1)  # fmt: skip
    return _binary(rows.tobytes(), np.arange(r + 1, dtype=np.int64) * rows.shape[1])


def _binary(data: bytes, offsets: np.ndarray):
    """A pyarrow (large_)binary array of the byte ranges ``offsets[i]:offsets[i+1]`` of
    ``data`` (large when the data passes 2 GiB)."""
    import pyarrow as pa

    large = offsets[-1] >= 2**31
    kind = pa.large_binary() if large else pa.binary()
    offs = offsets if large else offsets.astype(np.int32)
    return pa.Array.from_buffers(
        kind, len(offs) - 1, [None, pa.py_buffer(offs), pa.py_buffer(data)]
    )


def crs_projjson(crs: str) -> dict[str, Any]:
    """The PROJJSON object (a dict) of a CRS given as rasterio reads it ("EPSG:32616", WKT)."""
    from rasterio.crs import CRS

    return CRS.from_user_input(crs).to_dict(projjson=True)


@dataclass(frozen=True)
class Geometry:
    """A GeoParquet geometry column: ``wkb`` (a pyarrow binary array), its ``types``
    (GeoParquet names: "Point", "LineString"), the ``crs`` (rasterio's string) and the
    ``bbox`` ``(xmin, ymin, xmax, ymax)`` [m] of every geometry (``None`` for no rows)."""

    wkb: Any
    types: tuple[str, ...]
    crs: str
    bbox: tuple[float, float, float, float] | None

    @classmethod
    def points(cls, crs: str, easting: Any, northing: Any) -> Geometry:
        """Points at ``(easting, northing)`` [m] in ``crs``."""
        return cls(wkb_points(easting, northing), ("Point",), crs, _bbox(easting, northing))

    @classmethod
    def lines(cls, crs: str, easting: np.ndarray, northing: np.ndarray) -> Geometry:
        """Line strings, one per row of (R, P) ``easting``, ``northing`` [m], in ``crs``."""
        return cls(wkb_linestrings(easting, northing), ("LineString",), crs,
                   _bbox(easting, northing))  # fmt: skip

    def metadata(self) -> dict[str, Any]:
        """This column's entry of the ``geo`` file metadata."""
        return {
            "encoding": "WKB",
            "geometry_types": list(self.types),
            "crs": crs_projjson(self.crs),
            "edges": "planar",
            **({"bbox": list(self.bbox)} if self.bbox is not None else {}),
        }


def geo_metadata(columns: Mapping[str, Geometry], primary: str = GEOMETRY_COLUMN) -> bytes:
    """The GeoParquet ``geo`` file metadata (JSON bytes) of geometry ``columns``."""
    meta = {
        "version": GEOPARQUET_VERSION,
        "primary_column": primary,
        "columns": {name: g.metadata() for name, g in columns.items()},
    }
    return json.dumps(meta, allow_nan=False).encode()


def _bbox(x: Any, y: Any) -> tuple[float, float, float, float] | None:
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if x.size == 0:
        return None
    return (float(x.min()), float(y.min()), float(x.max()), float(y.max()))


def crs_label(crs: str, width: int = 40) -> str:
    """``crs`` for a label: as given up to ``width`` characters, else cut with "..."."""
    return crs if len(crs) <= width else crs[: width - 3] + "..."


def crs_of(source: Any) -> str | None:
    """The CRS a result or scene carries: ``scene.crs``, or ``provenance["crs"]``; ``None``
    when not georeferenced."""
    crs = getattr(source, "crs", None)
    if crs is None:
        crs = (getattr(source, "provenance", None) or {}).get("crs")
    return crs
