"""Objects from GIS files (SPEC §12): buildings as obstacles, tree points as trees.

Needs the ``[geo]`` extra (pyogrio, shapely, rasterio for the CRS and reprojection). The
frame is the one of ``warp_terrain/gis.py``: world ``x`` = easting, ``z`` = -northing, in
metres (CRS units times the CRS's metres a unit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import shown
from .records import Object, Obstacle, Tree

GEO_EXTRA = "pip install 'warp-terrain[geo]'"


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


def _value(fields: dict[str, np.ndarray], name: str | None, i: int, where: str) -> float | None:
    """Attribute ``name`` of feature ``i`` as a float [m or count], None when absent or null."""
    if not name or name not in fields:
        return None
    v = fields[name][i]
    if v is None or (isinstance(v, float) and math.isnan(v)) or v is np.ma.masked:
        return None
    try:
        return float(str(v).strip().removesuffix("m").strip()) if isinstance(v, str) else float(v)
    except ValueError:
        raise ValueError(f"{where}: {name} = {shown(v)} is not a number") from None


def _world(shapely, coords_geom, unit_m: float):
    """Geometries in (easting, northing) CRS units -> (x, z) = (E, -N) * unit_m [m]."""
    xy = shapely.get_coordinates(coords_geom)
    return shapely.set_coordinates(coords_geom, np.column_stack([xy[:, 0], -xy[:, 1]]) * unit_m)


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
) -> list[Object]:
    """Obstacles and trees from a GeoJSON, GeoPackage or Shapefile (anything GDAL reads).

    Polygons become :class:`Obstacle` s (a multipolygon one per part, in order; holes are
    dropped: a courtyard is not drivable ground), points :class:`Tree` s (a multipoint one per
    point); objects keep the file's order.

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
        The objects in world (x, z) = (easting, -northing) metres of ``target_crs``.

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
    unit_m = float(target.linear_units_factor[1])
    geoms = shapely.from_wkb(wkb)
    if source != target:
        xy = shapely.get_coordinates(geoms)
        xs, ys = transform(source, target, xy[:, 0], xy[:, 1])
        geoms = shapely.set_coordinates(geoms, np.column_stack([xs, ys]))
    geoms = _world(shapely, geoms, unit_m)
    attrs = _Attributes(
        height_attribute, levels_attribute, level_height, default_height,
        stem_attribute, default_stem_diameter,
    )  # fmt: skip
    out: list[Object] = []
    for i, g in enumerate(geoms):
        where = f"{path}: feature {i}"
        try:
            out += _objects_of(shapely, g, fields, i, where, repair, attrs)
        except (TypeError, ValueError) as e:
            msg = str(e)
            raise ValueError(msg if msg.startswith(where) else f"{where}: {msg}") from None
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


@dataclass(frozen=True)
class _Attributes:
    """:func:`read_objects`' attribute options, in its order."""

    height: str
    levels: str
    level_height: float
    default_height: float | None
    stem: str
    default_stem: float | None


def _objects_of(
    shapely, g, fields, i: int, where: str, repair: bool, a: _Attributes
) -> list[Object]:
    """The objects of feature ``i``'s geometry ``g`` (already in world metres)."""
    if g is None or shapely.is_empty(g):
        raise ValueError(f"{where}: has no geometry; drop it or give it a polygon or a point")
    kind = shapely.get_type_id(g)
    if kind in (0, 4):  # Point, MultiPoint
        stem = _value(fields, a.stem, i, where)
        stem = a.default_stem if stem is None else stem
        if stem is None:
            raise ValueError(f"{where}: a tree without {a.stem!r}; pass default_stem_diameter= [m]")
        height = _value(fields, a.height, i, where)
        return [Tree(float(x), float(z), stem, height) for x, z in shapely.get_coordinates(g)]
    if kind not in (3, 6):  # Polygon, MultiPolygon
        raise ValueError(f"{where}: is a {g.geom_type}; obstacles are polygons and trees points")
    if not shapely.is_valid(g):
        if not repair:
            raise ValueError(
                f"{where}: invalid polygon ({shapely.is_valid_reason(g)}); repair it "
                f"(repair=True uses shapely.make_valid)"
            )
        g = _polygonal(shapely, shapely.make_valid(g))
        if g is None:
            raise ValueError(f"{where}: invalid polygon that make_valid leaves without area")
    height = _value(fields, a.height, i, where)
    if height is None:
        levels = _value(fields, a.levels, i, where)
        height = a.default_height if levels is None else levels * a.level_height
    if height is None:
        raise ValueError(
            f"{where}: a building without {a.height!r} or {a.levels!r}; pass default_height= [m]"
        )
    parts = shapely.get_parts(g)
    return [Obstacle(np.asarray(p.exterior.coords)[:-1], height) for p in parts]


def _polygonal(shapely, g):
    """The polygons of a repaired geometry (a collection may add lines and points), or None."""
    polys = [p for p in shapely.get_parts(g) if shapely.get_type_id(p) in (3, 6)]
    polys = [q for p in polys for q in shapely.get_parts(p) if q.area > 0]
    return shapely.multipolygons(polys) if polys else None
