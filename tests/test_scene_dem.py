"""DEM rasters as scenes (#15): GeoTIFFs in UTM read through rasterio (the "geo" extra)."""

import sys
import warnings

import numpy as np
import pytest

import warp_terrain as wt
from warp_terrain import Crater, Scene

rasterio = pytest.importorskip("rasterio")
from rasterio.transform import Affine  # noqa: E402

WEST, NORTH, PIXEL = 512000.0, 4100640.0, 10.0  # UTM zone 33N: x ~ 5e5, northing ~ 4.1e6
NODATA = -9999.0
HOLE = (slice(20, 26), slice(40, 48))  # rows, cols of nodata


def _heights(n: int = 64) -> np.ndarray:
    r, c = np.mgrid[0:n, 0:n].astype(np.float64)
    return 350.0 + 0.4 * c - 0.25 * r + 3.0 * np.sin(c / 7.0) * np.cos(r / 9.0)


def _write(path, data, pixel=(PIXEL, PIXEL), crs="EPSG:32633", nodata=NODATA):
    with rasterio.open(
        path, "w", driver="GTiff", height=data.shape[0], width=data.shape[1], count=1,
        dtype="float32", crs=crs, transform=Affine(pixel[0], 0, WEST, 0, -pixel[1], NORTH),
        nodata=nodata,
    ) as dst:  # fmt: skip
        dst.write(data.astype(np.float32), 1)
    return path


@pytest.fixture(scope="module")
def dem(tmp_path_factory):
    data = _heights()
    data[HOLE] = NODATA
    return _write(tmp_path_factory.mktemp("dem") / "dem.tif", data)


def _pixel_centres(rows, cols, pixel=PIXEL):
    """World (x, z) of raster pixels: x = easting, z = -northing."""
    return WEST + (cols + 0.5) * pixel, -(NORTH - (rows + 0.5) * pixel)


def test_load_geotiff(dem):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the automatic local origin keeps float32 exact
        s = Scene.load(dem)
    assert s.crs == "EPSG:32633"
    assert s.transform == (PIXEL, 0.0, WEST, 0.0, -PIXEL, NORTH)
    assert s.local_origin == (512000.0, 0.0, -4100000.0)  # centre rounded to 1 km
    (x0, z0), (x1, z1) = s.bounds
    assert (x0, x1) == (WEST + 5, WEST + 635) and (z0, z1) == (-NORTH + 5, -NORTH + 635)
    assert s.heightfield[0].shape == (64, 64) and s.heightfield[1] == PIXEL
    assert "EPSG:32633" in repr(s)
    # every pixel centre: its value, to float32 height precision
    rows, cols = np.mgrid[0:64, 0:64]
    x, z = _pixel_centres(rows.ravel(), cols.ravel())
    h = wt.ray_heights(s, np.stack([x, z], 1), device="cpu")
    want = _heights().ravel()
    want[np.ravel_multi_index((rows[HOLE].ravel(), cols[HOLE].ravel()), (64, 64))] = np.nan
    # pixels on a hole's edge still have ground around them; the inside has none
    inside = np.isnan(want)
    inner = np.zeros((64, 64), bool)
    inner[21:25, 41:47] = True
    assert np.isnan(h[inner.ravel()]).all()
    ok = ~inside
    np.testing.assert_allclose(h[ok], want[ok], atol=2e-3)


def test_nodata_is_no_ground(dem):
    s = Scene.load(dem)
    x, z = _pixel_centres(np.array([23.0, 5.0]), np.array([44.0, 5.0]))
    fleet = dict(cx=x, cz=z, heading_deg=30.0, length=6.5, width=3.3, clearance=0.45)
    r = wt.evaluate(s, fleet, device="cpu")
    assert list(r.status) == [wt.Status.NO_GROUND, wt.Status.OK]
    assert 350 < r.y[1] < 360  # world heights


def test_resampling(dem):
    s = Scene.load(dem, cell=20.0, resampling="average")
    h, cell, corner = s.heightfield
    assert h.shape == (32, 32) and cell == 20.0
    assert corner == (WEST + 10.0, -NORTH + 10.0)
    assert s.transform == (20.0, 0.0, WEST, 0.0, -20.0, NORTH)
    assert np.isnan(h).any()  # the hole survives the resampling
    with pytest.raises(ValueError, match="resampling must be one of"):
        Scene.load(dem, resampling="fancy")


def test_toml_dem_base_with_features(dem, tmp_path):
    cx, cz = _pixel_centres(np.array([50.0]), np.array([15.0]))
    doc = tmp_path / "site.toml"
    doc.write_text(
        f'name = "site"\n[terrain]\nkind = "dem"\npath = "{dem}"\n\n'
        f'[[feature]]\nkind = "crater"\ncx = {cx[0]}\ncz = {cz[0]}\nradius = 12.0\ndepth = 2.0\n'
    )
    s = Scene.load(doc)
    assert s.name == "site" and s.crs == "EPSG:32633" and len(s.features) == 1
    fleet = dict(cx=cx, cz=cz, heading_deg=0.0, length=6.5, width=3.3, clearance=0.45)
    r = wt.evaluate(s, fleet, device="cpu")
    assert r.feature[0] == 0 and r.branch[0] == wt.Branch.CRATER_ALL_IN
    hx, hz = _pixel_centres(np.array([23.0]), np.array([44.0]))
    with pytest.raises(ValueError, match="nodata"):
        Scene.load(dem, features=[Crater(cx=hx[0], cz=hz[0], radius=5.0, depth=1.0)])
    s.save_toml(tmp_path / "again.toml")
    again = Scene.load(tmp_path / "again.toml")
    np.testing.assert_array_equal(again.vertices, s.vertices)


def test_bad_rasters(dem, tmp_path):
    bad = tmp_path / "bad.tif"
    bad.write_text("not a raster")
    with pytest.raises(ValueError, match="cannot read .* as a raster"):
        Scene.load(bad)
    with pytest.raises(FileNotFoundError):
        Scene.load(tmp_path / "none.tif")
    geo = _write(tmp_path / "geo.tif", _heights(8), pixel=(0.001, 0.001), crs="EPSG:4326")
    with pytest.raises(ValueError, match="geographic CRS"):
        Scene.load(geo)
    rect = _write(tmp_path / "rect.tif", _heights(8), pixel=(10.0, 5.0))
    with pytest.raises(ValueError, match="non-square pixels"):
        Scene.load(rect)
    assert Scene.load(rect, cell=10.0).heightfield[0].shape == (4, 8)
    with pytest.raises(ValueError, match="band 2"):
        Scene.load(dem, band=2)
    with pytest.raises(TypeError, match="unknown option 'up'"):
        Scene.load(dem, up="z")


def test_dem_size_checked_before_reading(dem):
    with pytest.raises(ValueError, match=r"too large.*64000 x 64000 grid.*larger cell"):
        Scene.load(dem, cell=0.01)


def test_missing_rasterio_names_the_extra(dem, monkeypatch):
    monkeypatch.setitem(sys.modules, "rasterio", None)  # import rasterio -> ImportError
    with pytest.raises(ImportError, match=r'pip install "warp-terrain\[geo\]"'):
        Scene.load(dem)
