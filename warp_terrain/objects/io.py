"""Objects from GIS files (SPEC §12): buildings as obstacles, tree points as trees.

Needs the ``[geo]`` extra (pyogrio, shapely, rasterio for the CRS and reprojection). The
frame is the one of ``warp_terrain/gis.py``: world ``x`` = easting, ``z`` = -northing, in
metres (CRS units times the CRS's metres a unit). The file is read into columns with
vectorised shapely calls (no Python loop over features but for repaired ones) and checked
by :meth:`ObjectsHost.from_arrays`, so a file of a million objects reads in seconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..checks import shown
from .records import ObjectKind, ObjectsHost

GEO_EXTRA = "pip install 'warp-terrain[geo]'"
#: shapely geometry type ids
_POINT, _POLYGON, _MULTIPOINT, _MULTIPOLYGON = 0, 3, 4, 6


def _geo_modules():
    """pyogrio, shapely and rasterio's CRS and transform, or an ImportError saying what to
    install."""
    try:
        import pyogrio
        import shapely
        from rasterio.crs import CRS
        from rasterio.warp import transform
    except ImportError as e:
        raise ImportError(f"read_objects needs {e.name}: {GEO_EXTRA}") from None
    return pyogrio, shapely, CRS, transform


def read_objects(
    path: str | Path,
    crs: str | None = None,
    *,
    height_attribute: str = "height",
    levels_attribute: str = "building:levels",
    level_height: float = 3.0,
    default_height: float | None = None,
    stem_attribute: str = "stem_diameter",
    default_stem_diameter: float | None = None,
    target_crs: str | None = None,
    layer: str | int | None = None,
    repair: bool = True,
) -> ObjectsHost:
    """Obstacles and trees from a GeoJSON, GeoPackage or Shapefile (anything GDAL reads).

    Polygons become obstacles (a multipolygon one per part, in order; holes are dropped: a
    courtyard is not drivable ground), points trees (a multipoint one per point); objects
    keep the file's order.

    Args:
        path: the file.
        crs: the file's CRS when it names none ("EPSG:32633", WKT); a file without a CRS is
            refused unless it is given, and a file whose CRS differs from it too.
        height_attribute: obstacle height [m] attribute (also a tree's height, optional).
        levels_attribute, level_height: else the height is levels x ``level_height`` [m].
        default_height: else this [m]; without it a building with neither is refused.
        stem_attribute: tree stem diameter [m] attribute; else ``default_stem_diameter``.
        target_crs: reproject into this CRS (a projected one; default: the file's CRS).
        layer: the layer of a multi-layer file (GeoPackage); default its first.
        repair: repair invalid polygons with ``shapely.make_valid``; False refuses them.

    Returns:
        The objects as :class:`ObjectsHost` columns (iterate it, or ``.objects()``, for the
        :class:`Obstacle` / :class:`Tree` records) in world (x, z) = (easting, -northing)
        metres of ``target_crs``.

    Raises:
        ValueError: naming the file and the feature index: no CRS, an invalid or empty
            geometry, a line, a missing height or stem diameter, or an object SPEC §12 refuses.
    """
    pyogrio, shapely, CRS, transform = _geo_modules()
    meta, _, wkb, columns = pyogrio.raw.read(str(path), layer=layer)
    fields = dict(zip(meta["fields"], columns, strict=True))
    source = _source_crs(CRS, meta.get("crs"), crs, path)
    target = source if target_crs is None else CRS.from_user_input(target_crs)
    if target.is_geographic:
        raise ValueError(
            f"{path}: CRS {target.to_string()} is geographic (degrees); pass "
            f"target_crs= a projected CRS in metres (e.g. the UTM zone of the area)"
        )
    geoms = shapely.from_wkb(wkb)
    n = len(geoms)

    def refuse(bad: np.ndarray, text: str) -> None:
        if np.any(bad):
            raise ValueError(f"{path}: feature {int(np.argmax(bad))}: {text}")

    kind = shapely.get_type_id(geoms)
    refuse(shapely.is_missing(geoms) | shapely.is_empty(geoms), "has no geometry; drop it or "
           "give it a polygon or a point")  # fmt: skip
    polygonal, points = (
        np.isin(kind, (_POLYGON, _MULTIPOLYGON)),
        np.isin(kind, (_POINT, _MULTIPOINT)),
    )
    if not np.all(polygonal | points):
        i = int(np.argmax(~(polygonal | points)))
        raise ValueError(f"{path}: feature {i}: is a {geoms[i].geom_type}; obstacles are "
                         f"polygons and trees points")  # fmt: skip
    geoms = _repaired(shapely, geoms, polygonal, repair, path)
    height = _column(fields, height_attribute, n, path)
    levels = _column(fields, levels_attribute, n, path) * level_height
    height = np.where(np.isnan(height) & polygonal, levels, height)
    if default_height is not None:
        height = np.where(np.isnan(height) & polygonal, float(default_height), height)
    refuse(polygonal & np.isnan(height), f"a building without {height_attribute!r} or "
           f"{levels_attribute!r}; pass default_height= [m]")  # fmt: skip
    stem = _column(fields, stem_attribute, n, path)
    if default_stem_diameter is not None:
        stem = np.where(np.isnan(stem), float(default_stem_diameter), stem)
    refuse(points & np.isnan(stem), f"a tree without {stem_attribute!r}; pass "
           "default_stem_diameter= [m]")  # fmt: skip

    # one object a polygon part or a point, in file order
    parts, feature = shapely.get_parts(geoms, return_index=True)
    unit_m = float(target.linear_units_factor[1])
    xy, vertex_part = shapely.get_coordinates(
        shapely.get_exterior_ring(np.where(polygonal[feature], parts, None)), return_index=True
    )
    obstacle_parts = np.flatnonzero(polygonal[feature])
    counts = np.bincount(vertex_part, minlength=len(parts))[obstacle_parts]
    tree_parts = np.flatnonzero(points[feature])
    tree_xy = shapely.get_coordinates(parts[tree_parts])
    xy, tree_xy = (_world(transform, source, target, a, unit_m) for a in (xy, tree_xy))
    host_kind = np.where(points[feature], ObjectKind.TREE, ObjectKind.OBSTACLE)
    return ObjectsHost.from_arrays(
        np.concatenate([[0], np.cumsum(counts)]), xy, height[feature[obstacle_parts]],
        tree_xy, stem[feature[tree_parts]], tree_height=height[feature[tree_parts]],
        kind=host_kind, name=lambda i: f"{path}: feature {int(feature[i])}",
    )  # fmt: skip


def _world(transform, source, target, xy: np.ndarray, unit_m: float) -> np.ndarray:
    """(n, 2) (easting, northing) in ``source`` -> world (x, z) [m] in ``target``."""
    if len(xy) and source != target:
        xs, ys = transform(source, target, xy[:, 0], xy[:, 1])
        xy = np.column_stack([xs, ys])
    return np.asarray(xy, np.float64).reshape(-1, 2) * [unit_m, -unit_m]


def _column(fields: dict[str, np.ndarray], name: str | None, n: int, path) -> np.ndarray:
    """Attribute ``name`` as (n,) float64, NaN where absent or null; strings such as "12" or
    "12 m" are read as numbers, anything else refused naming the feature."""
    if not name or name not in fields:
        return np.full(n, np.nan)
    col = fields[name]
    if col.dtype.kind in "fiu":
        return col.astype(np.float64)
    out = np.full(n, np.nan)
    for i, v in enumerate(col):
        if v is None or (isinstance(v, float) and np.isnan(v)):
            continue
        try:
            text = str(v).strip()
            out[i] = float(text[:-1] if text.endswith("m") else text)
        except ValueError:
            raise ValueError(f"{path}: feature {i}: {name} = {shown(v)} is not a number") from None
    return out


def _source_crs(CRS, file_crs: str | None, crs: str | None, path) -> Any:
    """The file's CRS, or ``crs`` when the file names none; refused when neither or they differ."""
    if file_crs is None and crs is None:
        raise ValueError(
            f"{path}: the file has no CRS; pass crs= the CRS of its coordinates "
            f"(e.g. crs='EPSG:32633')"
        )
    if file_crs is None:
        return CRS.from_user_input(crs)
    found = CRS.from_user_input(file_crs)
    if crs is not None and CRS.from_user_input(crs) != found:
        raise ValueError(
            f"{path}: the file's CRS is {found.to_string()}, crs= says {crs}; drop crs= "
            f"(it is for files without one) or fix the file"
        )
    return found


def _repaired(shapely, geoms: np.ndarray, polygonal: np.ndarray, repair: bool, path) -> np.ndarray:
    """``geoms`` with every invalid polygon repaired by ``shapely.make_valid`` (its polygonal
    parts as one multipolygon), or refused naming the feature when ``repair`` is False."""
    invalid = np.flatnonzero(polygonal & ~shapely.is_valid(geoms))
    if len(invalid) and not repair:
        i = int(invalid[0])
        raise ValueError(
            f"{path}: feature {i}: invalid polygon ({shapely.is_valid_reason(geoms[i])}); "
            f"repair it (repair=True uses shapely.make_valid)"
        )
    geoms = geoms.copy()
    for i in invalid:
        fixed = shapely.make_valid(geoms[i])
        polys = [p for p in shapely.get_parts(fixed) if shapely.get_type_id(p) in (3, 6)]
        polys = [q for p in polys for q in shapely.get_parts(p) if q.area > 0]
        if not polys:
            raise ValueError(f"{path}: feature {i}: invalid polygon that make_valid leaves "
                             f"without area")  # fmt: skip
        geoms[i] = shapely.multipolygons(polys)
    return geoms
