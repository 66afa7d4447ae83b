"""Scene.from_heightmap / from_mesh against SPEC §5 (ridge) and §6 (crater) by float64 numpy rays.

The oracle is ``scene.surface_mesh.DownRays`` (bucketed numpy ray), itself checked against the tiny
brute-force ray below.

Bowl error bound: the fine patch triangles are right isosceles with legs ``h`` (the fine cell),
circumradius ``h/sqrt(2)``; linear interpolation of ``-D(1-(d/Rc)^2)`` (Hessian ``2D/Rc^2 I``)
errs by at most ``(D/Rc^2) (h^2/2) = D h^2 / (2 Rc^2)`` on triangles wholly inside the bowl
(``d < Rc - h sqrt(2)``); the base ground is reproduced exactly (fine cells nest in coarse
triangles). Plus 1e-5 m for float32 vertices. With h = Rc/16 that is D/512.
"""

import math

import numpy as np
import pytest

from warp_terrain import Crater, Ridge, Scene
from warp_terrain.scene.bundled import noise_heights
from warp_terrain.scene.feature_crater import fine_cell
from warp_terrain.scene.grid import grid_height
from warp_terrain.scene.surface_mesh import DownRays


def brute_ray(v, f, x, z):
    """Highest surface at each (x, z) by testing every triangle (small meshes only)."""
    v = np.asarray(v, np.float64)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    out = np.full(len(x), np.nan)
    for i, (px, pz) in enumerate(zip(x, z, strict=True)):
        d = (p1[:, 0] - p0[:, 0]) * (p2[:, 2] - p0[:, 2]) - (p2[:, 0] - p0[:, 0]) * (
            p1[:, 2] - p0[:, 2]
        )
        ok = np.abs(d) > 1e-14
        with np.errstate(divide="ignore", invalid="ignore"):
            l1 = (
                (px - p0[:, 0]) * (p2[:, 2] - p0[:, 2]) - (p2[:, 0] - p0[:, 0]) * (pz - p0[:, 2])
            ) / d
            l2 = (
                (p1[:, 0] - p0[:, 0]) * (pz - p0[:, 2]) - (px - p0[:, 0]) * (p1[:, 2] - p0[:, 2])
            ) / d
        hit = ok & (l1 >= -1e-9) & (l2 >= -1e-9) & (l1 + l2 <= 1 + 1e-9)
        if hit.any():
            y = p0[:, 1] + l1 * (p1[:, 1] - p0[:, 1]) + l2 * (p2[:, 1] - p0[:, 1])
            out[i] = y[hit].max()
    return out


ORIGIN = (-30.0, -30.0)
CELL = 1.0


@pytest.fixture(scope="module")
def rolling():
    return noise_heights(61, 61, CELL, ORIGIN, amplitude=0.8, wavelength=25.0, seed=1)


@pytest.fixture(scope="module")
def built(rolling):
    feats = [
        Ridge(cx=-10, cz=8, yaw_deg=37, top_length=12, top_width=3, height=1.4, side_run=3,
              end_run=4.5),
        Ridge(cx=12, cz=15, yaw_deg=0, top_length=0, top_width=0, height=1.0, side_run=2,
              end_run=2, y_base=0.2),
        Crater(cx=10, cz=-10, radius=5, depth=1.5, rim_height=0.3, rim_width=1.5),
        Crater(cx=-12, cz=-12, radius=3, depth=0.8),
        Crater(cx=-6.5, cz=-12, radius=2.0, depth=0.5),  # patch overlaps the previous: merged
        Crater(cx=25, cz=-25, radius=4, depth=1.0, rim_height=0.2, rim_width=2.0),  # at the edge
    ]  # fmt: skip
    scene = Scene.from_heightmap(rolling, CELL, ORIGIN, feats, name="t")
    return scene, DownRays(scene.vertices, scene.faces)


def test_downrays_matches_brute_force(built):
    scene, rays = built
    rng = np.random.default_rng(0)
    x, z = rng.uniform(-31, 31, 300), rng.uniform(-31, 31, 300)
    np.testing.assert_allclose(rays.heights(x, z), brute_ray(scene.vertices, scene.faces, x, z),
                               atol=1e-9, equal_nan=True)  # fmt: skip


def test_no_ray_falls_through(built):
    scene, rays = built
    rng = np.random.default_rng(1)
    x, z = rng.uniform(-30, 30, 400_000), rng.uniform(-30, 30, 400_000)
    assert not np.isnan(rays.heights(x, z)).any()
    # exactly on coarse and fine grid lines (patch boundaries, T-junctions), and around craters
    lines = ORIGIN[0] + np.arange(0, 60.0001, 1.0 / 64)
    g = rng.uniform(-30, 30, lines.size)
    assert not np.isnan(rays.heights(lines, g)).any()
    assert not np.isnan(rays.heights(g, lines)).any()
    for c in scene.features:
        if isinstance(c, Crater):
            r = c.radius + c.rim_width + 2
            x = np.clip(c.cx + rng.uniform(-r, r, 50_000), -30, 30)
            z = np.clip(c.cz + rng.uniform(-r, r, 50_000), -30, 30)
            assert not np.isnan(rays.heights(x, z)).any()
    # outside the terrain: a miss
    assert np.isnan(rays.heights(np.array([-30.5, 0.0]), np.array([0.0, 30.5]))).all()


def test_ground_away_from_features_is_the_heightfield(built, rolling):
    scene, rays = built
    rng = np.random.default_rng(2)
    x, z = rng.uniform(-30, 30, 20_000), rng.uniform(-30, 30, 20_000)
    far = np.ones(x.shape, bool)
    for f in scene.features:
        x0, z0, x1, z1 = f.footprint_aabb()
        m = (f.rim_width if isinstance(f, Crater) else 0.0) + 2 * CELL
        far &= ~((x > x0 - m) & (x < x1 + m) & (z > z0 - m) & (z < z1 + m))
    assert far.sum() > 5000
    np.testing.assert_allclose(rays.heights(x[far], z[far]),
                               grid_height(rolling, CELL, ORIGIN, x[far], z[far]), atol=1e-5)  # fmt: skip


def test_ridge_faces_exact(built, rolling):
    scene, rays = built
    rng = np.random.default_rng(3)
    for r in (f for f in scene.features if isinstance(f, Ridge)):
        x0, z0, x1, z1 = r.footprint_aabb()
        x, z = rng.uniform(x0, x1, 20_000), rng.uniform(z0, z1, 20_000)
        ys = r.surface(x, z, r.y_base)
        ground = grid_height(rolling, CELL, ORIGIN, x, z)
        on = np.isfinite(ys) & (ys > ground + 1e-3)
        assert on.sum() > 1000
        np.testing.assert_allclose(rays.heights(x[on], z[on]), ys[on], atol=1e-4)
        # where the ground is above the frustum the ray returns the ground
        below = np.isfinite(ys) & (ys < ground - 1e-3)
        np.testing.assert_allclose(rays.heights(x[below], z[below]), ground[below], atol=1e-4)


def test_ridge_y_base_resolved_from_base_ground(built, rolling):
    scene, _ = built
    r0, r1 = scene.features[0], scene.features[1]
    assert r0.y_base == pytest.approx(float(grid_height(rolling, CELL, ORIGIN, r0.cx, r0.cz)))
    assert r1.y_base == 0.2  # given: kept
    assert all(f.y_base is not None for f in scene.features if isinstance(f, Ridge))


def test_crater_bowl_and_rim_within_interpolation_bound(built, rolling):
    scene, rays = built
    craters = [f for f in scene.features if isinstance(f, Crater)]
    rng = np.random.default_rng(4)
    for c in craters:
        # the patch's fine cell (merged patches take the finest of their craters)
        h = min(fine_cell([k], CELL, scene.crater_cells) for k in craters
                if math.hypot(k.cx - c.cx, k.cz - c.cz) < k.radius + c.radius + 4 * CELL)  # fmt: skip
        h = CELL / math.ceil(CELL / h - 1e-9)
        assert h <= c.radius / 16 + 1e-12
        ang, rad = rng.uniform(0, 2 * np.pi, 20_000), rng.uniform(0, 1, 20_000)
        d = np.sqrt(rad) * (c.radius + c.rim_width)
        x, z = c.cx + d * np.cos(ang), c.cz + d * np.sin(ang)
        inb = (x > -30) & (x < 30) & (z > -30) & (z < 30)
        x, z, d = x[inb], z[inb], d[inb]
        expect = grid_height(rolling, CELL, ORIGIN, x, z) + sum(k.offset(x, z) for k in craters)
        err = np.abs(rays.heights(x, z) - expect)
        bowl = d < c.radius - h * math.sqrt(2)
        bound = c.depth * h**2 / (2 * c.radius**2) + 1e-5
        assert err[bowl].max() <= bound, (c, err[bowl].max(), bound)
        if c.rim_height > 0:
            rim = (d > c.radius + h * math.sqrt(2)) & (
                d < c.radius + c.rim_width - h * math.sqrt(2)
            )
            m = c.rim_height * (math.pi**2 / c.rim_width**2 + math.pi / (c.rim_width * c.radius))
            assert err[rim].max() <= m * h**2 / 2 + 1e-5
        # everywhere (kinks at Rc and Rc + wr included): within slope jump x cell
        slope = 2 * c.depth / c.radius + math.pi * c.rim_height / max(c.rim_width, 1e-9)
        assert err.max() <= slope * h + 1e-5


def test_crater_cells_refines(rolling):
    c = Crater(cx=0, cz=0, radius=4, depth=1)
    coarse = Scene.from_heightmap(rolling, CELL, ORIGIN, [c], crater_cells=4)
    fine = Scene.from_heightmap(rolling, CELL, ORIGIN, [c], crater_cells=32)
    assert len(fine.faces) > 4 * len(coarse.faces) - 4 * 60 * 60
    x = np.linspace(-3, 3, 2001)
    z = np.full_like(x, 0.37)
    expect = grid_height(rolling, CELL, ORIGIN, x, z) + c.offset(x, z)
    e4 = np.abs(DownRays(coarse.vertices, coarse.faces).heights(x, z) - expect).max()
    e32 = np.abs(DownRays(fine.vertices, fine.faces).heights(x, z) - expect).max()
    assert e32 < e4 / 10


def test_from_mesh_ridges_only():
    base = Scene.from_heightmap(np.zeros((11, 11)), 2.0, (0, 0))
    r = Ridge(cx=10, cz=10, yaw_deg=90, top_length=4, top_width=1, height=1, side_run=2, end_run=2)
    s = Scene.from_mesh(base.vertices, base.faces, [r], name="m")
    assert s.features[0].y_base == pytest.approx(0.0)
    assert len(s.faces) > len(base.faces)
    assert DownRays(s.vertices, s.faces).heights(np.array([10.0]), np.array([10.0]))[0] == pytest.approx(1.0)  # fmt: skip
    with pytest.raises(ValueError, match="heightfield"):
        Scene.from_mesh(base.vertices, base.faces, [Crater(10, 10, 2, 1)])
    with pytest.raises(ValueError, match="not inside"):
        edge = Ridge(cx=19, cz=10, yaw_deg=0, top_length=4, top_width=1, height=1, side_run=2,
                     end_run=2)  # fmt: skip
        Scene.from_mesh(base.vertices, base.faces, [r, edge])


H = np.zeros((5, 5))


@pytest.mark.parametrize(
    "kwargs, exc, msg",
    [
        (dict(heights=np.zeros(5)), ValueError, "2-D"),
        (dict(heights=np.zeros((2, 2, 2))), ValueError, "2-D"),
        (dict(heights=np.zeros((1, 5))), ValueError, "2x2"),
        (dict(heights=np.array([["a", "b"], ["c", "d"]])), TypeError, "dtype"),
        (dict(heights=np.zeros((3, 3), bool)), TypeError, "bool"),
        (dict(heights=np.full((3, 3), np.nan)), ValueError, "NaN"),
        (dict(heights=np.full((3, 3), np.inf)), ValueError, "inf"),
        (dict(cell=0.0), ValueError, "cell"),
        (dict(cell=-1.0), ValueError, "cell"),
        (dict(cell=float("nan")), ValueError, "cell"),
        (dict(cell="1"), TypeError, "cell"),
        (dict(origin=(0.0,)), TypeError, "origin"),
        (dict(origin=(0.0, float("inf"))), ValueError, "origin"),
        (dict(features=[Crater(0.5, 0.5, 1, 1)]), ValueError, "not inside"),
        (dict(features=[Ridge(2, 2, 45, 2, 1, 1, 1, 1)]), ValueError, "not inside"),
        (dict(features=[{"kind": "crater"}]), TypeError, "features"),
        (dict(features=Crater(2, 2, 1, 1)), TypeError, "features"),
        (dict(crater_cells=0), ValueError, "crater_cells"),
        (dict(crater_cells=2.5), TypeError, "crater_cells"),
    ],
)
def test_from_heightmap_bad_input(kwargs, exc, msg):
    args = dict(heights=H, cell=1.0, origin=(0.0, 0.0), features=())
    args.update(kwargs)
    with pytest.raises(exc, match=msg):
        Scene.from_heightmap(**args)


def test_degenerate_and_empty_meshes():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)  # a vertical wall
    with pytest.raises(ValueError, match="degenerate"):
        Scene.from_arrays(v, np.array([[0, 1, 2], [0, 2, 3]]))
    with pytest.raises(ValueError, match="no triangles"):
        Scene.from_arrays(v, np.zeros((0, 3), np.int32))
    with pytest.raises(TypeError, match="integer"):
        Scene.from_arrays(v, np.array([[0.0, 1, 2]]))
    with pytest.raises(ValueError, match="NaN"):
        Scene.from_arrays(np.full((3, 3), np.nan), np.array([[0, 1, 2]]))


def test_crater_reach_is_each_rim_box_in_order():
    """``feature_crater.crater_reach``: the x/z extent of centre +- (radius + rim width) of every
    crater, in input order (patches pick the craters whose box meets theirs from it)."""
    from warp_terrain.scene.feature_crater import crater_reach

    rng = np.random.default_rng(3)
    craters = [
        Crater(float(x), float(z), float(r), 0.5, rim_height=0.1, rim_width=float(w))
        for x, z, r, w in rng.uniform([-50, -50, 1, 0], [50, 50, 6, 2], (20, 4))
    ]
    reach = crater_reach(craters)
    assert reach.shape == (4, 20)
    for k, c in enumerate(craters):
        lo_x, hi_x = c.cx - c.radius - c.rim_width, c.cx + c.radius + c.rim_width
        lo_z, hi_z = c.cz - c.radius - c.rim_width, c.cz + c.radius + c.rim_width
        np.testing.assert_allclose(reach[:, k], [lo_x, hi_x, lo_z, hi_z], rtol=0, atol=1e-12)
    assert crater_reach([]).shape == (4, 0)
