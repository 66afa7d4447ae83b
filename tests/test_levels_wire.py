"""SPEC §13 wired (#25): the vehicle's level (y_ref, reach, hull_height) in evaluate, sweeps and
maps; HEADROOM; the culvert kind in scenes; a bridge mesh from a file; the float64 oracle on
levels. The kernels' level functions alone are tests/test_levels.py."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

import warp_terrain as wt
from tests import oracle_levels
from tests.spec_oracle import evaluate_oracle
from warp_terrain.scene.feature_culvert import roof_height, tunnel_outline
from warp_terrain.scene.surface_mesh import has_overhangs
from warp_terrain.sweep.local import route_levels

TANK = dict(length=7.0, width=3.5, clearance=0.45)
#: Road along x (yaw 0), the tunnel along z: floor |x - 40| <= 3, |z - 40| <= 12, roof 4 m.
CULVERT = wt.Culvert(cx=40.0, cz=40.0, yaw_deg=0.0, top_length=24.0, top_width=8.0, height=6.0,
                     side_run=8.0, end_run=9.0, tunnel_width=6.0, tunnel_height=4.0)  # fmt: skip


def culvert_scene(heights: np.ndarray | None = None, **kw) -> wt.Scene:
    h = np.zeros((81, 81)) if heights is None else heights
    return wt.Scene.from_heightmap(h, 1.0, features=[CULVERT], **kw)


@pytest.fixture(scope="module")
def scene() -> wt.Scene:
    return culvert_scene()


def one(scene, device="cpu", **fields) -> wt.Result:
    return wt.evaluate(scene, wt.Fleet(**{**TANK, **fields}), device=device)


def test_a_culvert_scene_has_levels_and_answers_from_the_mesh(scene):
    assert scene.has_levels and scene.culverts == scene.features
    assert scene.features[0].y_base == 0.0  # resolved from the ground, as a ridge's
    assert "BVH" in scene.rays  # the grid holds one surface a point: the mesh answers
    with pytest.raises(ValueError, match="has levels .* ray_backend='heightfield' cannot"):
        scene.with_ray_backend("heightfield")
    plain = wt.Scene.from_heightmap(np.zeros((81, 81)), 1.0)
    assert not plain.has_levels and "heightfield" in plain.rays
    assert roof_height(scene.features[0]) == 4.0


def test_a_tank_on_the_road_reads_the_road(scene):
    """Across the road, over the tunnel: from the top (y_ref off) and from the road's level
    the culvert governs as a ridge (SPEC §5) and the tank stands on the road."""
    for y_ref in (math.nan, 6.0):
        r = one(scene, cx=40.0, cz=40.0, heading_deg=0.0, y_ref=y_ref)
        assert r.status[0] == wt.Status.OK and r.feature[0] == 0, y_ref
        assert r.branch[0] in (wt.Branch.RIDGE_TOP_FLAT, wt.Branch.RIDGE_TOP_ALONG)
        np.testing.assert_allclose(r.heights[0], 6.0, atol=1e-5)


def test_a_tank_in_the_tunnel_reads_the_floor(scene):
    """Along the tunnel with y_ref at the floor: the floor (no feature governs it); the ray
    from the top (y_ref off) would put the same tank on the road 6 m above."""
    r = one(scene, cx=40.0, cz=40.0, heading_deg=90.0, y_ref=0.0)
    assert r.status[0] == wt.Status.OK and r.feature[0] == -1 and r.branch[0] == wt.Branch.NORMAL
    np.testing.assert_allclose(r.heights[0], 0.0, atol=1e-6)
    top = one(scene, cx=40.0, cz=40.0, heading_deg=90.0)
    assert top.feature[0] == 0 and np.all(top.heights[0] > 5.0)
    # reach: the rays start at y_ref + reach, so a reach above the roof changes nothing here
    # (the roof's underside is never ground) and a tiny reach still finds the floor
    for reach in (0.05, 5.0):
        r = one(scene, cx=40.0, cz=40.0, heading_deg=90.0, y_ref=0.0, reach=reach)
        np.testing.assert_allclose(r.heights[0], 0.0, atol=1e-6)


def test_a_hull_taller_than_the_tunnel_is_headroom(scene):
    pose = dict(cx=40.0, cz=40.0, heading_deg=90.0, y_ref=0.0)
    assert one(scene, **pose, hull_height=3.9).status[0] == wt.Status.OK
    r = one(scene, **pose, hull_height=4.1)
    assert r.status[0] == wt.Status.HEADROOM and np.isnan(r.y[0])  # illegal: no pose
    # only the roof's span counts: the same hull in the open, and on the road, is fine
    assert one(scene, cx=40.0, cz=8.0, heading_deg=90.0, y_ref=0.0, hull_height=4.1).legal[0]
    assert one(scene, cx=40.0, cz=40.0, heading_deg=0.0, hull_height=4.1).legal[0]
    # half out of the mouth: the rear under the roof's edge strikes, clear of it does not
    edge = 40.0 + CULVERT.mouth_half_length()
    for cz, status in ((edge + 3.0, wt.Status.HEADROOM), (edge + 4.0, wt.Status.OK)):
        r = one(scene, cx=40.0, cz=cz, heading_deg=90.0, y_ref=0.0, hull_height=4.1)
        assert r.status[0] == status, cz


def test_headroom_comes_before_too_steep_after_no_ground():
    """SPEC §13's precedence: NO_GROUND > (COLLISION >) HEADROOM > BELLY_STRIKE > TOO_STEEP.
    The culvert on ground sloping 0.1 across the tunnel: the tank rolls 5.7 deg."""
    xs = np.arange(81.0)
    scene = culvert_scene(np.tile(0.1 * (xs - 40.0), (81, 1)))
    pose = dict(cx=40.0, cz=40.0, heading_deg=90.0, y_ref=0.0)
    assert one(scene, **pose, max_roll_deg=3.0).status[0] == wt.Status.TOO_STEEP
    assert one(scene, **pose, max_roll_deg=3.0, hull_height=4.5).status[0] == wt.Status.HEADROOM
    off_map = dict(cx=1.0, cz=40.0, heading_deg=90.0, y_ref=-4.0, hull_height=100.0)
    assert one(scene, **off_map).status[0] == wt.Status.NO_GROUND


def test_y_ref_is_a_world_height():
    """A scene far from the world origin (local frame, #15): y_ref is world, moved to the local
    frame with cx/cz on every host path (the CPU shards and the CUDA host pipeline's fills)."""
    import dataclasses

    far = dataclasses.replace(CULVERT, cx=5e5 + 40.0, cz=-4e6 + 40.0)
    h = np.full((81, 81), 1000.0)
    scene = wt.Scene.from_heightmap(h, 1.0, origin=(5e5, -4e6), features=[far],
                                    local_origin=(5e5, 1000.0, -4e6))  # fmt: skip
    assert scene.local_origin[1] != 0.0
    fleet = wt.Fleet(**TANK, cx=5e5 + 40.0, cz=-4e6 + 40.0, heading_deg=90.0,
                     y_ref=[1000.0, math.nan])  # fmt: skip
    ev = wt.Evaluator(scene, device="cpu")
    r = ev.evaluate(fleet)
    np.testing.assert_allclose(r.heights[0], 1000.0, atol=1e-3)  # the floor, world
    np.testing.assert_allclose(r.heights[1], 1006.0, atol=1e-3)  # the road
    piped = wt.Result.empty(len(fleet))
    ev._run_pipelined(fleet, None, piped, 1 << 20, 1, lambda n: None)
    np.testing.assert_array_equal(piped.heights, r.heights)


def test_a_route_along_the_tunnel_drives_through_at_the_floor(scene):
    """The scene has levels, so each step stands at the route's last accepted y: through the
    tunnel the whole way, under the road, with a hull that fits."""
    routes = wt.Routes(cx=40.0, cz=8.0, heading_deg=90.0, speed=2.0, waypoints=[[40.0, 72.0]],
                       waypoint_radius=3.0, hull_height=3.0)  # fmt: skip
    res = wt.sweep(scene, routes, steps=40, dt=1.0, record_every=1, device="cpu")
    t = res.trajectory
    assert res.reached_goal[0] and res.blocked_steps[0] == 0
    inside = (t.cz[0] > 30.0) & (t.cz[0] < 50.0)
    assert inside.sum() >= 8  # it passed under the road
    np.testing.assert_allclose(t.y[0], 0.0, atol=1e-4)
    # the same route with a hull taller than the tunnel is blocked at the mouth: HEADROOM
    tall = wt.Routes(cx=40.0, cz=8.0, heading_deg=90.0, speed=2.0, waypoints=[[40.0, 72.0]],
                     waypoint_radius=3.0, hull_height=4.5)  # fmt: skip
    res = wt.sweep(scene, tall, steps=40, dt=1.0, device="cpu")
    assert not res.reached_goal[0] and res.blocked_headroom[0] == res.blocked_steps[0] > 0
    # stopped where the front meets the face over the mouth (within the hull above the floor)
    assert 20.0 < res.final_cz[0] < 40.0 - CULVERT.mouth_half_length() - TANK["length"] / 2


def test_a_route_along_the_road_crosses_above(scene):
    routes = wt.Routes(cx=8.0, cz=40.0, heading_deg=0.0, speed=2.0, waypoints=[[72.0, 40.0]],
                       waypoint_radius=3.0)  # fmt: skip
    res = wt.sweep(scene, routes, steps=40, dt=1.0, record_every=1, device="cpu")
    t = res.trajectory
    assert res.reached_goal[0] and res.blocked_steps[0] == 0
    over = np.abs(t.cx[0] - 40.0) < 6.0  # over the tunnel: on the road, not in it
    assert over.sum() >= 4
    np.testing.assert_allclose(t.y[0][over], 6.0, atol=1e-4)


def test_sweeps_pass_y_ref_only_where_there_are_levels(scene):
    """Decided per route: every route on a scene with levels, a route giving y_ref elsewhere;
    a plain scene's routes without y_ref run today's path (levels 0)."""
    plain = wt.Scene.load("flat_ridge")
    routes = wt.Routes(cx=[0.0, 1.0], cz=0.0, y_ref=[math.nan, 0.5])
    assert route_levels(routes, plain).tolist() == [0, 1]
    assert route_levels(routes, scene).tolist() == [1, 1]


def test_a_map_takes_a_level(scene):
    """mobility_map(y_ref=...): the floor's map sees the tunnel (no feature, legal along it),
    the default (top) map sees the culvert as a ridge."""
    region = (34.0, 34.0, 46.0, 46.0)
    top = wt.mobility_map(scene, TANK, cell=4.0, headings=4, region=region, device="cpu")
    floor = wt.mobility_map(scene, TANK, cell=4.0, headings=4, region=region, device="cpu",
                            y_ref=0.0)  # fmt: skip
    centre = (1, 1)
    assert top.feature[centre] == 0 and floor.feature[centre] == -1
    assert floor.vehicle.y_ref == 0.0
    tall = wt.mobility_map(scene, {**TANK, "hull_height": 4.5}, cell=4.0, headings=4,
                           region=region, device="cpu", y_ref=0.0)  # fmt: skip
    # along the tunnel the roof strikes, across it the walls: 2 headings each, COLLISION first
    assert tall.cause[centre] == wt.Status.COLLISION and tall.legal_count[centre] == 0
    along = wt.mobility_map(
        scene,
        {**TANK, "hull_height": 4.5},
        cell=4.0,
        headings=2,
        region=region,
        device="cpu",
        y_ref=0.0,
    )  # 0 and 180 deg: across
    assert along.cause[centre] == wt.Status.COLLISION


def culvert_toml(tmp_path) -> Path:
    """A scene file: flat 80 x 80 m ground and :data:`CULVERT` as ``kind = "culvert"``."""
    lines = [f"{k} = {v!r}" if isinstance(v, str) else f"{k} = {float(v)}"
             for k, v in CULVERT.to_dict().items()]  # fmt: skip
    path = tmp_path / "c.toml"
    path.write_text('[terrain]\nkind = "flat"\nsize = [80.0, 80.0]\ncell = 2.0\n\n'
                    "[[feature]]\n" + "\n".join(lines) + "\n")  # fmt: skip
    return path


def test_the_culvert_kind_in_a_scene_file(tmp_path):
    scene = wt.Scene.load(culvert_toml(tmp_path))
    assert scene.has_levels and isinstance(scene.features[0], wt.Culvert)
    r = one(scene, cx=40.0, cz=40.0, heading_deg=90.0, y_ref=0.0)
    assert r.legal[0] and r.feature[0] == -1


def test_the_map_and_sweep_commands_take_the_level_fields(tmp_path):
    """``warp-terrain map --y-ref --hull-height --override-diameter`` and ``sweep
    --hull-height``: the floor's map of a tall hull has HEADROOM where the top's has none; a
    tall hull's routes count blocked_headroom steps where the default's count none."""
    import pandas as pd
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    path = culvert_toml(tmp_path)

    def headroom_share(*extra: str) -> float:
        out = tmp_path / f"map{len(extra)}"
        args = ["map", str(path), "--cell", "4", "--headings", "4", "--region", "30", "30",
                "50", "50", "--device", "cpu", "--out", str(out), "--no-png", "--no-progress",
                *extra]  # fmt: skip
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 0, res.output
        summary = pd.read_parquet(out / "map_summary.parquet").set_index("name")
        return float(summary.loc["HEADROOM", "share"])

    assert headroom_share() == 0.0
    tall = headroom_share("--y-ref", "0", "--hull-height", "4.5", "--override-diameter", "1")
    assert tall > headroom_share("--y-ref", "0", "--hull-height", "3") > 0.0
    res = CliRunner().invoke(app, ["map", str(path), "--hull-height", "3", "--hull-height", "4",
                                   "--out", str(tmp_path / "bad")])  # fmt: skip
    assert res.exit_code != 0 and "give one --hull-height, or one per vehicle (1), got 2" in (
        res.output
    )

    def blocked_headroom(*extra: str) -> int:
        out = tmp_path / f"sweep{len(extra)}"
        args = ["sweep", "--scene", str(path), "--routes", "200", "--steps", "40", "--device",
                "cpu", "--out", str(out), "--no-png", "--no-progress", *extra]  # fmt: skip
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 0, res.output
        return int(pd.read_parquet(out / "sweep.parquet")["blocked_headroom"].sum())

    assert blocked_headroom() == 0 and blocked_headroom("--hull-height", "4.5") > 0


# ------------------------------------------------------------------------------- a bridge


def bridge_mesh() -> trimesh.Trimesh:
    """A river bed (a 60 x 60 m sheet, 3 m deep channel along z at |x - 30| < 8) and a deck
    (a closed box, top 3 m, underside 2 m, x 15..45, z 27..33) across it."""
    xs = np.linspace(0.0, 60.0, 61)
    X, Z = np.meshgrid(xs, xs)
    Y = np.where(np.abs(X - 30.0) < 8.0, -3.0, 0.0)
    v = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    n = len(xs)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, 1:].ravel(),
        idx[1:, :-1].ravel(),
    )
    f = np.concatenate([np.stack([a, c, b], 1), np.stack([a, d, c], 1)])  # normals up (+y)
    bed = trimesh.Trimesh(v, f, process=False)
    assert (bed.face_normals[:, 1] > 0).all()
    deck = trimesh.creation.box(extents=(30.0, 1.0, 6.0))
    deck.apply_translation((30.0, 2.5, 30.0))
    return trimesh.util.concatenate([bed, deck])


def test_a_bridge_mesh_loads_and_answers_by_level(tmp_path):
    path = tmp_path / "bridge.ply"
    bridge_mesh().export(path)
    scene = wt.Scene.load(path)
    assert scene.overhangs and scene.has_levels and not scene.culverts
    on_deck = dict(cx=30.0, cz=30.0, heading_deg=0.0)
    r = one(scene, **on_deck)  # y_ref off: the top, the deck
    np.testing.assert_allclose(r.heights[0], 3.0, atol=1e-5)
    under = dict(cx=30.0, cz=30.0, heading_deg=90.0, y_ref=-3.0)
    np.testing.assert_allclose(one(scene, **under).heights[0], -3.0, atol=1e-5)
    assert one(scene, **under, hull_height=4.5).legal[0]  # 5 m under the deck
    assert one(scene, **under, hull_height=5.5).status[0] == wt.Status.HEADROOM
    # the deck's own top, from its level: the deck (its underside is never ground)
    np.testing.assert_allclose(one(scene, **on_deck, y_ref=3.0).heights[0], 3.0, atol=1e-5)


def test_overhangs_are_told_from_closed_solids_on_the_ground():
    m = bridge_mesh()
    assert has_overhangs(m.vertices, m.faces)
    bed = trimesh.Trimesh(m.vertices[: 61 * 61], m.faces[: 2 * 60 * 60], process=False)
    assert not has_overhangs(bed.vertices, bed.faces)  # one sheet
    box = trimesh.creation.box(extents=(10.0, 2.0, 10.0))  # a closed solid standing on it
    box.apply_translation((10.0, 1.0, 10.0))
    both = trimesh.util.concatenate([bed, box])
    assert not has_overhangs(both.vertices, both.faces)
    # a ridge scene (frusta on flat ground) has no levels: its sweeps stay on today's path
    assert not wt.Scene.load("flat_ridge").has_levels


# --------------------------------------------------------------------- the oracle, by level


def test_tunnel_fleets_match_the_float64_oracle_by_level():
    """Random tanks through the tunnel of a culvert on rough ground, y_ref at the floor:
    the tables (SPEC §1-§9, no feature governs below the roof) on the float64 oracle's level
    rays (tests/oracle_levels.py: every crossing, by facing) agree with the kernels."""
    from warp_terrain.scene.bundled import noise_heights

    h = noise_heights(81, 81, 1.0, (0.0, 0.0), amplitude=0.4, wavelength=12.0, seed=3)
    scene = culvert_scene(h)
    y0 = scene.features[0].y_base
    rng = np.random.default_rng(7)
    n = 400
    # clear of the tunnel's walls (obstacles for these tanks, which the oracle has not)
    fleet = dict(cx=rng.uniform(39.3, 40.7, n), cz=rng.uniform(20.0, 60.0, n),
                 heading_deg=90.0 + rng.uniform(-4.0, 4.0, n), **TANK)  # fmt: skip
    y_from = y0 + TANK["length"] / 2
    v, f = scene.vertices.astype(np.float64), scene.faces

    fx = v[f][:, :, 0]
    f_near = f[(fx.max(1) > 33.0) & (fx.min(1) < 47.0)]  # the faces the tanks stand over

    def level_ray(xz):  # in pieces: the brute force holds P x M floats
        return np.concatenate([
            oracle_levels.level_height(v, f_near, p[:, 0], p[:, 1], y_from)
            for p in np.array_split(xz, max(1, len(xz) // 2000))
        ])  # fmt: skip

    want = evaluate_oracle(v, f, [], fleet, ray=level_ray)
    got = wt.evaluate(scene, wt.Fleet(**fleet, y_ref=y0), device="cpu")
    clear = (want["margin_other"] >= 1e-3) & (want["margin_tol"] >= 5e-5)
    assert clear.mean() > 0.8
    assert (got.feature == -1).all()
    same = (got.status == want["status"]) & (got.branch == want["branch"])
    assert same[clear].mean() >= 0.999
    ok = clear & same & got.legal
    assert ok.sum() > 0.5 * n
    np.testing.assert_allclose(got.heights[ok], want["heights"][ok], atol=1e-3)
    # the level rays are what made the difference: from the top the same tanks read the road
    top = wt.evaluate(scene, wt.Fleet(**fleet), device="cpu")
    under = (np.abs(fleet["cz"] - 40.0) < 4.0) & ok
    assert under.any() and (top.heights[under] > y0 + 5.0).all()


def test_a_culvert_picture_draws_the_tunnel(tmp_path):
    from warp_terrain.scene.kinds import kind_of

    shapes = kind_of(CULVERT).outlines(CULVERT)
    assert len(shapes) == 3
    np.testing.assert_allclose(shapes[2][0], tunnel_outline(CULVERT))
    xs, zs = tunnel_outline(CULVERT).T
    assert (xs.min(), xs.max(), zs.min(), zs.max()) == pytest.approx((37.0, 43.0, 28.0, 52.0))


def test_scene_show_lists_levels(tmp_path):
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    path = tmp_path / "bridge.ply"
    bridge_mesh().export(path)
    runner = CliRunner()
    r = runner.invoke(app, ["scene", "show", str(path)], terminal_width=200)
    assert r.exit_code == 0, r.output
    assert "mesh overhangs" in r.output
    r = runner.invoke(app, ["scene", "show", "flat_ridge"], terminal_width=200)
    assert r.exit_code == 0 and "one (no culvert, no overhang)" in r.output
    toml = culvert_toml(tmp_path)
    png = tmp_path / "c.png"
    r = runner.invoke(app, ["scene", "show", str(toml), "--png", str(png)], terminal_width=200)
    assert r.exit_code == 0, r.output
    assert "culvert #0 (roof 4 m)" in r.output and "tunnel 6x4" in r.output and png.is_file()


def test_without_levels_the_headroom_test_casts_nothing():
    """Terrain.roofs = Scene.has_levels: on a one-level scene (ridge frusta standing on the
    ground included) a hull height changes no result, on either ray backend."""
    scene = wt.Scene.load("ridge_and_crater")
    assert not scene.has_levels
    from tests.test_evaluate import random_fleet

    fleet = random_fleet(scene, 3000, seed=4)
    for sc in (scene, scene.with_ray_backend("mesh")):
        a = wt.evaluate(sc, fleet, device="cpu")
        b = wt.evaluate(sc, {**fleet, "hull_height": 0.5}, device="cpu")
        np.testing.assert_array_equal(a.status, b.status)
        np.testing.assert_array_equal(a.heights, b.heights)


def test_a_hull_wider_than_the_tunnel_collides_with_its_walls(scene):
    """SPEC §13: the tunnel's walls are obstacles (§12) below the roof: a 6.5 m wide vehicle in
    the 6 m tunnel is COLLISION, numbered after the scene's objects (walls 0, 1: x' = -3, +3);
    the same vehicle on the road above (y_ref off or at the road) is not."""
    pose = dict(cx=40.0, cz=40.0, heading_deg=90.0, length=7.0, width=6.5, clearance=0.45)
    r = wt.evaluate(scene, wt.Fleet(**pose, y_ref=0.0), device="cpu")
    assert r.status[0] == wt.Status.COLLISION and r.object[0] in (0, 1)
    assert len(scene.objects) == 0
    # off to one side: the wall on that side (heading +z: the left is -x... x' = -3 is wall 0)
    r = wt.evaluate(scene, wt.Fleet(**{**pose, "width": 3.5, "cx": 38.5}, y_ref=0.0),
                    device="cpu")  # fmt: skip
    assert r.status[0] == wt.Status.COLLISION and r.object[0] == 0
    fits = wt.evaluate(scene, wt.Fleet(**{**pose, "width": 3.5}, y_ref=0.0), device="cpu")
    assert fits.legal[0] and fits.object[0] == -1
    for y_ref in (math.nan, 6.0):
        r = wt.evaluate(scene, wt.Fleet(**{**pose, "heading_deg": 0.0}, y_ref=y_ref),
                        device="cpu")  # fmt: skip
        assert r.legal[0] and r.object[0] == -1, y_ref
    # with the scene's own objects, the walls come after them
    tree = wt.Tree(cx=10.0, cz=10.0, stem_diameter=0.3)
    with_tree = scene.with_objects([tree])
    r = wt.evaluate(with_tree, wt.Fleet(**pose, y_ref=0.0), device="cpu")
    assert r.status[0] == wt.Status.COLLISION and r.object[0] in (1, 2)


def test_interacting_routes_read_their_level_in_the_tunnel(scene):
    """The interact engine (SPEC §12) runs the same step functions, levels included: two
    routes far apart (one through the tunnel with a hull that fits, one too tall for it)
    equal the non-interacting sweep, and the tall one's blocked steps are all HEADROOM."""
    routes = wt.Routes(cx=[40.0, 8.0], cz=[8.0, 8.0], heading_deg=90.0, speed=2.0,
                       waypoints=[[[40.0, 72.0]], [[8.0, 72.0]]], waypoint_radius=3.0,
                       hull_height=[3.0, 4.5])  # fmt: skip
    tall = wt.Routes(cx=[40.0, 8.0], cz=[8.0, 8.0], heading_deg=90.0, speed=2.0,
                     waypoints=[[[40.0, 72.0]], [[8.0, 72.0]]], waypoint_radius=3.0,
                     hull_height=[4.5, 3.0])  # fmt: skip
    for r in (routes, tall):
        alone = wt.sweep(scene, r, steps=40, dt=1.0, record_every=1, device="cpu")
        among = wt.sweep(scene, r, steps=40, dt=1.0, record_every=1, device="cpu", interact=True)
        np.testing.assert_array_equal(among.trajectory.y, alone.trajectory.y)
        np.testing.assert_array_equal(among.blocked_headroom, alone.blocked_headroom)
        assert among.blocked_collision.sum() == 0
        if r is routes:  # through the tunnel on its floor, not lifted onto the road
            assert among.reached_goal[0]
            np.testing.assert_allclose(among.trajectory.y[0], 0.0, atol=1e-4)
    assert among.blocked_headroom[0] == among.blocked_steps[0] > 0  # the tall one, in `tall`
    assert among.reached_goal[1]
