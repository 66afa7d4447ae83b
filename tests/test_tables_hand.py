"""Hand-worked cases for every branch and numbered step of the decision tables (SPEC §1-§9).

Every expected number below is worked out by hand from SPEC.md on exact, piecewise-planar
meshes (tests/hand_scenes.py), with the arithmetic in the comments; nothing is taken from the
kernels. Most cases use ``samples=3`` (K = 3: obstruction samples at s = 1/4, 1/2, 3/4) so that
each obstruction is three lines of arithmetic.

Conventions used throughout (SPEC §1): heading ψ, forward f = (cos ψ, sin ψ), right
s = (-sin ψ, cos ψ) in (x, z); corners 0 = c + L/2 f - W/2 s (front-left), 1 = c + L/2 f + W/2 s,
2 = c - L/2 f - W/2 s, 3 = c - L/2 f + W/2 s. For ψ = 0 and a centre (X, Z), L = 4, W = 2:
p0 = (X+2, Z-1), p1 = (X+2, Z+1), p2 = (X-2, Z-1), p3 = (X-2, Z+1).

"Plateau" = a flat-topped bump whose top follows the ground plane at ``plane + h``; its
footprint is given next to it, and samples or corners outside a footprint read the plane.
Plateau heights are dyadic so that a ray on a plateau top returns the height bit for bit:
the tie-break cases put both tied corners on plateau tops of the same height.

Every test takes the ``device`` argument that tests/conftest.py parametrises ("cpu", plus
"cuda:0" where Warp sees a GPU). Two SPEC outcomes no input can reach are shown as such:
the settle rule's diagonal tie (g0+g3 == g1+g2 means the rays are already planar) and
§6.3's UNRESOLVED flag (see test_crater_two_inside_unresolved_is_unreachable).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import warp_terrain as wt
from warp_terrain import Branch, Flags, Status

try:  # tests/ is on sys.path under pytest's default (prepend) import mode
    from hand_scenes import MeshBuilder
except ImportError:  # tests/ is a package
    from tests.hand_scenes import MeshBuilder

FIELDS = ("cx", "cz", "heading_deg", "length", "width", "clearance")
OK, STRIKE, NO_GROUND, TOO_STEEP = (
    Status.OK,
    Status.BELLY_STRIKE,
    Status.NO_GROUND,
    Status.TOO_STEEP,
)


# -------------------------------------------------------------------------------------------
# helpers
# -------------------------------------------------------------------------------------------


def fleet(vehicles):
    """Columns from vehicles given as (cx, cz, heading_deg, length, width, clearance)."""
    cols = list(zip(*vehicles, strict=True))
    return {k: np.asarray(c, np.float64) for k, c in zip(FIELDS, cols, strict=True)}


def run(scene, device, vehicles, samples=3, **kw):
    return wt.evaluate(scene, fleet(vehicles), device=device, samples=samples, workers=1, **kw)


def check_pose_formulas(r, i, length, width):
    """SPEC §8: y, pitch, roll from the reported heights; rectangle condition when legal."""
    h = r.heights[i].astype(np.float64)
    if np.isnan(h).any():
        assert np.isnan(h).all(), h
        assert np.isnan([r.y[i], r.pitch[i], r.roll[i]]).all()
        return
    assert r.y[i] == pytest.approx(h.mean(), abs=1e-5)
    pitch = math.atan2(((h[0] + h[1]) - (h[2] + h[3])) / 2, length)
    roll = math.atan2(((h[0] + h[2]) - (h[1] + h[3])) / 2, width)
    assert r.pitch[i] == pytest.approx(pitch, abs=1e-5)
    assert r.roll[i] == pytest.approx(roll, abs=1e-5)
    if r.status[i] == OK and r.flags[i] == 0:
        assert h[0] + h[3] == pytest.approx(h[1] + h[2], abs=1e-4), "rectangle condition"


def check(r, i, veh, *, branch, feature, status=OK, heights=None, flags=0, atol=2e-5):
    """Status, branch, feature, flags and (optionally) the four heights of vehicle i."""
    got = (Status(r.status[i]).name, Branch(r.branch[i]).name, int(r.feature[i]))
    assert got == (Status(status).name, Branch(branch).name, feature), r.heights[i]
    assert int(r.flags[i]) == int(flags)
    if heights is not None:
        np.testing.assert_allclose(r.heights[i], heights, rtol=0, atol=atol)
    elif status != OK:
        assert np.isnan(r.heights[i]).all()
    check_pose_formulas(r, i, veh[3], veh[4])


# -------------------------------------------------------------------------------------------
# scenes
# -------------------------------------------------------------------------------------------

# The ridge of every ridge case: yaw 0, centre (0, 0), top 20 x 2 at y = 2, side and end runs 4.
# u = (|x| - 10)/4, v = (|z| - 1)/4, surface y = 2 (1 - max(u, v, 0)) = 2 - 2 max(u, v, 0).
# Faces (all planar):  top (region 0)  y = 2            for |x| <= 10, |z| <= 1
#                      face 1 (+z)     y = 2.5 - z/2    where v >= u, z > 1,  a1 = 90°
#                      face 2 (-z)     y = 2.5 + z/2    where v >= u, z < -1, a2 = 270°
#                      face 3 (+x)     y = 7 - x/2      where u > v, x > 10,  a3 = 0°
#                      face 4 (-x)     y = 7 + x/2      where u > v, x < -10, a4 = 180°
# The hip between faces 1 and 3 is u = v, i.e. x = z + 9 (x, z > 0).
RIDGE = wt.Ridge(0.0, 0.0, 0.0, 20.0, 2.0, 2.0, 4.0, 4.0, 0.0)

_scenes: dict[str, wt.Scene] = {}


def scene(name):
    if name not in _scenes:
        _scenes[name] = _BUILD[name]()
    return _scenes[name]


def _frustum_scene():
    """Flat ground y = 0 on [-20, 20] x [-10, 10] plus the exact frustum of RIDGE."""
    v, f = MeshBuilder().plane(-20, 20, -10, 10).frustum(RIDGE).build()
    return wt.Scene.from_arrays(v, f, [RIDGE])


# Face-1 plane y = 2.5 - z/2 everywhere, with a long ridge as metadata: regions are those of
# RIDGE_LONG (top |x| <= 30, face 1 for 1 < z < 5 and |x| <= 30, face 3 beyond the hip
# x = z + 29), the mesh is the face-1 plane plus the plateaus listed (plane heights at
# z = 2, 3, 4: 1.5, 1.0, 0.5).
RIDGE_LONG = wt.Ridge(0.0, 0.0, 0.0, 60.0, 2.0, 2.0, 4.0, 4.0, 0.0)
FACE1 = dict(b=-0.5, c=2.5)


def _face_plane_scene():
    mb = MeshBuilder().plane(-40, 40, -2, 8, **FACE1)
    mb.plateau(31.5, 4, 0.0625, 0.25, 0.25, 0.125, **FACE1)  # x 31.3125..31.6875, z 3.625..4.375
    mb.plateau(10, 4, 0.0625, 0.25, 0.25, 0.125, **FACE1)  # x 9.8125..10.1875
    mb.plateau(10, 2, 0.0625, 0.25, 0.25, 0.125, **FACE1)  # x 9.8125..10.1875, z 1.625..2.375
    mb.plateau(19, 3, 0.25, 0.0625, 0.25, 0.125, **FACE1)  # x 18.625..19.375, z 2.8125..3.1875
    mb.plateau(25, 2, 0.0625, 0.25, 0.25, 0.125, **FACE1)  # x 24.8125..25.1875, z 1.625..2.375
    mb.plateau(0, 4, 0.0625, 0.25, 0.25, 0.125, **FACE1)  # x -0.1875..0.1875
    mb.plateau(-22, 4, 0.125, 0.125, 0.25, 0.125, **FACE1)  # corner pad, (-22, 4) +- 0.25
    mb.plateau(-11, 4, 0.125, 0.125, 0.25, 0.125, **FACE1)  # corner pad, (-11, 4) +- 0.25
    v, f = mb.build()
    return wt.Scene.from_arrays(v, f, [RIDGE_LONG])


_BUILD = {"frustum": _frustum_scene, "face_plane": _face_plane_scene}


def pad_scene(stations, features=(), plane=None, z_extent=6.0):
    """Mesh for ψ = 0, L = 4, W = 2 tanks at centres (X, 0), one per station.

    A station is ``(X, corner_pads, track_bumps, edge_bumps)``, positions relative to (X, 0):
    corners p0 (2,-1), p1 (2,1), p2 (-2,-1), p3 (-2,1). The ground is the plane (default
    y = 0) on [min X - 6, max X + 6] x [-z_extent, z_extent]; a pad of height ``corner_pads[i]``
    (nonzero) sits under corner i (footprint corner +- 0.25); a track bump ``(dx, z, h)`` has
    footprint x +- 0.1875, z +- 0.375, an edge bump ``(dx, z, h)`` x +- 0.375, z +- 0.1875.
    With K = 3 a track bump at dx = 0 is seen by the s = 1/2 sample of its track only, an edge
    bump at z = 0 by the s = 1/2 sample of its edge only.
    """
    p = plane or {}
    xs = [st[0] for st in stations]
    mb = MeshBuilder().plane(min(xs) - 6, max(xs) + 6, -z_extent, z_extent, **p)
    for x0, corner_pads, track_bumps, edge_bumps in stations:
        for (x, z), h in zip(((2, -1), (2, 1), (-2, -1), (-2, 1)), corner_pads, strict=True):
            if h:
                mb.plateau(x0 + x, z, 0.125, 0.125, h, 0.125, **p)
        for x, z, h in track_bumps:
            mb.plateau(x0 + x, z, 0.0625, 0.25, h, 0.125, **p)
        for x, z, h in edge_bumps:
            mb.plateau(x0 + x, z, 0.25, 0.0625, h, 0.125, **p)
    v, f = mb.build()
    return wt.Scene.from_arrays(v, f, list(features))


def tank(cx=0.0, heading=0.0, clearance=0.5, length=4.0, width=2.0, cz=0.0):
    """A vehicle tuple (cx, cz, heading_deg, length, width, clearance)."""
    return (cx, cz, heading, length, width, clearance)


def corners(cx, cz, heading, length, width):
    """SPEC §1 corner positions (4, 2) in (x, z)."""
    p = math.radians(heading)
    f = np.array([math.cos(p), math.sin(p)])
    s = np.array([-math.sin(p), math.cos(p)])
    c = np.array([cx, cz])
    lf, ws = length / 2 * f, width / 2 * s
    return np.array([c + lf - ws, c + lf + ws, c - lf - ws, c - lf + ws])


# -------------------------------------------------------------------------------------------
# SPEC §4 normal terrain: the settle rule
# -------------------------------------------------------------------------------------------


def test_settle_on_a_tilted_plane_all_four_branches(device):
    # Plane P(x, z) = x/8 + z/4 + 1; tanks heading 0 at (X, 0), P(c) = X/8 + 1. Corner offsets
    # of the plane from P(c): p0 (+2,-1): 2/8 - 1/4 = 0; p1 (+2,+1): +0.5; p2 (-2,-1): -0.5;
    # p3 (-2,+1): 0. A pad a_i under corner i gives g_i - P(c) = offset_i + a_i.
    cases = [  # X, pads a0..a3, expected h - P(c)
        # S1 g - P(c) = (0.5, 0.5, -0.25, 0): g0+g3 = 0.5 >= g1+g2 = 0.25 -> keep 0, 3. The
        #    heights, not the pads, decide: g1 = 0.5 > g2 = -0.25 although a2 > a1, so keep 1
        #    and compute 2 = g0 + g3 - g1 = 0.5 + 0 - 0.5 = 0.
        (-24.0, (0.5, 0, 0.25, 0), (0.5, 0.5, 0.0, 0.0)),
        # S2 g - P(c) = (1.5, 0.5, 0.75, 0): 1.5 >= 1.25 -> keep 0, 3; g2 = 0.75 > g1 = 0.5 ->
        #    keep 2, compute 1 = 1.5 + 0 - 0.75 = 0.75.
        (-12.0, (1.5, 0, 1.25, 0), (1.5, 0.75, 0.75, 0.0)),
        # S3 g - P(c) = (0.125, 0.75, -0.5, 0): 0.125 < 0.25 -> keep 1, 2; g0 = 0.125 > g3 = 0
        #    -> keep 0, compute 3 = g1 + g2 - g0 = 0.75 - 0.5 - 0.125 = 0.125.
        (0.0, (0.125, 0.25, 0, 0), (0.125, 0.75, -0.5, 0.125)),
        # S4 g - P(c) = (0, 1.0, -0.5, 0.125): 0.125 < 0.5 -> keep 1, 2; g3 = 0.125 > g0 = 0 ->
        #    keep 3, compute 0 = g1 + g2 - g3 = 1.0 - 0.5 - 0.125 = 0.375.
        (12.0, (0, 0.5, 0, 0.125), (0.375, 1.0, -0.5, 0.125)),
    ]
    plane = dict(a=0.125, b=0.25, c=1.0)
    stations = [(x, a, (), ()) for x, a, _ in cases] + [(24.0, (0, 0, 0, 0), (), ())]
    sc = pad_scene(stations, plane=plane)
    vehicles = [tank(cx=x) for x, _, _ in cases]
    # The bare plane at heading 30 (centre (24, 0), P(c) = 4): the heights are the plane's, so
    # pitch = atan(slope along f) = atan(cos30/8 + sin30/4) = atan(0.2332532), roll =
    # atan(-(slope along s)) = atan(sin30/8 - cos30/4) = atan(-0.1540064).
    vehicles.append(tank(cx=24.0, heading=30.0))
    r = run(sc, device, vehicles)
    for i, (x, _, rel) in enumerate(cases):
        want = np.add(rel, x / 8 + 1.0)
        check(r, i, vehicles[i], branch=Branch.NORMAL, feature=-1, heights=want)
    pc = corners(*vehicles[4][:5])
    check(r, 4, vehicles[4], branch=Branch.NORMAL, feature=-1, heights=pc @ [0.125, 0.25] + 1)
    assert r.y[4] == pytest.approx(4.0, abs=1e-5)
    assert r.pitch[4] == pytest.approx(math.atan(0.2332532), abs=1e-6)
    assert r.roll[4] == pytest.approx(math.atan(-0.1540064), abs=1e-6)


def test_settle_tie_breaks(device):
    stations = [
        # T1 g = (0.5, 0.125, 0.125, 0): g0+g3 = 0.5 >= 0.25 -> keep 0, 3; g1 == g2 -> keep 1
        #    (tie), compute 2 = 0.5 + 0 - 0.125 = 0.375.   [keep 2 would give (.5, .375, .125, 0)]
        (0.0, (0.5, 0.125, 0.125, 0), (), ()),
        # T2 g = (0.125, 0.5, 0, 0.125): 0.25 < 0.5 -> keep 1, 2; g0 == g3 -> keep 0 (tie),
        #    compute 3 = 0.5 + 0 - 0.125 = 0.375.   [keep 3 would give (.375, .5, 0, .125)]
        (12.0, (0.125, 0.5, 0, 0.125), (), ()),
        # T3 g0+g3 == g1+g2 (4.5 + 0.5 = 4.5 + 0.5): the rays already satisfy the rectangle
        #    condition, so either diagonal keeps all four: (4.5, 4.5, 0.5, 0.5).
        (24.0, (4.5, 4.5, 0.5, 0.5), (), ()),
    ]
    r = run(pad_scene(stations), device, [tank(cx=x) for x, *_ in stations])
    want = [(0.5, 0.125, 0.375, 0.0), (0.125, 0.5, 0.0, 0.375), (4.5, 4.5, 0.5, 0.5)]
    for i, h in enumerate(want):
        check(r, i, tank(cx=stations[i][0]), branch=Branch.NORMAL, feature=-1, heights=h)


# -------------------------------------------------------------------------------------------
# SPEC §5 earth ridge: the top face
# -------------------------------------------------------------------------------------------


def test_ridge_top_along_and_flat(device):
    # Centre (0, 0.25) on the top (u, v < 0). Face angles a3 = 0, a4 = 180; "along" when
    # (a - ψ) mod 360 is in [0, 45) or [315, 360) for a3 or a4.
    #   ψ = 45:  (0 - 45) mod 360 = 315 -> along (a3 + 45 counts as along)
    #   ψ = 225: (180 - 225) mod 360 = 315 -> along (a4 + 45)
    #   ψ = 315: (0 - 315) = 45, (180 - 315) = 225 -> across (a3 - 45 does not count)
    #   ψ = 135: (0 - 135) = 225, (180 - 135) = 45 -> across (a4 - 45)
    # ψ = 45, L 4, W 2: f = (r, r), s = (-r, r), r = 1/sqrt2. p0 = c + 2f - s = (3r, 0.25 + r):
    # top, 2. p1 = c + 2f + s = (r, 0.25 + 3r): face 1, 2.5 - (0.25 + 3r)/2 = 1.3143398.
    # p2 = c - 2f - s = (-r, 0.25 - 3r): face 2, 2.5 + (0.25 - 3r)/2 = 1.5643398. p3 =
    # (-3r, 0.25 - r): top, 2. Settle: g0+g3 = 4 >= 2.8787 -> keep 0, 3; g2 > g1 -> keep 2,
    # compute 1 = 4 - 1.5643398 = 2.4356602.
    # ψ = 225: f = (-r, -r), s = (r, -r): p0 = (-3r, 0.25 - r) top; p1 = (-r, 0.25 - 3r) face 2,
    # 1.5643398; p2 = (r, 0.25 + 3r) face 1, 1.3143398; p3 top. Keep 0, 3, keep 1 (higher),
    # compute 2 = 4 - 1.5643398 = 2.4356602.
    r3 = 3 / math.sqrt(2)
    g_face1 = 2.5 - (0.25 + r3) / 2
    g_face2 = 2.5 + (0.25 - r3) / 2
    vehicles = [
        (0.0, 0.25, 45.0, 4.0, 2.0, 0.5),
        (0.0, 0.25, 225.0, 4.0, 2.0, 0.5),
        (0.0, 0.25, 315.0, 4.0, 2.0, 0.5),
        (0.0, 0.25, 135.0, 4.0, 2.0, 0.5),
        # W 3, centre (0, 0.5): ψ = 0 along: p0 = (2, -1), p2 = (-2, -1) at the top edge, 2;
        # p1 = (2, 2), p3 = (-2, 2) on face 1, 2.5 - 1 = 1.5: planar, settle keeps all four.
        (0.0, 0.5, 0.0, 4.0, 3.0, 0.5),
        # ψ = 180 along: p0 = (-2, 2) 1.5, p1 = (-2, -1) 2, p2 = (2, 2) 1.5, p3 = (2, -1) 2.
        (0.0, 0.5, 180.0, 4.0, 3.0, 0.5),
        # ψ = 90 across: all four at the top height y_base + H = 2, whatever the rays say
        # (p0 = (1.5, 2.5) is on face 1 at 1.25).
        (0.0, 0.5, 90.0, 4.0, 3.0, 0.5),
    ]
    r = run(scene("frustum"), device, vehicles)
    along, flat = Branch.RIDGE_TOP_ALONG, Branch.RIDGE_TOP_FLAT
    want = [
        (along, (2.0, 4 - g_face2, g_face2, 2.0)),
        (along, (2.0, g_face2, 4 - g_face2, 2.0)),
        (flat, (2.0, 2.0, 2.0, 2.0)),
        (flat, (2.0, 2.0, 2.0, 2.0)),
        (along, (2.0, 1.5, 2.0, 1.5)),
        (along, (1.5, 2.0, 1.5, 2.0)),
        (flat, (2.0, 2.0, 2.0, 2.0)),
    ]
    assert g_face1 == pytest.approx(1.3143398, abs=1e-7)
    for i, (b, h) in enumerate(want):
        check(r, i, vehicles[i], branch=b, feature=0, heights=h)


# -------------------------------------------------------------------------------------------
# SPEC §5 earth ridge: side faces, sectors
# -------------------------------------------------------------------------------------------

# Face-plane heights of the frustum, by face (see RIDGE above).
FACE_Y = {
    1: lambda x, z: 2.5 - z / 2,
    2: lambda x, z: 2.5 + z / 2,
    3: lambda x, z: 7 - x / 2,
    4: lambda x, z: 7 + x / 2,
}


@pytest.mark.parametrize(
    "face, centre, a",
    [
        (1, (0.0, 3.0), 90.0),
        (2, (0.0, -3.0), 270.0),
        (3, (12.0, 0.0), 0.0),
        (4, (-12.0, 0.0), 180.0),
    ],
)
def test_ridge_sector_of_each_face(device, face, centre, a):
    # A small tank (L 2, W 1) wholly on one face: r = (a - ψ) mod 360 picks the case:
    # ψ = a -> r 0: d (down the slope); ψ = a + 90 -> r 270: a; ψ = a + 180 -> r 180: c;
    # ψ = a + 270 -> r 90: b. On one plane no obstruction fires and no computed corner is
    # below the plane, so every case ends with the face-plane heights at the corners.
    headings = [(a, Branch.RIDGE_D), (a + 90, Branch.RIDGE_A), (a + 180, Branch.RIDGE_C)]
    headings.append((a + 270, Branch.RIDGE_B))
    vehicles = [(*centre, psi, 2.0, 1.0, 0.5) for psi, _ in headings]
    r = run(scene("frustum"), device, vehicles)
    for i, (_, b) in enumerate(headings):
        pc = corners(*vehicles[i][:5])
        want = [FACE_Y[face](x, z) for x, z in pc]
        check(r, i, vehicles[i], branch=b, feature=0, heights=want, atol=1e-5)


def test_ridge_sector_boundaries_are_half_open(device):
    # Face 1 (a = 90), centre (0, 3). r = (90 - ψ) mod 360:
    #   ψ 45 -> r 45 -> b [45, 135);       ψ 46 -> r 44 -> d
    #   ψ 135 -> r 315 -> d [315, 360);    ψ 136 -> r 314 -> a
    #   ψ 225 -> r 225 -> a [225, 315);    ψ 226 -> r 224 -> c
    #   ψ 315 -> r 135 -> c [135, 225);    ψ 316 -> r 134 -> b
    #   ψ -45 -> r 135 -> c;  ψ 405 -> r -315 mod 360 = 45 -> b;  ψ 90 -> r 0 -> d
    table = [
        (45, Branch.RIDGE_B),
        (46, Branch.RIDGE_D),
        (135, Branch.RIDGE_D),
        (136, Branch.RIDGE_A),
        (225, Branch.RIDGE_A),
        (226, Branch.RIDGE_C),
        (315, Branch.RIDGE_C),
        (316, Branch.RIDGE_B),
        (-45, Branch.RIDGE_C),
        (405, Branch.RIDGE_B),
        (90, Branch.RIDGE_D),
    ]
    vehicles = [(0.0, 3.0, float(psi), 2.0, 1.0, 0.5) for psi, _ in table]
    r = run(scene("frustum"), device, vehicles)
    for i, (_, b) in enumerate(table):
        want = [2.5 - z / 2 for _, z in corners(*vehicles[i][:5])]
        check(r, i, vehicles[i], branch=b, feature=0, heights=want, atol=1e-5)


# -------------------------------------------------------------------------------------------
# SPEC §5 cases a and b on the exact frustum (K = 3)
# -------------------------------------------------------------------------------------------


def test_ridge_a_step2_pivot_raise_one_corner_off_face(device):
    # Centre (11, 3): u = 0.25, v = 0.5 -> face 1 (a 90). ψ 180 -> r = 270 -> case a.
    # f = (-1, 0), s = (0, -1): p0 = (9, 4), p1 = (9, 2), p2 = (13, 4), p3 = (13, 2).
    # Regions / rays: p1 u -.25 v .25 -> 1, 1.5;  p3 u .75 v .25 -> 3, 7 - 6.5 = 0.5;
    #                 p0 u -.25 v .75 -> 1, 0.5;  p2 u = v = .75 -> 1, 0.5.
    # 1. h1 = 1.5, h3 = 0.5.
    # 2. R(p1) = 1 != R(p3) = 3, only 3 is off face 1. obstruction(1, 3) along z = 2:
    #    s = 1/4, 1/2, 3/4 -> x = 10, 11, 12, ground 1.5, 1.5 (hip x = 11), 1.0;
    #    line 1.5 - s: 1.25, 1.0, 0.75 -> g - l = .25, .5, .25 -> o = 0.5 > tol.
    #    Pivot-raise 3 about 1: max(h1 + (g - h1)/s) = max(1.5, 1.5, 1.5 - .5/.75) = 1.5,
    #    so h3 = max(0.5, 1.5) = 1.5.
    # 3. h0 = 0.5.  4. h2 = h0 + h3 - h1 = 0.5 + 1.5 - 1.5 = 0.5.  5. g2 = 0.5: not below.
    # 6. (p2 sits on the face-1/face-3 hip u = v, but the ground along z = 4 is 0.5 from
    #    x = 9 to 13, so o = 0 either way): nothing.  -> (0.5, 1.5, 0.5, 1.5); roll = atan2(-1, 2).
    # (Without the pivot: h2 = -0.5 < 0.5 -> step 5 -> (1.5, 1.5, 0.5, 0.5).)
    veh = (11.0, 3.0, 180.0, 4.0, 2.0, 0.5)
    r = run(scene("frustum"), device, [veh])
    check(r, 0, veh, branch=Branch.RIDGE_A, feature=0, heights=(0.5, 1.5, 0.5, 1.5))
    assert r.roll[0] == pytest.approx(math.atan2(-1, 2), abs=1e-5)
    assert r.pitch[0] == pytest.approx(0.0, abs=1e-5)


def test_ridge_a_step2_lift_both_off_face_then_step5(device):
    # Centre (10, 1.5): u = 0, v = .125 -> face 1; ψ 180 -> case a.
    # p0 = (8, 2.5), p1 = (8, 0.5), p2 = (12, 2.5), p3 = (12, 0.5).
    # p1 u -.5 v -.125 -> top (0), 2;  p3 u .5 v -.125 -> 3, 2 - 1 = 1.0;
    # p0 u -.5 v .375 -> 1, 2 - .75 = 1.25;  p2 u .5 v .375 -> 3, 1.0.
    # 2. R(p1) = 0, R(p3) = 3: both off face 1 -> lift both by o. Along z = 0.5: x = 9, 10, 11
    #    ground 2, 2, 1.5; line 2 - s: 1.75, 1.5, 1.25 -> o = 0.5: h1 = 2.5, h3 = 1.5.
    # 3. h0 = 1.25.  4. h2 = 1.25 + 1.5 - 2.5 = 0.25.
    # 5. 0.25 < g2 - tol = 1.0 -> h2 = 1.0, compute 0 = h1 + h2 - h3 = 2.5 + 1.0 - 1.5 = 2.0.
    # 6. R(p0) = 1 != R(p2) = 3: along z = 2.5 (hip x = 11.5) x = 9, 10, 11 ground 1.25;
    #    line 2.0 - s: 1.75, 1.5, 1.25 -> o = 0: no lift.   -> (2.0, 2.5, 1.0, 1.5)
    veh = (10.0, 1.5, 180.0, 4.0, 2.0, 0.5)
    r = run(scene("frustum"), device, [veh])
    check(r, 0, veh, branch=Branch.RIDGE_A, feature=0, heights=(2.0, 2.5, 1.0, 1.5))
    assert r.pitch[0] == pytest.approx(math.atan2(1.0, 4), abs=1e-5)
    assert r.roll[0] == pytest.approx(math.atan2(-0.5, 2), abs=1e-5)


def test_ridge_b_step2_pivot_raise(device):
    # Centre (11, 3) face 1, ψ 0 -> r = 90 -> case b. f = (1, 0), s = (0, 1):
    # p0 = (13, 2) face 3, 0.5; p1 = (13, 4) 0.5; p2 = (9, 2) face 1, 1.5; p3 = (9, 4) 0.5.
    # 1. h0 = 0.5, h2 = 1.5. 2. R(p0) = 3 != R(p2) = 1, only 0 off face: obstruction(0, 2)
    #    o = 0.5 (as in case a); pivot-raise 0 about 2: samples from p2: x = 10, 11, 12,
    #    ground 1.5, 1.5, 1.0 -> max(1.5, 1.5, 1.5 - .5/.75) = 1.5 -> h0 = 1.5.
    # 3. h1 = 0.5. 4. h3 = h1 + h2 - h0 = 0.5 + 1.5 - 1.5 = 0.5. 5. g3 = 0.5: not below.
    # 6. ground along z = 4 is 0.5 everywhere: nothing.   -> (1.5, 0.5, 1.5, 0.5)
    veh = (11.0, 3.0, 0.0, 4.0, 2.0, 0.5)
    r = run(scene("frustum"), device, [veh])
    check(r, 0, veh, branch=Branch.RIDGE_B, feature=0, heights=(1.5, 0.5, 1.5, 0.5))
    assert r.roll[0] == pytest.approx(math.atan2(1, 2), abs=1e-5)


def test_ridge_b_step2_lift_both(device):
    # Centre (10, 1.5) face 1, ψ 0 -> case b. p0 = (12, .5) face 3, 1.0; p1 = (12, 2.5) face 3,
    # 1.0; p2 = (8, .5) top, 2; p3 = (8, 2.5) face 1, 1.25.
    # 2. R(p0) = 3, R(p2) = 0, both off face 1: along z = .5 samples x = 11, 10, 9: ground
    #    1.5, 2, 2; line 1 + (12 - x)/4: 1.25, 1.5, 1.75 -> o = .5: h0 = 1.5, h2 = 2.5.
    # 3. h1 = 1.0. 4. h3 = 1.0 + 2.5 - 1.5 = 2.0. 5. g3 = 1.25: not below.
    # 6. R(p1) = 3 != R(p3) = 1: along z = 2.5 (hip x = 11.5), x = 11, 10, 9 ground 1.25;
    #    line 1 + (12 - x)/4: 1.25, 1.5, 1.75 -> o = 0: nothing.   -> (1.5, 1.0, 2.5, 2.0)
    veh = (10.0, 1.5, 0.0, 4.0, 2.0, 0.5)
    r = run(scene("frustum"), device, [veh])
    check(r, 0, veh, branch=Branch.RIDGE_B, feature=0, heights=(1.5, 1.0, 2.5, 2.0))


# Face-plane scene (mesh = the face-1 plane 2.5 - z/2 with bumps, regions from RIDGE_LONG).


def test_ridge_a_b_step6_lift_low_track_across_faces(device):
    # Centre (31.5, 3): u = (31.5 - 30)/4 = .375, v = .5 -> face 1. L 4, W 2.
    # Case a, ψ 180: p0 = (29.5, 4) face 1, p2 = (33.5, 4) face 3 (u .875 > v .75),
    #   p1 = (29.5, 2) face 1, p3 = (33.5, 2) face 3. Plane rays: 0.5, 1.5, 0.5, 1.5.
    #   2. R(p1) != R(p3) but the plane has no obstruction (o = 0). 3./4. h0 = .5,
    #   h2 = .5 + 1.5 - 1.5 = .5; 5. not below. 6. R(p0) != R(p2): along z = 4 samples
    #   x = 30.5, 31.5, 32.5; the bump at 31.5 is 0.25 above the plane and the line: o = .25
    #   -> lift 0 and 2: (0.75, 1.5, 0.75, 1.5).
    # Case b, ψ 0: p0 = (33.5, 2), p1 = (33.5, 4), p2 = (29.5, 2), p3 = (29.5, 4).
    #   h0 = h2 = 1.5, h1 = .5, h3 = .5 + 1.5 - 1.5 = .5; 6. R(p1) = 3 != R(p3) = 1, the same
    #   bump: o = .25 -> lift 1 and 3: (1.5, 0.75, 1.5, 0.75).
    # Control, centre (10, 3) with the same kind of bumps at (10, 4) on the low track and
    #   (10, 2) on the uphill track (s = 1/2 of each): all four corners on face 1, so neither
    #   step 2 nor step 6 runs: the plane heights (0.5, 1.5, 0.5, 1.5) / (1.5, .5, 1.5, .5).
    vehicles = [
        (31.5, 3.0, 180.0, 4.0, 2.0, 0.5),
        (31.5, 3.0, 0.0, 4.0, 2.0, 0.5),
        (10.0, 3.0, 180.0, 4.0, 2.0, 0.5),
        (10.0, 3.0, 0.0, 4.0, 2.0, 0.5),
    ]
    r = run(scene("face_plane"), device, vehicles)
    a, b = Branch.RIDGE_A, Branch.RIDGE_B
    check(r, 0, vehicles[0], branch=a, feature=0, heights=(0.75, 1.5, 0.75, 1.5))
    check(r, 1, vehicles[1], branch=b, feature=0, heights=(1.5, 0.75, 1.5, 0.75))
    check(r, 2, vehicles[2], branch=a, feature=0, heights=(0.5, 1.5, 0.5, 1.5))
    check(r, 3, vehicles[3], branch=b, feature=0, heights=(1.5, 0.5, 1.5, 0.5))


def test_ridge_b_step5_and_a_without_step5(device):
    # Centre (-20, 3) face 1, a pad 0.25 above the plane at (-22, 4).
    # Case b, ψ 0: p0 = (-18, 2) 1.5, p1 = (-18, 4) 0.5, p2 = (-22, 2) 1.5, p3 = (-22, 4) pad
    #   0.75. 1. h0 = h2 = 1.5. 3. h1 = .5. 4. h3 = h1 + h2 - h0 = .5 < .75 - tol ->
    #   5. h3 = .75, compute 1 = h0 + h3 - h2 = .75.   -> (1.5, 0.75, 1.5, 0.75)
    # Case a, ψ 180: p0 = (-22, 4) pad .75, p1 = (-22, 2) 1.5, p2 = (-18, 4) .5, p3 = (-18, 2)
    #   1.5. 4. h2 = h0 + h3 - h1 = .75 >= g2 = .5: step 5 does not fire. -> (.75, 1.5, .75, 1.5)
    vehicles = [(-20.0, 3.0, 0.0, 4.0, 2.0, 0.5), (-20.0, 3.0, 180.0, 4.0, 2.0, 0.5)]
    r = run(scene("face_plane"), device, vehicles)
    check(r, 0, vehicles[0], branch=Branch.RIDGE_B, feature=0, heights=(1.5, 0.75, 1.5, 0.75))
    check(r, 1, vehicles[1], branch=Branch.RIDGE_A, feature=0, heights=(0.75, 1.5, 0.75, 1.5))


# -------------------------------------------------------------------------------------------
# SPEC §5 cases c and d
# -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("clearance, status", [(0.2, STRIKE), (0.3, OK)])
def test_ridge_c_uphill_edge_strike_then_steps5_and_7(device, clearance, status):
    # Frustum, centre (11, 3) face 1, ψ 270 -> r = (90 - 270) mod 360 = 180 -> case c.
    # L 2, W 2: f = (0, -1), s = (1, 0): p0 = (10, 2), p1 = (12, 2), p2 = (10, 4), p3 = (12, 4).
    # p0 u 0 v .25 -> face 1, 1.5; p1 u .5 v .25 -> face 3, 1.0; p2, p3 face 1, 0.5 each.
    # 1. h0 = 1.5, h1 = 1.0. 2. R(p0) != R(p1): strike test (0, 1) along z = 2: x = 10.5, 11,
    #    11.5, ground 1.5, 1.5, 1.25; line 1.5 - .5s: 1.375, 1.25, 1.125 -> o = 0.25:
    #    clearance 0.2 -> BELLY_STRIKE; clearance 0.3 goes on:
    # 3. h2 = 0.5. 4. h3 = h1 + h2 - h0 = 0. 5. 0 < 0.5 - tol -> h3 = .5, h2 = h0 + h3 - h1 = 1.0.
    # 6. (0, 2) along x = 10 (face 1): ground 1.25, 1.0, .75 under line 1.375, 1.25, 1.125: none.
    # 7. (1, 3) along x = 12 (hip z = 3): z = 2.5, 3, 3.5 ground 1.0, 1.0, .75; line
    #    1.0 - .5s: .875, .75, .625 -> o = .25 -> lift: h1 = 1.25, h3 = .75.
    # 8. (2, 3) along z = 4: ground .5 under the line 1.0 -> .75: OK.  -> (1.5, 1.25, 1.0, .75)
    veh = (11.0, 3.0, 270.0, 2.0, 2.0, clearance)
    r = run(scene("frustum"), device, [veh])
    h = (1.5, 1.25, 1.0, 0.75) if status == OK else None
    check(r, 0, veh, branch=Branch.RIDGE_C, feature=0, status=status, heights=h)


@pytest.mark.parametrize("clearance, status", [(0.2, STRIKE), (0.3, OK)])
def test_ridge_d_uphill_edge_strike_then_step7(device, clearance, status):
    # Frustum, centre (11, 3) face 1, ψ 90 -> r = 0 -> case d. f = (0, 1), s = (-1, 0):
    # p0 = (12, 4) face 1, .5; p1 = (10, 4) .5; p2 = (12, 2) face 3, 1.0; p3 = (10, 2) face 1, 1.5.
    # 1. h2 = 1.0, h3 = 1.5. 2. R(p2) != R(p3): strike test (2, 3) along z = 2 from x = 12:
    #    x = 11.5, 11, 10.5 ground 1.25, 1.5, 1.5; line 1 + .5s: 1.125, 1.25, 1.375 -> o = .25.
    # 3. h0 = .5. 4. h1 = h0 + h3 - h2 = 1.0. 5. g1 = .5: not below.
    # 6. (1, 3) along x = 10 from z = 4: ground .75, 1.0, 1.25 under 1.125, 1.25, 1.375: none.
    # 7. (0, 2) along x = 12 from z = 4: z = 3.5 (face 1) .75, z = 3 1.0, z = 2.5 (face 3) 1.0;
    #    line .5 + .5s: .625, .75, .875 -> o = .25 -> lift: h0 = .75, h2 = 1.25.
    # 8. (0, 1) along z = 4: ground .5 under .75 -> 1.0: OK.   -> (.75, 1.0, 1.25, 1.5)
    veh = (11.0, 3.0, 90.0, 2.0, 2.0, clearance)
    r = run(scene("frustum"), device, [veh])
    h = (0.75, 1.0, 1.25, 1.5) if status == OK else None
    check(r, 0, veh, branch=Branch.RIDGE_D, feature=0, status=status, heights=h)
    if status == OK:
        assert r.pitch[0] == pytest.approx(math.atan2(-0.5, 2), abs=1e-5)
        assert r.roll[0] == pytest.approx(math.atan2(-0.25, 2), abs=1e-5)


@pytest.mark.parametrize("clearance, status", [(0.1875, STRIKE), (0.3125, OK)])
def test_ridge_c_d_downhill_edge_strike(device, clearance, status):
    # Face-plane scene, centre (0, 3), L 2, W 2, a bump 0.25 above the plane at (0, 4)
    # (x +- .1875): all corners on face 1, so steps 2 and 6/7 see nothing.
    # c, ψ 270: p0 = (-1, 2), p1 = (1, 2), p2 = (-1, 4), p3 = (1, 4); h0 = h1 = 1.5, h2 = .5,
    #   h3 = 1.5 + .5 - 1.5 = .5; 8. strike test (2, 3) along z = 4: x = -.5, 0, .5 -> the
    #   bump at s = 1/2 is .25 above the line -> o = .25.
    # d, ψ 90: p0 = (1, 4), p1 = (-1, 4), p2 = (1, 2), p3 = (-1, 2): h2 = h3 = 1.5, h0 = .5,
    #   h1 = .5 + 1.5 - 1.5 = .5; 8. strike test (0, 1) along z = 4: o = .25.
    # 0.25 > 0.1875 -> BELLY_STRIKE; 0.25 <= 0.3125 -> OK with the plane heights.
    vehicles = [(0.0, 3.0, 270.0, 2.0, 2.0, clearance), (0.0, 3.0, 90.0, 2.0, 2.0, clearance)]
    r = run(scene("face_plane"), device, vehicles)
    ok = status == OK
    check(r, 0, vehicles[0], branch=Branch.RIDGE_C, feature=0, status=status,
          heights=(1.5, 1.5, 0.5, 0.5) if ok else None)  # fmt: skip
    check(r, 1, vehicles[1], branch=Branch.RIDGE_D, feature=0, status=status,
          heights=(0.5, 0.5, 1.5, 1.5) if ok else None)  # fmt: skip


def test_ridge_c_d_track_lifts_need_no_face_change(device):
    # Face-plane scene, all corners on face 1, L 2, W 2 (K = 3: track samples z = 2.5, 3, 3.5).
    # Station (20, 3): a bump .25 above the plane at (19, 3) (x 18.625..19.375, z +-.1875)
    # on the track x = 19. Unlike a/b step 6, c/d steps 6 and 7 have no region condition:
    # c, ψ 270: p0 = (19, 2), p1 = (21, 2), p2 = (19, 4), p3 = (21, 4); h0 = h1 = 1.5, h2 = .5,
    #   h3 = .5; 6. (0, 2) along x = 19: the bump at s = 1/2 is .25 over the line -> lift 0, 2:
    #   h0 = 1.75, h2 = .75. 7. (1, 3): plane, none. 8. (2, 3): line .75 -> .5 over the plane
    #   .5: OK.   -> (1.75, 1.5, .75, .5)
    # d, ψ 90: p0 = (21, 4), p1 = (19, 4), p2 = (21, 2), p3 = (19, 2); h2 = h3 = 1.5, h0 = h1 =
    #   .5; 6. (1, 3) along x = 19: o = .25 -> h1 = .75, h3 = 1.75. 7. none. 8. OK.
    #   -> (.5, .75, 1.5, 1.75)
    # Station (25, 3): a bump .25 at (25, 2) on the uphill edge z = 2 (s = 1/2), clearance
    # .1875 < .25: the edge is on one face, so step 2's strike test does not run: OK with the
    # plane heights (c (1.5, 1.5, .5, .5), d (.5, .5, 1.5, 1.5)).
    vehicles = [
        (20.0, 3.0, 270.0, 2.0, 2.0, 0.5),
        (20.0, 3.0, 90.0, 2.0, 2.0, 0.5),
        (25.0, 3.0, 270.0, 2.0, 2.0, 0.1875),
        (25.0, 3.0, 90.0, 2.0, 2.0, 0.1875),
    ]
    r = run(scene("face_plane"), device, vehicles)
    c, d = Branch.RIDGE_C, Branch.RIDGE_D
    check(r, 0, vehicles[0], branch=c, feature=0, heights=(1.75, 1.5, 0.75, 0.5))
    check(r, 1, vehicles[1], branch=d, feature=0, heights=(0.5, 0.75, 1.5, 1.75))
    check(r, 2, vehicles[2], branch=c, feature=0, heights=(1.5, 1.5, 0.5, 0.5))
    check(r, 3, vehicles[3], branch=d, feature=0, heights=(0.5, 0.5, 1.5, 1.5))


def test_ridge_c_d_half_off_the_ridge_foot(device):
    # Frustum, centre (0, 4.5) (v = .875, face 1), L 4, W 2: one edge on face 1 at z = 2.5
    # (2.5 - 1.25 = 1.25), the other on the flat ground beyond the foot z = 5 at z = 6.5 (0).
    # d, ψ 90: p0 = (1, 6.5), p1 = (-1, 6.5), p2 = (1, 2.5), p3 = (-1, 2.5). 1. h2 = h3 = 1.25.
    #   2. same region (face 1): no strike test. 3. h0 = 0. 4. h1 = 0 + 1.25 - 1.25 = 0.
    #   6./7. along x = +-1: z = 5.5, 4.5, 3.5 ground 0, .25, .75 under the line .3125, .625,
    #   .9375 (the foot is a valley): none. 8. flat front edge: OK.   -> (0, 0, 1.25, 1.25)
    # c, ψ 270: p0 = (-1, 2.5), p1 = (1, 2.5), p2 = (-1, 6.5), p3 = (1, 6.5). h0 = h1 = 1.25,
    #   h2 = 0, h3 = 1.25 + 0 - 1.25 = 0; no lifts, OK.   -> (1.25, 1.25, 0, 0)
    vehicles = [(0.0, 4.5, 90.0, 4.0, 2.0, 0.5), (0.0, 4.5, 270.0, 4.0, 2.0, 0.5)]
    r = run(scene("frustum"), device, vehicles)
    check(r, 0, vehicles[0], branch=Branch.RIDGE_D, feature=0, heights=(0, 0, 1.25, 1.25))
    check(r, 1, vehicles[1], branch=Branch.RIDGE_C, feature=0, heights=(1.25, 1.25, 0, 0))
    assert r.pitch[0] == pytest.approx(math.atan2(-1.25, 4), abs=1e-5)


def test_ridge_d_step5_and_c_without_step5(device):
    # Face-plane scene, centre (-10, 3), L 2, W 2, a pad 0.25 above the plane at (-11, 4).
    # d, ψ 90: p0 = (-9, 4) .5, p1 = (-11, 4) pad .75, p2 = (-9, 2) 1.5, p3 = (-11, 2) 1.5.
    #   1. h2 = h3 = 1.5. 3. h0 = .5. 4. h1 = h0 + h3 - h2 = .5 < .75 - tol ->
    #   5. h1 = .75, compute 0 = h1 + h2 - h3 = .75. 6./7. both tracks' lines lie above the
    #   plane (by .25(1 - s)): none. 8. front edge line .75 over ground .5: OK.
    #   -> (.75, .75, 1.5, 1.5)
    # c, ψ 270: p0 = (-11, 2) 1.5, p1 = (-9, 2) 1.5, p2 = (-11, 4) pad .75, p3 = (-9, 4) .5.
    #   3. h2 = .75. 4. h3 = h1 + h2 - h0 = .75 >= g3 = .5: no step 5. 6./7. tracks 1.5 -> .75
    #   above the plane 1.5 -> .5: none. 8. rear edge .75 over .5: OK. -> (1.5, 1.5, .75, .75)
    vehicles = [(-10.0, 3.0, 90.0, 2.0, 2.0, 0.5), (-10.0, 3.0, 270.0, 2.0, 2.0, 0.5)]
    r = run(scene("face_plane"), device, vehicles)
    check(r, 0, vehicles[0], branch=Branch.RIDGE_D, feature=0, heights=(0.75, 0.75, 1.5, 1.5))
    check(r, 1, vehicles[1], branch=Branch.RIDGE_C, feature=0, heights=(1.5, 1.5, 0.75, 0.75))


def test_previous_pose_after_belly_strike(device):
    # The case c downhill strike above (clearance 0.1875) with a previous pose: the vehicle
    # reports the previous heights, y = (1 + .5 + .25 + 0)/4 = .4375, pitch = atan2((1.5 -
    # .25)/2, L 2) = atan2(.625, 2), roll = atan2((1.25 - .5)/2, W 2) = atan2(.375, 2).
    veh = (0.0, 3.0, 270.0, 2.0, 2.0, 0.1875)
    prev = np.array([[1.0, 0.5, 0.25, 0.0]], np.float32)
    r = run(scene("face_plane"), device, [veh], previous=prev)
    check(r, 0, veh, branch=Branch.RIDGE_C, feature=0, status=STRIKE, heights=prev[0])
    assert r.y[0] == pytest.approx(0.4375, abs=1e-6)
    assert r.pitch[0] == pytest.approx(math.atan2(0.625, 2), abs=1e-6)
    assert r.roll[0] == pytest.approx(math.atan2(0.375, 2), abs=1e-6)
    # a Result works as the previous pose too
    r2 = run(scene("face_plane"), device, [veh], previous=r)
    np.testing.assert_array_equal(r2.heights, prev)


# -------------------------------------------------------------------------------------------
# SPEC §6 shell crater (flat ground y = 0 with pads; craters are metadata)
# ψ = 0, L 4, W 2 tanks at (X, 0): p0 (X+2, -1), p1 (X+2, 1), p2 (X-2, -1), p3 (X-2, 1).
# -------------------------------------------------------------------------------------------


def _crater_run(device, stations, crater, vehicles=None, **kw):
    """One crater per station, ``crater = (dx, cz, radius)`` relative to the station."""
    dx, cz, rc = crater
    feats = [wt.Crater(x + dx, cz, rc, 1.0) for x, *_ in stations]
    sc = pad_scene(stations, feats)
    vehicles = vehicles or [tank(cx=x) for x, *_ in stations]
    return run(sc, device, vehicles, **kw), vehicles


def test_crater_all_inside(device):
    # Crater (X, 0), Rc 3: every corner is at sqrt(5) = 2.236 < 3 -> §6.2.
    stations = [
        # K1 g = (.5, .375, .25, 0): T = 0; compute 0 = g1 + g2 - g3 = .625 >= .5: kept.
        #    -> (.625, .375, .25, 0)   [the settle rule would give (.5, .375, .25, .125)]
        (0.0, (0.5, 0.375, 0.25, 0), (), ()),
        # K2 g = (.5, .25, .125, 0): T = 0, compute 0 = .375 < .5 -> c. h0 = .5; neighbours
        #    track 2 (.125) < edge 1 (.25) -> compute 1 = h0 + h3 - h2 = .375.
        #    -> (.5, .375, .125, 0)
        (12.0, (0.5, 0.25, 0.125, 0), (), ()),
        # K3 g = (.5, .125, .25, 0): compute 0 = .375 < .5 -> h0 = .5; track 2 (.25) > edge 1
        #    (.125) -> compute 2 = h0 + h3 - h1 = .375.   -> (.5, .125, .375, 0)
        (24.0, (0.5, 0.125, 0.25, 0), (), ()),
        # K4 g = (.5, .125, .125, 0): compute 0 = .25 < .5 -> h0 = .5; track 2 == edge 1
        #    (.125, pad tops) -> the track neighbour: compute 2 = .5 + 0 - .125 = .375.
        #    -> (.5, .125, .375, 0)   [the edge neighbour would give (.5, .375, .125, 0)]
        (36.0, (0.5, 0.125, 0.125, 0), (), ()),
        # K5 g = (.5, .125, .125, .5): g0 == g3 highest -> T = 0 (lowest id). compute 0 =
        #    .125 + .125 - .5 = -.25 < .5 -> h0 = .5; neighbours tie (.125) -> track 2:
        #    compute 2 = h0 + h3 - h1 = .875.  -> (.5, .125, .875, .5)
        #    [T = 3 would compute 1 instead: (.5, .875, .125, .5)]
        (48.0, (0.5, 0.125, 0.125, 0.5), (), ()),
    ]
    r, veh = _crater_run(device, stations, (0.0, 0.0, 3.0))
    want = [
        (0.625, 0.375, 0.25, 0.0),
        (0.5, 0.375, 0.125, 0.0),
        (0.5, 0.125, 0.375, 0.0),
        (0.5, 0.125, 0.375, 0.0),
        (0.5, 0.125, 0.875, 0.5),
    ]
    for i, h in enumerate(want):
        check(r, i, veh[i], branch=Branch.CRATER_ALL_IN, feature=i, heights=h)


def test_crater_centre_inside_no_corner_inside(device):
    # Crater (X, 0), Rc 1: centre inside, corners at 2.236 outside -> §6.3 |I| = 0: settle.
    # g = (.5, .25, .125, 0): .5 >= .375 -> keep 0, 3; g1 > g2 -> keep 1, compute 2 = .25.
    # -> (.5, .25, .25, 0)   [the all-inside rule would give (.5, .375, .125, 0)]
    stations = [(0.0, (0.5, 0.25, 0.125, 0), (), ())]
    r, veh = _crater_run(device, stations, (0.0, 0.0, 1.0))
    check(r, 0, veh[0], branch=Branch.CRATER_IN_0, feature=0, heights=(0.5, 0.25, 0.25, 0.0))


def test_crater_inside_is_the_open_disc(device):
    # W 3: corners (X +- 2, +- 1.5) at distance sqrt(4 + 2.25) = 2.5 exactly from (X, 0).
    # Rc = 2.5: d < Rc is false for all four -> |I| = 0. Rc = 2.5 + 2^-10 -> all inside.
    sc = pad_scene(
        [(0.0, (0, 0, 0, 0), (), ()), (12.0, (0, 0, 0, 0), (), ())],
        [wt.Crater(0.0, 0.0, 2.5, 1.0), wt.Crater(12.0, 0.0, 2.5 + 2**-10, 1.0)],
    )
    vehicles = [tank(cx=0.0, width=3.0), tank(cx=12.0, width=3.0)]
    r = run(sc, device, vehicles)
    check(r, 0, vehicles[0], branch=Branch.CRATER_IN_0, feature=0, heights=(0, 0, 0, 0))
    check(r, 1, vehicles[1], branch=Branch.CRATER_ALL_IN, feature=1, heights=(0, 0, 0, 0))


def test_crater_one_inside(device):
    # Crater (X+1, -.5), Rc 1.25: d(p0) = |(1, -.5)| = 1.118 < 1.25; d(p1) = |(1, 1.5)| = 1.80,
    # d(p2) = 3.04, d(p3) = 3.35 outside; centre |(-1, .5)| = 1.118 inside. v = 0, m = 2
    # (track), n = 1 (edge), diagonal 3. A track bump .25 at (X, -1), on 0-2 at s = 1/2.
    # 1. h2 = 0; obstruction(0, 2): samples x = X+1, X, X-1 ground 0, .25, 0 over the line 0:
    #    o = .25 -> pivot-raise 2 about 0: max(0 + g/s) = .25/.5 = .5 -> h2 = .5.
    # 2. h1 = 0; strike test (0, 1) along x = X+2: station 0 flat -> o = 0, OK; station 1 has
    #    an edge bump .25 at (X+2, 0) (s = 1/2): o = .25.
    # 3. compute 3 = h1 + h2 - h0 = .5.   -> (0, 0, .5, .5)   [lifting 0 and 2 instead would
    #    give (.25, 0, .25, 0)]
    # Station 1 with clearance .1875 -> BELLY_STRIKE; with clearance .3125 -> OK (0, 0, .5, .5).
    stations = [
        (0.0, (0, 0, 0, 0), [(0, -1, 0.25)], ()),
        (12.0, (0, 0, 0, 0), [(0, -1, 0.25)], [(2, 0, 0.25)]),
    ]
    vehicles = [tank(cx=0.0), tank(cx=12.0, clearance=0.1875), tank(cx=12.0, clearance=0.3125)]
    r, veh = _crater_run(device, stations, (1.0, -0.5, 1.25), vehicles)
    b = Branch.CRATER_IN_1
    check(r, 0, veh[0], branch=b, feature=0, heights=(0, 0, 0.5, 0.5))
    check(r, 1, veh[1], branch=b, feature=1, status=STRIKE)
    check(r, 2, veh[2], branch=b, feature=1, heights=(0, 0, 0.5, 0.5))


def test_crater_two_inside_same_track(device):
    # Crater (X, -1.5), Rc 2.25: d(p0) = d(p2) = |(2, .5)| = 2.06 inside, d(p1) = d(p3) =
    # |(2, 2.5)| = 3.20 outside, centre 1.5 inside: I = {0, 2}; first o = 1, then q = 3.
    stations = [
        # E1 pad .25 under 1: 1. h1 = .25; strike test (1, 0): the line .25 -> 0 is above the
        #    flat edge: OK. 2. compute 3 = h1 + h2 - h0 = .25 >= g3 = 0: done.
        #    -> (0, .25, 0, .25)
        (0.0, (0, 0.25, 0, 0), (), ()),
        # E2 pad .25 under 3: 1. h1 = 0, strike (1, 0) OK; 2. compute 3 = 0 < .25 - tol ->
        #    start again with 3: h3 = .25, strike test (3, 2): OK; compute 1 = h0 + h3 - h2 =
        #    .25 >= g1 = 0: resolved, flags 0.   -> (0, .25, 0, .25)   [no retry: (0, 0, 0, 0)]
        (12.0, (0, 0, 0, 0.25), (), ()),
        # E3 as E2 plus an edge bump .5 at (X-2, 0) on the rear edge: the retry's strike test
        #    (3, 2) has the line .25 -> 0, at s = 1/2 l = .125, ground .5 -> o = .375.
        (24.0, (0, 0, 0, 0.25), (), [(-2, 0, 0.5)]),
        # E4 an edge bump .5 at (X+2, 0): the first strike test (1, 0): o = .5.
        (36.0, (0, 0, 0, 0), (), [(2, 0, 0.5)]),
    ]
    vehicles = [
        tank(cx=0.0),
        tank(cx=12.0),
        tank(cx=24.0, clearance=0.25),  # .375 > .25: BELLY_STRIKE
        tank(cx=24.0, clearance=0.5),  # .375 <= .5: OK, (0, .25, 0, .25)
        tank(cx=36.0, clearance=0.25),  # .5 > .25: BELLY_STRIKE
        tank(cx=36.0, clearance=0.5),  # .5 <= .5 (strict >): OK, (0, 0, 0, 0)
    ]
    r, veh = _crater_run(device, stations, (0.0, -1.5, 2.25), vehicles)
    b = Branch.CRATER_IN_2_SAME_TRACK
    check(r, 0, veh[0], branch=b, feature=0, heights=(0, 0.25, 0, 0.25))
    check(r, 1, veh[1], branch=b, feature=1, heights=(0, 0.25, 0, 0.25))
    check(r, 2, veh[2], branch=b, feature=2, status=STRIKE)
    check(r, 3, veh[3], branch=b, feature=2, heights=(0, 0.25, 0, 0.25))
    check(r, 4, veh[4], branch=b, feature=3, status=STRIKE)
    check(r, 5, veh[5], branch=b, feature=3, heights=(0, 0, 0, 0))


def test_crater_two_inside_front_pair(device):
    # Crater (X+1.5, 0), Rc 1.75: d(p0) = d(p1) = |(.5, 1)| = 1.118 inside, d(p2) = d(p3) =
    # |(3.5, 1)| = 3.64 outside, centre 1.5 inside: I = {0, 1} (not one track); o = 2 (track
    # neighbour 0), q = 3 (track neighbour 1).
    stations = [
        # O1 track bump .25 at (X, -1): 1. h2 = 0, obstruction(0, 2) o = .25 -> pivot-raise 2
        #    about 0: .25/.5 = .5. 2. compute 3 = h1 + h2 - h0 = .5; obstruction(1, 3): the
        #    line 0 -> .5 over flat ground: none.   -> (0, 0, .5, .5)
        (0.0, (0, 0, 0, 0), [(0, -1, 0.25)], ()),
        # O2 track bump .25 at (X, 1): try 1: h2 = 0 (no obstruction), compute 3 = 0;
        #    obstruction(1, 3) = .25 -> start again with 3: h3 = 0, obstruction(1, 3) -> pivot-
        #    raise 3 about 1: .5; compute 2 = h0 + h3 - h1 = .5; obstruction(0, 2): line 0 ->
        #    .5 over flat: none. flags 0.   -> (0, 0, .5, .5)   [without the retry: (0, 0, 0, 0)]
        (12.0, (0, 0, 0, 0), [(0, 1, 0.25)], ()),
        # O3 bumps .25 at (X, -1) (s = 1/2 of 0-2) and (X+1, 1) (s = 1/4 of 1-3):
        #    try 1: h2 = .5 (pivot), h3 = .5; obstruction(1, 3): at s = 1/4 l = .125 < .25 ->
        #    fails. try 2: h3 = 0, pivot-raise 3 about 1: .25/.25 = 1.0; compute 2 = 1.0;
        #    obstruction(0, 2): at s = 1/2 l = .5 > .25: none -> resolved.  -> (0, 0, 1, 1)
        (24.0, (0, 0, 0, 0), [(0, -1, 0.25), (1, 1, 0.25)], ()),
    ]
    r, veh = _crater_run(device, stations, (1.5, 0.0, 1.75))
    b = Branch.CRATER_IN_2_OTHER
    check(r, 0, veh[0], branch=b, feature=0, heights=(0, 0, 0.5, 0.5))
    check(r, 1, veh[1], branch=b, feature=1, heights=(0, 0, 0.5, 0.5))
    check(r, 2, veh[2], branch=b, feature=2, heights=(0, 0, 1.0, 1.0))


def test_crater_three_inside(device):
    # Crater (X+.5, -.25), Rc 2.75: d(p0) = |(1.5, -.75)| = 1.68, d(p1) = |(1.5, 1.25)| = 1.95,
    # d(p2) = |(-2.5, -.75)| = 2.61 inside; d(p3) = |(-2.5, 1.25)| = 2.795 outside; centre .56.
    # P = 3, S = 1 (track), X = 2 (edge). A track bump .375 at (X, 1): s = 1/2 of 1-3.
    stations = [
        # Q1 pad .25 under 2: 2. compute 3 = h1 + h2 - h0 = .25. 3. obstruction(1, 3): line
        #    0 -> .25, at s = 1/2 l = .125, ground .375 -> o = .25. h_S = 0 < h_X = .25 ->
        #    raise P and X by the pivot amount: pivot h3 = max(.25, .375/.5) = .75, amount .5
        #    -> h3 = .75, h2 = .75.   -> (0, 0, .75, .75)
        (0.0, (0, 0, 0.25, 0), [(0, 1, 0.375)], ()),
        # Q2 pads .125 under 1 and 2 (h_S == h_X): compute 3 = .25; line .125 -> .25, at
        #    s = 1/2 l = .1875 -> o = .1875; h_S < h_X is false -> lift P and S by o:
        #    h1 = .3125, h3 = .4375.   -> (0, .3125, .125, .4375)
        #    [raising P and X instead: pivot .125 + .25/.5 = .625 -> (0, .125, .5, .625)]
        (12.0, (0, 0.125, 0.125, 0), [(0, 1, 0.375)], ()),
        # Q3 pad .25 under 1 (h_S > h_X): compute 3 = .25; line .25 -> .25 -> o = .125 ->
        #    lift P and S: h1 = .375, h3 = .375.   -> (0, .375, 0, .375)
        (24.0, (0, 0.25, 0, 0), [(0, 1, 0.375)], ()),
    ]
    r, veh = _crater_run(device, stations, (0.5, -0.25, 2.75))
    b = Branch.CRATER_IN_3
    check(r, 0, veh[0], branch=b, feature=0, heights=(0, 0, 0.75, 0.75))
    check(r, 1, veh[1], branch=b, feature=1, heights=(0, 0.3125, 0.125, 0.4375))
    check(r, 2, veh[2], branch=b, feature=2, heights=(0, 0.375, 0, 0.375))


def test_crater_two_inside_unresolved_is_unreachable(device):
    # SPEC §6.3 sets UNRESOLVED when both tries fail, but with a disc crater no input can get
    # there (so flags stays 0):
    # * same track, I = {0, 2}: try 1 fails when g1 + g2 - g0 < g3 - tol, try 2 when
    #   g3 + g0 - g2 < g1 - tol; adding both gives 0 < -2 tol: impossible.
    # * not one track: a disc holding two opposite corners (p, -p about the centre) holds a
    #   third (|C-p|^2 + |C+p|^2 = |C-q|^2 + |C+q|^2 for the other diagonal), so I is the front
    #   or rear pair. Both tracks then rise by the same D from their inside corner, and each
    #   obstruction is a decreasing function of D; try 1 leaves the first track clear at D1
    #   (o1(D1) <= tol) and fails the second (o2(D1) > tol), try 2 leaves o2(D2) <= tol, so
    #   D2 > D1 and o1(D2) <= o1(D1) <= tol: the second try always succeeds.
    # Random rough ground checks it: every 2-inside vehicle ends with flags 0.
    rng = np.random.default_rng(5)
    n = 40
    xs = np.linspace(-8, 8, n + 1)
    hgt = rng.uniform(0, 0.4, (n + 1, n + 1))
    gx, gz = np.meshgrid(xs, xs, indexing="ij")
    v = np.stack([gx.ravel(), hgt.ravel(), gz.ravel()], 1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:], idx[1:, 1:]
    f = np.concatenate(
        [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    )
    sc = wt.Scene.from_arrays(v, f, [wt.Crater(0.0, 0.0, 2.5, 1.0)])
    m = 3000
    ang = rng.uniform(0, 2 * np.pi, m)
    rad = 2.5 * np.sqrt(rng.uniform(0, 1, m))
    veh = {
        "cx": rad * np.cos(ang),
        "cz": rad * np.sin(ang),
        "heading_deg": rng.uniform(0, 360, m),
        "length": rng.uniform(3.0, 4.0, m),
        "width": rng.uniform(1.5, 2.5, m),
        "clearance": 10.0,
    }
    r = wt.evaluate(sc, veh, device=device, workers=1)
    two = np.isin(r.branch, [Branch.CRATER_IN_2_SAME_TRACK, Branch.CRATER_IN_2_OTHER])
    assert (r.branch[two] == Branch.CRATER_IN_2_SAME_TRACK).sum() > 50
    assert (r.branch[two] == Branch.CRATER_IN_2_OTHER).sum() > 50
    assert (r.flags == Flags.NONE).all()
    assert (r.status[two] == OK).all()
    h = r.heights[two].astype(np.float64)
    np.testing.assert_allclose(h[:, 0] + h[:, 3], h[:, 1] + h[:, 2], atol=1e-4)


# -------------------------------------------------------------------------------------------
# SPEC §2, §7, §8: no ground, governing feature, previous pose
# -------------------------------------------------------------------------------------------


def test_no_ground_hanging_off_the_terrain(device):
    # Ground [-6, 6]^2 (pad_scene of one station at X = 0); a crater (5, 0) Rc 2 and a tank at
    # (5, 0): p0, p1 at x = 7 miss -> NO_GROUND before any table: branch NORMAL, the crater
    # still reported, NaN pose; with a previous pose (1, .5, .25, 0): that pose, y = .4375,
    # pitch = atan2((1.5 - .25)/2, 4), roll = atan2((1.25 - .5)/2, 2).
    sc = pad_scene([(0.0, (0, 0, 0, 0), (), ())], [wt.Crater(5.0, 0.0, 2.0, 1.0)])
    veh = tank(cx=5.0)
    r = run(sc, device, [veh, tank(cx=0.0)])
    check(r, 0, veh, branch=Branch.NORMAL, feature=0, status=NO_GROUND)
    check(r, 1, tank(), branch=Branch.NORMAL, feature=-1, heights=(0, 0, 0, 0))
    prev = np.array([[1.0, 0.5, 0.25, 0.0], [9.0, 9.0, 9.0, 9.0]], np.float32)
    r = run(sc, device, [veh, tank(cx=0.0)], previous=prev)
    check(r, 0, veh, branch=Branch.NORMAL, feature=0, status=NO_GROUND, heights=prev[0])
    assert r.y[0] == pytest.approx(0.4375, abs=1e-6)
    assert r.pitch[0] == pytest.approx(math.atan2(0.625, 4), abs=1e-6)
    assert r.roll[0] == pytest.approx(math.atan2(0.375, 2), abs=1e-6)
    # a legal vehicle ignores its previous pose
    check(r, 1, tank(), branch=Branch.NORMAL, feature=-1, heights=(0, 0, 0, 0))


def test_first_feature_in_scene_order_governs(device):
    # Flat ground; a crater (0, 0) Rc 3 and a ridge (0, 0) yaw 0, top 20 x 10 at y_base 0 +
    # H 1, both holding the centre. ψ = 90 (across the ridge: (0 - 90) mod 360 = 270,
    # (180 - 90) = 90, neither within 45).
    # crater first: §6.2 on flat ground -> (0, 0, 0, 0), feature 0 = the crater.
    # ridge first: top face across -> all four at the top height 1, feature 0 = the ridge.
    crater = wt.Crater(0.0, 0.0, 3.0, 1.0)
    ridge = wt.Ridge(0.0, 0.0, 0.0, 20.0, 10.0, 1.0, 1.0, 1.0, 0.0)
    veh = tank(heading=90.0)
    st = [(0.0, (0, 0, 0, 0), (), ())]
    r = run(pad_scene(st, [crater, ridge]), device, [veh])
    check(r, 0, veh, branch=Branch.CRATER_ALL_IN, feature=0, heights=(0, 0, 0, 0))
    r = run(pad_scene(st, [ridge, crater]), device, [veh])
    check(r, 0, veh, branch=Branch.RIDGE_TOP_FLAT, feature=0, heights=(1, 1, 1, 1))


def test_feature_must_hold_the_centre(device):
    # Pads g = (.5, .25, .125, 0). Crater A (2.5, -1.5) Rc 1 D 1 holds p0 = (2, -1) (d^2 = .5)
    # but not the centre (d = 2.9): it does not govern -> normal terrain, and (SPEC §6) p0 reads
    # A's bowl filled back: g0 = .5 + 1 (1 - .5/1) = 1. Settle: 1 >= .375 -> keep 0, 3; g1 >
    # g2 -> keep 1, compute 2 = 1 + 0 - .25 = .75 -> (1, .25, .75, 0), feature -1. With crater
    # B (0, 0) Rc 1 after it, B governs (feature 1, |I| = 0 -> settle); A still does not:
    # the same heights. [Without the fill: (.5, .25, .25, 0).]
    st = [(0.0, (0.5, 0.25, 0.125, 0), (), ())]
    a = wt.Crater(2.5, -1.5, 1.0, 1.0)
    b = wt.Crater(0.0, 0.0, 1.0, 1.0)
    h = (1.0, 0.25, 0.75, 0.0)
    r = run(pad_scene(st, [a]), device, [tank()])
    check(r, 0, tank(), branch=Branch.NORMAL, feature=-1, heights=h)
    r = run(pad_scene(st, [a, b]), device, [tank()])
    check(r, 0, tank(), branch=Branch.CRATER_IN_0, feature=1, heights=h)


# -------------------------------------------------------------------------------------------
# SPEC §6 revised: a crater affects only the vehicles it governs. Every ray of a vehicle a
# crater does not govern reads, inside that crater's disc, ray(p) + D (1 - (d/Rc)^2).
# Craters are metadata here (the mesh is planar), so a ray inside a disc reads the plane plus
# the fill, and a governing crater's own disc reads the plane.
# -------------------------------------------------------------------------------------------


def test_tank_beside_a_crater_is_level(device):
    # The tank: flat ground, one carved crater Rc 4, D 1.5; a 6.5 x 3.3 tank centred
    # 0.6 m outside the rim, facing the crater (cx 4.6, heading 180): its front corners
    # (1.35, +-1.65) are inside the disc (d = 2.13). The crater does not govern it, so it sees
    # the ground as if the crater were not there: NORMAL, OK, level, heights 0 (to the
    # triangulation of the carved bowl: the fill is the exact parabola, the mesh a piecewise
    # linear one, ~3 mm apart here). [Before SPEC §6's revision: pitched -9.4° nose-down,
    # front corners 1.07 m below the ground.]
    h = np.zeros((61, 61))
    sc = wt.Scene.from_heightmap(h, 0.5, origin=(-15.0, -15.0),
                                 features=[wt.Crater(0.0, 0.0, 4.0, 1.5)])  # fmt: skip
    veh = (4.6, 0.0, 180.0, 6.5, 3.3, 0.45)
    for multipass in (False, True):
        r = run(sc, device, [veh], samples=16, multipass=multipass)
        check(r, 0, veh, branch=Branch.NORMAL, feature=-1, heights=(0, 0, 0, 0), atol=5e-3)
        assert abs(r.pitch[0]) < 1e-3 and abs(r.roll[0]) < 1e-3
    # a sweep step (the same tables) from 4.9 to 4.6 ends level too
    routes = wt.Routes(cx=4.9, cz=0.0, heading_deg=180.0, speed=1.5, length=6.5, width=3.3)
    res = wt.sweep(sc, routes, steps=1, dt=0.2, device=device, workers=1)
    assert res.final_cx[0] == pytest.approx(4.6, abs=1e-5) and res.blocked_steps[0] == 0
    assert abs(res.final_pitch[0]) < 1e-3 and abs(res.final_y[0]) < 5e-3
    # a tank whose centre is inside the same crater still sees the bowl
    inside = (2.0, 0.0, 180.0, 6.5, 3.3, 0.45)
    r = run(sc, device, [inside], samples=16)
    assert r.feature[0] == 0 and Branch(r.branch[0]).name.startswith("CRATER")
    assert r.heights[0].min() < -0.5


@pytest.mark.parametrize("multipass", [False, True])
def test_sample_in_a_crater_inside_a_ridge_footprint(device, multipass):
    # The face-1 plane with RIDGE_LONG (as in test_ridge_c_d_track_lifts_need_no_face_change)
    # and, after it, a crater (19, 3) Rc .25 D .25 inside the ridge's footprint. Tank (20, 3),
    # L 2, W 2: the ridge governs (first in scene order; the crater does not hold the centre).
    # c, ψ 270: p0 = (19, 2), p1 = (21, 2), p2 = (19, 4), p3 = (21, 4) on face 1 (none in the
    # disc): h0 = h1 = 1.5, h2 = .5, h3 = .5. 6. (0, 2) along x = 19: the s = 1/2 sample (19, 3)
    # is the crater's centre: the plane 1.0 + its fill .25 (1 - 0) = 1.25, .25 over the line
    # -> lift 0, 2: h0 = 1.75, h2 = .75. 7. (1, 3): plane, none. 8. (2, 3): OK.
    #   -> (1.75, 1.5, .75, .5)   [the crater seen (no fill): the plane, (1.5, 1.5, .5, .5)]
    # d, ψ 90: p0 = (21, 4), p1 = (19, 4), p2 = (21, 2), p3 = (19, 2); 6. (1, 3) along x = 19:
    #   o = .25 -> h1 = .75, h3 = 1.75.   -> (.5, .75, 1.5, 1.75)
    crater = wt.Crater(19.0, 3.0, 0.25, 0.25)
    mb = MeshBuilder().plane(-40, 40, -2, 8, **FACE1)
    sc = wt.Scene.from_arrays(*mb.build(), [RIDGE_LONG, crater])
    vehicles = [(20.0, 3.0, 270.0, 2.0, 2.0, 0.5), (20.0, 3.0, 90.0, 2.0, 2.0, 0.5)]
    r = run(sc, device, vehicles, multipass=multipass)
    check(r, 0, vehicles[0], branch=Branch.RIDGE_C, feature=0, heights=(1.75, 1.5, 0.75, 0.5))
    check(r, 1, vehicles[1], branch=Branch.RIDGE_D, feature=0, heights=(0.5, 0.75, 1.5, 1.75))


@pytest.mark.parametrize("multipass", [False, True])
def test_overlapping_craters(device, multipass):
    # Flat ground y = 0; craters A (0, 0) and B (1, 0), both Rc 2, D 1, overlapping.
    # V1 (.5, 3), ψ 270, L 4, W 1 (f = (0, -1), s = (1, 0)): p0 = (0, 1), p1 = (1, 1),
    #   p2 = (0, 5), p3 = (1, 5); the centre is outside both discs (d = 3.04): no feature.
    #   p0 is in both discs: d_A^2 = 1 -> .75, d_B^2 = 2 -> .5: g0 = 1.25; p1 likewise 1.25;
    #   p2, p3 outside: 0. Settle (g0 + g3 = g1 + g2: planar) -> (1.25, 1.25, 0, 0).
    # V2 (-1.5, 0), ψ 0, L 4, W 1: p0 = (.5, -.5), p1 = (.5, .5), p2 = (-3.5, -.5),
    #   p3 = (-3.5, .5). A governs (d = 1.5 < 2); B does not (d = 2.5). p0, p1 are inside A
    #   (d = .707): I = {0, 1}, the front pair -> §6.3 |I| = 2 other. A is seen (the plane);
    #   p0, p1 are also in B: g = 0 + 1 (1 - .5/4) = .875. h0 = h1 = .875; o = 2: h2 = 0;
    #   obstruction(0, 2) along z = -.5: x = -.5 (in B: 1 - 2.5/4 = .375), -1.5, -2.5 (0)
    #   under the line .65625, .4375, .21875: none. compute 3 = .875 + 0 - .875 = 0;
    #   obstruction(1, 3) likewise none.  -> (.875, .875, 0, 0)
    #   [B seen: (0, 0, 0, 0); A filled too: g0 = 1.75]
    mb = MeshBuilder().plane(-10, 10, -10, 10)
    sc = wt.Scene.from_arrays(
        *mb.build(), [wt.Crater(0.0, 0.0, 2.0, 1.0), wt.Crater(1.0, 0.0, 2.0, 1.0)]
    )
    vehicles = [(0.5, 3.0, 270.0, 4.0, 1.0, 0.5), (-1.5, 0.0, 0.0, 4.0, 1.0, 0.5)]
    r = run(sc, device, vehicles, multipass=multipass)
    check(r, 0, vehicles[0], branch=Branch.NORMAL, feature=-1, heights=(1.25, 1.25, 0, 0))
    check(r, 1, vehicles[1], branch=Branch.CRATER_IN_2_OTHER, feature=0,
          heights=(0.875, 0.875, 0, 0))  # fmt: skip


@pytest.mark.parametrize("multipass", [False, True])
@pytest.mark.parametrize("depth, status", [(1.0, STRIKE), (0.25, OK)])
def test_hull_sample_in_a_crater_that_does_not_govern(device, multipass, depth, status):
    # Flat ground; tank (0, 0), ψ 0, L 4, W 2, clearance .5, hull grid 3: samples at
    # x = -1, 0, 1, z = -.5, 0, .5 under the contact plane y = 0. A crater (1, 0) Rc .8 does
    # not hold the centre (d = 1) nor any corner (d = 1.41): it does not govern, and the
    # sample (1, 0) at its centre reads 0 + D. D 1 > .5 -> BELLY_STRIKE; D .25 -> OK, level.
    mb = MeshBuilder().plane(-10, 10, -10, 10)
    sc = wt.Scene.from_arrays(*mb.build(), [wt.Crater(1.0, 0.0, 0.8, depth)])
    veh = tank()
    r = run(sc, device, [veh], hull_check=True, hull_grid=3, multipass=multipass)
    check(r, 0, veh, branch=Branch.NORMAL, feature=-1, status=status,
          heights=(0, 0, 0, 0) if status == OK else None)  # fmt: skip


# -------------------------------------------------------------------------------------------
# SPEC §9: TOO_STEEP and the hull check
# -------------------------------------------------------------------------------------------


def _steep_scene():
    # Pitch tank at (0, 0): front pad 4.5 under p0, p1 (x = 2, z -1.125..1.125), rear pad .5
    # under p2, p3: settle keeps (4.5, 4.5, .5, .5) (g0+g3 == g1+g2, planar):
    # pitch = atan2((9 - 1)/2, L 4) = atan2(4, 4) = 45 deg exactly, roll 0.
    # Roll tank at (12, 0): left pad 2.5 under p0 = (14, -1), p2 = (10, -1), right pad .5:
    # (2.5, .5, 2.5, .5): roll = atan2((5 - 1)/2, W 2) = 45 deg, pitch 0.
    mb = MeshBuilder().plane(-6, 18, -6, 6)
    mb.plateau(2, 0, 0.125, 1.125, 4.5, 0.125).plateau(-2, 0, 0.125, 1.125, 0.5, 0.125)
    mb.plateau(12, -1, 2.125, 0.125, 2.5, 0.125).plateau(12, 1, 2.125, 0.125, 0.5, 0.125)
    return wt.Scene.from_arrays(*mb.build())


@pytest.mark.parametrize(
    "max_pitch, max_roll, status",
    [
        (None, None, (OK, OK)),
        (45.0, 45.0, (OK, OK)),  # exactly equal is not "> max"
        (44.999, None, (TOO_STEEP, OK)),
        (None, 44.999, (OK, TOO_STEEP)),
        (45.001, 45.001, (OK, OK)),
    ],
)
def test_too_steep_is_strictly_greater(device, max_pitch, max_roll, status):
    # Vehicles 0, 1 as in _steep_scene (+45 deg); 2, 3 the same turned to ψ 180 (-45 deg):
    # 2: p0 = (-2, 1), p1 = (-2, -1) on the .5 pad, p2, p3 on the 4.5 pad: g0+g3 == g1+g2 ->
    #    keep 0, 3; g2 > g1 -> keep 2, compute 1 = .5: (.5, .5, 4.5, 4.5), pitch = atan2(-4, 4).
    # 3: p0 = (10, 1) .5, p1 = (10, -1) 2.5, p2 = (14, 1) .5, p3 = (14, -1) 2.5: keep 0, 3, keep 1,
    #    compute 2 = .5: (.5, 2.5, .5, 2.5), roll = atan2(-2, 2). |angle| is compared.
    vehicles = [tank(), tank(cx=12.0), tank(heading=180.0), tank(cx=12.0, heading=180.0)]
    r = run(_steep_scene(), device, vehicles, max_pitch_deg=max_pitch, max_roll_deg=max_roll)
    want = [(4.5, 4.5, 0.5, 0.5), (2.5, 0.5, 2.5, 0.5), (0.5, 0.5, 4.5, 4.5), (0.5, 2.5, 0.5, 2.5)]
    for i in range(4):
        st = status[i % 2]
        h = want[i] if st == OK else None
        check(r, i, vehicles[i], branch=Branch.NORMAL, feature=-1, status=st, heights=h)
    if status == (OK, OK):
        assert r.pitch[0] == pytest.approx(math.pi / 4, abs=1e-6)
        assert r.roll[1] == pytest.approx(math.pi / 4, abs=1e-6)
        assert r.pitch[2] == pytest.approx(-math.pi / 4, abs=1e-6)
        assert r.roll[3] == pytest.approx(-math.pi / 4, abs=1e-6)


def test_too_steep_restores_previous_and_only_follows_a_legal_table(device):
    vehicles = [tank(), tank(cx=12.0)]
    prev = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], np.float32)
    r = run(_steep_scene(), device, vehicles, max_pitch_deg=30.0, previous=prev)
    check(r, 0, vehicles[0], branch=Branch.NORMAL, feature=-1, status=TOO_STEEP, heights=prev[0])
    assert r.pitch[0] == pytest.approx(math.atan2(1.0, 4), abs=1e-6)
    check(r, 1, vehicles[1], branch=Branch.NORMAL, feature=-1, heights=(2.5, 0.5, 2.5, 0.5))
    # A BELLY_STRIKE stays a BELLY_STRIKE under any limit (TOO_STEEP is tested only on OK):
    # the case c downhill strike (clearance .1875) on the face plane.
    veh = (0.0, 3.0, 270.0, 2.0, 2.0, 0.1875)
    r = run(scene("face_plane"), device, [veh], max_pitch_deg=1.0, max_roll_deg=1.0)
    check(r, 0, veh, branch=Branch.RIDGE_C, feature=0, status=STRIKE)


def test_hull_check_contact_plane(device):
    # Plane P = x/8 + z/4 + 1, tank at the origin: settle keeps the plane heights (1, 1.5, .5, 1).
    # Hull grid n = 4: body parameters a = i/5 (rear 0 -> front 1), b = j/5 (left -> right);
    # (a, b) = (.8, .8) is at (-2 + 4a, -1 + 2b) = (1.2, .6), where the contact plane (bilinear
    # in the corner heights = the plane here) is 1 + .15 + .15 = 1.3. A spike .25 above the plane
    # there (top +-.05, footprint +-.1, clear of the other grid points .8 / .4 away):
    # rise .25. clearance .1875 -> BELLY_STRIKE with hull_check only; .3125 -> OK. (Against the
    # centre height y = 1 the rise would be .55 and .3125 would strike.)
    pl = dict(a=0.125, b=0.25, c=1.0)
    mb = MeshBuilder().plane(-6, 6, -6, 6, **pl).plateau(1.2, 0.6, 0.05, 0.05, 0.25, 0.05, **pl)
    sc = wt.Scene.from_arrays(*mb.build())
    lo, hi = tank(clearance=0.1875), tank(clearance=0.3125)
    h = (1.0, 1.5, 0.5, 1.0)
    r = run(sc, device, [lo, hi])
    check(r, 0, lo, branch=Branch.NORMAL, feature=-1, heights=h)
    check(r, 1, hi, branch=Branch.NORMAL, feature=-1, heights=h)
    r = run(sc, device, [lo, hi], hull_check=True, hull_grid=4)
    check(r, 0, lo, branch=Branch.NORMAL, feature=-1, status=STRIKE)
    check(r, 1, hi, branch=Branch.NORMAL, feature=-1, heights=h)


@pytest.mark.parametrize("grid, status", [(1, STRIKE), (2, OK), (3, STRIKE), (4, OK)])
def test_hull_check_grid_points(device, grid, status):
    # Flat ground, a spike .5 high at the hull centre (footprint +-.1), clearance .25.
    # The centre (a, b) = (1/2, 1/2) is a grid point i/(n+1) for n = 1 (1/2) and n = 3 (2/4),
    # not for n = 2 (1/3, 2/3: points (+-.667, +-.333)) or n = 4 (.2 .. .8: nearest (+-.4, +-.2)).
    mb = MeshBuilder().plane(-6, 6, -6, 6).plateau(0, 0, 0.05, 0.05, 0.5, 0.05)
    sc = wt.Scene.from_arrays(*mb.build())
    veh = tank(clearance=0.25)
    r = run(sc, device, [veh], hull_check=True, hull_grid=grid)
    h = (0, 0, 0, 0) if status == OK else None
    check(r, 0, veh, branch=Branch.NORMAL, feature=-1, status=status, heights=h)
    r = run(sc, device, [veh])  # hull check off: the tables alone see no obstruction
    check(r, 0, veh, branch=Branch.NORMAL, feature=-1, heights=(0, 0, 0, 0))


# -------------------------------------------------------------------------------------------
# bad input
# -------------------------------------------------------------------------------------------


def _good():
    return {k: [v] for k, v in zip(FIELDS, (0.0, 0.0, 0.0, 4.0, 2.0, 0.5), strict=True)}


def _with(**kw):
    f = _good()
    f.update(kw)
    return f


def _without(name):
    f = _good()
    del f[name]
    return f


@pytest.mark.parametrize(
    "fleet_cols, match",
    [
        (_with(heading_deg=[math.nan]), "heading_deg"),
        (_with(heading_deg=[math.inf]), "heading_deg"),
        (_with(heading_deg=[-math.inf]), "heading_deg"),
        (_with(cx=[math.nan]), "cx"),
        (_with(length=[0.0]), "length"),
        (_with(length=[-1.0]), "length"),
        (_with(width=[0.0]), "width"),
        (_with(width=[-2.0]), "width"),
        (_with(clearance=[-0.01]), "clearance"),
        (_with(cx=[0.0, 1.0], cz=[0.0, 1.0, 2.0]), "mismatched"),
        (_without("clearance"), "missing"),
        (_with(max_pitch=[1.0]), "did you mean .max_pitch_deg."),  # other columns pass through
    ],
)
def test_bad_fleet_raises(device, fleet_cols, match):
    sc = pad_scene([(0.0, (0, 0, 0, 0), (), ())])
    with pytest.raises(ValueError, match=match):
        wt.evaluate(sc, fleet_cols, device=device)


def test_bad_options_raise(device):
    sc = pad_scene([(0.0, (0, 0, 0, 0), (), ())])
    with pytest.raises(ValueError, match="previous"):
        wt.evaluate(sc, _good(), device=device, previous=np.zeros((2, 4), np.float32))
    with pytest.raises(ValueError, match="previous"):
        wt.evaluate(sc, _good(), device=device, previous=np.zeros((1, 3), np.float32))
    for k in (0, -1):
        with pytest.raises(ValueError, match="samples"):
            wt.evaluate(sc, _good(), device=device, samples=k)
    # clearance 0 is allowed (>= 0)
    r = wt.evaluate(sc, _with(clearance=[0.0]), device=device)
    assert r.status[0] == OK
