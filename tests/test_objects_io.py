"""read_objects (#24): GeoJSON / GeoPackage / Shapefile with a CRS -> obstacles and trees in
the frame of warp_terrain/gis.py (x = easting, z = -northing, metres)."""

from __future__ import annotations

import numpy as np
import pytest

import warp_terrain as wt

pyogrio = pytest.importorskip("pyogrio")
shapely = pytest.importorskip("shapely")
rasterio_warp = pytest.importorskip("rasterio.warp")

UTM = "EPSG:32633"
E0, N0 = 500_000.0, 5_000_000.0
SQUARE = shapely.Polygon([(E0, N0), (E0 + 10, N0), (E0 + 10, N0 + 8), (E0, N0 + 8)])
ELL = shapely.Polygon(
    [(E0 + 20, N0), (E0 + 30, N0), (E0 + 30, N0 + 4), (E0 + 24, N0 + 4), (E0 + 24, N0 + 9), (E0 + 20, N0 + 9)]
)  # fmt: skip


def write(path, geoms, crs=UTM, driver=None, **fields):
    """``geoms`` (shapely) with float attribute columns ``fields`` (NaN: null) to ``path``."""
    names = list(fields)
    pyogrio.raw.write(
        str(path), shapely.to_wkb(np.array(geoms, dtype=object)),
        [np.asarray(fields[k], np.float64) for k in names], names, crs=crs, driver=driver,
        geometry_type="Unknown",
    )  # fmt: skip
    return path


def city(path, **kw):
    geoms = [SQUARE, ELL, shapely.Point(E0 + 5, N0 + 20), shapely.Point(E0 + 6, N0 + 21)]
    return write(
        path, geoms, height=[12.0, np.nan, np.nan, 15.0], levels=[np.nan, 4.0, np.nan, np.nan],
        stem=[np.nan, np.nan, 0.4, np.nan], **kw,
    )  # fmt: skip


def read(path, **kw):
    return list(
        wt.read_objects(
            path, levels_attribute="levels", stem_attribute="stem", default_stem_diameter=0.25, **kw
        )
    )


@pytest.mark.parametrize(("name", "driver"), [("city.geojson", "GeoJSON"), ("city.gpkg", "GPKG")])
def test_round_trip_with_a_crs(tmp_path, name, driver):
    objs = read(city(tmp_path / name, driver=driver))
    assert [o.kind for o in objs] == ["obstacle", "obstacle", "tree", "tree"]
    square, ell, t0, t1 = objs
    assert square.height == 12.0 and ell.height == 4 * 3.0  # building:levels x 3 m
    # x = easting, z = -northing (gis.py), the closing vertex dropped
    got = np.array(square.footprint)
    np.testing.assert_allclose(got, np.array(SQUARE.exterior.coords)[:-1] * [1, -1])
    assert shapely.Polygon(ell.footprint).area == pytest.approx(ELL.area)
    assert (t0.cx, t0.cz, t0.stem_diameter, t0.height) == (E0 + 5, -(N0 + 20), 0.4, None)
    assert (t1.stem_diameter, t1.height) == (0.25, 15.0)  # the default stem, its height


def test_reprojected_into_the_target_crs(tmp_path):
    path = city(tmp_path / "city.gpkg", driver="GPKG")
    objs = read(path, target_crs="EPSG:32634")
    e, n = rasterio_warp.transform(UTM, "EPSG:32634", [E0 + 5], [N0 + 20])
    assert objs[2].cx == pytest.approx(e[0], abs=1e-6) and objs[2].cz == pytest.approx(
        -n[0], abs=1e-6
    )
    assert abs(objs[2].cx - (E0 + 5)) > 1000  # another zone: really moved
    # feet: x and z in metres whatever the CRS unit (EPSG:2263, US survey feet)
    feet = write(tmp_path / "ft.gpkg", [shapely.Point(1000.0, 2000.0)], crs="EPSG:2263", stem=[0.3])
    (tree,) = wt.read_objects(feet, stem_attribute="stem")
    assert tree.cx == pytest.approx(1000.0 * 0.3048006096, rel=1e-9)
    with pytest.raises(ValueError, match="is geographic \\(degrees\\); pass target_crs="):
        read(path, target_crs="EPSG:4326")


def test_a_file_without_a_crs_is_refused_unless_crs_is_given(tmp_path):
    with pytest.warns(UserWarning, match="'crs' was not provided"):
        path = write(tmp_path / "nocrs.shp", [SQUARE], crs=None, height=[5.0])
    with pytest.raises(ValueError, match=r"nocrs.shp: the file has no CRS; pass crs="):
        wt.read_objects(path)
    (o,) = wt.read_objects(path, crs=UTM).objects()
    assert o.height == 5.0
    with pytest.raises(ValueError, match="the file's CRS is EPSG:32633, crs= says EPSG:32634"):
        wt.read_objects(city(tmp_path / "c.gpkg", driver="GPKG"), crs="EPSG:32634")


def test_bad_features_are_named_by_index(tmp_path):
    bowtie = shapely.Polygon([(E0, N0), (E0 + 4, N0 + 4), (E0 + 4, N0), (E0, N0 + 4)])
    path = write(
        tmp_path / "bad.gpkg", [SQUARE, SQUARE, bowtie], driver="GPKG", height=[3.0, 3.0, 3.0]
    )
    with pytest.raises(
        ValueError, match=r"bad.gpkg: feature 2: invalid polygon \(Self-intersection"
    ):
        wt.read_objects(path, repair=False)
    objs = list(wt.read_objects(path))  # repaired: the bow tie's two triangles
    assert len(objs) == 4 and sum(
        shapely.Polygon(o.footprint).area for o in objs[2:]
    ) == pytest.approx(8.0)
    line = write(
        tmp_path / "line.gpkg",
        [SQUARE, shapely.LineString([(E0, N0), (E0 + 1, N0)])],
        driver="GPKG",
        height=[3.0, 3.0],
    )
    with pytest.raises(
        ValueError, match="line.gpkg: feature 1: is a LineString; obstacles are polygons"
    ):
        wt.read_objects(line)
    nohigh = write(tmp_path / "nh.gpkg", [SQUARE, SQUARE], driver="GPKG", height=[3.0, np.nan])
    with pytest.raises(
        ValueError,
        match=r"feature 1: a building without 'height' or 'building:levels'; pass default_height=",
    ):
        wt.read_objects(nohigh)
    assert wt.read_objects(nohigh, default_height=7.0).height[1] == 7.0
    neg = write(tmp_path / "neg.gpkg", [SQUARE, SQUARE], driver="GPKG", height=[3.0, -1.0])
    with pytest.raises(
        ValueError,
        match=r"neg.gpkg: feature 1 \(obstacle\): height must be a finite number > 0 m, got -1.0",
    ):
        wt.read_objects(neg)
    pts = write(tmp_path / "pts.gpkg", [shapely.Point(E0, N0)], driver="GPKG", height=[3.0])
    with pytest.raises(
        ValueError, match="feature 0: a tree without 'stem_diameter'; pass default_stem_diameter="
    ):
        wt.read_objects(pts)


def test_multipolygon_parts_keep_file_order_and_errors_name_the_feature(tmp_path):
    far = shapely.transform(SQUARE, lambda c: c + [50.0, 0.0])
    multi = shapely.MultiPolygon([SQUARE, far])
    tree = shapely.Point(E0 + 90, N0)
    path = write(
        tmp_path / "m.gpkg",
        [multi, tree, ELL],
        driver="GPKG",
        height=[6.0, 20.0, 9.0],
        stem=[np.nan, 0.5, np.nan],
    )
    objs = list(wt.read_objects(path, stem_attribute="stem"))
    assert [o.kind for o in objs] == ["obstacle", "obstacle", "tree", "obstacle"]
    assert objs[1].footprint[0][0] == pytest.approx(E0 + 50) and objs[2].height == 20.0
    bad = write(
        tmp_path / "b.gpkg",
        [multi, tree, ELL],
        driver="GPKG",
        height=[6.0, 20.0, 0.0],
        stem=[np.nan, 0.5, np.nan],
    )
    with pytest.raises(ValueError, match=r"b.gpkg: feature 2 \(obstacle\): height must be"):
        wt.read_objects(bad, stem_attribute="stem")  # object 3, feature 2
