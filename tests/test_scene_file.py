"""TOML scene files: bundled scenes, round trips, mesh/heightmap bases, every bad-input case."""

import math
import time

import numpy as np
import pytest
import trimesh

from warp_terrain import Crater, Ridge, Scene
from warp_terrain.scene.io import bundled_scenes
from warp_terrain.scene.surface_mesh import DownRays

SMALL = ["flat_crater", "flat_ridge", "ridge_and_crater"]


def test_bundled_names():
    assert set(SMALL) | {"proving_ground"} <= set(bundled_scenes())


@pytest.mark.parametrize("name", SMALL)
def test_small_bundled_scenes(name):
    s = Scene.load(name)
    assert s.name == name
    assert len(s.faces) <= 100_000
    assert s.features
    rng = np.random.default_rng(0)
    (x0, z0), (x1, z1) = s.bounds
    x, z = rng.uniform(x0, x1, 100_000), rng.uniform(z0, z1, 100_000)
    assert not np.isnan(DownRays(s.vertices, s.faces).heights(x, z)).any()


def test_flat_ridge_is_the_papers_setting():
    s = Scene.load("flat_ridge")
    (r,) = s.features
    assert isinstance(r, Ridge) and r.yaw_deg == 0 and r.y_base == 0.0


@pytest.mark.slow
def test_proving_ground():
    t = time.perf_counter()
    s = Scene.load("proving_ground")
    build = time.perf_counter() - t
    assert build < 20.0, build  # ~1 s on a laptop core
    assert 1_500_000 <= len(s.faces) <= 3_000_000
    (x0, z0), (x1, z1) = s.bounds
    assert (x1 - x0) * (z1 - z0) >= 2e6  # a few km^2
    ridges = [f for f in s.features if isinstance(f, Ridge)]
    craters = [f for f in s.features if isinstance(f, Crater)]
    assert len(ridges) >= 20 and len({r.yaw_deg for r in ridges}) >= 4
    assert len(craters) >= 50
    assert any(c.rim_height > 0 for c in craters) and any(c.rim_height == 0 for c in craters)
    # no two features overlap (bounding circles)
    circ = [(f.cx, f.cz, math.hypot(*f.half_extents()) if isinstance(f, Ridge)
             else f.radius + f.rim_width) for f in s.features]  # fmt: skip
    for i, a in enumerate(circ):
        for b in circ[i + 1 :]:
            assert math.hypot(a[0] - b[0], a[1] - b[1]) > a[2] + b[2]
    rng = np.random.default_rng(0)
    x, z = rng.uniform(x0, x1, 200_000), rng.uniform(z0, z1, 200_000)
    assert not np.isnan(DownRays(s.vertices, s.faces).heights(x, z)).any()


def same(a: Scene, b: Scene) -> None:
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    assert a.features == b.features
    assert a.name == b.name


@pytest.mark.parametrize("name", SMALL)
def test_toml_round_trip(name, tmp_path):
    s = Scene.load(name)
    s.save_toml(tmp_path / "copy.toml")
    same(s, Scene.load(tmp_path / "copy.toml"))
    assert "[terrain]" in s.to_toml() and "[[feature]]" in s.to_toml()


def test_heightmap_round_trip_and_relative_paths(tmp_path):
    h = np.random.default_rng(0).normal(0, 0.1, (21, 31))
    feats = [Crater(cx=9, cz=4, radius=3, depth=1), Ridge(cx=2, cz=2, yaw_deg=10, top_length=2,
             top_width=1, height=1, side_run=1, end_run=1)]  # fmt: skip
    s = Scene.from_heightmap(h, 0.5, (-1.0, -2.0), feats, name="hm", crater_cells=20)
    (tmp_path / "a").mkdir()
    s.save_toml(tmp_path / "a" / "hm.toml")
    assert (tmp_path / "a" / "hm.npz").is_file()
    r = Scene.load(tmp_path / "a" / "hm.toml")
    same(s, r)
    assert r.crater_cells == 20
    # save elsewhere: the heightmap path is rewritten relative to the new file
    (tmp_path / "b" / "c").mkdir(parents=True)
    r.save_toml(tmp_path / "b" / "c" / "again.toml")
    assert "../../a/hm.npz" in (tmp_path / "b" / "c" / "again.toml").read_text()
    same(s, Scene.load(tmp_path / "b" / "c" / "again.toml"))
    # a .npy heightmap
    np.save(tmp_path / "h.npy", h)
    t = tmp_path / "npy.toml"
    t.write_text(
        '[terrain]\nkind = "heightmap"\npath = "h.npy"\ncell = 0.5\norigin = [-1.0, -2.0]\n'
    )
    np.testing.assert_array_equal(Scene.load(t).heightfield[0], h)


def test_from_arrays_scene_cannot_be_saved(tmp_path):
    s = Scene.load("flat_ridge")
    a = Scene.from_arrays(s.vertices, s.faces, s.features)
    with pytest.raises(ValueError, match="no recorded base"):
        a.save_toml(tmp_path / "x.toml")


@pytest.mark.parametrize("ext", ["obj", "ply", "stl", "glb"])
def test_export_and_reload(ext, tmp_path):
    s = Scene.load("ridge_and_crater")
    p = tmp_path / f"s.{ext}"
    s.export(p)
    m = trimesh.load(p, force="mesh", process=False)
    assert len(m.faces) == len(s.faces)
    np.testing.assert_allclose(m.bounds[:, [0, 2]], np.array(s.bounds), atol=1e-4)
    # and as the base of a mesh scene file (ridge appended again on top: still loads)
    t = tmp_path / "m.toml"
    t.write_text(f'[terrain]\nkind = "mesh"\npath = "s.{ext}"\n')
    assert len(Scene.load(t).faces) == len(s.faces)


def test_mesh_base_up_z_ridges_and_resample(tmp_path):
    base = Scene.load("flat_crater")
    v = base.vertices.astype(np.float64)
    vz = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)  # Y-up -> Z-up
    trimesh.Trimesh(vz, base.faces, process=False).export(tmp_path / "z.ply")
    ridge = '[[feature]]\nkind = "ridge"\ncx = 20.0\ncz = 20.0\nyaw_deg = 45.0\n' \
            'top_length = 4.0\ntop_width = 1.0\nheight = 1.0\nside_run = 1.0\nend_run = 1.0\n'  # fmt: skip
    t = tmp_path / "z.toml"
    t.write_text('[terrain]\nkind = "mesh"\npath = "z.ply"\nup = "z"\n\n' + ridge)
    s = Scene.load(t)
    np.testing.assert_allclose(s.vertices[: len(v)], base.vertices, atol=1e-6)
    assert s.features[0].y_base == pytest.approx(0.0, abs=1e-6)
    crater = '[[feature]]\nkind = "crater"\ncx = -20.0\ncz = -20.0\nradius = 3.0\ndepth = 1.0\n'
    t.write_text('[terrain]\nkind = "mesh"\npath = "z.ply"\nup = "z"\n\n' + crater)
    with pytest.raises(ValueError, match="heightfield"):
        Scene.load(t)
    t.write_text('[terrain]\nkind = "mesh"\npath = "z.ply"\nup = "z"\nresample = 0.5\n\n' + crater)
    s = Scene.load(t)
    assert s.heightfield is not None and len(s.features) == 1
    y = DownRays(s.vertices, s.faces).heights(np.array([-20.0, 0.0]), np.array([-20.0, 0.0]))
    np.testing.assert_allclose(y, [-1.0, -1.8], atol=1e-3)  # the new crater, the mesh's own


def test_unknown_names_and_paths():
    with pytest.raises(FileNotFoundError, match="proving_ground"):
        Scene.load("no_such_scene")
    with pytest.raises(FileNotFoundError, match="not found"):
        Scene.load("/nope/x.toml")
    with pytest.raises(TypeError):
        Scene.load(3)


FLAT = '[terrain]\nkind = "flat"\nsize = [20.0, 20.0]\ncell = 1.0\n'
CRATER = '\n[[feature]]\nkind = "crater"\ncx = 10.0\ncz = 10.0\nradius = 2.0\ndepth = 0.5\n'
NOISE = ('[terrain]\nkind = "noise"\nsize = [20.0, 20.0]\ncell = 1.0\namplitude = 1.0\n'
         'wavelength = 10.0\nseed = 1\n')  # fmt: skip

BAD = [
    ("malformed", "[terrain\nkind = 1", ValueError, "malformed TOML"),
    ("unknown top key", FLAT + "colour = 1\n", ValueError, "colour"),
    ("ridge table hint", "[[ridge]]\ncx = 1\n" + FLAT, ValueError, r"\[\[feature\]\]"),
    ("missing terrain", 'name = "x"\n', ValueError, "terrain"),
    ("terrain not table", 'terrain = 1\n', TypeError, "terrain"),
    ("no kind", "[terrain]\nsize = [1.0, 1.0]\n", ValueError, "terrain.kind"),
    ("bad kind", '[terrain]\nkind = "lava"\n', ValueError, "lava"),
    ("unknown terrain key", FLAT + "wavelength = 3.0\n", ValueError, "wavelength"),
    ("missing size", '[terrain]\nkind = "flat"\ncell = 1.0\n', ValueError, "size"),
    ("size type", FLAT.replace("[20.0, 20.0]", '"big"'), TypeError, "terrain.size"),
    ("size len", FLAT.replace("[20.0, 20.0]", "[20.0]"), TypeError, "terrain.size"),
    ("size zero", FLAT.replace("[20.0, 20.0]", "[0.0, 20.0]"), ValueError, r"terrain.size\[0\]"),
    ("size negative", FLAT.replace("[20.0, 20.0]", "[20.0, -5.0]"), ValueError, r"size\[1\]"),
    ("size not multiple", FLAT.replace("[20.0, 20.0]", "[20.5, 20.0]"), ValueError, "multiple"),
    ("cell zero", FLAT.replace("cell = 1.0", "cell = 0.0"), ValueError, "terrain.cell"),
    ("cell nan", FLAT.replace("cell = 1.0", "cell = nan"), ValueError, "terrain.cell"),
    ("cell inf", FLAT.replace("cell = 1.0", "cell = inf"), ValueError, "terrain.cell"),
    ("cell bool", FLAT.replace("cell = 1.0", "cell = true"), TypeError, "terrain.cell"),
    ("height str", FLAT + 'height = "0"\n', TypeError, "terrain.height"),
    ("origin nan", FLAT + "origin = [nan, 0.0]\n", ValueError, "origin"),
    ("too large", FLAT.replace("cell = 1.0", "cell = 0.001"), ValueError, "too large"),
    ("noise missing seed", NOISE.replace("seed = 1\n", ""), ValueError, "seed"),
    ("noise seed float", NOISE.replace("seed = 1", "seed = 1.5"), TypeError, "seed"),
    ("noise amplitude <0", NOISE.replace("amplitude = 1.0", "amplitude = -1.0"), ValueError, "amplitude"),
    ("noise wavelength 0", NOISE.replace("wavelength = 10.0", "wavelength = 0"), ValueError, "wavelength"),
    ("name type", "name = 3\n" + FLAT, TypeError, "name"),
    ("crater_cells 0", "crater_cells = 0\n" + FLAT, ValueError, "crater_cells"),
    ("feature not array", 'feature = 3\n' + FLAT, TypeError, "feature"),
    ("feature no kind", FLAT + "\n[[feature]]\ncx = 1.0\n", ValueError, r"feature\[0\].*kind"),
    ("feature bad kind", FLAT + '\n[[feature]]\nkind = "hill"\n', ValueError, "hill"),
    ("feature unknown key", FLAT + CRATER + "rimm = 1.0\n", ValueError, r"feature\[0\].*rimm"),
    ("feature missing key", FLAT + CRATER.replace("depth = 0.5\n", ""), ValueError, "depth"),
    ("feature str", FLAT + CRATER.replace("depth = 0.5", 'depth = "deep"'), TypeError, "depth"),
    ("feature nan", FLAT + CRATER.replace("depth = 0.5", "depth = nan"), ValueError, "depth"),
    ("feature negative", FLAT + CRATER.replace("radius = 2.0", "radius = -2.0"), ValueError, "radius"),
    ("second feature", FLAT + CRATER + CRATER.replace("depth = 0.5", "depth = 0.0"), ValueError, r"feature\[1\].*depth"),
    ("outside bounds", FLAT + CRATER.replace("cx = 10.0", "cx = 19.0"), ValueError, "not inside"),
    ("heightmap missing file", '[terrain]\nkind = "heightmap"\npath = "none.npy"\ncell = 1.0\n', FileNotFoundError, "none.npy"),
    ("mesh missing file", '[terrain]\nkind = "mesh"\npath = "none.obj"\n', FileNotFoundError, "none.obj"),
    ("mesh bad up", '[terrain]\nkind = "mesh"\npath = "none.obj"\nup = "x"\n', ValueError, "terrain.up"),
]  # fmt: skip


@pytest.mark.parametrize("text, exc, msg", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_scene_files(text, exc, msg, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(exc, match=msg):
        Scene.load(p)


def write_hm(tmp_path, arr, extra=""):
    p = tmp_path / "hm.toml"
    p.write_text(f'[terrain]\nkind = "heightmap"\npath = "{arr}"\ncell = 1.0\n{extra}')
    return p


@pytest.mark.parametrize(
    "data, exc, msg",
    [
        (np.zeros(7), ValueError, "2-D"),
        (np.zeros((1, 7)), ValueError, "2x2"),
        (np.array([["a", "b"], ["c", "d"]]), TypeError, "dtype"),
        (np.full((3, 3), np.nan), ValueError, "NaN"),
    ],
)
def test_bad_heightmap_arrays(data, exc, msg, tmp_path):
    np.save(tmp_path / "h.npy", data)
    with pytest.raises(exc, match=msg):
        Scene.load(write_hm(tmp_path, "h.npy"))


def test_bad_npz_and_mesh_files(tmp_path):
    np.savez(tmp_path / "two.npz", a=np.zeros((3, 3)), b=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="key"):
        Scene.load(write_hm(tmp_path, "two.npz"))
    with pytest.raises(ValueError, match="'c' not in"):
        Scene.load(write_hm(tmp_path, "two.npz", 'key = "c"\n'))
    assert Scene.load(write_hm(tmp_path, "two.npz", 'key = "b"\n')).heightfield[0].shape == (3, 3)
    (tmp_path / "junk.npy").write_bytes(b"not numpy")
    with pytest.raises(ValueError, match="cannot read"):
        Scene.load(write_hm(tmp_path, "junk.npy"))
    # meshes: empty, degenerate (vertical wall only), garbage
    (tmp_path / "empty.obj").write_text("# nothing\n")
    (tmp_path / "wall.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    (tmp_path / "junk.glb").write_bytes(b"\x00garbage")
    for name, msg in [("empty.obj", "no triangles"), ("wall.obj", "looks Z-up"),
                      ("junk.glb", "cannot read|no triangles")]:  # fmt: skip
        p = tmp_path / "m.toml"
        p.write_text(f'[terrain]\nkind = "mesh"\npath = "{name}"\n')
        with pytest.raises(ValueError, match=msg):
            Scene.load(p)
    p.write_text('[terrain]\nkind = "mesh"\npath = "wall.obj"\nup = "y"\n')
    with pytest.raises(ValueError, match="degenerate"):  # taken as it is: a wall
        Scene.load(p)
    # the wall is fine once it is turned Z-up -> Y-up (it lies flat then)
    p.write_text('[terrain]\nkind = "mesh"\npath = "wall.obj"\nup = "z"\n')
    assert len(Scene.load(p).faces) == 2


def test_export_bad_extension(tmp_path):
    s = Scene.load("flat_crater")
    with pytest.raises(ValueError, match="unsupported"):
        s.export(tmp_path / "x.xyzzy")
    with pytest.raises(ValueError, match="extension"):
        s.export(tmp_path / "noext")


def test_a_scene_without_a_mesh_saves_and_loads(tmp_path, monkeypatch):
    """A height grid above limits.MAX_VERTICES (no mesh) writes a scene file like any other
    (its "auto" origin found from its extent, not from mesh vertices it does not have)."""
    from warp_terrain.scene import limits

    monkeypatch.setattr(limits, "MAX_VERTICES", 100)
    x = np.linspace(0.0, 3.0, 20)
    grid = Scene.from_heightmap(np.add.outer(x, x), 1.0, origin=(5e5, 4e6), name="g")
    assert not grid.has_mesh
    grid.save_toml(tmp_path / "g.toml")
    back = Scene.load(tmp_path / "g.toml")
    assert not back.has_mesh and back.local_origin == grid.local_origin
    assert back.bounds == grid.bounds and back.y_range == grid.y_range
