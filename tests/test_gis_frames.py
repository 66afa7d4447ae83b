"""Frames for GIS users (#23 item 3): easting/northing and azimuth in tables, GeoParquet,
north-up plots and ``scene show`` on georeferenced (DEM) scenes; other scenes unchanged."""

import json
import math
import struct

import numpy as np
import pyarrow.parquet as pq
import pytest

import warp_terrain as wt
from warp_terrain import gis
from warp_terrain.sweep import RESULT_COLUMNS, Routes, sweep
from warp_terrain.sweep.result import GIS_COLUMNS

rasterio = pytest.importorskip("rasterio")
from rasterio.crs import CRS  # noqa: E402
from rasterio.transform import Affine  # noqa: E402

WEST, NORTH, PIXEL, N = 512000.0, 4100640.0, 10.0, 40  # UTM 33N
SLOPE = 0.1  # height rises 0.1 m per metre northward
CRS_TEXT = "EPSG:32633"
E0, N0 = WEST + 200.0, NORTH - 200.0  # a point in the middle of the raster
VEHICLE = dict(length=7.0, width=3.5, clearance=0.4)


@pytest.fixture(scope="module")
def dem_scene(tmp_path_factory):
    """A 40 x 40 UTM DEM, a plane rising to the north (height 100 m at northing N0)."""
    r = np.arange(N)[:, None] + np.zeros((1, N))
    northing = NORTH - (r + 0.5) * PIXEL
    path = tmp_path_factory.mktemp("gis") / "north_up.tif"
    with rasterio.open(
        path, "w", driver="GTiff", height=N, width=N, count=1, dtype="float32", crs=CRS_TEXT,
        transform=Affine(PIXEL, 0, WEST, 0, -PIXEL, NORTH),
    ) as dst:  # fmt: skip
        dst.write((100.0 + SLOPE * (northing - N0)).astype(np.float32), 1)
    scene = wt.Scene.load(path)
    assert scene.crs == CRS_TEXT
    return scene


def _fleet(**heading):
    """Vehicles at (E0, N0) (a position shared by all: length-1 fields)."""
    return wt.Fleet.from_any({"cx": E0, "cz": -N0, **heading, **VEHICLE})


# -- the heading <-> azimuth relation ------------------------------------------------------------


def test_azimuth_relation_hand_values():
    """SPEC §1: heading 0 = +X = east, +Z = -northing = south; azimuth clockwise from north."""
    heading = [0.0, 90.0, 180.0, -90.0, 270.0, 359.0]
    np.testing.assert_array_equal(
        gis.azimuth_from_heading(heading), [90.0, 180.0, 270.0, 0.0, 0.0, 89.0]
    )
    np.testing.assert_array_equal(gis.heading_from_azimuth([0.0, 90.0, 180.0]), [-90.0, 0.0, 90.0])
    # the directions agree: heading (cos, sin) in (x, z) is azimuth (sin, cos) in (E, N)
    psi = np.radians(np.arange(-720.0, 720.0, 7.5))
    az = np.radians(gis.azimuth_from_heading(np.degrees(psi)).astype(np.float64))
    e, n = gis.easting_northing(np.cos(psi), np.sin(psi))
    np.testing.assert_allclose(np.stack([np.sin(az), np.cos(az)]), np.stack([e, n]), atol=1e-6)


def test_vehicle_pointing_north_climbs_the_north_slope(dem_scene):
    """The tables themselves: on a plane rising to the north, azimuth 0 (north) is nose up by
    atan(slope), azimuth 90 (east) is level with the left (north) side up, heading_deg 90
    (the frame's +Z) is south: nose down."""
    az = [0.0, 90.0, 180.0, 270.0]
    res = wt.evaluate(dem_scene, _fleet(azimuth_deg=az), device="cpu")
    assert (res.status == wt.Status.OK).all()
    a = math.atan(SLOPE)
    np.testing.assert_allclose(res.pitch, [a, 0, -a, 0], atol=2e-5)
    np.testing.assert_allclose(res.roll, [0, a, 0, -a], atol=2e-5)
    df = res.to_pandas(_fleet(azimuth_deg=az))  # shared fields broadcast to the fleet
    np.testing.assert_array_equal(df["azimuth_deg"], az)
    np.testing.assert_array_equal(df["heading_deg"], [-90.0, 0.0, 90.0, 180.0])
    np.testing.assert_array_equal(df["northing"], [N0] * 4)
    by_heading = wt.evaluate(dem_scene, _fleet(heading_deg=[-90.0, 0.0, 90.0, 180.0]), device="cpu")
    np.testing.assert_array_equal(by_heading.pitch, res.pitch)
    np.testing.assert_array_equal(by_heading.roll, res.roll)


def test_fleet_azimuth_column():
    f = wt.Fleet.from_any({"cx": 0.0, "cz": 0.0, "azimuth_deg": [0.0, 90.0], **VEHICLE})
    np.testing.assert_array_equal(f.heading_deg, [-90.0, 0.0])
    assert f.heading_deg.dtype == np.float32 and "azimuth_deg" not in f.extra
    g = wt.Fleet(0.0, 0.0, None, 7.0, 3.5, 0.4, azimuth_deg=180.0)
    np.testing.assert_array_equal(g.heading_deg, [90.0])
    with pytest.raises(ValueError, match="both 'heading_deg' and 'azimuth_deg'"):
        wt.Fleet.from_any({"cx": 0, "cz": 0, "heading_deg": 0, "azimuth_deg": 90, **VEHICLE})
    with pytest.raises(ValueError, match="'azimuth_deg' must be finite.*vehicle 1"):
        wt.Fleet.from_any({"cx": 0, "cz": 0, "azimuth_deg": [0, np.nan], **VEHICLE})
    with pytest.raises(ValueError, match="azimuth_deg' may stand for 'heading_deg'"):
        wt.Fleet.from_any({"cx": 0, "cz": 0, **VEHICLE})


def test_routes_azimuth():
    r = Routes(cx=[0.0, 1.0], cz=0.0, azimuth_deg=[0.0, 270.0])
    np.testing.assert_array_equal(r.heading_deg, [-90.0, 180.0])
    np.testing.assert_array_equal(Routes(cx=0.0, cz=0.0).heading_deg, [0.0])
    with pytest.raises(ValueError, match="routes has both"):
        Routes(cx=0.0, cz=0.0, heading_deg=0.0, azimuth_deg=90.0)


# -- evaluate tables and GeoParquet ----------------------------------------------------------------


def _decode_points(wkb: list[bytes]) -> np.ndarray:
    """(n, 2) of little-endian ISO WKB points, decoded with struct (an independent reader)."""
    out = []
    for b in wkb:
        order, kind, x, y = struct.unpack("<BIdd", b)
        assert (order, kind, len(b)) == (1, 1, 21)
        out.append((x, y))
    return np.array(out)


def _check_geo(path, types):
    meta = pq.read_schema(path).metadata
    geo = json.loads(meta[b"geo"])
    assert geo["version"] == gis.GEOPARQUET_VERSION and geo["primary_column"] == "geometry"
    col = geo["columns"]["geometry"]
    assert col["encoding"] == "WKB" and col["geometry_types"] == types
    assert CRS.from_user_input(json.dumps(col["crs"])) == CRS.from_user_input(CRS_TEXT)
    assert col["crs"]["id"] == {"authority": "EPSG", "code": 32633}
    return geo, meta


def test_evaluate_table_easting_northing_azimuth(dem_scene, tmp_path):
    e = E0 + np.array([-50.0, 0.0, 75.5])
    n = N0 + np.array([30.0, 0.0, -20.25])
    fleet = wt.Fleet.from_any(
        {"cx": e, "cz": -n, "heading_deg": [-90.0, 0.0, 135.0], "id": [7, 8, 9], **VEHICLE}
    )
    res = wt.evaluate(dem_scene, fleet, device="cpu")
    assert res.provenance["crs"] == CRS_TEXT
    df = res.to_pandas(fleet)
    assert list(df.columns[-3:]) == ["easting", "northing", "azimuth_deg"]
    np.testing.assert_array_equal(df["easting"], e)
    np.testing.assert_array_equal(df["northing"], n)
    np.testing.assert_array_equal(df["azimuth_deg"], [0.0, 90.0, 225.0])
    np.testing.assert_array_equal(df["cx"], e)  # kept beside: the frame's own columns
    np.testing.assert_array_equal(df["cz"], -n)

    path = res.to_parquet(tmp_path / "r.parquet", fleet)
    geo, meta = _check_geo(path, ["Point"])
    np.testing.assert_array_equal(
        geo["columns"]["geometry"]["bbox"], [e.min(), n.min(), e.max(), n.max()]
    )
    assert json.loads(meta[b"warp_terrain.crs"]) == CRS_TEXT
    table = pq.read_table(path)
    assert table.schema.names[-1] == "geometry"
    assert table.schema.field("northing").metadata == {b"unit": b"m"}
    assert table.schema.field("azimuth_deg").metadata == {b"unit": b"deg"}
    np.testing.assert_array_equal(
        _decode_points(table.column("geometry").to_pylist()), np.stack([e, n], 1)
    )
    csv = res.to_csv(tmp_path / "r.csv", fleet).read_text().splitlines()[0].split(",")
    assert csv[-3:] == ["easting", "northing", "azimuth_deg"]


def test_pass_through_column_named_easting_is_refused(dem_scene):
    fleet = wt.Fleet.from_any({"cx": E0, "cz": -N0, "heading_deg": 0, "easting": 1, **VEHICLE})
    res = wt.evaluate(dem_scene, fleet, device="cpu")
    with pytest.raises(ValueError, match=r"\['easting'\] are written by warp_terrain"):
        res.to_pandas(fleet)


def test_geopandas_reads_the_files(dem_scene, tmp_path):
    gpd = pytest.importorskip("geopandas")
    fleet = _fleet(azimuth_deg=[0.0, 45.0])
    path = wt.evaluate(dem_scene, fleet, device="cpu").to_parquet(tmp_path / "g.parquet", fleet)
    g = gpd.read_parquet(path)
    assert g.crs.to_epsg() == 32633
    np.testing.assert_array_equal(g.geometry.x, [E0, E0])
    np.testing.assert_array_equal(g.geometry.y, [N0, N0])


def test_non_georeferenced_tables_unchanged(tmp_path):
    scene = wt.Scene.from_heightmap(np.zeros((20, 20)), 1.0)
    fleet = wt.Fleet.from_any({"cx": 10.0, "cz": 10.0, "azimuth_deg": 0.0, **VEHICLE})
    res = wt.evaluate(scene, fleet, device="cpu")
    assert "crs" not in res.provenance
    df = res.to_pandas(fleet)
    assert not {"easting", "northing", "azimuth_deg"} & set(df.columns)
    assert df["heading_deg"].iloc[0] == -90.0  # the azimuth was read
    meta = pq.read_schema(res.to_parquet(tmp_path / "r.parquet", fleet)).metadata
    assert b"geo" not in meta and b"warp_terrain.crs" not in meta
    sw = sweep(scene, Routes(cx=10.0, cz=10.0), steps=2, dt=0.2, device="cpu")
    assert list(sw.to_pandas().columns) == list(RESULT_COLUMNS)


# -- sweeps ----------------------------------------------------------------------------------------


def test_sweep_table_and_geoparquet(dem_scene, tmp_path):
    """Two routes driving north and east at 5 m/s for 10 steps of 0.2 s: 10 m each."""
    routes = Routes(cx=E0, cz=-N0, azimuth_deg=[0.0, 90.0], speed=5.0)
    res = sweep(dem_scene, routes, steps=10, dt=0.2, device="cpu", record_every=5)
    assert res.crs == CRS_TEXT
    df = res.to_pandas()
    assert list(df.columns) == [*RESULT_COLUMNS, *GIS_COLUMNS]
    np.testing.assert_array_equal(df["start_azimuth_deg"], [0.0, 90.0])
    np.testing.assert_array_equal(df["start_easting"], [E0, E0])
    np.testing.assert_array_equal(df["start_northing"], [N0, N0])
    np.testing.assert_allclose(df["final_easting"], [E0, E0 + 10.0], atol=1e-3)
    np.testing.assert_allclose(df["final_northing"], [N0 + 10.0, N0], atol=1e-3)
    np.testing.assert_allclose(df["final_azimuth_deg"], [0.0, 90.0], atol=1e-3)
    np.testing.assert_array_equal(df["final_northing"], -df["final_cz"])

    path = tmp_path / "sweep.parquet"
    res.to_parquet(path)
    _check_geo(path, ["Point"])
    table = pq.read_table(path)
    pts = _decode_points(table.column("geometry").to_pylist())
    np.testing.assert_array_equal(pts, df[["final_easting", "final_northing"]].to_numpy())
    assert table.schema.field("final_northing").metadata == {b"unit": b"m"}
    # the route lines: start, then the points recorded at steps 5 and 10
    geo = json.loads(pq.read_schema(path).metadata[b"geo"])
    assert geo["columns"]["route"]["geometry_types"] == ["LineString"]
    assert table.schema.names[-2:] == ["geometry", "route"]
    north = _decode_line(table.column("route")[0].as_py())
    np.testing.assert_allclose(north, [[E0, N0], [E0, N0 + 5], [E0, N0 + 10]], atol=1e-3)


def test_sweep_route_line_ends_at_the_final_position(dem_scene, tmp_path):
    """steps 10, recorded every 3 (steps 3, 6, 9): the line's last vertex is the final pose."""
    routes = Routes(cx=E0, cz=-N0, azimuth_deg=90.0, speed=5.0)
    res = sweep(dem_scene, routes, steps=10, dt=0.2, device="cpu", record_every=3)
    res.to_parquet(tmp_path / "s.parquet")
    line = _decode_line(pq.read_table(tmp_path / "s.parquet").column("route")[0].as_py())
    expect = [[E0 + d, N0] for d in (0.0, 3.0, 6.0, 9.0, 10.0)]
    np.testing.assert_allclose(line, expect, atol=1e-3)
    no_traj = sweep(dem_scene, routes, steps=2, dt=0.2, device="cpu")
    no_traj.to_parquet(tmp_path / "n.parquet")
    assert "route" not in pq.read_schema(tmp_path / "n.parquet").names


def _decode_line(b: bytes) -> np.ndarray:
    order, kind, n = struct.unpack_from("<BII", b)
    assert (order, kind, len(b)) == (1, 2, 9 + 16 * n)
    return np.array(struct.unpack_from(f"<{2 * n}d", b, 9)).reshape(n, 2)


def test_wkb_linestrings_decode():
    x = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.5]])
    y = -x * 10
    wkb = gis.wkb_linestrings(x, y).to_pylist()
    for row, b in enumerate(wkb):
        order, kind, n = struct.unpack_from("<BII", b)
        assert (order, kind, n, len(b)) == (1, 2, 3, 9 + 48)
        xy = np.array(struct.unpack_from("<6d", b, 9)).reshape(3, 2)
        np.testing.assert_array_equal(xy, np.stack([x[row], y[row]], 1))


# -- pictures and scene show -----------------------------------------------------------------------


def _axes(scene):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from warp_terrain.plot import draw_features, draw_terrain

    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_terrain(ax, scene, resolution=40, device="cpu", colorbar=False)
    draw_features(ax, scene.features, north_up=scene.crs is not None)
    fig.canvas.draw()
    return ax


def _assert_north_up(ax):
    (x0, z0), (x1, z1) = (WEST + 5, -NORTH + 5), (WEST + N * PIXEL - 5, -NORTH + N * PIXEL - 5)
    assert ax.get_xlabel() == "easting [m] (EPSG:32633)" and ax.get_ylabel() == "northing [m]"
    lo, hi = ax.get_ylim()
    assert lo < hi and lo == pytest.approx(-z1, abs=PIXEL) and hi == pytest.approx(-z0, abs=PIXEL)
    assert ax.get_xlim() == pytest.approx((x0, x1), abs=PIXEL)
    assert not ax.yaxis_inverted()
    for axis in (ax.xaxis, ax.yaxis):
        assert axis.get_offset_text().get_text() == ""
        labels = [t.get_text() for t in axis.get_ticklabels() if t.get_text()]
        assert labels and all(float(t.replace("\u2212", "-")) > 5e5 for t in labels), labels


def test_terrain_picture_north_up(dem_scene):
    ax = _axes(dem_scene)
    _assert_north_up(ax)
    # the image: its top row is the northernmost, the highest ground (the plane rises north)
    img = ax.get_images()[0]
    left, right, bottom, top = img.get_extent()
    assert top > bottom and top == pytest.approx(NORTH - 5, abs=PIXEL)


def test_terrain_picture_plain_scene_unchanged():
    ax = _axes(wt.Scene.from_heightmap(np.zeros((20, 20)), 1.0))
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel().startswith("z [m]")
    assert ax.yaxis_inverted()


def test_sweep_and_map_pictures_north_up(dem_scene, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from warp_terrain.mobility import mobility_map
    from warp_terrain.mobility_plot import map_png
    from warp_terrain.sweep_plot import sweep_png

    figures = []
    real = Figure.savefig

    def keep(fig, *args, **kwargs):
        fig.canvas.draw()
        figures.append(fig)
        return real(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    routes = Routes(cx=E0, cz=-N0, azimuth_deg=[0.0, 90.0])
    res = sweep(dem_scene, routes, steps=10, dt=0.2, device="cpu", record_every=5)
    sweep_png(dem_scene, res, tmp_path / "s.png", resolution=40)
    ends = sorted(tuple(seg[-1]) for seg in figures[0].axes[0].collections[0].get_segments())
    np.testing.assert_allclose(ends, [[E0, N0 + 10.0], [E0 + 10.0, N0]], atol=1e-3)  # N, E
    _assert_north_up(figures[0].axes[0])

    m = mobility_map(dem_scene, dict(VEHICLE), cell=20.0, headings=4, device="cpu")
    m.reach((E0, -N0), heading_deg=-90.0, device="cpu")
    map_png(m, dem_scene, tmp_path / "m.png", resolution=40)
    for ax in figures[1].axes[:2]:
        _assert_north_up(ax)
    start = [ln for ln in figures[1].axes[0].lines if ln.get_marker() == "o"][0]
    np.testing.assert_allclose(start.get_xydata()[0], [E0, N0])


def test_scene_show_prints_easting_northing(dem_scene):
    from rich.console import Console

    from warp_terrain.cli.scene import summary_tables

    con = Console(width=200, record=True, markup=False)  # as the CLI's console
    summary, _ = summary_tables(dem_scene)
    con.print(summary)
    text = con.export_text()
    assert "easting [m]" in text and f"[{WEST + 5:.0f}, {WEST + N * PIXEL - 5:.0f}]" in text
    assert "northing [m]" in text and f"[{NORTH - N * PIXEL + 5:.0f}, {NORTH - 5:.0f}]" in text
    assert "crs" in text and CRS_TEXT in text
    assert "bounds z" not in text and "-41" not in text


def test_cli_evaluate_azimuth_fleet_to_geoparquet(dem_scene, tmp_path):
    """`warp-terrain evaluate dem.tif fleet.csv` with an azimuth_deg column: GeoParquet out."""
    import pandas as pd
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    src, out = tmp_path / "fleet.csv", tmp_path / "out.parquet"
    pd.DataFrame(dict(cx=E0, cz=-N0, azimuth_deg=[0.0, 90.0], **VEHICLE)).to_csv(src, index=False)
    dem = dem_scene.terrain["path"]
    res = CliRunner().invoke(
        app, ["evaluate", str(dem), str(src), "--device", "cpu", "-o", str(out)]
    )
    assert res.exit_code == 0, res.output
    _check_geo(out, ["Point"])
    df = pd.read_parquet(out)
    np.testing.assert_array_equal(df["heading_deg"], [-90.0, 0.0])
    np.testing.assert_array_equal(df["azimuth_deg"], [0.0, 90.0])
    np.testing.assert_allclose(df["pitch"], [math.atan(SLOPE), 0.0], atol=2e-5)


def test_feet_crs_tables_and_pictures_are_in_the_crs_unit(tmp_path):
    """EPSG:2229 (US survey feet): world x/z are metres, easting/northing and the GeoParquet
    geometry are the CRS's own feet (the raster's coordinates), as are the picture's axes."""
    ft = 1200 / 3937
    west, north = 6_500_000.0, 1_850_000.0
    path = tmp_path / "ft.tif"
    with rasterio.open(
        path, "w", driver="GTiff", height=30, width=30, count=1, dtype="float32",
        crs="EPSG:2229", transform=Affine(10.0, 0, west, 0, -10.0, north),
    ) as dst:  # fmt: skip
        dst.write(np.full((30, 30), 50.0, np.float32), 1)
    scene = wt.Scene.load(path)
    e_ft, n_ft = west + 150.0, north - 120.0  # inside the raster, in feet
    fleet = wt.Fleet.from_any({"cx": e_ft * ft, "cz": -n_ft * ft, "heading_deg": 0.0, **VEHICLE})
    res = wt.evaluate(scene, fleet, device="cpu")
    assert res.status[0] == wt.Status.OK
    df = res.to_pandas(fleet)
    np.testing.assert_allclose(df["easting"], e_ft, rtol=0, atol=1e-6)
    np.testing.assert_allclose(df["northing"], n_ft, rtol=0, atol=1e-6)
    out = res.to_parquet(tmp_path / "ft.parquet", fleet)
    table = pq.read_table(out)
    assert table.schema.field("easting").metadata == {b"unit": b"0.3048006 m"}
    pts = _decode_points(table.column("geometry").to_pylist())
    np.testing.assert_allclose(pts, [[e_ft, n_ft]], rtol=0, atol=1e-6)
    ax = _axes(scene)
    assert ax.get_xlim() == pytest.approx((west + 5, west + 295), abs=10.0)  # feet, not metres
    assert ax.get_ylim() == pytest.approx((north - 295, north - 5), abs=10.0)
    assert ax.get_xlabel().startswith("easting [0.3048006 m]")
