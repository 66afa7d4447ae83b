"""Ridge and Crater geometry helpers against the SPEC §5/§6 formulas, and their validation."""

import math

import numpy as np
import pytest

from warp_terrain import Crater, Ridge
from warp_terrain.scene.kinds import feature_from_dict


def test_ridge_surface_top_edges_and_regions():
    r = Ridge(cx=3.0, cz=-2.0, yaw_deg=30.0, top_length=10, top_width=2, height=1.5,
              side_run=3, end_run=4, y_base=0.5)  # fmt: skip
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))

    def world(xl, zl):
        return 3.0 + xl * c - zl * s, -2.0 + xl * s + zl * c

    x, z = world(0.0, 0.0)
    assert r.surface(x, z, r.y_base) == pytest.approx(2.0)
    assert r.region(np.array([x]), np.array([z]))[0] == 0
    # on the footprint edge the surface is y_base; just outside it is NaN
    x, z = world(0.0, 1 + 3 - 1e-9)
    assert r.surface(x, z, r.y_base) == pytest.approx(0.5, abs=1e-6)
    x, z = world(0.0, 4.01)
    assert np.isnan(r.surface(x, z, r.y_base))
    # regions 1..4 at the middle of each face
    pts = [world(0, 2.5), world(0, -2.5), world(7, 0), world(-7, 0)]
    reg = r.region(np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    assert reg.tolist() == [1, 2, 3, 4]
    # footprint AABB contains the rotated corners
    x0, z0, x1, z1 = r.footprint_aabb()
    for sx in (-1, 1):
        for sz in (-1, 1):
            x, z = world(sx * 9, sz * 4)
            assert x0 - 1e-9 <= x <= x1 + 1e-9 and z0 - 1e-9 <= z <= z1 + 1e-9


def test_crater_offset_profile():
    c = Crater(cx=1.0, cz=2.0, radius=4.0, depth=1.2, rim_height=0.3, rim_width=2.0)
    d = np.array([0.0, 2.0, 4.0, 5.0, 6.0, 7.0])
    off = c.offset(1.0 + d, np.full_like(d, 2.0))
    expect = [-1.2, -1.2 * (1 - 0.25), 0.0, 0.3, 0.0, 0.0]
    np.testing.assert_allclose(off, expect, atol=1e-12)
    assert Crater(0, 0, 1, 1).offset(np.array([1.5]), np.array([0.0]))[0] == 0


@pytest.mark.parametrize(
    "make, exc, msg",
    [
        (lambda: Ridge(0, 0, 0, 1, 1, 0, 1, 1), ValueError, "height"),
        (lambda: Ridge(0, 0, 0, -1, 1, 1, 1, 1), ValueError, "top_length"),
        (lambda: Ridge(0, 0, 0, 1, 1, 1, 1, float("nan")), ValueError, "end_run"),
        (lambda: Ridge(0, 0, "x", 1, 1, 1, 1, 1), TypeError, "yaw_deg"),
        (lambda: Ridge(0, 0, 0, 1, 1, 1, 1, 1, y_base=True), TypeError, "y_base"),
        (lambda: Crater(0, 0, 0, 1), ValueError, "radius"),
        (lambda: Crater(0, 0, 1, -1), ValueError, "depth"),
        (lambda: Crater(0, 0, 1, 1, rim_height=0.2), ValueError, "rim_width"),
        (lambda: Crater(0, float("inf"), 1, 1), ValueError, "cz"),
        (lambda: feature_from_dict({"kind": "hill"}), ValueError, "kind"),
        (
            lambda: feature_from_dict(
                {"kind": "crater", "cx": 0, "cz": 0, "radius": 1, "depth": 1, "rimm": 1}
            ),
            ValueError,
            "rimm",
        ),  # fmt: skip
    ],
)
def test_feature_validation(make, exc, msg):
    with pytest.raises(exc, match=msg):
        make()
