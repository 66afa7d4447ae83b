"""Mobility maps (#17): layers, classes, reachability, files and the ``map`` command."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import warp_terrain as wt
from warp_terrain import Crater, MapClass, Status, Vehicle
from warp_terrain.cli import app
from warp_terrain.mobility import move_headings, reach_states, write_raster, write_summary

TANK = Vehicle(6.9, 3.4, 0.45)
ALL8 = np.uint64(0xFF)


def bits(*hs: int) -> np.uint64:
    return np.uint64(sum(1 << h for h in hs))


@pytest.fixture(scope="module")
def flat():
    return wt.Scene.from_heightmap(np.zeros((41, 41)), 1.0)


@pytest.fixture(scope="module")
def flat_ridge():
    return wt.Scene.load("flat_ridge")


@pytest.fixture(scope="module")
def rimmed_crater():
    c = Crater(cx=0.0, cz=0.0, radius=4.0, depth=1.5, rim_height=0.8, rim_width=1.5)
    return wt.Scene.from_heightmap(np.zeros((81, 81)), 0.5, origin=(-20.0, -20.0), features=[c])


def test_flat_scene_is_all_go(flat, device):
    m = wt.mobility_map(flat, TANK, cell=2.0, headings=16, region=(8, 8, 32, 30), device=device)
    g = m.grid
    assert (g.nz, g.nx, g.headings) == (11, 12, 16)
    assert np.allclose(g.xs, 9 + 2 * np.arange(12)) and np.allclose(g.zs, 9 + 2 * np.arange(11))
    assert (m.map_class == MapClass.GO).all() and (m.heading_mask == 0xFFFF).all()
    assert (m.legal_fraction == 1).all() and (m.legal_count == 16).all()
    assert (m.max_abs_pitch_deg == 0).all() and (m.max_abs_roll_deg == 0).all()
    assert (m.cause == Status.OK).all() and (m.feature == -1).all()
    assert m.class_shares() == {"GO": 1.0, "PARTIAL": 0.0, "NO_GO": 0.0}
    # the whole scene: vehicles near the edge have corners off the terrain
    whole = wt.mobility_map(flat, TANK, cell=4.0, headings=4, device=device)
    assert whole.grid.bounds == ((0.0, 0.0), (40.0, 40.0))
    edge = whole.map_class[0, 0]
    assert edge == MapClass.NO_GO and whole.cause[0, 0] == Status.NO_GROUND
    assert np.isnan(whole.max_abs_pitch_deg[0, 0]) and whole.map_class[5, 5] == MapClass.GO


def test_ridge_along_its_axis_is_legal_across_it_too_steep(flat_ridge, device):
    """flat_ridge: yaw 0 (long axis along x), faces 3 m wide and 1.5 m high on z in
    [1.5, 4.5] and [-4.5, -1.5]. A pitch limit of 8 deg: on a face only the headings along
    the axis (0 and 180 deg) are legal, across it (90, 270) the tank is too steep; on the flat
    top (|z| < 1.5) and on the plain every heading is legal."""
    v = Vehicle(6.9, 3.4, 0.45, max_pitch_deg=8.0)
    m = wt.mobility_map(flat_ridge, v, cell=1.0, headings=8, region=(-1, -10, 1, 10),
                        device=device)  # fmt: skip
    z = m.grid.zs
    for r in np.flatnonzero(np.isin(z, [-3.5, -2.5, 2.5, 3.5])):
        assert (m.heading_mask[r] == bits(0, 4)).all(), z[r]
        assert (m.cause[r] == Status.TOO_STEEP).all() and (m.feature[r] == 0).all()
        assert (m.map_class[r] == MapClass.PARTIAL).all()
        assert m.legal(0)[r].all() and not m.legal(2)[r].any()
    for r in np.flatnonzero(np.isin(z, [-0.5, 0.5, -9.5, 9.5])):
        assert (m.heading_mask[r] == ALL8).all(), z[r]
    assert (m.feature[np.abs(z) > 5] == -1).all()
    # without the limit, the faces are legal in every heading
    free = wt.mobility_map(flat_ridge, TANK, cell=1.0, headings=8, region=(-1, -4, 1, 4),
                           device=device)  # fmt: skip
    assert (free.heading_mask == ALL8).all()


def test_crater_interior_strikes_a_low_belly_not_a_tall_one(rimmed_crater):
    """A rimmed crater (Rc 4 m, 1.5 m deep, 0.8 m rim) under a 6.9 x 3.4 m tank. Centre
    inside, not every corner inside (2 m <= d < Rc): the edge pairs crossing the rim strike a
    0.2 m belly in some headings (SPEC §6.3), none of a 2.5 m one. Every heading fails only
    with the hull check (§9), on the rim ring (4 <= d < 5). The tables never make the
    interior NO-GO in every heading: with the front or rear pair inside (§6.3 "other") the
    outside corners pivot-raise over the rim without a strike test."""
    region = (-8, -8, 8, 8)
    low, tall = Vehicle(6.9, 3.4, 0.2), Vehicle(6.9, 3.4, 2.5)
    maps = wt.mobility_map(rimmed_crater, [low, tall], cell=0.5, headings=16, region=region,
                           device="cpu")  # fmt: skip
    assert isinstance(maps, list) and [m.vehicle for m in maps] == [low, tall]
    m_low, m_tall = maps
    x, z = np.meshgrid(m_low.grid.xs, m_low.grid.zs)
    d = np.hypot(x, z)
    ring = (d >= 2) & (d < 4)
    assert (m_low.map_class[ring] == MapClass.PARTIAL).all()
    assert (m_low.cause[ring] == Status.BELLY_STRIKE).all()
    assert (m_low.map_class[d < 1] == MapClass.GO).all()
    assert (m_low.feature[d < 4] == 0).all() and (m_low.feature[d > 4.01] == -1).all()
    assert (m_tall.map_class == MapClass.GO).all()
    hull = wt.mobility_map(rimmed_crater, [low, tall], cell=0.5, headings=16, region=region,
                           device="cpu", hull_check=True)  # fmt: skip
    rim = (d >= 4) & (d < 5)
    assert (hull[0].map_class[rim] == MapClass.NO_GO).all()
    assert (hull[0].cause[rim] == Status.BELLY_STRIKE).all()
    assert (hull[1].map_class == MapClass.GO).all()


def test_map_equals_a_brute_force_loop_of_evaluate(device):
    """Every (cell, heading) of a region over the ridge and the crater, one ``wt.evaluate``
    call each, folded into the layers by hand; a small chunk (several launches, cells split
    across chunks' threads) and one worker give the same map."""
    scene = wt.Scene.load("ridge_and_crater")
    v = Vehicle(7.0, 5.4, 0.3, max_pitch_deg=14.0)  # corners off the map at x = -37.5
    region, cell, H = (-40.0, -20.0, 20.0, 20.0), 5.0, 8
    m = wt.mobility_map(scene, v, cell=cell, headings=H, region=region, device=device)
    g = m.grid
    assert (g.nz, g.nx) == (8, 12)
    mask = np.zeros((g.nz, g.nx), np.uint64)
    pitch = np.full((g.nz, g.nx), -np.inf)
    cause = np.zeros((g.nz, g.nx), np.int8)
    feature = np.zeros((g.nz, g.nx), np.int32)
    for r, zc in enumerate(g.zs):
        for q, xc in enumerate(g.xs):
            statuses = []
            for h, psi in enumerate(g.headings_deg):
                res = wt.evaluate(scene, dict(cx=[xc], cz=[zc], heading_deg=[psi], length=7.0,
                                              width=5.4, clearance=0.3, max_pitch_deg=14.0),
                                  device=device)  # fmt: skip
                s = int(res.status[0])
                statuses.append(s)
                if s == Status.OK:
                    mask[r, q] |= np.uint64(1 << h)
                    pitch[r, q] = max(pitch[r, q], abs(float(res.pitch[0])))
                if h == 0:
                    feature[r, q] = res.feature[0]
            counts = [statuses.count(int(s)) for s in (1, 3, 2)]  # belly, steep, ground
            if max(counts) > 0:
                cause[r, q] = (1, 3, 2)[counts.index(max(counts))]
    assert (m.heading_mask == mask).all()
    assert (m.cause == cause).all() and (m.feature == feature).all()
    ok = np.isfinite(pitch)
    assert np.allclose(m.max_abs_pitch_deg[ok], np.degrees(pitch[ok]), atol=1e-4)
    assert np.isnan(m.max_abs_pitch_deg[~ok]).all()
    # the region has every class and several causes, so the comparison means something
    assert set(np.unique(m.map_class)) == {0, 1, 2}
    assert set(np.unique(cause)) == {0, 1, 2, 3}, np.unique(cause)
    assert (m.feature == 0).any() and (m.feature == 1).any()
    other = wt.mobility_map(scene, v, cell=cell, headings=H, region=region, device=device,
                            chunk_size=3 * H + 5, workers=2)  # fmt: skip
    one = wt.mobility_map(scene, v, cell=cell, headings=H, region=region, device=device,
                          workers=1)  # fmt: skip
    for a in (other, one):
        for k, layer in m.layers().items():
            np.testing.assert_array_equal(a.layers()[k], layer, err_msg=k)


def test_bad_input_is_refused_with_a_clear_error(flat):
    def bad(match, exc=ValueError, **kw):
        args = dict(cell=1.0, headings=8, region=None, device="cpu") | kw
        with pytest.raises(exc, match=match):
            wt.mobility_map(flat, kw.pop("vehicle", TANK), **args)

    bad(r"cell must be a finite number > 0 m, got 0\.0", cell=0)
    bad(r"cell must be a finite number > 0 m, got -1\.0", cell=-1.0)
    bad(r"cell must be a finite number > 0 m, got nan", cell=math.nan)
    bad(r"cell must be a number", TypeError, cell="1")
    bad(r"headings must be an integer in \[1, 64\], got 0", headings=0)
    bad(r"headings must be in \[1, 64\] \(the heading mask is one uint64", headings=65)
    bad(r"headings must be an integer", TypeError, headings=8.0)
    bad(r"region \(10, 10, 50, 20\) is not inside the scene .*x \[0, 40\], z \[0, 40\] m",
        region=(10, 10, 50, 20))  # fmt: skip
    bad(r"region \(100.*is not inside", region=(100, 100, 110, 110))
    bad(r"region must be finite", region=(0, 0, math.nan, 10))
    bad(r"needs x1 > x0 and z1 > z0", region=(10, 10, 5, 20))
    bad(r"narrower than one cell of 4 m", region=(0, 0, 3, 30), cell=4.0)
    bad(r"region must be four numbers", TypeError, region=(0, 0, 1))
    for vehicle, match in (
        ({"length": 6.9, "width": 3.4, "clearance": 0.45, "heading": 3}, "unknown field"),
        ("tank", "vehicle must be a warp_terrain.mobility.Vehicle or a dict"),
    ):
        with pytest.raises((TypeError, ValueError), match=match):
            wt.mobility_map(flat, vehicle, device="cpu")
    with pytest.raises(ValueError, match=r"vehicle .*'clearance' must be finite"):
        Vehicle(6.9, 3.4, math.nan)
    with pytest.raises(ValueError, match=r"'length' must be > 0 m"):
        Vehicle(0.0, 3.4, 0.45)
    with pytest.raises(ValueError, match=r"'max_pitch_deg' must be > 0 deg"):
        Vehicle(6.9, 3.4, 0.45, max_pitch_deg=-5)
    with pytest.raises(ValueError, match="vehicle list is empty"):
        wt.mobility_map(flat, [], device="cpu")
    with pytest.raises(TypeError, match="load it once"):
        wt.mobility_map("flat_crater", TANK)
    with pytest.raises(ValueError, match="samples must be an integer in"):
        wt.mobility_map(flat, TANK, device="cpu", samples=0)
    m = wt.mobility_map(flat, TANK, cell=10.0, headings=4, device="cpu")
    with pytest.raises(ValueError, match=r"start \(50, 5\) is outside the map's grid"):
        m.reach((50.0, 5.0))
    with pytest.raises(ValueError, match="must be finite"):
        m.reach((5.0, math.nan))


def test_move_headings_are_the_nearest_computed_headings():
    assert move_headings(8).tolist() == list(range(8))
    assert move_headings(16).tolist() == list(range(0, 16, 2))
    # 45 deg is half-way between 0 and 90: ties go to the next heading counter-clockwise
    assert move_headings(4).tolist() == [0, 1, 1, 2, 2, 3, 3, 0]
    assert move_headings(1).tolist() == [0] * 8


def test_reachability_on_a_hand_worked_grid(device):
    """H = 8, so heading h drives move h (east, south-east, south, ...; x right, z down).

    Grid (3 rows x 5 columns), every cell legal in every heading except: column 2 rows 0-1
    illegal (a wall), and the gap (2, 2) legal only in the headings listed. Start (0, 0)
    facing east.
      * gap legal in 0 and 4 (east / west): drive along row 2 through it: all 13 legal cells.
      * gap legal only in 2 (south): a drive into it must arrive heading south, from (1, 2),
        the wall: columns 3-4 are cut off; the gap and the wall are not reached.
    """
    base = np.full((3, 5), ALL8, np.uint64)
    base[0:2, 2] = 0
    open_gap, south_gap = base.copy(), base.copy()
    open_gap[2, 2] = bits(0, 4)
    south_gap[2, 2] = bits(2)
    reached = reach_states(open_gap, (0, 0), 0, headings=8, device=device)
    assert ((reached != 0) == (open_gap != 0)).all()
    assert reached[2, 2] == bits(0, 4)  # east from (2, 1), west from (2, 3)
    assert (reached[open_gap == ALL8] == ALL8).all()  # turned on the spot to every heading
    reached = reach_states(south_gap, (0, 0), 0, headings=8, device=device)
    expect = np.zeros((3, 5), bool)
    expect[:, :2] = True
    assert ((reached != 0) == expect).all()
    # pivot turns pass only through legal headings: a corridor legal east/west only
    corridor = np.array([[ALL8, bits(0, 4), bits(0, 4), bits(0, 4)]], np.uint64)
    reached = reach_states(corridor, (0, 0), 0, headings=8, device=device)
    assert reached.tolist() == [[0xFF, 1, 1, 1]]  # in heading east; no turn back at the end
    reached = reach_states(corridor, (0, 3), 4, headings=8, device=device)
    assert reached.tolist() == [[0xFF, 17, 17, 17]]  # west, turn in the open cell, east again
    closed = np.full((1, 4), bits(0, 4), np.uint64)
    reached = reach_states(closed, (0, 1), 0, headings=8, device=device)
    assert reached.tolist() == [[0, 1, 1, 1]]  # no turn anywhere, no reversing
    # an illegal start reaches nothing
    assert not reach_states(south_gap, (2, 2), 0, headings=8, device=device).any()


def test_reach_on_a_map(flat_ridge):
    v = Vehicle(6.9, 3.4, 0.45, max_pitch_deg=8.0)
    m = wt.mobility_map(flat_ridge, v, cell=1.0, headings=8, region=(-10, -12, 10, 12),
                        device="cpu")  # fmt: skip
    reach = m.reach((0.0, -11.0), 90.0)  # south of the ridge, facing it
    assert reach is m.reachable and reach.dtype == bool
    # the faces are legal only along the axis: no drive crosses them (the ridge is 30 m long,
    # longer than the region), so only the -z side up to the face is reached
    z = m.grid.zs
    assert reach[z < -4.6].all() and not reach[z > -1.5].any()
    assert m.reach_start == {"x": 0.0, "z": -11.0, "heading_deg": 90.0, "row": 1,
                             "column": 10, "heading_index": 2}  # fmt: skip
    summary = m.summary().set_index("name")
    assert summary.loc["REACHABLE", "cells"] == reach.sum()
    with pytest.warns(UserWarning, match="illegal .*nothing is reachable"):
        assert not m.reach((0.0, -3.0), 90.0).any()


def test_files_npz_and_summary(tmp_path, flat_ridge):
    m = wt.mobility_map(flat_ridge, Vehicle(6.9, 3.4, 0.45, max_pitch_deg=8.0, name="T"),
                        cell=2.0, headings=8, region=(-20, -10, 20, 10), device="cpu")  # fmt: skip
    m.reach((0.0, -9.0), 0.0)
    path = write_raster(m, tmp_path / "map", flat_ridge)
    assert path.endswith(".npz")
    with np.load(path) as f:
        for k, layer in m.layers().items():
            assert f[k].dtype == layer.dtype
            np.testing.assert_array_equal(f[k], layer)
        meta = json.loads(str(f["metadata"]))
    assert meta["grid"]["x0"] == -20 and meta["grid"]["cell"] == 2 and meta["grid"]["nx"] == 20
    assert meta["grid"]["headings"] == 8 and meta["vehicle"]["name"] == "T"
    assert meta["vehicle"]["max_pitch_deg"] == 8 and meta["vehicle"]["max_roll_deg"] is None
    assert meta["version"] == wt.__version__ and meta["scene"] == "flat_ridge"
    assert meta["options"]["samples"] == 16 and meta["units"]["max_abs_pitch_deg"] == "deg"
    assert meta["reach_start"]["heading_index"] == 0
    out = write_summary([m], tmp_path / "s.parquet")
    df = pd.read_parquet(out)
    shares = df[df.group == "class"].set_index("name")["share"]
    assert math.isclose(shares.sum(), 1.0) and shares["PARTIAL"] > 0
    assert df["area_m2"].iloc[0] == df["cells"].iloc[0] * 4
    import pyarrow.parquet as pq

    schema = pq.read_schema(out)
    assert json.loads(schema.metadata[b"warp_terrain.scene"]) == "flat_ridge"
    assert json.loads(schema.metadata[b"warp_terrain.maps"])[0]["grid"]["nz"] == 10
    assert schema.field("area_m2").metadata[b"unit"] == b"m2"
    csv = pd.read_csv(write_summary([m, m], tmp_path / "s.csv"))
    assert len(csv) == 2 * len(df)


def test_geotiff_keeps_the_dem_georeference(tmp_path):
    rasterio = pytest.importorskip("rasterio")
    from rasterio.transform import Affine

    west, north, pixel = 512000.0, 4100640.0, 2.0
    r, c = np.mgrid[0:40, 0:40].astype(np.float64)
    dem = tmp_path / "dem.tif"
    with rasterio.open(
        dem, "w", driver="GTiff", height=40, width=40, count=1, dtype="float32",
        crs="EPSG:32633", transform=Affine(pixel, 0, west, 0, -pixel, north),
    ) as dst:  # fmt: skip
        dst.write((300 + 0.05 * c + 0.02 * r).astype(np.float32), 1)
    scene = wt.Scene.load(dem)
    (x0, z0), _ = scene.bounds
    m = wt.mobility_map(scene, TANK, cell=4.0, headings=40, device="cpu",
                        region=(x0 + 10, z0 + 10, x0 + 50, z0 + 30))  # fmt: skip
    path = write_raster(m, tmp_path / "map", scene)
    assert path.endswith(".vrt")
    with rasterio.open(path) as src:
        assert src.crs.to_string() == "EPSG:32633"
        # the region snaps outward to the 4 m cells counted from the DEM's north-west corner:
        # x0 + 10 = west + 11 -> west + 8, x0 + 50 = west + 51 -> west + 52 (11 columns)
        assert src.transform == Affine(4.0, 0, west + 8, 0, -4.0, north - 8)
        assert (src.height, src.width) == (6, 11)
        names = list(src.descriptions)
        assert "heading_mask_bits_0_31" in names and "max_abs_pitch_deg" in names
        lo = src.read(names.index("heading_mask_bits_0_31") + 1).astype(np.uint64)
        hi = src.read(names.index("heading_mask_bits_32_63") + 1).astype(np.uint64)
        np.testing.assert_array_equal(lo | (hi << np.uint64(32)), m.heading_mask)
        pitch = src.read(names.index("max_abs_pitch_deg") + 1)
        np.testing.assert_array_equal(pitch, m.max_abs_pitch_deg)
        meta = json.loads(src.tags()["warp_terrain"])
        assert meta["grid"]["headings"] == 40 and meta["vehicle"]["length"] == 6.9
        assert src.units[0] == "1"
    assert (m.heading_mask == np.uint64(2**40 - 1)).all()  # a gentle plane: all GO


def test_map_command_writes_its_files(tmp_path):
    out = tmp_path / "m"
    runner = CliRunner()
    res = runner.invoke(app, [
        "map", "ridge_and_crater", "--length", "6.9", "--width", "3.4", "--clearance", "0.45",
        "--max-pitch", "20", "--cell", "2", "--headings", "8", "--region", "-30", "-30", "30",
        "30", "--start", "-25", "25", "--device", "cpu", "--out", str(out), "--no-progress",
    ])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "GO [% of area]" in res.output and "reachable from start" in res.output
    for name in ("map.png", "map.npz", "map_summary.parquet"):
        assert (out / name).is_file(), name
    assert 20_000 < (out / "map.png").stat().st_size < 1_000_000
    summary = pd.read_parquet(out / "map_summary.parquet")
    assert len(summary) == 9  # 3 classes, 5 causes (COLLISION, HEADROOM too), reach
    # two vehicle types: one raster and picture each, one summary
    res = runner.invoke(app, [
        "map", "flat_crater", "--length", "6.9", "--width", "3.4", "--clearance", "0.45",
        "--length", "4", "--width", "2.5", "--clearance", "0.3", "--cell", "4", "--headings",
        "4", "--device", "cpu", "--out", str(out), "--no-png", "--no-progress",
    ])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert (out / "map_0.npz").is_file() and (out / "map_1.npz").is_file()
    assert set(pd.read_parquet(out / "map_summary.parquet")["vehicle"].str[:9]) == {
        "vehicle 0",
        "vehicle 1",
    }
    for argv, message in (
        (["--cell", "0"], "cell must be a finite number > 0 m"),
        (["--headings", "100"], "headings must be in [1, 64]"),
        (["--region", "0", "0", "500", "10"], "is not inside the scene"),
        (["--width", "3", "--width", "2"], "give one --width and one --clearance per --length"),
        (["--clearance", "-1"], "'clearance' must be >= 0 m"),
    ):
        res = runner.invoke(app, ["map", "flat_crater", "--device", "cpu", "--out", str(out),
                                  *argv])  # fmt: skip
        assert res.exit_code == 2, res.output
        assert message in " ".join(res.output.split()), res.output
