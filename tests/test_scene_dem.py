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


# ----------------------------------------------------------------------------- #23: exact grids

P5 = 5.0  # a 200 x 160 m raster of 5 m pixels (40 x 32)


def _plane(e, n):
    """Height [m] of a tilted plane at easting e, northing n."""
    return 100.0 + 0.03 * (e - WEST) - 0.02 * (NORTH - n)


@pytest.fixture(scope="module")
def plane_dem(tmp_path_factory):
    r, c = np.mgrid[0:32, 0:40].astype(np.float64)
    data = _plane(WEST + (c + 0.5) * P5, NORTH - (r + 0.5) * P5)
    path = tmp_path_factory.mktemp("plane") / "plane.tif"
    with rasterio.open(
        path, "w", driver="GTiff", height=32, width=40, count=1, dtype="float64",
        crs="EPSG:32633", transform=Affine(P5, 0, WEST, 0, -P5, NORTH),
    ) as dst:  # fmt: skip
        dst.write(data, 1)
    return path


@pytest.mark.parametrize("cell", [8.0, 2.5, 4.0, 40 / 7])  # 40 / 7: not whole pixels
def test_cell_resampling_is_exact_on_a_plane(plane_dem, cell):
    s = Scene.load(plane_dem, cell=cell)
    h, got, corner = s.heightfield
    nz, nx = round(160 / cell), round(200 / cell)
    assert h.shape == (nz, nx) and got == cell
    # the extent kept: the same north-west corner, the cells filling it exactly
    assert s.transform == (cell, 0.0, WEST, 0.0, -cell, NORTH)
    assert corner == pytest.approx((WEST + cell / 2, -NORTH + cell / 2), abs=1e-9)
    # every sample is the plane at its pixel centre (bilinear of a plane is exact) ...
    r, c = np.mgrid[0:nz, 0:nx]
    e, n = WEST + (c + 0.5) * cell, NORTH - (r + 0.5) * cell
    inside = (e > WEST + P5 / 2) & (e < WEST + 200 - P5 / 2)
    inside &= (n < NORTH - P5 / 2) & (n > NORTH - 160 + P5 / 2)
    np.testing.assert_allclose(h[inside], _plane(e, n)[inside], atol=1e-9)
    # ... and so is the scene's height at any point (x = easting, z = -northing)
    rng = np.random.default_rng(7)
    lo, hi = P5 / 2 + cell, 160 - P5 / 2 - cell
    pe = WEST + rng.uniform(lo, 200 - lo, 200)
    pn = NORTH - rng.uniform(lo, hi, 200)
    y = wt.ray_heights(s, np.stack([pe, -pn], 1), device="cpu")
    np.testing.assert_allclose(y, _plane(pe, pn), atol=2e-4)  # float32 noise at 100 m


def test_non_dividing_cell_is_refused_naming_the_nearest(plane_dem):
    # 200 x 160 m: square cells that divide both sides are 40 / k m (5k x 4k cells)
    with pytest.raises(ValueError, match=r"cell 1\.5 m does not divide plane\.tif's extent "
                       r"200 x 160 m .*nearest being 1\.53846153846 m \(130 x 104 cells\) or "
                       r"1\.48148148148 m \(135 x 108 cells\)"):  # fmt: skip
        Scene.load(plane_dem, cell=1.5)
    assert Scene.load(plane_dem, cell=200 / 130).heightfield[0].shape == (104, 130)


def test_feet_crs_is_converted(tmp_path):
    ft = 1200 / 3937  # the US survey foot [m]
    heights = np.full((6, 50), 100.0)  # 500 ft x 60 ft, 100 ft high

    def write(name, crs, unit=None):
        path = tmp_path / name
        with rasterio.open(
            path, "w", driver="GTiff", height=6, width=50, count=1, dtype="float32", crs=crs,
            transform=Affine(10.0, 0, 6_500_000.0, 0, -10.0, 1_850_000.0),
        ) as dst:  # fmt: skip
            dst.write(heights.astype(np.float32), 1)
            if unit:
                dst.set_band_unit(1, unit)
        return path

    s = Scene.load(write("ft.tif", "EPSG:2229"))
    assert s.crs == "EPSG:2229" and s.crs_unit_m == pytest.approx(ft, rel=1e-12)
    h, cell, corner = s.heightfield
    assert cell == pytest.approx(10 * ft)
    (x0, _), (x1, _) = s.bounds
    assert (x1 - x0) + cell == pytest.approx(500 * ft)  # 152.4 m wide, not 500 (nor 490)
    assert corner[0] == pytest.approx(6_500_005.0 * ft)
    np.testing.assert_allclose(h, 100 * ft)  # heights in the CRS's unit, converted
    assert s.transform == (10.0, 0.0, 6_500_000.0, 0.0, -10.0, 1_850_000.0)  # the CRS's feet
    # the band's own unit says metres: the heights are kept
    np.testing.assert_allclose(Scene.load(write("m.tif", "EPSG:2229", "metre")).heightfield[0],
                               100.0)  # fmt: skip
    # a compound CRS whose vertical part (NAVD88 height, EPSG:5703) is in metres: kept too
    v = Scene.load(write("v.tif", "EPSG:2229+5703"))
    np.testing.assert_allclose(v.heightfield[0], 100.0)
    assert v.heightfield[1] == pytest.approx(10 * ft)
    # cell= is in metres on a feet raster: 500 ft / 25 cells
    assert Scene.load(write("ft2.tif", "EPSG:2229"), cell=20 * ft).heightfield[0].shape == (3, 25)
    with pytest.raises(ValueError, match=r"heights are in 'furlong', not a length unit"):
        Scene.load(write("fur.tif", "EPSG:2229", "furlong"))


def test_truncated_raster_names_the_file(dem, tmp_path):
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    bad = tmp_path / "cut.tif"
    data = dem.read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    for options in ({}, {"cell": 20.0}):  # a plain read and a warp
        with pytest.raises(ValueError, match=r"cut\.tif.*truncated or corrupt") as e:
            Scene.load(bad, **options)
        assert "\n" not in str(e.value) and "See previous exception" not in str(e.value)
    for argv in (["scene", "show", str(bad)], ["scene", "show", str(bad), "--cell", "20"]):
        r = CliRunner().invoke(app, argv)
        assert r.exit_code == 2, r.output
        lines = r.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:") and "cut.tif" in lines[0]


def test_cli_cell_resamples_the_dem(dem, tmp_path):
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    r = CliRunner().invoke(app, ["scene", "show", str(dem), "--cell", "20"])
    assert r.exit_code == 0, r.output
    assert "32 x 32" in r.output or "1,024" in r.output, r.output
    out = tmp_path / "e.csv"
    argv = ["evaluate", str(dem), "--random", "20", "--device", "cpu", "-o", str(out)]
    r = CliRunner().invoke(app, [*argv, "--cell", "20"])
    assert r.exit_code == 0, r.output
    assert out.is_file()
    r = CliRunner().invoke(app, ["scene", "show", str(dem), "--cell", "30"])
    assert (
        r.exit_code == 2
        and "nearest being 30.4761904762 m (21 x 21 cells) or 29.0909090909 m" in r.output
    ), r.output


def test_south_up_and_crs_less_rasters_resample_alike(tmp_path):
    d = np.arange(32 * 40, dtype=np.float64).reshape(32, 40)

    def write(name, data, transform, crs):
        with rasterio.open(
            tmp_path / name, "w", driver="GTiff", height=32, width=40, count=1,
            dtype="float64", crs=crs, transform=transform,
        ) as dst:  # fmt: skip
            dst.write(data, 1)
        return tmp_path / name

    north_up = write("n.tif", d, Affine(P5, 0, WEST, 0, -P5, NORTH), "EPSG:32633")
    south_up = write("s.tif", d[::-1], Affine(P5, 0, WEST, 0, P5, NORTH - 160), "EPSG:32633")
    no_crs = write("c.tif", d, Affine(P5, 0, WEST, 0, -P5, NORTH), None)
    for options in ({}, {"cell": 10.0}):
        want = Scene.load(north_up, **options)
        for path in (south_up, no_crs):
            s = Scene.load(path, **options)
            assert s.transform == want.transform  # north-up, the same corner
            np.testing.assert_array_equal(s.heightfield[0], want.heightfield[0])
    assert Scene.load(no_crs).crs is None
