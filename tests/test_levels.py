"""SPEC §13 level rays (kernels/levels.py) against the float64 oracle (tests/oracle_levels.py):
a culvert on a flat ground grid, a trimesh bridge over a river bed, roofs, coincident faces."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import shapely
import trimesh
import warp as wp
from warp_terrain.kernels.features import FeatureParams
from warp_terrain.kernels.ground import (
    TERRAIN_HEIGHTFIELD,
    TERRAIN_MESH,
    Terrain,
    terrain_headroom_hit,
    terrain_height,
    terrain_level_height,
)
from warp_terrain.kernels.levels import headroom_hit, level_height, level_nudge

from tests import oracle_levels as oracle
from warp_terrain.device_scene import build_feature_grid, features_on_device
from warp_terrain.scene.bundled import flat_heights, noise_heights
from warp_terrain.scene.feature_culvert import Culvert, culvert_mesh
from warp_terrain.scene.feature_ridge import Ridge, frustum_mesh
from warp_terrain.scene.grid import grid_faces, grid_vertices

L = 7.0  # the tank's length: reach = L/2 (SPEC §13 default)
TOL = 1e-4


@wp.kernel
def _level_kernel(
    mesh: wp.uint64,
    xs: wp.array(dtype=float),
    zs: wp.array(dtype=float),
    y_from: wp.array(dtype=float),
    depth: float,
    out: wp.array(dtype=float),
):
    i = wp.tid()
    out[i] = level_height(mesh, xs[i], zs[i], y_from[i], depth)


@wp.kernel
def _headroom_kernel(
    mesh: wp.uint64,
    xs: wp.array(dtype=float),
    zs: wp.array(dtype=float),
    y_ground: wp.array(dtype=float),
    hull_height: float,
    tol: float,
    out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    out[i] = wp.where(headroom_hit(mesh, xs[i], zs[i], y_ground[i], hull_height, tol), 1, 0)


@wp.kernel
def _nudge_kernel(ys: wp.array(dtype=float), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = level_nudge(ys[i])


@wp.kernel
def _terrain_kernel(
    terrain: Terrain,
    xs: wp.array(dtype=float),
    zs: wp.array(dtype=float),
    y_from: wp.array(dtype=float),
    hull_height: float,
    levels: wp.array(dtype=float),
    tops: wp.array(dtype=float),
    roofs: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    y = terrain_level_height(terrain, xs[i], zs[i], y_from[i])
    levels[i] = y
    tops[i] = terrain_height(terrain, xs[i], zs[i])
    roofs[i] = wp.where(terrain_headroom_hit(terrain, xs[i], zs[i], y, hull_height, TOL), 1, 0)


def _mesh(vertices, faces, device) -> wp.Mesh:
    return wp.Mesh(
        points=wp.array(np.asarray(vertices, np.float32), dtype=wp.vec3, device=device),
        indices=wp.array(np.asarray(faces, np.int32).ravel(), dtype=wp.int32, device=device),
    )


def _f32(a, device):
    return wp.array(np.asarray(a, np.float32), dtype=float, device=device)


def kernel_levels(vertices, faces, x, z, y_from, device, depth=1e6) -> np.ndarray:
    """level_height per point, through a test kernel."""
    m = _mesh(vertices, faces, device)
    out = wp.empty(len(x), dtype=float, device=device)
    y_from = np.broadcast_to(y_from, np.shape(x))
    inputs = [m.id, _f32(x, device), _f32(z, device), _f32(y_from, device), float(depth)]
    wp.launch(_level_kernel, dim=len(x), inputs=inputs, outputs=[out], device=device)
    return out.numpy().astype(np.float64)


def kernel_headroom(vertices, faces, x, z, y_ground, hull_height, device) -> np.ndarray:
    """headroom_hit per point, through a test kernel."""
    m = _mesh(vertices, faces, device)
    out = wp.empty(len(x), dtype=wp.int32, device=device)
    y_ground = np.broadcast_to(y_ground, np.shape(x))
    inputs = [m.id, _f32(x, device), _f32(z, device), _f32(y_ground, device), hull_height, TOL]
    wp.launch(_headroom_kernel, dim=len(x), inputs=inputs, outputs=[out], device=device)
    return out.numpy().astype(bool)


def margin_at(magnitude: float) -> float:
    """Float32 noise [m] of heights and plan positions at world magnitude ``magnitude``."""
    return 2e-3 + 1e-6 * magnitude


def nudge_at(y: float) -> float:
    return 1e-3 + 8 * 2.0**-23 * abs(y)


def flat_grid(x0, z0, size, cell, y):
    """A flat ground grid ``size`` x ``size`` m from (x0, z0) at height ``y`` (float64)."""
    n = int(round(size / cell)) + 1
    v = grid_vertices(flat_heights(n, n, y), cell, (x0, z0))
    return v, grid_faces(n, n)


def join(*parts):
    """One mesh from several ``(vertices, faces)``."""
    vs, fs, n = [], [], 0
    for v, f in parts:
        vs.append(np.asarray(v, np.float64))
        fs.append(np.asarray(f, np.int64) + n)
        n += len(v)
    return np.concatenate(vs), np.concatenate(fs)


# ----------------------------------------------------------------------------- the culvert

OFFSETS = [(0.0, 0.0, 0.0), (9000.0, 9500.0, -9000.0)]  # world magnitudes up to ~1e4 m


@functools.cache
def culvert_scene(offset: tuple, tunnel_height: float):
    """A culvert (road along x' at yaw 30 deg) on a flat 4 m grid; (culvert, y_base, v, f)."""
    ox, oy, oz = offset
    c = Culvert(ox + 1.3, oz - 0.7, 30.0, 20.0, 8.0, 5.0, 6.0, 8.0, 4.0, tunnel_height)
    y_base = oy + 0.25
    v, f = join(flat_grid(ox - 41.0, oz - 39.0, 80.0, 4.0, y_base), culvert_mesh(c, y_base))
    return c, y_base, v, f


def local(c: Culvert, x, z):
    xl, zl, _, _ = Ridge(**c.ridge_fields()).local_uv(x, z)
    return xl, zl


def points_in(c: Culvert, rng, n, xl_half, zl_half):
    """``n`` random world points with |x'| < xl_half, |z'| < zl_half."""
    xl = rng.uniform(-xl_half, xl_half, n)
    zl = rng.uniform(-zl_half, zl_half, n)
    yaw = math.radians(c.yaw_deg)
    x = c.cx + xl * math.cos(yaw) - zl * math.sin(yaw)
    z = c.cz + xl * math.sin(yaw) + zl * math.cos(yaw)
    return x, z


def set_aside(v, f, x, z, heights, magnitude) -> np.ndarray:
    """SPEC §11: points whose answer float32 may decide either way."""
    m = margin_at(magnitude)
    near = oracle.near_edges(v, f, x, z, m)
    for h in heights:
        near |= oracle.near_heights(v, f, x, z, h, m)
    return near


def assert_levels_agree(v, f, x, z, y_from, got, magnitude):
    want = oracle.level_height(v, f, x, z, y_from)
    keep = ~set_aside(v, f, x, z, [y_from], magnitude)
    assert keep.mean() > 0.8
    np.testing.assert_array_equal(np.isnan(got[keep]), np.isnan(want[keep]))
    ok = keep & ~np.isnan(want)
    np.testing.assert_allclose(got[ok], want[ok], rtol=0, atol=margin_at(magnitude))
    return want, keep


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("tunnel_height", [4.0, 2.5])  # > L/2 and < L/2
def test_culvert_levels_agree_with_oracle(device, offset, tunnel_height):
    """Random points over the whole footprint, y_from anywhere from below the floor to above
    the road: the kernel is the oracle's highest upward face at or below y_from."""
    c, y_base, v, f = culvert_scene(offset, tunnel_height)
    rng = np.random.default_rng(1)
    x, z = points_in(c, rng, 3000, 22.0, 16.0)
    y_from = y_base + rng.uniform(-1.0, c.height + 2.0, len(x))
    got = kernel_levels(v, f, x, z, y_from, device)
    want, keep = assert_levels_agree(v, f, x, z, y_from, got, abs(offset[1]))
    # the draw reaches every level: the floor under the roof, the road, the side faces
    assert np.sum(keep & np.isclose(want, y_base) & (y_from > y_base + tunnel_height)) > 20
    assert np.sum(keep & np.isclose(want, y_base + c.height)) > 20


@pytest.mark.parametrize("offset", OFFSETS)
def test_culvert_road_reads_road(device, offset):
    """A corner on the road with y_from = road + L/2 reads the road, never the floor under it."""
    c, y_base, v, f = culvert_scene(offset, 4.0)
    x, z = points_in(c, np.random.default_rng(2), 500, c.top_length / 2, c.top_width / 2)
    road = y_base + c.height
    got = kernel_levels(v, f, x, z, road + L / 2, device)
    keep = ~set_aside(v, f, x, z, [], abs(offset[1]))
    np.testing.assert_allclose(got[keep], road, rtol=0, atol=margin_at(abs(offset[1])))


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("tunnel_height", [4.0, 2.5])  # the roof above y_from, and below it
def test_culvert_tunnel_reads_floor(device, offset, tunnel_height):
    """In the tunnel with y_from = floor + L/2: the floor wherever the embankment above
    rises over y_from, also when y_from is inside the material above the roof (the cast
    passes the roof's underside); where a side face above the mouth is at or below y_from,
    that face (the oracle agrees on all)."""
    c, y_base, v, f = culvert_scene(offset, tunnel_height)
    wb = c.top_width / 2 + c.side_run
    x, z = points_in(c, np.random.default_rng(3), 1500, c.tunnel_width / 2, wb)
    y_from = y_base + L / 2
    got = kernel_levels(v, f, x, z, y_from, device)
    want, keep = assert_levels_agree(v, f, x, z, y_from, got, abs(offset[1]))
    above = Ridge(**c.ridge_fields()).surface(x, z, y_base)
    covered = keep & (above > y_from + 0.01)
    np.testing.assert_allclose(got[covered], y_base, rtol=0, atol=margin_at(abs(offset[1])))
    _, zl = local(c, x, z)
    under_roof = covered & (np.abs(zl) < c.mouth_half_length() - 0.01)
    assert under_roof.sum() > 100
    if tunnel_height < L / 2:  # y_from lies in the material over the roof
        slope = keep & (above < y_from - 0.01) & (above > y_base + tunnel_height + 0.01)
        assert slope.sum() > 20
        np.testing.assert_allclose(got[slope], above[slope], atol=margin_at(abs(offset[1])))
    else:  # the roof is above y_from: every tunnel point reads the floor
        np.testing.assert_allclose(got[keep], y_base, rtol=0, atol=margin_at(abs(offset[1])))


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("tunnel_height", [4.0, 2.5])
def test_culvert_headroom(device, offset, tunnel_height):
    """From the floor: a hull taller than the tunnel meets the roof wherever the roof is over
    it, one lower than the tunnel never does; the oracle agrees on every point."""
    c, y_base, v, f = culvert_scene(offset, tunnel_height)
    wb = c.top_width / 2 + c.side_run
    x, z = points_in(c, np.random.default_rng(4), 1500, c.tunnel_width / 2, wb)
    _, zl = local(c, x, z)
    zr = c.mouth_half_length()
    skip = max(TOL, nudge_at(y_base))
    for hull, expect_under_roof in ((tunnel_height + 0.5, True), (tunnel_height - 0.5, False)):
        got = kernel_headroom(v, f, x, z, y_base, hull, device)
        want = oracle.headroom_hit(v, f, x, z, y_base, hull, skip)
        keep = ~set_aside(v, f, x, z, [y_base + hull], abs(offset[1]))
        np.testing.assert_array_equal(got[keep], want[keep])
        under = keep & (np.abs(zl) < zr - 0.01)
        assert under.sum() > 100
        assert np.all(got[under] == expect_under_roof)
        assert not np.any(got[keep & (np.abs(zl) > zr + 0.01)])  # the open mouths


def test_headroom_ignores_the_ground_face(device):
    """The upward cast from a point on the ground does not hit the ground's own face, nor the
    face of a closed solid's bottom lying on it (both within the skip)."""
    ridge = Ridge(0.0, 0.0, 0.0, 4.0, 4.0, 2.0, 3.0, 3.0, 0.0)
    ground = flat_grid(-20.0, -20.0, 40.0, 2.0, 0.0)
    v, f = join(ground, frustum_mesh(ridge, 0.0))
    rng = np.random.default_rng(5)
    x, z = rng.uniform(-19, 19, 400), rng.uniform(-19, 19, 400)
    inside = ridge.region(x, z) >= 0
    got = kernel_headroom(v, f, x, z, 0.0, 10.0, device)
    keep = ~oracle.near_edges(v, f, x, z, 1e-3)
    np.testing.assert_array_equal(got[keep], inside[keep])  # only the frustum's top or faces
    assert not np.any(kernel_headroom(*ground, x, z, 0.0, 10.0, device))


# ----------------------------------------------------------------------------- the bridge


@functools.cache
def bridge_scene():
    """A deck box (40 x 1 x 10 m, yaw 20 deg, bottom at y = 2) over a river bed grid whose
    channel runs along z (3 m deep at x = 50); built with trimesh."""
    n, cell = 41, 2.5
    xs = cell * np.arange(n)
    bed = -3.0 * np.exp(-(((xs - 50.0) / 10.0) ** 2))
    heights = np.tile(bed, (n, 1))
    ground = trimesh.Trimesh(
        grid_vertices(heights, cell, (0.0, 0.0)), grid_faces(n, n), process=False
    )
    deck = trimesh.creation.box(extents=[40.0, 1.0, 10.0])
    deck.apply_transform(trimesh.transformations.rotation_matrix(math.radians(20), [0, 1, 0]))
    deck.apply_translation([50.0, 2.5, 50.0])
    assert deck.is_watertight and deck.volume > 0  # outward faces: the underside faces down
    both = trimesh.util.concatenate([ground, deck])
    return np.asarray(both.vertices), np.asarray(both.faces), deck


@pytest.mark.parametrize(
    "y_from, what",
    [(6.5, "above the deck"), (2.5, "inside the deck"), (1.0, "under the deck"), (None, "any")],
)
def test_bridge_levels(device, y_from, what):
    """Over the deck from above: the deck's top; from inside it or under it: the river bed
    (the underside is passed); at random heights: the oracle."""
    v, f, deck = bridge_scene()
    rng = np.random.default_rng(6)
    x, z = rng.uniform(20, 80, 2000), rng.uniform(20, 80, 2000)
    y = rng.uniform(-4.0, 5.0, len(x)) if y_from is None else np.full(len(x), y_from)
    got = kernel_levels(v, f, x, z, y, device)
    want, keep = assert_levels_agree(v, f, x, z, y, got, 100.0)
    plan = shapely.MultiPoint(deck.vertices[:, [0, 2]]).convex_hull
    on_deck = keep & shapely.contains_xy(plan, x, z)
    assert on_deck.sum() > 100
    bed = oracle.level_height(v, f, x, z, 0.5)  # the bed alone
    if y_from == 6.5:
        np.testing.assert_allclose(got[on_deck], 3.0, atol=1e-4)
    elif y_from is not None:
        np.testing.assert_allclose(got[on_deck], bed[on_deck], atol=1e-4)


def test_bridge_headroom(device):
    """From the river bed under the deck, a 4 m hull meets the deck's underside (at 2 m) where
    the bed is higher than -2 m, not where the channel is deeper."""
    v, f, deck = bridge_scene()
    rng = np.random.default_rng(7)
    x, z = rng.uniform(20, 80, 2000), rng.uniform(20, 80, 2000)
    bed = oracle.level_height(v, f, x, z, 0.5)
    got = kernel_headroom(v, f, x, z, bed, 4.0, device)
    want = oracle.headroom_hit(v, f, x, z, bed, 4.0, max(TOL, nudge_at(0.0)))
    keep = ~set_aside(v, f, x, z, [bed + 4.0], 100.0)
    np.testing.assert_array_equal(got[keep], want[keep])
    assert got[keep].sum() > 100 and (~got[keep]).sum() > 100


# ----------------------------------------------------------------------------- edge cases


def test_below_every_surface_is_nan(device):
    """y_from under every surface, or a depth that stops short of the ground: NaN."""
    v, f, _ = bridge_scene()
    rng = np.random.default_rng(8)
    x, z = rng.uniform(1, 99, 500), rng.uniform(1, 99, 500)
    assert np.all(np.isnan(kernel_levels(v, f, x, z, -10.0, device)))
    assert np.all(np.isnan(kernel_levels(v, f, x, z, 10.0, device, depth=5.0)))
    assert not np.any(np.isnan(kernel_levels(v, f, x, z, 10.0, device, depth=20.0)))


def test_downward_faces_are_never_ground(device):
    """A roof (normal down) over the ground is passed: the ground under it is read (the first
    hit, what SPEC §2's ray returns, is the roof); a roof alone is no ground at all (NaN)."""
    ground = flat_grid(-10.0, -10.0, 20.0, 2.0, 0.0)
    roof_v = np.array([[-5, 3, -5], [5, 3, -5], [5, 3, 5], [-5, 3, 5]], np.float64)
    roof_f = np.array([[0, 1, 2], [0, 2, 3]])  # wound clockwise from above: normal down
    _, ny = oracle.vertical_hits(roof_v, roof_f, [0.0], [0.0])
    assert np.all(ny < 0)
    v, f = join(ground, (roof_v, roof_f))
    rng = np.random.default_rng(9)
    x, z = rng.uniform(-4.9, 4.9, 300), rng.uniform(-4.9, 4.9, 300)
    keep = ~oracle.near_edges(v, f, x, z, 1e-3)
    np.testing.assert_allclose(oracle.highest(v, f, x, z)[keep], 3.0)  # SPEC §2's answer
    np.testing.assert_allclose(kernel_levels(v, f, x, z, 10.0, device)[keep], 0.0, atol=1e-5)
    assert np.all(np.isnan(kernel_levels(roof_v, roof_f, x, z, 10.0, device)))
    many = join(ground, *[(roof_v + [0, 1 + k, 0], roof_f) for k in range(8)])  # 8 roofs
    np.testing.assert_allclose(kernel_levels(*many, x, z, 20.0, device)[keep], 0.0, atol=1e-5)


@pytest.mark.parametrize("y_ground", [0.0, 9500.0])
def test_coincident_upward_face_under_a_roof(device, y_ground):
    """A ridge frustum (closed: its bottom faces down) standing on flat ground: from inside
    the ridge, the cast meets the bottom and the ground at the same height; the ground is
    read (a nudge below both would find nothing, NaN)."""
    ridge = Ridge(0.3, -0.2, 17.0, 6.0, 3.0, 4.0, 4.0, 5.0, y_ground)
    v, f = join(flat_grid(-20.0, -20.0, 40.0, 2.0, y_ground), frustum_mesh(ridge, y_ground))
    rng = np.random.default_rng(10)
    x, z = rng.uniform(-10, 10, 2000), rng.uniform(-10, 10, 2000)
    y_from = y_ground + 1.0
    inside = ridge.surface(x, z, y_ground) > y_from + 0.01
    assert inside.sum() > 200
    got = kernel_levels(v, f, x, z, y_from, device)
    keep = inside & ~oracle.near_edges(v, f, x, z, margin_at(y_ground))
    np.testing.assert_allclose(got[keep], y_ground, rtol=0, atol=margin_at(y_ground))
    assert_levels_agree(v, f, x, z, y_from, got, y_ground)


def test_level_nudge_exceeds_float32_noise(device):
    """The nudge is a few times the float32 spacing at every magnitude up to 1e4 m and stays
    thin (about 1 cm at 1e4 m)."""
    ys = np.array([0.0, 1.0, 100.0, 1e3, 8191.0, 1e4, -1e4], np.float32)
    out = wp.empty(len(ys), dtype=float, device=device)
    wp.launch(_nudge_kernel, dim=len(ys), inputs=[_f32(ys, device)], outputs=[out], device=device)
    nudge = out.numpy()
    assert np.all(nudge >= 4 * np.spacing(np.abs(ys)))
    assert np.all(nudge >= 1e-3) and np.all(nudge < 0.011)
    np.testing.assert_allclose(nudge, [nudge_at(y) for y in ys], rtol=1e-5)


def terrain_run(t, x, z, y_from, hull, device):
    """(level, top ray, headroom) per point on Terrain ``t`` through the test kernel."""
    outs = [wp.empty(len(x), dtype=d, device=device) for d in (float, float, wp.int32)]
    y_from = _f32(np.broadcast_to(y_from, np.shape(x)), device)
    inputs = [t, _f32(x, device), _f32(z, device), y_from, hull]
    wp.launch(_terrain_kernel, dim=len(x), inputs=inputs, outputs=outs, device=device)
    level, ray, roof = (o.numpy() for o in outs)
    return level.astype(np.float64), ray.astype(np.float64), roof.astype(bool)


def test_terrain_wrappers(device):
    """On a scene's Terrain (top/depth as device_scene sets them): y_from NaN is SPEC §2's ray
    from the top (the deck), else the level (the bed under the deck); headroom off with a NaN
    hull, on with a hull; on a heightfield terrain, one surface: no roof, NaN above y_from."""
    v, f, _ = bridge_scene()
    m = _mesh(v, f, device)
    t = Terrain()
    t.kind, t.mesh, t.heightfield, t.roofs = TERRAIN_MESH, m.id, 0, 1
    t.top = float(v[:, 1].max() + 1.0)
    t.depth = t.top - float(v[:, 1].min()) + 1.0
    no_features = wp.empty(0, dtype=FeatureParams, device=device)
    t.features, _keep = features_on_device(
        no_features, build_feature_grid(np.zeros((0, 4)), device), device
    )
    rng = np.random.default_rng(11)
    x, z = rng.uniform(20, 80, 500), rng.uniform(20, 80, 500)
    keep = ~oracle.near_edges(v, f, x, z, 1e-3)
    top = oracle.highest(v, f, x, z)
    bed = oracle.level_height(v, f, x, z, 0.5)

    def run(y_from, hull):
        return terrain_run(t, x, z, y_from, hull, device)

    level, ray, roof = run(np.nan, np.nan)
    np.testing.assert_allclose(level[keep], top[keep], atol=1e-4)
    np.testing.assert_allclose(ray[keep], top[keep], atol=1e-4)
    assert not roof.any()
    level, _, roof = run(1.0, 4.0)
    np.testing.assert_allclose(level[keep], bed[keep], atol=1e-4)
    want = oracle.headroom_hit(v, f, x, z, bed, 4.0, max(TOL, nudge_at(0.0)))
    ok = keep & ~set_aside(v, f, x, z, [bed + 4.0], 100.0)
    np.testing.assert_array_equal(roof[ok], want[ok])
    assert roof[ok].sum() > 10
    level, _, _ = run(100.0, 4.0)  # y_from above the top: the top's answer
    np.testing.assert_allclose(level[keep], top[keep], atol=1e-4)


def test_terrain_wrappers_heightfield(device):
    """A height-grid scene answered from its heightfield and from its mesh: one level, so the
    same heights; NaN where the ground is above y_from; no headroom (on the heightfield, and
    on the mesh away from the ridge's closed frustum)."""
    from warp_terrain import Scene
    from warp_terrain.device_scene import device_scene

    heights = noise_heights(41, 41, 1.0, (0.0, 0.0), amplitude=1.0, wavelength=15.0, seed=3)
    scene = Scene.from_heightmap(heights, 1.0, features=[Ridge(20, 20, 10, 4, 3, 2, 3, 3)])
    by_mesh = scene.with_ray_backend("mesh")  # held: its device scene owns the wp.Mesh
    grid, mesh = device_scene(scene, device).terrain, device_scene(by_mesh, device).terrain
    assert grid.kind == TERRAIN_HEIGHTFIELD and mesh.kind == TERRAIN_MESH
    rng = np.random.default_rng(12)
    x, z = rng.uniform(0.5, 39.5, 800), rng.uniform(0.5, 39.5, 800)
    x, z = x - scene.local_origin[0], z - scene.local_origin[1]  # kernels take local (x, z)
    g_level, g_top, g_roof = terrain_run(grid, x, z, 10.0, 3.0, device)
    m_level, m_top, m_roof = terrain_run(mesh, x, z, 10.0, 3.0, device)
    np.testing.assert_allclose(g_level, g_top, atol=1e-4)
    np.testing.assert_allclose(m_level, g_top, atol=1e-4)
    assert not g_roof.any()
    off_ridge = (
        Ridge(20, 20, 10, 4, 3, 2, 3, 3).region(
            x + scene.local_origin[0], z + scene.local_origin[1]
        )
        < 0
    )
    assert off_ridge.sum() > 500 and not m_roof[off_ridge].any()
    y_from = g_top - 0.3 + 0.6 * rng.uniform(size=len(x))  # just under or over the ground
    g_level, _, _ = terrain_run(grid, x, z, y_from, np.nan, device)
    m_level, _, _ = terrain_run(mesh, x, z, y_from, np.nan, device)
    clear = np.abs(y_from - g_top) > 1e-3
    below = clear & (y_from < g_top)
    assert below.sum() > 100 and np.all(np.isnan(g_level[below]))
    np.testing.assert_allclose(g_level[clear & ~below], g_top[clear & ~below], atol=1e-4)
    np.testing.assert_array_equal(np.isnan(m_level[clear & off_ridge]), below[clear & off_ridge])
