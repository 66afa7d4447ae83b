"""SPEC §12 objects (#24, the standalone half): records and their checks, the pack (pieces,
discs, grid) and the collision test ``first_collision``, with shapely as the oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import warp as wp
from warp_terrain.kernels.collisions import collisions_kernel
from warp_terrain.kernels.evaluate import vehicle_corners
from warp_terrain.kernels.objects import Objects, disc_meets, piece_meets, shrunk_box

import warp_terrain as wt
from warp_terrain.objects.pack import (
    MAX_PIECE_VERTICES,
    cell_items,
    decompose,
    pack,
    pack_host,
)
from warp_terrain.objects.records import ObjectsHost, object_from_dict, objects_from_dicts, shifted

TOL = 0.05
BAND = 2e-3  # oracle cases this close to touching (after the tol shrink) are set aside


def collide(objects, cx, cz, heading=0.0, length=4.0, width=2.0, override=0.0, tol=TOL,
            device="cpu", cell=None, first=True) -> np.ndarray:  # fmt: skip
    """first_collision of each vehicle, through collisions_kernel on ``device`` (``first``
    False: any colliding object, the sweeps' scan)."""
    host = objects if isinstance(objects, ObjectsHost) else ObjectsHost.from_objects(objects)
    cx = np.atleast_1d(np.asarray(cx, np.float32))
    n = len(cx)

    def arr(v):
        return wp.array(np.broadcast_to(np.asarray(v, np.float32), (n,)).copy(), device=device)

    out = wp.zeros(n, dtype=int, device=device)
    inputs = [pack(host, device, cell=cell), arr(cx), arr(cz), arr(heading), arr(length)]
    inputs += [arr(width), arr(override), float(tol), int(first), out]
    wp.launch(collisions_kernel, n, inputs=inputs, device=device)
    return out.numpy()


def box(x0, z0, x1, z1, height=3.0) -> wt.Obstacle:
    return wt.Obstacle([(x0, z0), (x1, z0), (x1, z1), (x0, z1)], height)


# ------------------------------------------------------------------------ records and checks


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"footprint": [(0, 0), (1, 0)], "height": 1}, "Obstacle: footprint has 2 distinct vertices"),
        ({"footprint": [(0, 0), (1, 0), (1, 0), (0, 0)], "height": 1}, "has 2 distinct vertices"),
        ({"footprint": [(0, 0), (2, 2), (2, 0), (0, 2)], "height": 1}, "self-intersecting \\(edges 0 and 2"),
        ({"footprint": [(0, 0), (4, 0), (4, 4), (2, -1), (0, 4)], "height": 1}, "self-intersecting"),
        ({"footprint": [(0, 0), (1, 0), (2, 0)], "height": 1}, "zero area"),
        ({"footprint": [(0, 0), (1, 0), (1, 1)], "height": 0}, "height must be a finite number > 0 m, got 0"),
        ({"footprint": [(0, 0), (1, 0), (1, 1)], "height": -2.0}, "got -2.0"),
        ({"footprint": [(0, 0), (1, math.nan), (1, 1)], "height": 1}, "NaN or infinite coordinate"),
        ({"footprint": [(0, 0), (1, math.inf), (1, 1)], "height": 1}, "NaN or infinite coordinate"),
        ({"footprint": [(0, 0), (1, 0), (1, 1)], "height": math.nan}, "height must be a finite"),
    ],
)  # fmt: skip
def test_obstacle_refuses_what_spec_12_refuses(kwargs, message):
    with pytest.raises(ValueError, match=message):
        wt.Obstacle(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"cx": 0, "cz": 0, "stem_diameter": 0}, "Tree: stem_diameter must be a finite number > 0 m"),
        ({"cx": 0, "cz": 0, "stem_diameter": -0.1}, "got -0.1"),
        ({"cx": math.nan, "cz": 0, "stem_diameter": 0.3}, "Tree: centre must be finite"),
        ({"cx": 0, "cz": math.inf, "stem_diameter": 0.3}, "centre must be finite"),
        ({"cx": 0, "cz": 0, "stem_diameter": 0.3, "height": 0}, "height must be .* or None"),
    ],
)  # fmt: skip
def test_tree_refuses_what_spec_12_refuses(kwargs, message):
    with pytest.raises(ValueError, match=message):
        wt.Tree(**kwargs)


def test_types_are_named():
    with pytest.raises(TypeError, match=r"Obstacle.height must be a number, got '3'"):
        wt.Obstacle([(0, 0), (1, 0), (1, 1)], "3")
    with pytest.raises(TypeError, match="Obstacle.footprint must be a sequence of"):
        wt.Obstacle([0, 1, 2], 3)


def test_a_list_names_the_object_by_its_index():
    rows = [wt.Tree(1, 2, 0.3).to_dict(), {"kind": "tree", "cx": 0, "cz": 0, "stem_diameter": -1}]
    with pytest.raises(ValueError, match=r"object\[1\]: Tree: stem_diameter"):
        objects_from_dicts(rows)
    with pytest.raises(ValueError, match=r"object kind must be 'obstacle' or 'tree', got 'rock'"):
        object_from_dict({"kind": "rock"})
    with pytest.raises(ValueError, match=r"unknown tree field\(s\) \['radius'\]"):
        object_from_dict({"kind": "tree", "cx": 0, "cz": 0, "radius": 1})
    # the columns: the scene index of the first bad object, whichever kind
    square = [0, 0, 1, 0, 1, 1, 0, 1]
    bowtie = [0, 0, 1, 1, 1, 0, 0, 1]
    good = {"tree_xz": [(5, 5)], "stem_diameter": [0.2], "kind": [1, 0, 0]}
    with pytest.raises(ValueError, match=r"objects\[2\] \(obstacle\): footprint is self-inter"):
        ObjectsHost.from_arrays([0, 4, 8], square + bowtie, [2, 2], **good)
    with pytest.raises(ValueError, match=r"objects\[0\] \(tree\): stem_diameter"):
        ObjectsHost.from_arrays([0, 4, 8], square + square, [2, 2], [(5, 5)], [0.0], kind=[1, 0, 0])
    with pytest.raises(ValueError, match=r"objects\[1\] \(obstacle\): height"):
        ObjectsHost.from_arrays([0, 4, 8], square + square, [-1, 2], **good)


def test_records_round_trip_and_shift():
    o = wt.Obstacle([(0, 0), (4, 0), (4, 3), (0, 3), (0, 0)], 6.0, y_base=2.0)
    assert o.footprint == ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0))  # closing vertex dropped
    t = wt.Tree(1.5, -2.0, 0.4)
    assert t.to_dict() == {"kind": "tree", "cx": 1.5, "cz": -2.0, "stem_diameter": 0.4}
    assert "y_base" not in wt.Obstacle([(0, 0), (1, 0), (0, 1)], 1).to_dict()
    for obj in (o, t, wt.Tree(0, 0, 1, height=12)):
        assert object_from_dict(obj.to_dict()) == obj
    moved = shifted([o, t], (100.0, -50.0))
    assert moved[0].footprint[0] == (-100.0, 50.0) and moved[0].y_base == 2.0
    assert (moved[1].cx, moved[1].cz) == (-98.5, 48.0)
    host = ObjectsHost.from_objects([t, o])
    assert host.objects() == [t, o]
    np.testing.assert_array_equal(host.shifted((100.0, -50.0)).tree_xz, [[-98.5, 48.0]])
    with pytest.raises(TypeError, match=r"objects\[1\] must be an Obstacle or a Tree"):
        ObjectsHost.from_objects([t, {"kind": "tree"}])


# ------------------------------------------------------------------------ pack


def star(rng, cx, cz, n, concave) -> list[tuple[float, float]]:
    """A simple polygon: n vertices at jittered angles, radii in [2, 6] m (halved at random
    for a concave one)."""
    ang = 2 * np.pi * (np.arange(n) + rng.uniform(0.1, 0.9, n)) / n
    r = rng.uniform(2.0, 6.0, n)
    if concave:
        r[rng.random(n) < 0.4] *= 0.35
    return list(zip(cx + r * np.cos(ang), cz + r * np.sin(ang), strict=True))


def random_objects(rng, count=120, side=120.0) -> list:
    objs = []
    for _ in range(count):
        cx, cz = rng.uniform(0, side, 2)
        u = rng.random()
        if u < 0.35:
            objs.append(wt.Tree(cx, cz, rng.uniform(0.1, 1.6)))
        else:
            n = int(rng.integers(3, 15))
            objs.append(wt.Obstacle(star(rng, cx, cz, n, concave=u > 0.65 and n > 4), 5.0))
    return objs


def test_pieces_are_convex_ccw_and_cover_the_polygon_exactly():
    rng = np.random.default_rng(3)
    objs = [o for o in random_objects(rng, 200) if isinstance(o, wt.Obstacle)]
    objs.append(
        wt.Obstacle([(10 * math.cos(a), 10 * math.sin(a)) for a in np.linspace(0, 6, 40)], 3)
    )
    host = ObjectsHost.from_objects(objs)
    pieces = decompose(host)
    assert np.all(np.diff(pieces.obstacle) >= 0)  # in obstacle (scene) order
    polys = [
        shapely.Polygon(pieces.xz[a:b])
        for a, b in zip(pieces.start[:-1], pieces.start[1:], strict=True)
    ]
    for p in polys:
        assert (
            p.is_valid
            and shapely.is_ccw(p.exterior)
            and len(p.exterior.coords) - 1 <= MAX_PIECE_VERTICES
        )
        assert math.isclose(p.area, p.convex_hull.area, rel_tol=1e-9)
    for k, o in enumerate(objs):
        mine = [polys[i] for i in np.flatnonzero(pieces.obstacle == k)]
        union = shapely.union_all(mine)
        exact = shapely.Polygon(o.footprint)
        assert math.isclose(union.area, exact.area, rel_tol=1e-9), k
        assert math.isclose(sum(p.area for p in mine), exact.area, rel_tol=1e-9), k  # no overlap
    assert len(objs[-1].footprint) == 40 and np.count_nonzero(pieces.obstacle == len(objs) - 1) == 7


def test_grid_lists_every_shape_in_every_cell_of_its_box_in_object_order():
    rng = np.random.default_rng(4)
    objs = random_objects(rng, 80, side=60.0)
    packed = pack_host(ObjectsHost.from_objects(objs), cell=2.5)
    offsets, items, x0, z0, cell, nx, nz = packed.grid
    shape_object = np.concatenate([packed.piece_object, packed.disc_object])
    cells = {}
    for c in range(nx * nz):
        listed = items[offsets[c] : offsets[c + 1]]
        assert np.all(np.diff(shape_object[listed]) >= 0), c
        cells[c] = set(listed.tolist())
    k = len(packed.piece_object)
    for s in range(len(shape_object)):
        if s < k:
            a, b = packed.pieces.start[s], packed.pieces.start[s + 1]
            lo, hi = packed.pieces.xz[a:b].min(0), packed.pieces.xz[a:b].max(0)
        else:
            cx, cz, r = packed.discs[s - k]
            lo, hi = np.array([cx - r, cz - r]), np.array([cx + r, cz + r])
        i0, j0 = np.floor((lo - (x0, z0)) / cell).astype(int)
        i1, j1 = np.floor((hi - (x0, z0)) / cell).astype(int)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                assert s in cells[j * nx + i], (s, i, j)


def test_cell_items_are_the_grid_entries_with_their_circles():
    """``cell_items``: one record a grid entry, in ``items`` order: its object, a tree's own
    disc (r > 0) and a piece's circle (r < 0) holding every vertex of the piece by its pad."""
    rng = np.random.default_rng(5)
    objs = random_objects(rng, 80, side=60.0)
    packed = pack_host(ObjectsHost.from_objects(objs), cell=2.5)
    items = packed.grid[1]
    circles, objects, pieces = cell_items(packed)
    k = len(packed.piece_object)
    shape_object = np.concatenate([packed.piece_object, packed.disc_object])
    assert len(circles) == len(objects) == len(pieces) == len(items)
    np.testing.assert_array_equal(objects, shape_object[items])
    np.testing.assert_array_equal(pieces, np.where(items < k, items, -1))
    tree = items >= k
    np.testing.assert_array_equal(circles[tree], packed.discs[items[tree] - k].astype(np.float32))
    assert np.all(circles[~tree, 2] < 0)
    for e in np.flatnonzero(~tree):
        a, b = packed.pieces.start[items[e]], packed.pieces.start[items[e] + 1]
        xz = packed.pieces.xz[a:b].astype(np.float32).astype(np.float64)
        d = np.hypot(*(xz - circles[e, :2].astype(np.float64)).T)
        assert d.max() + 1e-3 <= -float(circles[e, 2]), e


# ------------------------------------------------------------------------ the collision test


def rectangle(cx, cz, heading_deg, length, width, shrink=0.0):
    """The footprint rectangle (SPEC §1, float64) shrunk by ``shrink`` on every side."""
    psi = np.radians(heading_deg)
    f = np.array([np.cos(psi), np.sin(psi)])
    r = np.array([-f[1], f[0]])
    hl, hw = max(length / 2 - shrink, 0), max(width / 2 - shrink, 0)
    c = np.array([cx, cz])
    return shapely.Polygon(
        [c + hl * f - hw * r, c + hl * f + hw * r, c - hl * f + hw * r, c - hl * f - hw * r]
    )


def oracle(objs, rects, override) -> np.ndarray:
    """Expected first collision per rectangle (already shrunk by tol): -1 none, -2 set aside
    (an object within BAND of touching before the first clear hit)."""
    rects = np.asarray(rects)
    inner = shapely.buffer(rects, -BAND, join_style="mitre")
    expect = np.full(len(rects), -1)
    open_ = np.ones(len(rects), bool)
    for k, o in enumerate(objs):
        if isinstance(o, wt.Tree):
            d = shapely.distance(rects, shapely.Point(o.cx, o.cz))
            r = o.stem_diameter / 2
            yes, no = d < r - BAND, d > r + BAND
            if o.stem_diameter <= override:
                yes, no = np.zeros_like(yes), np.ones_like(no)
        else:
            p = shapely.Polygon(o.footprint)
            yes = shapely.intersects(inner, p.buffer(-BAND, join_style="mitre"))
            no = shapely.distance(rects, p) > BAND
        expect[open_ & yes] = k
        expect[open_ & ~yes & ~no] = -2
        open_ &= no
    return expect


@pytest.mark.parametrize("seed", [0, 1])
def test_first_collision_agrees_with_shapely(seed, device):
    rng = np.random.default_rng(seed)
    objs = random_objects(rng)
    n = 3000
    cx, cz = rng.uniform(-5, 125, (2, n))
    heading = rng.uniform(-180, 180, n)
    length, width = rng.uniform(3, 9, n), rng.uniform(1.5, 4, n)
    override = 0.8 * (seed == 1)
    rects = [rectangle(*v, shrink=TOL) for v in zip(cx, cz, heading, length, width, strict=True)]
    expect = oracle(objs, rects, override)
    got = collide(objs, cx, cz, heading, length, width, override, TOL, device=device)
    clear = expect != -2
    assert clear.mean() > 0.97
    assert 0.2 < np.mean(expect[clear] >= 0) < 0.8  # both outcomes well represented
    np.testing.assert_array_equal(got[clear], expect[clear])
    # the sweeps' scan (first=0, ending at any hit): the same vehicles collide, each with an
    # object the oracle says it meets (not always the first)
    anyhit = collide(objs, cx, cz, heading, length, width, override, TOL, device=device,
                     first=False)  # fmt: skip
    np.testing.assert_array_equal(anyhit >= 0, got >= 0)
    hit = np.flatnonzero(clear & (got >= 0))
    assert (anyhit[hit] >= got[hit]).all() and (anyhit[hit] != got[hit]).any()
    for i in hit[anyhit[hit] != got[hit]][:50]:
        alone = oracle([objs[anyhit[i]]], [rects[i]], override)[0]
        assert alone in (0, -2), (i, anyhit[i])  # met (or within BAND of touching)


@wp.kernel
def brute_force_kernel(
    objects: Objects,
    cx: wp.array(dtype=float),
    cz: wp.array(dtype=float),
    heading_deg: wp.array(dtype=float),
    length: wp.array(dtype=float),
    width: wp.array(dtype=float),
    override: float,
    tol: float,
    out: wp.array(dtype=int),
):
    """first_collision without the grid or the circles: every shape through its own float32
    predicate (``piece_meets`` / ``disc_meets``), the lowest object."""
    i = wp.tid()
    fp = vehicle_corners(wp.vec2(cx[i], cz[i]), heading_deg[i], length[i], width[i], 0.0)
    b = shrunk_box(fp, tol)
    best = int(-1)
    for s in range(objects.shape_object.shape[0]):
        hit = bool(False)
        if s < objects.piece_count:
            hit = piece_meets(objects, s, b)
        else:
            disc = objects.discs[s - objects.piece_count]
            hit = not (2.0 * disc[2] <= override) and disc_meets(disc, b)
        obj = objects.shape_object[s]
        if hit and (best < 0 or obj < best):
            best = obj
    out[i] = best


def test_grid_and_circles_change_no_answer_on_grazing_vehicles():
    """Vehicles whose front edge grazes a piece's vertex or a tree's rim (within +-1 mm, the
    cases the shapely oracle sets aside): the grid scan with its circles gives exactly the
    brute-force answer of the same float32 predicates (a circle never rejects a piece that
    its separating axes accept)."""
    rng = np.random.default_rng(7)
    objs = random_objects(rng, 150, side=300.0)
    host = ObjectsHost.from_objects(objs)
    packed = pack_host(host)
    n = 4000
    k = len(packed.piece_object)
    # a piece's vertex farthest from its box centre (where its circle is tight) or a point of
    # a tree's rim, approached from outside along the centre's direction (then the front
    # edge is a supporting line: it meets the shape at that point only)
    start, xz = packed.pieces.start, packed.pieces.xz
    mid = 0.5 * (np.minimum.reduceat(xz, start[:-1]) + np.maximum.reduceat(xz, start[:-1]))
    far = np.hypot(*(xz - np.repeat(mid, np.diff(start), axis=0)).T)
    tip = np.array([a + np.argmax(far[a:b]) for a, b in zip(start[:-1], start[1:], strict=True)])
    pick = rng.integers(0, k + len(packed.discs), n)
    target, inward = np.empty((n, 2)), np.empty((n, 2))
    on_piece = pick < k
    target[on_piece] = xz[tip[pick[on_piece]]]
    inward[on_piece] = mid[pick[on_piece]] - target[on_piece]
    d = packed.discs[pick[~on_piece] - k]
    ang = rng.uniform(0, 2 * np.pi, len(d))
    target[~on_piece] = d[:, :2] + d[:, 2:3] * np.column_stack([np.cos(ang), np.sin(ang)])
    inward[~on_piece] = d[:, :2] - target[~on_piece]
    heading = np.degrees(np.arctan2(inward[:, 1], inward[:, 0])) + rng.uniform(-1, 1, n)
    length, width = rng.uniform(3, 9, n), rng.uniform(1.5, 4, n)
    psi = np.radians(heading)
    f = np.column_stack([np.cos(psi), np.sin(psi)])
    r = np.column_stack([-f[:, 1], f[:, 0]])
    reach = length / 2 - TOL + rng.uniform(-1e-3, 1e-3, n)
    c = target - reach[:, None] * f + rng.uniform(-0.45, 0.45, n)[:, None] * width[:, None] * r
    objects = pack(host, "cpu")

    def arr(v):
        return wp.array(np.asarray(v, np.float32), dtype=float, device="cpu")

    ins = [objects, arr(c[:, 0]), arr(c[:, 1]), arr(heading), arr(length), arr(width)]
    for override in (0.0, 0.8):
        want = wp.zeros(n, dtype=int, device="cpu")
        wp.launch(brute_force_kernel, n, inputs=[*ins, override, TOL, want], device="cpu")
        got = collide(host, c[:, 0], c[:, 1], heading, length, width, override, TOL)
        np.testing.assert_array_equal(got, want.numpy())
        assert 0.01 < np.mean(got < 0) < 0.5  # both outcomes
    assert k > 0


def test_touching_and_the_tolerance_band():
    """An obstacle overlapping the rectangle by less than tol does not collide, by more does;
    touching never (tol = 0 included)."""
    wall = [box(2.0, -5.0, 3.0, 5.0)]  # vehicle at the origin, heading +X, front at x = 2
    for overlap, hit in [(-0.01, False), (0.0, False), (0.5 * TOL, False), (2 * TOL, True)]:
        got = collide(wall, overlap, 0.0, 0.0, 4.0, 2.0, tol=TOL)
        assert (got[0] == 0) == hit, overlap
    assert collide(wall, 0.0, 0.0, 0.0, 4.0, 2.0, tol=0.0)[0] == -1  # touching with tol = 0
    assert collide(wall, 1e-3, 0.0, 0.0, 4.0, 2.0, tol=0.0)[0] == 0
    tree = [wt.Tree(0.0, 1.0 + 0.3, 0.6)]  # disc of radius 0.3 touching the right side z = 1
    assert collide(tree, 0.0, 0.0, tol=TOL)[0] == -1
    assert collide(tree, 0.0, 0.5 * TOL, tol=TOL)[0] == -1
    assert collide(tree, 0.0, 2 * TOL, tol=TOL)[0] == 0


def test_corners_follow_the_tables_convention():
    """Heading 90 deg points the vehicle's length along +Z (SPEC §1, kernels' vehicle_corners)."""
    ahead = [box(-0.5, 3.5, 0.5, 4.5)]  # 3.5 m along +Z
    beside = [box(3.5, -0.5, 4.5, 0.5)]  # 3.5 m along +X
    assert collide(ahead, 0.0, 0.0, 90.0, 8.0, 2.0)[0] == 0
    assert collide(beside, 0.0, 0.0, 90.0, 8.0, 2.0)[0] == -1
    assert collide(beside, 0.0, 0.0, 0.0, 8.0, 2.0)[0] == 0


def test_override_threshold():
    tree = [wt.Tree(0.0, 0.0, 0.4)]
    assert collide(tree, 0.0, 0.0, override=0.0)[0] == 0
    assert collide(tree, 0.0, 0.0, override=0.4)[0] == -1  # equal: pushed over
    assert collide(tree, 0.0, 0.0, override=0.3999)[0] == 0  # just below the stem
    assert collide(tree, 0.0, 0.0, override=0.41)[0] == -1
    assert collide([box(-1, -1, 1, 1)], 0.0, 0.0, override=100.0)[0] == 0  # never overridden


def test_first_in_scene_order_across_cells():
    """Objects 0 and 1 both under the vehicle, object 0 in a later grid cell: 0 wins; and a
    vehicle spanning several cells finds an object in its last one."""
    objs = [box(5.5, -0.5, 6.5, 0.5), wt.Tree(-5.0, 0.0, 0.8), box(-6.5, -0.5, -5.5, 0.5)]
    got = collide(objs, 0.0, 0.0, 0.0, 14.0, 2.0, cell=1.0)
    assert got[0] == 0
    assert collide(objs[1:], 0.0, 0.0, 0.0, 14.0, 2.0, cell=1.0)[0] == 0  # the tree, then the box
    assert collide(objs[::-1], 0.0, 0.0, 0.0, 14.0, 2.0, cell=1.0)[0] == 0
    # straddling: the only object is 6 m ahead, 6 cells away, heading along the diagonal
    far = [box(4.0, 4.0, 4.6, 4.6)]
    d = 6.2 / math.sqrt(2)
    assert collide(far, 0.0, 0.0, 45.0, 2 * 6.2 + 0.4, 1.0, cell=1.0)[0] == 0
    assert collide(far, -d, -d, 45.0, 2 * 6.2 - 2.0, 1.0, cell=1.0)[0] == -1


def test_empty_object_set_nan_and_far_away():
    assert list(collide([], [0.0, 10.0], 0.0)) == [-1, -1]
    objs = [box(-1, -1, 1, 1)]
    assert collide(objs, math.nan, 0.0)[0] == -1
    assert list(collide(objs, [-1e9, 0.0], [0.0, 0.0], 0.0, [4.0, 1e9])) == [-1, 0]


def test_the_benchmark_runs(tmp_path):
    import json

    from benchmarks.__main__ import main

    out = tmp_path / "b.jsonl"
    argv = ["objects", "--device", "cpu", "-p", "trees=2000", "-p", "buildings=300", "-p"]
    argv += ["query_trees=500", "-p", "query_buildings=50"]
    assert main([*argv, "-p", "vehicles=1000", "--out", str(out), "--quiet"]) == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    units = {r["metric"]: r["unit"] for r in rows}
    assert units["pack (pieces + grid)"] == "s" and units["first_collision"] == "vehicles/s"
    assert all(r["value"] > 0 for r in rows)


def test_pack_moves_world_objects_into_the_local_frame():
    """pack(offset=) subtracts the local origin in float64 before float32: a 1 m tree 1e6 m
    out is found by a vehicle at its local position, and not at its world one."""
    world = ObjectsHost.from_objects([wt.Tree(1_000_004.0, -2_000_000.0, 1.0)])
    objects = pack(world, "cpu", offset=(1_000_000.0, -2_000_000.0))
    assert objects.discs.numpy().tolist() == [[4.0, 0.0, 0.5]]
    n = 2
    args = [wp.array(np.asarray(v, np.float32), device="cpu") for v in
            ([4.0 + 2.4, 1_000_004.0], [0.0, -2_000_000.0], [0.0] * n, [4.0] * n, [2.0] * n, [0.0] * n)]  # fmt: skip
    out = wp.zeros(n, dtype=int, device="cpu")
    wp.launch(collisions_kernel, n, inputs=[objects, *args, TOL, 1, out], device="cpu")
    assert out.numpy().tolist() == [0, -1]
