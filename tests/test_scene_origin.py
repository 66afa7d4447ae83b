"""World <-> local coordinates (#15): a scene at UTM-size coordinates gives the poses of the
same scene at the origin; float32 alone could not."""

import warnings

import numpy as np
import pytest

import warp_terrain as wt
from warp_terrain import Crater, Ridge, Scene
from warp_terrain.scene import CoordinatePrecisionWarning
from warp_terrain.scene.bundled import noise_heights

#: Where the shifted copy of the scene lies (world): x ~ 5e5 m, z ~ 4.1e6 m, as UTM.
SHIFT = (512345.0, 100.0, 4100123.0)
N = 3000


def _scene(shift=(0.0, 0.0, 0.0), **kw) -> Scene:
    """The same 40 m noise ground with a ridge and a rimmed crater, moved by ``shift``."""
    dx, dy, dz = shift
    h = noise_heights(81, 81, 0.5, (-20.0, -20.0), amplitude=0.6, wavelength=15.0, seed=3)
    feats = [
        Ridge(cx=5.0 + dx, cz=-4.0 + dz, yaw_deg=30.0, top_length=8.0, top_width=2.0,
              height=1.2, side_run=3.0, end_run=3.0, y_base=0.2 + dy),
        Crater(cx=-8.0 + dx, cz=7.0 + dz, radius=4.0, depth=0.9, rim_height=0.3, rim_width=1.0),
    ]  # fmt: skip
    return Scene.from_heightmap(h + dy, 0.5, (-20.0 + dx, -20.0 + dz), feats, **kw)


def _fleet(shift=(0.0, 0.0, 0.0)) -> dict:
    rng = np.random.default_rng(7)
    return dict(
        cx=rng.uniform(-15, 15, N) + shift[0],
        cz=rng.uniform(-15, 15, N) + shift[2],
        heading_deg=rng.uniform(0, 360, N),
        length=6.5,
        width=3.3,
        clearance=0.45,
    )


@pytest.fixture(scope="module")
def scenes():
    base = _scene()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a local origin leaves nothing to warn about
        moved = _scene(SHIFT, local_origin=SHIFT)
    return base, moved


def test_local_mesh_is_the_same(scenes):
    base, moved = scenes
    assert base.local_origin == (0.0, 0.0, 0.0) and moved.local_origin == SHIFT
    np.testing.assert_allclose(moved.vertices, base.vertices, atol=2e-5)
    (x0, z0), (x1, z1) = moved.bounds  # reported in world coordinates
    assert (x0, z0, x1, z1) == (SHIFT[0] - 20, SHIFT[2] - 20, SHIFT[0] + 20, SHIFT[2] + 20)
    assert moved.local_bounds == base.bounds
    assert moved.features[1].cx == SHIFT[0] - 8.0  # features as given: world
    local = moved.local_features
    assert local[1].cx == pytest.approx(-8.0) and local[0].y_base == pytest.approx(0.2)


def test_evaluate_same_poses(scenes):
    base, moved = scenes
    a = wt.evaluate(base, _fleet(), device="cpu")
    b = wt.evaluate(moved, _fleet(SHIFT), device="cpu")
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.branch, b.branch)
    assert (a.status == wt.Status.OK).mean() > 0.5
    assert set(np.unique(a.feature)) == {-1, 0, 1}  # both features govern some vehicles
    np.testing.assert_allclose(b.heights - SHIFT[1], a.heights, atol=1e-4)
    np.testing.assert_allclose(b.y - SHIFT[1], a.y, atol=1e-4)
    np.testing.assert_allclose(b.pitch, a.pitch, atol=1e-5)
    np.testing.assert_allclose(b.roll, a.roll, atol=1e-5)
    # previous poses are world heights too: an illegal vehicle reports them as given
    prev = np.full((N, 4), 123.25, np.float32)
    again = wt.evaluate(moved, _fleet(SHIFT), device="cpu", previous=prev, max_pitch_deg=3.0)
    ok = again.status == wt.Status.OK
    assert (~ok).sum() > 10
    np.testing.assert_array_equal(again.heights[~ok], 123.25)


def test_float32_alone_loses_the_ground(scenes):
    """The same world mesh without a local origin: float32 rounds z ~ 4.1e6 m to 0.25 m steps."""
    base, _ = scenes
    with pytest.warns(CoordinatePrecisionWarning, match="local_origin"):
        raw = _scene(SHIFT, local_origin=(0.0, 0.0, 0.0))
    world = base.vertices.astype(np.float64) + np.array(SHIFT)  # to ~2e-5 m
    assert np.abs(raw.vertices - world).max() > 0.05  # float32 steps are 0.25 m at 4.1e6 m
    a = wt.evaluate(base, _fleet(), device="cpu")
    c = wt.evaluate(raw, _fleet(SHIFT), device="cpu")
    both = (a.status == wt.Status.OK) & (c.status == wt.Status.OK)
    assert np.nanmax(np.abs(c.heights[both] - SHIFT[1] - a.heights[both])) > 1e-2


def test_rays_and_sweep_in_world_coordinates(scenes):
    base, moved = scenes
    rng = np.random.default_rng(1)
    xz = rng.uniform(-25, 25, (2000, 2))  # some off the terrain: NaN in both
    shift = np.array([SHIFT[0], SHIFT[2]])
    ha = wt.ray_heights(base, xz, device="cpu")
    hb = wt.ray_heights(moved, xz + shift, device="cpu")
    np.testing.assert_array_equal(np.isnan(ha), np.isnan(hb))
    np.testing.assert_allclose(hb - SHIFT[1], ha, atol=1e-4)

    def routes(d):
        starts = rng_r.uniform(-10, 10, (64, 2))
        return wt.Routes(
            cx=starts[:, 0] + d[0], cz=starts[:, 1] + d[1], heading_deg=rng_r.uniform(0, 360, 64),
            speed=3.0, heading_noise_deg=2.0, block_turn_deg=45.0,
            waypoints=np.array([[12.0, 12.0], [-12.0, 12.0]]) + d,
        )  # fmt: skip

    rng_r = np.random.default_rng(5)
    ra = routes(np.zeros(2))
    rng_r = np.random.default_rng(5)
    rb = routes(shift)
    kw = dict(steps=60, dt=0.2, seed=1, record_every=10, device="cpu")
    sa, sb = wt.sweep(base, ra, **kw), wt.sweep(moved, rb, **kw)
    np.testing.assert_array_equal(sa.blocked_steps, sb.blocked_steps)
    np.testing.assert_array_equal(sa.reached_goal, sb.reached_goal)
    assert sb.final_cx.dtype == np.float64 and sb.trajectory.cx.dtype == np.float64
    np.testing.assert_allclose(sb.start_cx - SHIFT[0], sa.start_cx, atol=1e-9)
    np.testing.assert_allclose(sb.final_cx - SHIFT[0], sa.final_cx, atol=1e-4)
    np.testing.assert_allclose(sb.final_cz - SHIFT[2], sa.final_cz, atol=1e-4)
    np.testing.assert_allclose(sb.final_y - SHIFT[1], sa.final_y, atol=1e-4)
    np.testing.assert_allclose(sb.trajectory.cz - SHIFT[2], sa.trajectory.cz, atol=1e-4)
    np.testing.assert_allclose(sb.trajectory.y - SHIFT[1], sa.trajectory.y, atol=1e-4)


def test_auto_origin():
    assert Scene.load("flat_crater").local_origin == (0.0, 0.0, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = _scene(SHIFT)  # default local_origin="auto"
    assert s.local_origin == (512000.0, 0.0, 4100000.0)  # centre rounded to 1 km; y fits
    assert np.abs(s.vertices).max() < 500
    x, z = s.to_world(*s.to_local(np.array([512345.123456]), np.array([4100123.654321])))
    # local float32 near the origin: ~3e-5 m steps at 345 m (a float32 world z has 0.25 m)
    assert abs(x[0] - 512345.123456) < 5e-5 and abs(z[0] - 4100123.654321) < 5e-5
    assert s.to_local(np.float64(512345.25), np.float64(4100123.5))[0].dtype == np.float32


def test_origin_errors_and_huge_terrain():
    v = np.array([[0, 0, 0], [1e5, 0, 0], [0, 0, 1e5]], np.float64)
    with pytest.warns(CoordinatePrecisionWarning, match="too large for float32 from any origin"):
        Scene(v, [[0, 1, 2]])  # 100 km across: no origin helps
    with pytest.raises(ValueError, match="local_origin"):
        Scene(v, [[0, 1, 2]], local_origin="centre")
    with pytest.raises(TypeError, match="local_origin"):
        Scene(v, [[0, 1, 2]], local_origin=(1.0, 2.0))


def test_files_keep_world_coordinates(scenes, tmp_path):
    _, moved = scenes
    moved.export(tmp_path / "m.ply")
    again = Scene.load(tmp_path / "m.ply")  # auto origin: no warning, same world bounds
    np.testing.assert_allclose(np.array(again.bounds), np.array(moved.bounds), atol=1e-6)
    moved.save_toml(tmp_path / "m.toml")
    back = Scene.load(tmp_path / "m.toml")
    assert back.local_origin == SHIFT  # not what "auto" picks: written out
    np.testing.assert_array_equal(back.vertices, moved.vertices)
    assert back.features == moved.features
    auto = _scene(SHIFT)
    auto.save_toml(tmp_path / "a.toml")
    assert "local_origin" not in (tmp_path / "a.toml").read_text()
    assert Scene.load(tmp_path / "a.toml").local_origin == auto.local_origin


def test_local_features_feed_the_kernels(scenes):
    """A moved scene's device feature table holds local centres (device_scene reads
    ``local_features``)."""
    from warp_terrain.device_scene import device_scene

    _, moved = scenes
    ds = device_scene(moved, "cpu")
    table = ds.features.numpy()
    assert table["cx"][1] == pytest.approx(-8.0) and table["cz"][1] == pytest.approx(7.0)
    assert table["top_height"][0] == pytest.approx(0.2 + 1.2)
