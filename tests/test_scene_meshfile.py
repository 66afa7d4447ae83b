"""Scene.load of mesh files and arrays by suffix, and Scene.from_trimesh (#15)."""

import numpy as np
import pytest
import trimesh

from warp_terrain import Crater, Ridge, Scene

RIDGE = Ridge(cx=5.0, cz=5.0, yaw_deg=45.0, top_length=4.0, top_width=1.0, height=1.0,
              side_run=1.0, end_run=1.0)  # fmt: skip


@pytest.fixture(scope="module")
def base():
    return Scene.load("flat_crater")  # 60 m, a crater at the centre


@pytest.mark.parametrize("ext", ["obj", "ply", "stl", "glb", "off"])
def test_load_mesh_file_directly(base, ext, tmp_path):
    """Before: ``Scene.load("terrain.obj")`` read the file as TOML ("malformed TOML")."""
    p = tmp_path / f"terrain.{ext}"
    base.export(p)
    s = Scene.load(p)
    assert s.name == "terrain" and s.terrain == {"kind": "mesh", "path": str(p.resolve())}
    assert len(s.faces) == len(base.faces)
    np.testing.assert_allclose(np.array(s.bounds), np.array(base.bounds), atol=1e-5)
    assert s.features == []


def test_load_options_as_keywords(base, tmp_path):
    v = base.vertices.astype(np.float64)
    vz = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)  # Y-up -> Z-up
    p = tmp_path / "z.ply"
    trimesh.Trimesh(vz, base.faces, process=False).export(p)
    s = Scene.load(p, up="z", features=[RIDGE], name="zz")
    np.testing.assert_allclose(s.vertices[: len(v)], base.vertices, atol=1e-6)
    assert s.name == "zz" and s.features[0].y_base == pytest.approx(0.0, abs=1e-6)
    crater = Crater(cx=-20.0, cz=-20.0, radius=3.0, depth=1.0)
    r = Scene.load(p, up="z", resample=0.5, features=[crater], crater_cells=8)
    assert r.heightfield is not None and r.crater_cells == 8 and r.features == [crater]
    # the scene saves as the TOML it stands for and loads back the same
    r.save_toml(tmp_path / "r.toml")
    np.testing.assert_array_equal(Scene.load(tmp_path / "r.toml").vertices, r.vertices)


def test_from_trimesh(base, tmp_path):
    mesh = trimesh.Trimesh(base.vertices, base.faces, process=False)
    s = Scene.from_trimesh(mesh, features=[RIDGE])
    p = tmp_path / "m.ply"  # PLY keeps every vertex (OBJ export merges duplicates)
    base.export(p)
    t = Scene.load(p, features=[RIDGE])
    np.testing.assert_allclose(s.vertices, t.vertices, atol=1e-6)
    assert s.features == t.features and s.features[0].y_base is not None
    scene = trimesh.Scene([mesh])  # a trimesh.Scene: its geometry joined
    assert len(Scene.from_trimesh(scene).faces) == len(base.faces)
    with pytest.raises(TypeError, match="trimesh.Trimesh"):
        Scene.from_trimesh(base.vertices)
    with pytest.raises(ValueError, match="terrain.up"):
        Scene.from_trimesh(mesh, up="x")


def test_load_heightmap_array(tmp_path):
    np.save(tmp_path / "h.npy", np.zeros((11, 21)))
    s = Scene.load(tmp_path / "h.npy", cell=0.5, origin=(1.0, 2.0))
    assert s.bounds == ((1.0, 2.0), (11.0, 7.0))
    with pytest.raises(ValueError, match=r"missing key\(s\) \['cell'\]"):
        Scene.load(tmp_path / "h.npy")


def test_unknown_suffixes_and_bad_options(base, tmp_path):
    p = tmp_path / "terrain.xyz123"
    p.write_text("?")
    with pytest.raises(ValueError, match=r"unknown scene file type '\.xyz123'.*\.obj"):
        Scene.load(p)
    with pytest.raises(TypeError, match="keyword options"):
        Scene.load("flat_crater", up="z")
    m = tmp_path / "m.obj"
    base.export(m)
    with pytest.raises(TypeError, match="unknown option 'cell' for a mesh file"):
        Scene.load(m, cell=1.0)
    with pytest.raises(TypeError, match="given by the file"):
        Scene.load(m, path="other.obj")
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"\x00garbage")
    with pytest.raises(ValueError, match="cannot read|no triangles"):
        Scene.load(junk)
    with pytest.raises(FileNotFoundError, match="none.obj"):
        Scene.load(tmp_path / "none.obj")


def test_a_z_up_mesh_is_refused_unless_up_is_given(base, tmp_path):
    """A Z-up terrain read Y-up is a wall seen from above: it loaded silently (issue #23)."""
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    v = base.vertices.astype(np.float64)
    p = tmp_path / "z.ply"
    trimesh.Trimesh(np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1), base.faces,
                    process=False).export(p)  # fmt: skip
    with pytest.raises(ValueError, match=r"z.ply'?: the mesh looks Z-up: .* 60 m in x.*up='z'"):
        Scene.load(p)
    with pytest.raises(ValueError, match="looks Z-up"):
        Scene.from_trimesh(trimesh.load(p))
    np.testing.assert_allclose(Scene.load(p, up="z").vertices, base.vertices, atol=1e-6)
    wall = Scene.load(p, up="y")  # asked for: taken as it is
    assert wall.y_range[1] - wall.y_range[0] == pytest.approx(60.0)
    # a Y-up terrain steeper than wide is not one: only more than Z_UP_RATIO x its width
    from warp_terrain.scene.io import Z_UP_RATIO

    tall = v.copy()
    tall[:, 1] += np.where(tall[:, 0] > 0, 0.9 * Z_UP_RATIO * 60.0, 0.0)  # a cliff
    assert len(Scene.from_trimesh(trimesh.Trimesh(tall, base.faces, process=False)).faces) > 0
    runner = CliRunner()
    res = runner.invoke(app, ["scene", "show", str(p)])
    assert res.exit_code == 2 and "looks Z-up" in res.output and "--up z" in res.output
    res = runner.invoke(app, ["--up", "z", "scene", "show", str(p)])
    assert res.exit_code == 0 and "bounds z [m] │ [-30, 30]" in res.output, res.output
    res = runner.invoke(app, ["--up", "z", "scene", "show", "flat_crater"])
    assert res.exit_code == 2 and "--up is for mesh files" in res.output
