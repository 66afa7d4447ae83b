"""Heightfield terrain (#16): height-grid scenes answer rays by a grid lookup, with the same
heights as their mesh's BVH (to float32 rounding), the same decisions, the same sweeps."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from spec_oracle import evaluate_oracle
from test_crater_visibility import crowded_scene
from test_evaluate import oracle_features, random_fleet

import warp_terrain as wt
from warp_terrain.device_scene import device_scene

HEIGHT_ATOL = 2e-5  # m: float32 rounding of the same triangles


def query_points(scene: wt.Scene, n: int, seed: int) -> np.ndarray:
    """Random points over and around the scene (misses outside), plus points exactly on grid
    vertices, on cell edges and diagonals, and on the border."""
    rng = np.random.default_rng(seed)
    (x0, z0), (x1, z1) = scene.bounds
    pts = np.stack([rng.uniform(x0 - 3, x1 + 3, n), rng.uniform(z0 - 3, z1 + 3, n)], 1)
    if scene.heightfield is not None:
        _, cell, (ox, oz) = scene.heightfield
        m = n // 8
        ix = rng.integers(0, int((x1 - x0) / cell) + 1, (4, m))
        iz = rng.integers(0, int((z1 - z0) / cell) + 1, (4, m))
        t = rng.random(m)
        on_grid = [
            np.stack([ox + cell * ix[0], oz + cell * iz[0]], 1),  # vertices
            np.stack([ox + cell * (ix[1] + t), oz + cell * iz[1]], 1),  # x edges
            np.stack([ox + cell * ix[2], oz + cell * (iz[2] + t)], 1),  # z edges
            np.stack([ox + cell * (ix[3] + t), oz + cell * (iz[3] + t)], 1),  # diagonals
            np.stack([np.full(m, x0), rng.uniform(z0, z1, m)], 1),  # the border
            np.stack([rng.uniform(x0, x1, m), np.full(m, z1)], 1),
        ]
        pts = np.concatenate([pts, *on_grid])
    return pts


def assert_same_heights(scene: wt.Scene, device, n: int = 200_000, seed: int = 0) -> None:
    mesh = scene.with_ray_backend("mesh")
    pts = query_points(scene, n, seed)
    a = wt.ray_heights(scene, pts, device=device)
    b = wt.ray_heights(mesh, pts, device=device)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    assert np.isnan(a).sum() > 0.001 * len(a) and (~np.isnan(a)).sum() > 0.5 * len(a)
    np.testing.assert_allclose(a, b, rtol=0, atol=HEIGHT_ATOL, equal_nan=True)


@pytest.mark.parametrize("name", ["flat_ridge", "flat_crater", "ridge_and_crater"])
def test_heights_equal_the_mesh_on_bundled_scenes(device, name):
    scene = wt.Scene.load(name)
    assert scene.rays.startswith("heightfield")
    assert_same_heights(scene, device)


@pytest.mark.slow
def test_heights_equal_the_mesh_on_proving_ground(device):
    """2.2 M triangles, 24 ridges at many yaws, 60 craters with rims, up to 800 m from the
    origin (where rounding the mesh's vertices to float32 moves them by ~3e-5 m: the
    heightfield reads those same float32 vertices)."""
    assert_same_heights(wt.Scene.load("proving_ground"), device, n=300_000)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_heights_equal_the_mesh_on_crowded_scenes(device, seed):
    """Rolling ground, overlapping craters with rims, ridges at random yaws, one over a crater."""
    assert_same_heights(crowded_scene(seed), device, seed=seed)


def test_heights_equal_the_mesh_far_from_the_origin(device):
    """A scene at UTM-size coordinates (its local origin) with a ridge at an odd yaw."""
    rng = np.random.default_rng(4)
    h = rng.normal(0.0, 0.3, (81, 81)).cumsum(axis=0) * 0.2 + 210.0
    x0, z0 = 512_345.25, -4_100_123.75
    features = [
        wt.Ridge(x0 + 20.0, z0 + 20.0, 37.0, 8.0, 2.0, 1.5, 3.0, 2.0),
        wt.Crater(x0 + 30.0, z0 + 31.0, 3.5, 1.2, rim_height=0.3, rim_width=1.0),
    ]
    scene = wt.Scene.from_heightmap(h, 0.5, origin=(x0, z0), features=features)
    assert any(scene.local_origin)
    assert_same_heights(scene, device, n=50_000)


@pytest.mark.parametrize("name", ["ridge_and_crater", "flat_ridge"])
def test_same_decisions_as_the_mesh(device, name):
    """Status, branch, feature and flags equal on >= 99.99% of random vehicles; poses close
    where no decision is within float32 noise (SPEC §11: the float64 oracle's margins; e.g.
    the settle rule's tie g0 >= g3 with both ~1e-7 from 0 at a ridge's foot goes either way
    and swaps which corner is computed)."""
    scene = wt.Scene.load(name)
    fleet = random_fleet(scene, 20_000, seed=9)
    v = scene.vertices.astype(np.float64)
    for hull_check in (False, True):
        a = wt.evaluate(scene, fleet, device=device, hull_check=hull_check)
        b = wt.evaluate(scene.with_ray_backend("mesh"), fleet, device=device, hull_check=hull_check)
        same = (a.status == b.status) & (a.branch == b.branch) & (a.feature == b.feature)
        same &= a.flags == b.flags
        assert same.mean() >= 0.9999, np.flatnonzero(~same)[:5]
        oracle = evaluate_oracle(v, scene.faces, oracle_features(scene), fleet,
                                 hull_check=hull_check)  # fmt: skip
        clear = (oracle["margin_other"] >= 1e-3) & (oracle["margin_tol"] >= 5e-5) & same
        assert clear.mean() > 0.8
        np.testing.assert_allclose(a.heights[clear], b.heights[clear], atol=1e-4)


def test_same_sweep_as_the_mesh(device):
    scene = wt.Scene.load("ridge_and_crater")
    routes = wt.Routes.random(scene, 300, seed=1, heading_noise_deg=3, block_turn_deg=45)
    kw = dict(steps=120, dt=0.2, seed=3, device=device)
    a = wt.sweep(scene, routes, **kw)
    b = wt.sweep(scene.with_ray_backend("mesh"), routes, **kw)
    # a float-noise decision can flip a route's path; nearly all routes end the same
    same = np.isclose(a.final_cx, b.final_cx, atol=1e-3) & np.isclose(
        a.final_cz, b.final_cz, atol=1e-3
    )
    same &= a.blocked_steps == b.blocked_steps
    assert same.mean() >= 0.98
    np.testing.assert_allclose(a.max_abs_pitch[same], b.max_abs_pitch[same], atol=1e-4)


def test_the_backend_is_chosen_by_the_scene(device):
    grid = wt.Scene.load("flat_crater")
    assert grid.ray_backend == "auto" and grid.rays.startswith("heightfield lookup")
    assert device_scene(grid, device).mesh is None  # no BVH is built
    assert "rays: heightfield lookup" in repr(grid)
    forced = grid.with_ray_backend("mesh")
    assert forced.rays == "BVH over the triangle mesh" and grid.ray_backend == "auto"
    assert device_scene(forced, device).mesh is not None
    v, f = forced.vertices, forced.faces
    mesh_scene = wt.Scene.from_arrays(v, f, grid.features)
    assert mesh_scene.rays == "BVH over the triangle mesh"
    with pytest.raises(ValueError, match="has no heightfield"):
        mesh_scene.with_ray_backend("heightfield")
    with pytest.raises(ValueError, match="ray_backend must be one of"):
        grid.with_ray_backend("octree")


def test_cli_says_and_forces_the_backend():
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    runner = CliRunner()
    res = runner.invoke(app, ["scene", "show", "flat_crater"])
    assert res.exit_code == 0 and "heightfield lookup" in res.output
    res = runner.invoke(app, ["--rays", "mesh", "scene", "show", "flat_crater"])
    assert res.exit_code == 0 and "BVH over the triangle mesh" in res.output
    res = runner.invoke(app, ["--help"])
    assert "--rays" in res.output


def test_a_grid_too_large_for_a_mesh_is_a_scene(device, monkeypatch):
    """#16: above limits.MAX_VERTICES a height-grid scene builds no mesh and answers every ray
    from its grid: the same bounds, top, heights, decisions and sweeps as with its mesh."""
    from warp_terrain.scene import kinds, limits

    meshed = crowded_scene(6)
    h, cell, origin = meshed.heightfield
    # its mesh: 61,583 vertices, of which the crater patches (built either way) 46,942
    monkeypatch.setattr(limits, "MAX_VERTICES", 50_000)
    with warnings.catch_warnings():  # crowded_scene lays a ridge over a crater on purpose
        warnings.simplefilter("ignore", kinds.FeatureOverlapWarning)
        grid = wt.Scene.from_heightmap(h, cell, origin=origin, features=meshed.features)
    assert not grid.has_mesh and "no mesh" in repr(grid) and "no mesh" in grid.size_text
    assert grid.bounds == meshed.bounds and grid.top == meshed.top
    assert grid.y_range == meshed.y_range and grid.local_origin == meshed.local_origin
    assert grid.features == meshed.features  # ridge y_base resolved alike
    pts = query_points(meshed, 50_000, 6)
    np.testing.assert_array_equal(
        wt.ray_heights(grid, pts, device=device), wt.ray_heights(meshed, pts, device=device)
    )
    fleet = random_fleet(meshed, 5_000, seed=6)
    a, b = wt.evaluate(grid, fleet, device=device), wt.evaluate(meshed, fleet, device=device)
    for k in ("heights", "status", "branch", "feature", "flags"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    routes = wt.Routes.random(meshed, 100, seed=2)
    sa = wt.sweep(grid, routes, steps=50, dt=0.2, device=device)
    sb = wt.sweep(meshed, routes, steps=50, dt=0.2, device=device)
    np.testing.assert_array_equal(sa.final_cx, sb.final_cx)
    # what needs the mesh says so
    with pytest.raises(ValueError, match="no triangle mesh"):
        grid.export("x.obj")
    from warp_terrain.result import scene_sha256

    assert scene_sha256(grid) != scene_sha256(meshed)  # different content, both hashable


def test_heights_equal_the_mesh_on_degenerate_ridges(device):
    """Ridges whose top has no length, no width or neither (the frustum's top or a face's
    second triangle has no area), including the points on their crest lines and apexes."""
    features = [
        wt.Ridge(0.0, 0.0, 20.0, 0.0, 2.0, 1.5, 3.0, 2.0),
        wt.Ridge(15.0, 0.0, 70.0, 6.0, 0.0, 1.5, 3.0, 2.0),
        wt.Ridge(-15.0, 5.0, 0.0, 0.0, 0.0, 1.0, 2.0, 2.0),
    ]
    scene = wt.Scene.from_heightmap(np.zeros((161, 161)), 0.5, origin=(-40.0, -40.0),
                                    features=features)  # fmt: skip
    crest = np.array([[0.0, 0.0], [15.0, 0.0], [-15.0, 5.0], [0.3, 0.1], [-15.0, 5.5]])
    pts = np.concatenate([query_points(scene, 100_000, 8), crest])
    a = wt.ray_heights(scene, pts, device=device)
    b = wt.ray_heights(scene.with_ray_backend("mesh"), pts, device=device)
    np.testing.assert_allclose(a, b, rtol=0, atol=HEIGHT_ATOL, equal_nan=True)
    np.testing.assert_allclose(a[-5:-2], [1.5, 1.5, 1.0], atol=1e-6)  # the apexes
