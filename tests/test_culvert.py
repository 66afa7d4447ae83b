"""warp_terrain/scene/feature_culvert.py (SPEC §13): the Culvert record, its mesh (trimesh: watertight,
oriented, the frustum's volume less the tunnel's), its surface against the SPEC §5 ridge, and
the tunnel walls' footprints (shapely)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import trimesh

from tests import oracle_levels as oracle
from warp_terrain.scene.feature_culvert import (
    BASE_QUADS,
    Culvert,
    culvert_mesh,
    culvert_walls,
    quads_to_triangles,
    roof_height,
)
from warp_terrain.scene.feature_ridge import Ridge

ARGS = dict(
    cx=3.0,
    cz=-2.0,
    yaw_deg=30.0,
    top_length=20.0,
    top_width=8.0,
    height=5.0,
    side_run=6.0,
    end_run=8.0,
    tunnel_width=4.0,
    tunnel_height=3.0,
)

CULVERTS = [
    Culvert(**ARGS),
    Culvert(**{**ARGS, "yaw_deg": -115.0, "tunnel_width": 19.0, "tunnel_height": 4.9}),
    Culvert(**{**ARGS, "yaw_deg": 90.0, "top_width": 0.5, "side_run": 1.0, "end_run": 0.2}),
]


def frustum_volume(c: Culvert) -> float:
    """Prismatoid volume of the embankment without its tunnel."""
    top = c.top_length * c.top_width
    bot = (c.top_length + 2 * c.end_run) * (c.top_width + 2 * c.side_run)
    mid = (c.top_length + c.end_run) * (c.top_width + c.side_run)
    return c.height / 6 * (top + bot + 4 * mid)


def tunnel_volume(c: Culvert) -> float:
    """The tunnel inside the embankment: |x'| <= tw/2, y <= th, |z'| <= Wt/2 + Rs (1 - y/H)."""
    th = c.tunnel_height
    return c.tunnel_width * (c.top_width * th + 2 * c.side_run * (th - th**2 / (2 * c.height)))


def test_record_round_trip_and_ridge():
    c = Culvert(**ARGS)
    d = c.to_dict()
    assert d == {"kind": "culvert", **ARGS}
    assert Culvert.from_dict(d) == c
    assert roof_height(c) == 3.0 and roof_height(c, 10.0) == 13.0
    r = Ridge(**{**c.ridge_fields(), "y_base": 1.5})
    assert (r.top_length, r.top_width, r.height, r.side_run, r.end_run, r.y_base) == (
        20.0,
        8.0,
        5.0,
        6.0,
        8.0,
        1.5,
    )
    assert c.footprint_aabb() == r.footprint_aabb()


@pytest.mark.parametrize(
    "change, message",
    [
        ({"height": 0.0}, "Culvert.height must be > 0 m, got 0.0"),
        ({"side_run": -1.0}, "Culvert.side_run must be > 0 m"),
        ({"top_width": 0.0}, "Culvert.top_width must be > 0 m"),
        ({"tunnel_width": 0.0}, "Culvert.tunnel_width must be > 0 m"),
        ({"tunnel_width": 20.0}, "Culvert.tunnel_width must be < top_length (20.0 m), got 20.0"),
        ({"tunnel_height": 5.5}, "Culvert.tunnel_height must be < height (5.0 m), got 5.5"),
        ({"cx": math.nan}, "Culvert.cx must be finite, got nan"),
        ({"yaw_deg": math.inf}, "Culvert.yaw_deg must be finite"),
    ],
)
def test_invalid_fields_are_named(change, message):
    with pytest.raises(ValueError) as e:
        Culvert(**{**ARGS, **change})
    assert message in str(e.value) and "\n" not in str(e.value)


def test_from_dict_errors():
    with pytest.raises(TypeError, match=r"Culvert.height must be a number, got '5'"):
        Culvert.from_dict({**ARGS, "height": "5"})
    with pytest.raises(ValueError, match=r"unknown culvert field\(s\) \['y_bass'\]"):
        Culvert.from_dict({**ARGS, "y_bass": 0.0})
    assert Culvert.from_dict({**ARGS, "y_base": 2.0}).y_base == 2.0  # optional, as a ridge's
    assert "y_base" not in Culvert(**ARGS).to_dict() and Culvert(**ARGS).y_base is None
    with pytest.raises(ValueError, match=r"missing field\(s\) \['tunnel_height'\]"):
        Culvert.from_dict({k: v for k, v in ARGS.items() if k != "tunnel_height"})
    with pytest.raises(ValueError, match="kind must be 'culvert', got 'ridge'"):
        Culvert.from_dict({**ARGS, "kind": "ridge"})
    assert Culvert.from_dict(ARGS) == Culvert(**ARGS)  # kind may be left out


@pytest.mark.parametrize("c", CULVERTS)
def test_mesh_closes_watertight_with_the_base(c):
    """With the two base pieces the surface is a closed, consistently wound solid whose volume
    (positive: faces point outward) is the frustum's less the tunnel's."""
    v, f = culvert_mesh(c, 2.0)
    assert v.shape == (16, 3) and f.shape == (24, 3)
    solid = trimesh.Trimesh(v, np.concatenate([f, quads_to_triangles(BASE_QUADS)]), process=False)
    assert solid.is_watertight and solid.is_winding_consistent
    assert solid.volume == pytest.approx(frustum_volume(c) - tunnel_volume(c), rel=1e-9)
    assert not trimesh.Trimesh(v, f, process=False).is_watertight  # open at the bottom
    np.testing.assert_allclose(v[:, 1].min(), 2.0)
    np.testing.assert_allclose(v[:, 1].max(), 2.0 + c.height)


@pytest.mark.parametrize("c", CULVERTS)
def test_face_orientation(c):
    """The road faces up, the roof down, each tunnel wall toward the tunnel's axis."""
    v, f = culvert_mesh(c, 0.0)
    n = trimesh.Trimesh(v, f, process=False).face_normals
    np.testing.assert_allclose(n[0:2], [[0, 1, 0]] * 2, atol=1e-12)  # top
    np.testing.assert_allclose(n[22:24], [[0, -1, 0]] * 2, atol=1e-12)  # roof
    centroid = v[f].mean(axis=1)
    walls = np.arange(18, 22)
    np.testing.assert_allclose(n[walls, 1], 0.0, atol=1e-12)
    to_axis = np.array([c.cx, 0.0, c.cz]) - centroid[walls]
    yaw = math.radians(c.yaw_deg)
    axis_x = np.array([math.cos(yaw), 0.0, math.sin(yaw)])  # x' (the road)
    assert np.all(np.sum(n[walls] * to_axis, axis=1) > 0)
    np.testing.assert_allclose(np.abs(n[walls] @ axis_x), 1.0, atol=1e-12)
    assert np.all(n[2:18, 1] > 0)  # side and end faces slope up and outward


@pytest.mark.parametrize("c", CULVERTS)
def test_surface_is_the_ridge_over_the_tunnel(c):
    """Seen from above, the mesh is SPEC §5's frustum (Ridge.surface) everywhere except the
    tunnel's open mouths (no surface over the floor); under the roof, the roof at
    tunnel_height faces down and the embankment's surface is above it."""
    v, f = culvert_mesh(c, 1.0)
    ridge = Ridge(**{**c.ridge_fields(), "y_base": 1.0})
    hx, hz = ridge.half_extents()
    rng = np.random.default_rng(0)
    xl, zl = rng.uniform(-hx, hx, 4000), rng.uniform(-hz, hz, 4000)
    yaw = math.radians(c.yaw_deg)
    x = c.cx + xl * math.cos(yaw) - zl * math.sin(yaw)
    z = c.cz + xl * math.sin(yaw) + zl * math.cos(yaw)
    keep = ~oracle.near_edges(v, f, x, z, 1e-6)
    x, z, xl, zl = x[keep], z[keep], xl[keep], zl[keep]
    top = oracle.highest(v, f, x, z)
    spec = ridge.surface(x, z, 1.0)
    mouth = (np.abs(xl) < c.tunnel_width / 2) & (np.abs(zl) > c.mouth_half_length())
    np.testing.assert_allclose(top[~mouth], spec[~mouth], atol=1e-9)
    assert mouth.sum() > 10 and np.all(np.isnan(top[mouth]))
    y, ny = oracle.vertical_hits(v, f, x, z)
    roof = (np.abs(xl) < c.tunnel_width / 2) & ~mouth
    lowest = np.nanmin(y[roof], axis=1)
    np.testing.assert_allclose(lowest, 1.0 + c.tunnel_height, atol=1e-9)
    face = np.nanargmin(y[roof], axis=1)
    assert np.all(ny[face] < 0)
    assert np.all(oracle.level_height(v, f, x[roof], z[roof], 100.0) == top[roof])


@pytest.mark.parametrize("c", CULVERTS)
def test_walls_are_thin_strips_beside_the_tunnel(c):
    """Each wall footprint is a thin strip along one tunnel wall, on the material's side: the
    mesh's wall faces lie on its inner edge, it holds no point of the tunnel, and a vehicle
    in the tunnel overlaps both walls when wider than the tunnel and neither when narrower."""
    walls = [shapely.Polygon(w) for w in culvert_walls(c)]
    wb = c.top_width / 2 + c.side_run
    for w in walls:
        assert w.is_valid and w.area == pytest.approx(0.1 * 2 * wb)
    v, _ = culvert_mesh(c, 0.0)
    for w, idx in zip(walls, [(8, 11, 12, 15), (9, 10, 13, 14)], strict=True):
        assert max(w.exterior.distance(shapely.Point(v[i, 0], v[i, 2])) for i in idx) < 1e-9
    yaw = math.radians(c.yaw_deg)

    def rect(width, length):
        xl = np.array([-1, 1, 1, -1]) * width / 2
        zl = np.array([-1, -1, 1, 1]) * length / 2
        x = c.cx + xl * math.cos(yaw) - zl * math.sin(yaw)
        z = c.cz + xl * math.sin(yaw) + zl * math.cos(yaw)
        return shapely.Polygon(np.stack([x, z], 1))

    tunnel = rect(c.tunnel_width, 2 * wb)
    assert all(tunnel.intersection(w).area < 1e-9 for w in walls)
    assert all(rect(c.tunnel_width + 0.05, 3.0).intersection(w).area > 1e-3 for w in walls)
    assert not any(rect(c.tunnel_width - 0.05, 3.0).intersects(w) for w in walls)
    with pytest.raises(ValueError, match="culvert_walls: thickness must be > 0 m"):
        culvert_walls(c, 0.0)
