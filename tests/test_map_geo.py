"""Mobility maps over georeferenced DEMs (#23): the map overlays its DEM pixel for pixel and its
raster bands carry their own dtypes, nodata, GDAL units and descriptions (read back by rasterio)."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import warp_terrain as wt
from warp_terrain.cli import app
from warp_terrain.mobility import LAYER_UNITS, Vehicle, write_raster

rasterio = pytest.importorskip("rasterio")
from rasterio.transform import Affine  # noqa: E402

WEST, NORTH, PIXEL = 700000.0, 4003440.0, 10.0  # UTM zone 16N, as in the issue
NX, NZ = 12, 10
TANK = Vehicle(6.9, 3.4, 0.45, max_pitch_deg=30.0)
DEM_TRANSFORM = Affine(PIXEL, 0, WEST, 0, -PIXEL, NORTH)


def _plane(nz=NZ, nx=NX):
    r, c = np.mgrid[0:nz, 0:nx].astype(np.float64)
    return 120.0 + 0.2 * c - 0.1 * r


def _write_dem(path, data=None, transform=DEM_TRANSFORM, crs="EPSG:32616"):
    data = _plane() if data is None else data
    with rasterio.open(
        path, "w", driver="GTiff", height=data.shape[0], width=data.shape[1], count=1,
        dtype="float32", crs=crs, transform=transform, nodata=-9999.0,
    ) as dst:  # fmt: skip
        dst.write(data.astype(np.float32), 1)
    return path


@pytest.fixture(scope="module")
def dem(tmp_path_factory):
    return _write_dem(tmp_path_factory.mktemp("geo") / "dem.tif")


@pytest.fixture(scope="module")
def scene(dem):
    return wt.Scene.load(dem)


def test_default_map_is_the_dem_pixel_grid(scene, dem, tmp_path):
    m = wt.mobility_map(scene, TANK, headings=4, device="cpu")
    g = m.grid
    assert (g.nz, g.nx, g.cell) == (NZ, NX, PIXEL)
    # lattice points on the DEM's samples (pixel centres): x = easting, z = -northing
    np.testing.assert_array_equal(g.xs, WEST + (np.arange(NX) + 0.5) * PIXEL)
    np.testing.assert_array_equal(g.zs, -NORTH + (np.arange(NZ) + 0.5) * PIXEL)
    path = write_raster(m, tmp_path / "map", scene)
    with rasterio.open(dem) as src, rasterio.open(path) as out:
        assert out.transform == src.transform and out.shape == src.shape
        assert out.crs == src.crs
    with rasterio.open(tmp_path / "map.legal_fraction.tif") as layer:
        assert layer.transform == DEM_TRANSFORM and layer.shape == (NZ, NX)


@pytest.mark.parametrize("k", [2, 3])
def test_cell_of_whole_pixels_stays_on_pixel_edges(scene, tmp_path, k):
    m = wt.mobility_map(scene, TANK, cell=k * PIXEL, headings=4, device="cpu")
    assert (m.grid.nx, m.grid.nz) == (NX // k, NZ // k)  # cells past the east/south edge left out
    with rasterio.open(write_raster(m, tmp_path / "map", scene)) as out:
        assert out.transform == DEM_TRANSFORM @ Affine.scale(k)
        # every map cell corner is a DEM pixel corner
        q, r = np.meshgrid(np.arange(out.width + 1), np.arange(out.height + 1))
        t = out.transform
        col, row = (t.c + q * t.a - WEST) / PIXEL, (NORTH - (t.f + r * t.e)) / PIXEL
        np.testing.assert_array_equal(col, k * q)
        np.testing.assert_array_equal(row, k * r)


def test_region_snaps_outward_to_the_lattice(scene):
    # world x = easting, z = -northing; cells of 20 m counted from the DEM's north-west corner
    region = (WEST + 13.0, -NORTH + 7.0, WEST + 61.0, -NORTH + 41.0)
    g = wt.mobility_map(scene, TANK, cell=20.0, headings=4, region=region, device="cpu").grid
    assert (g.x0, g.z0) == (WEST, -NORTH)
    assert (g.nx, g.nz) == (4, 3)  # x [0, 80] covers [13, 61]; z [0, 60] covers [7, 41]
    (x0, z0), (x1, z1) = g.bounds
    assert x0 <= region[0] and z0 <= region[1] and x1 >= region[2] and z1 >= region[3]
    # a region already on the pixel grid is kept as it is
    on = (WEST + 20.0, -NORTH + 30.0, WEST + 50.0, -NORTH + 70.0)
    g = wt.mobility_map(scene, TANK, headings=4, region=on, device="cpu").grid
    assert (g.x0, g.z0, g.nx, g.nz) == (WEST + 20.0, -NORTH + 30.0, 3, 4)
    with pytest.raises(ValueError, match="not inside the scene"):
        wt.mobility_map(scene, TANK, headings=4, region=(WEST - 5, -NORTH, WEST + 50, -NORTH + 50))


@pytest.mark.parametrize(("headings", "mask_dtype"), [(8, "uint8"), (16, "uint16")])
def test_bands_dtypes_nodata_units_descriptions(scene, tmp_path, headings, mask_dtype):
    m = wt.mobility_map(scene, TANK, headings=headings, device="cpu")
    m.reach((WEST + 55.0, -NORTH + 45.0), 0.0)
    path = write_raster(m, tmp_path / "map", scene)
    want = {
        "legal_fraction": ("float32", None), "legal_count": ("uint8", None),
        "heading_mask": (mask_dtype, None), "max_abs_pitch_deg": ("float32", "nan"),
        "max_abs_roll_deg": ("float32", "nan"), "cause": ("uint8", 0), "feature": ("int32", -1),
        "map_class": ("uint8", None), "reachable": ("uint8", None),
    }  # fmt: skip
    layers = m.layers()
    with rasterio.open(path) as src:
        assert list(src.descriptions) == list(want)
        assert list(src.dtypes) == [d for d, _ in want.values()]
        assert list(src.units) == [LAYER_UNITS[name] for name in want]
        for i, (name, (dtype, nodata)) in enumerate(want.items(), start=1):
            nd = src.nodatavals[i - 1]
            assert (
                (nd is None)
                if nodata is None
                else (np.isnan(nd) if nodata == "nan" else nd == nodata)
            ), (name, nd)
            data = src.read(i)
            assert data.dtype == dtype
            np.testing.assert_array_equal(data, layers[name].astype(dtype))
        assert json.loads(src.tags()["warp_terrain"])["grid"]["headings"] == headings
        # the rim cells: the hull hangs off the DEM in every heading, so no max |pitch| there
        pitch = src.read(4, masked=True)
        assert pitch.mask[0].all() and pitch.mask[-1].all() and not pitch.mask[1:-1, 1:-1].any()
        cause = src.read(6, masked=True)
        assert (cause.mask == (m.legal_count == headings)).all()  # GO cells have no cause
    # each layer's own GeoTIFF says the same
    with rasterio.open(tmp_path / "map.max_abs_roll_deg.tif") as one:
        assert one.count == 1 and one.dtypes == ("float32",) and np.isnan(one.nodata)
        assert one.units == ("deg",) and one.descriptions == ("max_abs_roll_deg",)
        assert one.crs.to_string() == "EPSG:32616"


def test_raster_path_suffixes(scene, tmp_path):
    m = wt.mobility_map(scene, TANK, headings=4, device="cpu")
    assert write_raster(m, tmp_path / "a.vrt", scene).endswith("a.vrt")
    with pytest.raises(ValueError, match=r"one dtype for all its bands.*\.vrt"):
        write_raster(m, tmp_path / "a.tif", scene)
    assert write_raster(m, tmp_path / "b", None).endswith("b.npz")


def test_feet_dem_map_keeps_its_transform(tmp_path):
    # EPSG:2229 (NAD83 / California zone 5, US survey feet): 10 ft pixels
    t = Affine(10.0, 0, 6_500_000.0, 0, -10.0, 1_850_000.0)
    dem = _write_dem(tmp_path / "ft.tif", transform=t, crs="EPSG:2229")
    s = wt.Scene.load(dem)
    m = wt.mobility_map(s, TANK, headings=4, device="cpu")
    assert m.grid.cell == pytest.approx(10 * 1200 / 3937)
    with rasterio.open(write_raster(m, tmp_path / "map", s)) as out:
        assert out.transform == t and out.shape == (NZ, NX)
        assert out.crs.to_epsg() == 2229


def test_map_command_on_a_dem(dem, tmp_path):
    runner = CliRunner()
    out = tmp_path / "m"
    base = ["map", str(dem), "--headings", "4", "--device", "cpu", "--out", str(out),
            "--no-png", "--no-progress"]  # fmt: skip
    res = runner.invoke(app, base)
    assert res.exit_code == 0, res.output
    with rasterio.open(out / "map.vrt") as src:
        assert src.transform == DEM_TRANSFORM and src.shape == (NZ, NX)
    res = runner.invoke(app, [*base, "--dem-cell", "20"])  # the DEM resampled on load
    assert res.exit_code == 0, res.output
    with rasterio.open(out / "map.vrt") as src:
        assert src.transform == DEM_TRANSFORM @ Affine.scale(2) and src.shape == (5, 6)
    res = runner.invoke(app, [*base, "--dem-cell", "7"])
    assert res.exit_code == 2
    assert res.output.startswith("error:") and "does not divide dem.tif's extent" in res.output
    assert "nearest being" in res.output
