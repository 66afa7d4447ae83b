"""Objects wired into scenes and every evaluation path (#24, SPEC §12): scene objects
(builders, ``with_objects``, scene files, bounds, digest, provenance), the collision test's
precedence and thresholds through ``evaluate``, the one-kernel, multi-pass and sweep paths
agreeing, a sweep stopped by a wall, a map cell beside a building, and bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
import trimesh
from shapely.affinity import rotate, translate

import warp_terrain as wt
from warp_terrain.device_scene import device_scene
from warp_terrain.objects import ObjectsHost
from warp_terrain.result import scene_sha256

STATUS = wt.Status
FLAT = np.zeros((101, 101))  # 0 .. 100 m, 1 m cells
WALL = wt.Obstacle([(40, 40), (60, 40), (60, 60), (40, 60)], 5.0)


def flat(objects=(), **kw) -> wt.Scene:
    return wt.Scene.from_heightmap(FLAT, 1.0, objects=objects, **kw)


def one(scene, cx, cz, heading=0.0, *, multipass=False, tol=1e-4, **fields):
    """Evaluate one 7 x 3.5 m tank; its result."""
    fleet = {"cx": [cx], "cz": [cz], "heading_deg": [heading], "length": [7.0],
             "width": [3.5], "clearance": [0.4], **{k: [v] for k, v in fields.items()}}  # fmt: skip
    return wt.evaluate(scene, fleet, device="cpu", multipass=multipass, tol=tol)


# -- precedence (SPEC §12: NO_GROUND, COLLISION, the table's BELLY_STRIKE, TOO_STEEP) -------


@pytest.mark.parametrize("multipass", [False, True])
def test_no_ground_beats_collision_and_the_object_is_still_reported(multipass):
    edge = wt.Obstacle([(0, 48), (3, 48), (3, 52), (0, 52)], 2.0)  # inside the bounds
    scene = flat([WALL, edge])
    r = one(scene, 1.0, 50.0, multipass=multipass)  # rear corners at x = -2.5: off the map
    assert r.status[0] == STATUS.NO_GROUND and r.object[0] == 1
    r = one(scene, 6.0, 50.0, multipass=multipass)  # on the map, overlapping the edge block
    assert r.status[0] == STATUS.COLLISION and r.object[0] == 1


@pytest.mark.parametrize("multipass", [False, True])
def test_collision_beats_too_steep_and_restores_the_previous_pose(multipass):
    x = np.arange(101.0)
    slope = np.broadcast_to(0.3 * x, (101, 101)).copy()  # 16.7 deg nose up at heading 0
    bare = wt.Scene.from_heightmap(slope, 1.0)
    steep = one(bare, 50.0, 50.0, max_pitch_deg=10.0, multipass=multipass)
    assert steep.status[0] == STATUS.TOO_STEEP
    scene = bare.with_objects([wt.Tree(52.0, 50.0, 0.4)])
    r = one(scene, 50.0, 50.0, max_pitch_deg=10.0, multipass=multipass)
    assert r.status[0] == STATUS.COLLISION and r.object[0] == 0
    assert np.isnan(r.heights).all()  # §8: an illegal position, no previous pose
    prev = np.array([[1.0, 2.0, 3.0, 4.0]], np.float32)
    fleet = {"cx": [50.0], "cz": [50.0], "heading_deg": [0.0], "length": [7.0],
             "width": [3.5], "clearance": [0.4]}  # fmt: skip
    again = wt.evaluate(scene, fleet, previous=prev, device="cpu", multipass=multipass)
    assert again.status[0] == STATUS.COLLISION
    np.testing.assert_array_equal(again.heights, prev)  # §8: the previous pose


@pytest.mark.parametrize("multipass", [False, True])
def test_collision_beats_a_table_belly_strike_and_branch_feature_are_still_reported(multipass):
    bare = wt.Scene.load("flat_ridge")
    rng = np.random.default_rng(4)
    f = bare.features[0]
    x0, z0, x1, z1 = f.footprint_aabb()
    n = 4000
    fleet = {"cx": rng.uniform(x0, x1, n), "cz": rng.uniform(z0, z1, n),
             "heading_deg": rng.uniform(0, 360, n), "length": np.full(n, 7.0),
             "width": np.full(n, 3.5), "clearance": np.full(n, 0.3)}  # fmt: skip
    base = wt.evaluate(bare, fleet, device="cpu", multipass=multipass)
    hit = np.flatnonzero((base.status == STATUS.BELLY_STRIKE) & (base.branch != wt.Branch.NORMAL))
    assert len(hit) >= 3
    pick = hit[:3]
    # a small post under each chosen tank's centre
    posts = [wt.Obstacle([(fleet["cx"][i] + dx, fleet["cz"][i] + dz) for dx, dz in
                          ((-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2))], 1.0)
             for i in pick]  # fmt: skip
    scene = bare.with_objects(posts)
    got = wt.evaluate(scene, {k: v[pick] for k, v in fleet.items()}, device="cpu",
                      multipass=multipass)  # fmt: skip
    assert (got.status == STATUS.COLLISION).all()
    np.testing.assert_array_equal(got.object, np.arange(3))
    np.testing.assert_array_equal(got.branch, base.branch[pick])  # the table still ran
    np.testing.assert_array_equal(got.feature, base.feature[pick])


# -- thresholds: override_diameter and tol -------------------------------------------------


@pytest.mark.parametrize("multipass", [False, True])
def test_override_diameter_pushes_over_trees_up_to_and_including_it(multipass):
    scene = flat([wt.Tree(50.0, 50.0, 0.3), wt.Tree(20.0, 20.0, 0.8)])
    for override, status, obj in ((0.0, STATUS.COLLISION, 0), (0.29, STATUS.COLLISION, 0),
                                  (0.3, STATUS.OK, -1), (1.0, STATUS.OK, -1)):  # fmt: skip
        r = one(scene, 50.0, 50.0, override_diameter=override, multipass=multipass)
        assert (r.status[0], r.object[0]) == (status, obj), override
    r = one(scene, 20.0, 20.0, override_diameter=0.5, multipass=multipass)
    assert r.status[0] == STATUS.COLLISION and r.object[0] == 1  # a thicker stem
    walled = flat([WALL])
    r = one(walled, 50.0, 50.0, override_diameter=100.0, multipass=multipass)
    assert r.status[0] == STATUS.COLLISION  # obstacles are never pushed over


def test_override_diameter_is_a_checked_vehicle_field():
    with pytest.raises(ValueError, match="override_diameter"):
        wt.Fleet(cx=0, cz=0, heading_deg=0, length=7, width=3.5, clearance=0.4,
                 override_diameter=-1.0)  # fmt: skip
    with pytest.raises(ValueError, match="override_diameter"):
        wt.Vehicle(7.0, 3.5, 0.4, override_diameter=float("nan"))
    assert wt.Vehicle(7.0, 3.5, 0.4).override_diameter == 0.0


def test_tol_band_through_evaluate():
    """A tree entering the rectangle (front side at x = 53.5) by 0.005 m does not collide
    with tol = 0.01; by 0.02 m it does (the band of docs/notes.md "Spec")."""
    r_stem = 0.1
    for depth, status in ((0.005, STATUS.OK), (0.02, STATUS.COLLISION)):
        scene = flat([wt.Tree(53.5 + r_stem - depth, 50.0, 2 * r_stem)])
        assert one(scene, 50.0, 50.0, tol=0.01).status[0] == status, depth


# -- paths agree ---------------------------------------------------------------------------


def scattered(scene: wt.Scene, buildings: int, trees: int, seed: int) -> ObjectsHost:
    """Seeded rotated rectangles and trees inside ``scene``'s bounds (margin 5 m)."""
    rng = np.random.default_rng(seed)
    (x0, z0), (x1, z1) = scene.bounds
    rings = []
    for _ in range(buildings):
        w, d = rng.uniform(2, 10, 2)
        p = shapely.box(-w / 2, -d / 2, w / 2, d / 2)
        p = translate(rotate(p, rng.uniform(0, 180)), rng.uniform(x0 + 10, x1 - 10),
                      rng.uniform(z0 + 10, z1 - 10))  # fmt: skip
        rings.append(np.asarray(p.exterior.coords)[:-1])
    start = np.concatenate([[0], np.cumsum([len(r) for r in rings])])
    xz = np.concatenate(rings) if rings else np.zeros((0, 2))
    tree_xz = np.column_stack(
        [rng.uniform(x0 + 5, x1 - 5, trees), rng.uniform(z0 + 5, z1 - 5, trees)]
    )
    return ObjectsHost.from_arrays(start, xz, rng.uniform(3, 20, buildings), tree_xz,
                                   rng.uniform(0.1, 0.8, trees))  # fmt: skip


def shapely_first_collision(fleet, host: ObjectsHost, tol: float) -> np.ndarray:
    """The oracle: the first object whose footprint's interior meets the rectangle shrunk
    by ``tol`` (shapely, float64), -1 for none."""
    out = np.full(len(fleet["cx"]), -1)
    shapes = []
    k_ob = k_tr = 0
    for kind in host.kind:
        if kind == 0:
            a, b = host.ring_start[k_ob], host.ring_start[k_ob + 1]
            shapes.append(shapely.Polygon(host.ring_xz[a:b]))
            k_ob += 1
        else:
            c = host.tree_xz[k_tr]
            shapes.append(shapely.Point(*c).buffer(host.stem_diameter[k_tr] / 2, 64))
            k_tr += 1
    for i in range(len(out)):
        hl, hw = fleet["length"][i] / 2 - tol, fleet["width"][i] / 2 - tol
        rect = rotate(shapely.box(-hl, -hw, hl, hw), fleet["heading_deg"][i])
        rect = translate(rect, fleet["cx"][i], fleet["cz"][i])
        for j, s in enumerate(shapes):
            if s.intersection(rect).area > 1e-6:
                out[i] = j
                break
    return out


def test_one_kernel_multipass_and_sweep_agree_on_object_and_status():
    bare = wt.Scene.load("ridge_and_crater")
    host = scattered(bare, 15, 80, seed=3)
    scene = bare.with_objects(host)
    rng = np.random.default_rng(8)
    (x0, z0), (x1, z1) = scene.bounds
    n = 1500
    fleet = {"cx": rng.uniform(x0 + 10, x1 - 10, n), "cz": rng.uniform(z0 + 10, z1 - 10, n),
             "heading_deg": rng.uniform(0, 360, n), "length": np.full(n, 7.0),
             "width": np.full(n, 3.5), "clearance": np.full(n, 0.45),
             "override_diameter": rng.choice([0.0, 0.5], n)}  # fmt: skip
    one_kernel = wt.evaluate(scene, fleet, device="cpu", multipass=False)
    passes = wt.evaluate(scene, fleet, device="cpu", multipass=True)
    for k in ("status", "object", "branch", "feature"):
        np.testing.assert_array_equal(getattr(passes, k), getattr(one_kernel, k), err_msg=k)
    collide = one_kernel.object >= 0
    assert 0.05 < collide.mean() < 0.95
    assert (one_kernel.status[collide] != STATUS.OK).all()
    assert set(one_kernel.status[collide]) <= {STATUS.COLLISION, STATUS.NO_GROUND}
    bare_result = wt.evaluate(bare, fleet, device="cpu")
    free = ~collide
    np.testing.assert_array_equal(one_kernel.status[free], bare_result.status[free])
    assert (bare_result.object == -1).all()
    # shapely, the oracle, on a sample (random poses: touching cases have measure zero)
    sample = {k: v[:300] for k, v in fleet.items()}
    for override in (0.0, 0.5):
        rows = np.flatnonzero(sample["override_diameter"] == override)
        kept = _Kept(host, host.stem_diameter <= override)
        sub = {k: v[rows] for k, v in sample.items()}
        expect = shapely_first_collision(sub, kept.host, 1e-4)
        np.testing.assert_array_equal(one_kernel.object[rows], kept.to_scene(expect))
    # sweep: speed 0, one step: the start pose and the proposal are the same pose
    routes = wt.Routes(cx=fleet["cx"], cz=fleet["cz"], heading_deg=fleet["heading_deg"],
                       speed=0.0, clearance=0.45, override_diameter=fleet["override_diameter"])  # fmt: skip
    swept = wt.sweep(scene, routes, steps=1, dt=1.0, device="cpu")
    np.testing.assert_array_equal(swept.last_status, one_kernel.status)
    blocked_by_collision = one_kernel.status == STATUS.COLLISION
    np.testing.assert_array_equal(swept.blocked_collision, blocked_by_collision.astype(np.int32))


class _Kept:
    """Objects with some trees left out, and the map of their indices back to the scene's."""

    def __init__(self, host: ObjectsHost, drop_tree: np.ndarray) -> None:
        tree_ids = np.flatnonzero(host.kind == 1)
        keep = np.ones(len(host), bool)
        keep[tree_ids[drop_tree]] = False
        self.index = np.flatnonzero(keep)
        self.host = ObjectsHost(host.kind[keep], host.ring_start, host.ring_xz, host.height,
                                host.y_base, host.tree_xz[~drop_tree],
                                host.stem_diameter[~drop_tree], host.tree_height[~drop_tree])  # fmt: skip

    def to_scene(self, found: np.ndarray) -> np.ndarray:
        return np.where(found >= 0, self.index[np.maximum(found, 0)], -1)


def test_an_untouched_host_maps_to_itself():
    host = scattered(flat(), 3, 4, seed=1)
    kept = _Kept(host, np.zeros(4, bool))
    np.testing.assert_array_equal(kept.to_scene(np.array([-1, 0, 6])), [-1, 0, 6])


def test_a_route_is_stopped_by_a_wall():
    wall = wt.Obstacle([(120, 0.5), (121, 0.5), (121, 99.5), (120, 99.5)], 3.0)
    scene = wt.Scene.from_heightmap(np.zeros((101, 201)), 1.0, objects=[wall])
    routes = wt.Routes(cx=[50.0], cz=[50.0], heading_deg=[0.0], speed=5.0)
    r = wt.sweep(scene, routes, steps=30, dt=1.0, device="cpu", record_every=1)
    # accepted while the front (cx + 3.5) stays at or behind x = 120 (+ tol): 55 .. 115
    assert r.final_cx[0] == pytest.approx(115.0, abs=1e-4)
    assert r.final_cx[0] + 3.5 <= 120.0
    assert r.blocked_steps[0] == 17 and r.blocked_collision[0] == 17
    assert r.blocked_belly_strike[0] == r.blocked_too_steep[0] == r.blocked_no_ground[0] == 0
    assert r.last_status[0] == STATUS.COLLISION
    assert r.summary()["blocked_collision_pct"] == pytest.approx(100 * 17 / 30, rel=1e-2)
    assert r.trajectory.blocked[0].sum() == 17
    table = r.to_pandas()
    assert int(table["blocked_collision"][0]) == 17


def test_a_map_cell_beside_a_building_is_collision():
    scene = flat([WALL])
    tank = wt.Vehicle(7.0, 3.5, 0.4)
    m = wt.mobility_map(scene, tank, 1.0, 8, region=(30.0, 30.0, 70.0, 70.0), device="cpu")
    r, q = m.grid.cell_of(39.5, 50.0)  # centre 0.5 m from the wall: every heading enters
    assert m.legal_count[r, q] == 0 and m.cause[r, q] == STATUS.COLLISION
    r, q = m.grid.cell_of(50.5, 50.5)  # inside the building
    assert m.cause[r, q] == STATUS.COLLISION
    r, q = m.grid.cell_of(33.5, 33.5)  # 6.5 m from the wall's corner: free
    assert m.legal_count[r, q] == 8 and m.cause[r, q] == STATUS.OK
    share = m.summary()
    assert "COLLISION" in set(share["name"])


# -- scenes: builders, with_objects, frame, files, digest ---------------------------------


def test_every_builder_takes_objects_and_with_objects_copies():
    objects = [WALL, wt.Tree(10.0, 10.0, 0.5)]
    v = np.array([[0, 0, 0], [100, 0, 0], [100, 0, 100], [0, 0, 100]], float)
    f = np.array([[0, 2, 1], [0, 3, 2]])
    scenes = [
        flat(objects),
        wt.Scene.from_arrays(v, f, objects=objects),
        wt.Scene.from_mesh(v, f, objects=objects),
        wt.Scene.load("flat_ridge", objects=objects[1:]),
        wt.Scene.from_trimesh(trimesh.creation.box((100.0, 1.0, 100.0)), objects=objects[1:]),
    ]
    for s in scenes[:3]:
        assert len(s.objects) == 2 and list(s.objects) == objects
        assert "1 obstacle, 1 tree" in repr(s) and s.objects_text == "1 obstacle, 1 tree"
    assert list(scenes[3].objects) == list(scenes[4].objects) == objects[1:]
    bare = flat()
    with_wall = bare.with_objects(ObjectsHost.from_objects([WALL]))
    assert len(bare.objects) == 0 and len(with_wall.objects) == 1
    assert device_scene(bare, "cpu").terrain.objects == 0  # no objects: a null pointer
    assert device_scene(with_wall, "cpu").terrain.objects != 0
    assert one(bare, 50, 50).status[0] == STATUS.OK
    assert one(with_wall, 50, 50).status[0] == STATUS.COLLISION


def test_objects_follow_the_scene_frame():
    """Objects are world coordinates: a scene 1e6 m out (local origin there) collides as
    the same scene at the origin."""
    far = 1.0e6
    near_scene = flat([WALL, wt.Tree(20.0, 20.0, 0.4)])
    moved = [wt.Obstacle([(x + far, z - far) for x, z in WALL.footprint], 5.0),
             wt.Tree(20.0 + far, 20.0 - far, 0.4)]  # fmt: skip
    far_scene = wt.Scene.from_heightmap(FLAT, 1.0, origin=(far, -far), objects=moved)
    assert far_scene.local_origin[0] != 0.0
    cx = np.array([50.0, 20.0, 36.0, 37.9, 80.0])
    cz = np.array([50.0, 20.0, 50.0, 50.0, 80.0])
    fleet = {"cx": cx, "cz": cz, "heading_deg": np.zeros(5), "length": 7.0, "width": 3.5,
             "clearance": 0.4}  # fmt: skip
    a = wt.evaluate(near_scene, fleet, device="cpu")
    b = wt.evaluate(far_scene, {**fleet, "cx": cx + far, "cz": cz - far}, device="cpu")
    np.testing.assert_array_equal(a.object, [0, 1, -1, 0, -1])
    np.testing.assert_array_equal(b.object, a.object)
    np.testing.assert_array_equal(b.status, a.status)


def test_scene_file_round_trip_with_objects(tmp_path):
    objects = [WALL, wt.Tree(10.0, 10.0, 0.5, height=8.0),
               wt.Obstacle([(70, 70), (80, 70), (75, 72), (80, 80), (70, 80)], 4.0, y_base=1.0)]  # fmt: skip
    scene = flat(objects)
    path = tmp_path / "s.toml"
    scene.save_toml(path)
    text = path.read_text()
    assert text.count("[[object]]") == 3 and 'kind = "tree"' in text
    back = wt.Scene.load(path)
    assert list(back.objects) == objects
    assert scene_sha256(back) == scene_sha256(scene)
    fleet = {"cx": [50.0, 10.0, 75.0], "cz": [50.0, 10.0, 76.0], "heading_deg": [0.0] * 3,
             "length": 7.0, "width": 3.5, "clearance": 0.4}  # fmt: skip
    np.testing.assert_array_equal(wt.evaluate(back, fleet, device="cpu").object, [0, 1, 2])


def test_scene_file_reads_an_objects_file_then_object_tables(tmp_path):
    pyogrio = pytest.importorskip("pyogrio")
    # a square building and a tree in a local metric CRS: world x = easting, z = -northing
    geoms = [shapely.box(40, -60, 60, -40), shapely.Point(10, -10)]
    pyogrio.raw.write(
        str(tmp_path / "city.geojson"), shapely.to_wkb(np.array(geoms, dtype=object)),
        [np.array([5.0, np.nan]), np.array([np.nan, 0.4])], ["height", "stem"],
        crs="EPSG:32633", driver="GeoJSON", geometry_type="Unknown",
    )  # fmt: skip
    path = tmp_path / "s.toml"
    path.write_text(
        'objects = { path = "city.geojson", stem_attribute = "stem" }\n'
        + TOML_HEAD
        + '\n[[object]]\nkind = "tree"\ncx = 80.0\ncz = 80.0\nstem_diameter = 0.3\n'
    )
    scene = wt.Scene.load(path)
    kinds = [o.kind for o in scene.objects]
    assert kinds == ["obstacle", "tree", "tree"]  # the file's objects first, then the tables
    assert scene.objects.tree_xz.tolist() == [[10.0, 10.0], [80.0, 80.0]]
    assert scene.provenance["objects"]["file"] == str((tmp_path / "city.geojson").resolve())
    fleet = {"cx": [50.0, 10.0, 80.0], "cz": [50.0, 10.0, 80.0], "heading_deg": [0.0] * 3,
             "length": 7.0, "width": 3.5, "clearance": 0.4}  # fmt: skip
    np.testing.assert_array_equal(wt.evaluate(scene, fleet, device="cpu").object, [0, 1, 2])
    path.write_text('objects = { path = "city.geojson", colour = 1 }\n' + TOML_HEAD)
    with pytest.raises(ValueError, match=r"objects: unknown key\(s\) \['colour'\]"):
        wt.Scene.load(path)


def test_digest_and_provenance_cover_the_objects():
    bare = flat()
    a = bare.with_objects([WALL])
    b = bare.with_objects([wt.Obstacle([(40, 40), (60, 40), (60, 60.5), (40, 60)], 5.0)])
    c = bare.with_objects([WALL, wt.Tree(10, 10, 0.3)])
    digests = {scene_sha256(s) for s in (bare, a, b, c)}
    assert len(digests) == 4
    assert scene_sha256(bare.with_objects([])) == scene_sha256(bare)  # none: as before #24
    assert scene_sha256(flat([WALL])) == scene_sha256(a)
    assert bare.provenance is None
    assert a.provenance["objects"]["obstacle"] == 1 and c.provenance["objects"]["tree"] == 1
    assert a.provenance["objects"]["sha256"] != b.provenance["objects"]["sha256"]
    fleet = {"cx": [50.0], "cz": [50.0], "heading_deg": [0.0], "length": 7.0, "width": 3.5,
             "clearance": 0.4}  # fmt: skip
    assert wt.evaluate(c, fleet, device="cpu").provenance["objects"] == {"obstacle": 1, "tree": 1}


# -- bad inputs -----------------------------------------------------------------------------


def test_an_object_outside_the_scene_is_refused_naming_it():
    with pytest.raises(ValueError, match=r"objects\[1\] \(tree\).*not inside the scene's bounds"):
        flat([WALL, wt.Tree(100.2, 50.0, 0.5)])
    with pytest.raises(ValueError, match=r"objects\[0\] \(obstacle\)"):
        flat().with_objects([wt.Obstacle([(-1, 0), (5, 0), (5, 5)], 2.0)])
    with pytest.raises(TypeError, match="objects must be a sequence"):
        flat(WALL)
    with pytest.raises(TypeError, match=r"objects\[0\] must be an Obstacle or a Tree"):
        flat(["tree"])


TOML_HEAD = '[terrain]\nkind = "flat"\nsize = [100.0, 100.0]\ncell = 1.0\n'


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ('kind = "tree"\ncx = 10.0\ncz = 10.0\nstem_diameter = -0.5', r"object\[1\].*stem_diameter"),
        ('kind = "tree"\ncx = 10.0\ncz = nan\nstem_diameter = 0.5', r"object\[1\].*centre must be finite"),
        ('kind = "obstacle"\nfootprint = [[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]\nheight = 2.0',
         r"object\[1\].*zero area"),
        ('kind = "obstacle"\nfootprint = [[0.0, 0.0], [5.0, 5.0], [5.0, 0.0], [0.0, 5.0]]\n'
         "height = 2.0", r"object\[1\].*self-intersecting"),
        ('kind = "obstacle"\nfootprint = [[0.0, 0.0], [5.0, 0.0], [5.0, 5.0]]\nheight = -2.0',
         r"object\[1\].*height must be"),
        ('kind = "house"\ncx = 1.0', r"object\[1\].*kind must be 'obstacle' or 'tree'"),
        ('kind = "tree"\ncx = 10.0\ncz = 10.0\nstem_diameter = 0.5\ncolour = "green"',
         r"object\[1\].*unknown tree field"),
        ('kind = "tree"\ncx = 150.0\ncz = 10.0\nstem_diameter = 0.5', r"objects\[1\] \(tree\)"),
    ],
)  # fmt: skip
def test_each_object_error_reaches_the_user_through_scene_load(tmp_path, table, match):
    good = '\n[[object]]\nkind = "tree"\ncx = 20.0\ncz = 20.0\nstem_diameter = 0.3\n'
    path = tmp_path / "bad.toml"
    path.write_text(TOML_HEAD + good + "\n[[object]]\n" + table + "\n")
    with pytest.raises((ValueError, TypeError), match=match):
        wt.Scene.load(path)


# -- pictures ------------------------------------------------------------------------------


def test_pictures_draw_obstacles_as_polygons_and_trees_as_sized_dots(tmp_path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PathCollection, PolyCollection
    from matplotlib.figure import Figure

    from warp_terrain import plot
    from warp_terrain.mobility_plot import map_png
    from warp_terrain.sweep_plot import sweep_png

    objects = ObjectsHost.from_objects([WALL, wt.Tree(10.0, 10.0, 0.5), wt.Tree(90.0, 90.0, 1.0),
                                        wt.Obstacle([(5, 80), (9, 80), (9, 84)], 2.0)])  # fmt: skip

    def drawn(bounds, figsize):
        fig = Figure(figsize=figsize)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        plot.draw_objects(ax, objects, bounds)
        polys = [c for c in ax.collections if isinstance(c, PolyCollection)]
        dots = [c for c in ax.collections if isinstance(c, PathCollection)]
        box = ax.get_position()  # the axes' smaller side [pt] holds the 20 or 100 m
        return (
            polys,
            dots,
            72 * min(fig.get_figwidth() * box.width, fig.get_figheight() * box.height),
        )

    polys, dots, width_pt = drawn(((0.0, 0.0), (100.0, 100.0)), (2.0, 2.0))  # zoomed out
    assert len(polys) == 1 and len(polys[0].get_paths()) == 2
    assert len(dots) == 1 and len(dots[0].get_offsets()) == 2
    np.testing.assert_allclose(dots[0].get_sizes(), plot.MIN_TREE_POINTS**2)  # small dots
    polys, dots, width_pt = drawn(((0.0, 0.0), (20.0, 20.0)), (8.0, 8.0))  # zoomed in
    assert polys == []  # no obstacle meets the view
    assert len(dots[0].get_offsets()) == 1  # the tree at (10, 10) only
    np.testing.assert_allclose(np.sqrt(dots[0].get_sizes()), 0.5 * width_pt / 20.0, rtol=1e-6)

    scene = flat(objects)
    plot.scene_png(scene, tmp_path / "scene.png", resolution=50)
    m = wt.mobility_map(scene, wt.Vehicle(7.0, 3.5, 0.4), 2.0, 4, device="cpu")
    map_png(m, scene, tmp_path / "map.png", resolution=50)
    res = wt.sweep(scene, wt.Routes.random(scene, 20, seed=1), steps=5, dt=0.5, device="cpu")
    sweep_png(scene, res, tmp_path / "sweep.png", resolution=50)
    for name in ("scene", "map", "sweep"):
        assert (tmp_path / f"{name}.png").stat().st_size > 1000


def test_cli_scene_show_and_sweep_among_trees(tmp_path):
    import pandas as pd
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    rng = np.random.default_rng(2)
    trees = "".join(
        f'\n[[object]]\nkind = "tree"\ncx = {x!r}\ncz = {z!r}\nstem_diameter = 0.3\n'
        for x, z in rng.uniform(5.0, 95.0, (300, 2)).tolist()
    )
    path = tmp_path / "wood.toml"
    path.write_text(TOML_HEAD + trees)
    shown = CliRunner().invoke(app, ["scene", "show", str(path)])
    assert shown.exit_code == 0, shown.output
    assert "300 trees" in shown.output
    blocked = {}
    for override in ("0", "0.5"):
        out = tmp_path / f"res{override}"
        args = ["sweep", "--scene", str(path), "--routes", "30", "--steps", "20",
                "--override-diameter", override, "--out", str(out), "--no-progress",
                "--device", "cpu", "--no-png"]  # fmt: skip
        res = CliRunner().invoke(app, args)
        assert res.exit_code == 0, res.output
        assert "collision (objects)" in res.output
        blocked[override] = int(pd.read_parquet(out / "sweep.parquet")["blocked_collision"].sum())
    assert blocked["0"] > 0 and blocked["0.5"] == 0  # 0.3 m stems pushed over


def test_sorted_and_tiled_cpu_paths_agree_among_objects():
    """A scene with objects is Morton-sorted on the CPU (``ordering.sort_pays``): the same
    outputs as input order, one thread or tiles on two."""
    from warp_terrain.ordering import SORT_MIN_COUNT

    bare = wt.Scene.load("ridge_and_crater")
    scene = bare.with_objects(scattered(bare, 15, 80, seed=5))
    rng = np.random.default_rng(9)
    n = max(SORT_MIN_COUNT, 40_000)
    fleet = {"cx": rng.uniform(-38, 38, n), "cz": rng.uniform(-38, 38, n),
             "heading_deg": rng.uniform(0, 360, n), "length": 7.0, "width": 3.5,
             "clearance": 0.45}  # fmt: skip
    plain = wt.evaluate(scene, fleet, device="cpu", workers=1, sort=False)
    assert (plain.status == STATUS.COLLISION).any()
    for workers in (1, 2):
        got = wt.evaluate(scene, fleet, device="cpu", workers=workers)
        for k in ("status", "object", "branch", "feature", "flags"):
            np.testing.assert_array_equal(getattr(got, k), getattr(plain, k), err_msg=k)
        np.testing.assert_array_equal(got.heights, plain.heights)
