"""The scene package's kinds (#22): the one table of feature kinds, the frame, and the grid
surface as the one source of its mesh and its lookup tables."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import warp_terrain as wt
from warp_terrain.enums import FeatureKind
from warp_terrain.scene import Frame, surface_grid
from warp_terrain.scene.frame import CoordinatePrecisionWarning
from warp_terrain.scene.io import parse_features
from warp_terrain.scene.kinds import FEATURE_KINDS, kind_of, pack

#: What every feature kind's entry answers (scene.kinds reads these and nothing else).
KIND_API = ("name", "record", "code", "levels", "height_fields", "solid_vertices", "to_local",
            "resolve", "check_heights", "solid", "outlines", "pack")  # fmt: skip


def test_every_feature_kind_has_the_whole_entry_and_its_own_code():
    codes = [int(k.code) for k in FEATURE_KINDS.values()]
    assert sorted(codes) == sorted(int(c) for c in FeatureKind) and len(set(codes)) == len(codes)
    for name, entry in FEATURE_KINDS.items():
        assert all(hasattr(entry, a) for a in KIND_API), name
        assert entry.name == name == entry.record.kind
        solid = entry.solid(_example(entry.record))
        assert (0 if solid is None else len(solid[0])) == entry.solid_vertices


def _example(record):
    """A valid record of each kind, world frame."""
    if record is wt.Ridge:
        return wt.Ridge(3.0, 4.0, 30.0, 6.0, 2.0, 1.5, 2.0, 3.0, y_base=0.5)
    if record is wt.Culvert:
        return wt.Culvert(3.0, 4.0, 30.0, 12.0, 6.0, 4.0, 5.0, 6.0, 4.0, 2.5, y_base=0.5)
    return wt.Crater(3.0, 4.0, radius=2.0, depth=0.5, rim_height=0.2, rim_width=1.0)


@pytest.mark.parametrize("name", sorted(FEATURE_KINDS))
def test_a_kind_round_trips_its_file_form_and_frame(name):
    f = _example(FEATURE_KINDS[name].record)
    assert parse_features([f.to_dict()]) == [f]
    local = kind_of(f).to_local(f, (100.0, 10.0, -50.0))
    assert (local.cx, local.cz) == (f.cx - 100.0, f.cz + 50.0)
    if name in ("ridge", "culvert"):
        assert local.y_base == f.y_base - 10.0
    (p,) = pack([local])
    assert p.kind == int(FEATURE_KINDS[name].code) and (p.cx, p.cz) == (local.cx, local.cz)


def test_the_file_reader_names_every_kind():
    with pytest.raises(ValueError) as e:
        parse_features([{"kind": "dune", "cx": 0.0, "cz": 0.0}])
    assert all(f'"{n}"' in str(e.value) for n in FEATURE_KINDS)


def test_the_frame_converts_in_float64_and_rounds_once():
    frame = Frame((500_000.25, 100.0, -4_000_000.5))
    x = np.array([500_001.0, 499_999.125])
    lx, lz = frame.to_local(x, np.array([-4_000_001.0, -3_999_999.0]))
    assert lx.dtype == np.float32 and lx.tolist() == [0.75, -1.125]
    assert lz.tolist() == [-0.5, 1.5]
    wx, _ = frame.to_world(lx, lz)
    assert wx.dtype == np.float64 and wx.tolist() == x.tolist()
    assert frame.bounds_to_local(((500_000.25, -4_000_000.5), (500_010.25, -3_999_990.5))) == (
        (0.0, 0.0),
        (10.0, 10.0),
    )
    far = np.array([[0.0, 0.0, 0.0], [1e5, 0.0, 1e5]])
    assert Frame.for_points("s", far + [5e5, 0.0, 5e5]).origin == (550_000.0, 0.0, 550_000.0)
    with pytest.warns(CoordinatePrecisionWarning, match="cut it into tiles"):  # 100 km across
        wt.Scene.from_arrays(far[[0, 1, 1]] + [[0, 0, 0], [0, 0, 0], [0, 0, -1e5]], [[0, 1, 2]])
    with pytest.raises(ValueError, match="beyond the"):
        Frame.for_points("s", far * 1e4)
    scene = wt.Scene.load("flat_ridge")
    assert scene.frame.origin == scene.local_origin and scene.surface == "grid"


def test_the_grid_surface_is_the_one_source_of_its_mesh_and_its_tables(monkeypatch):
    """The crater patches come from surface_grid.grid_patches for the mesh and the lookup
    tables alike: lifting them there lifts both encodings, which still agree ray by ray
    (re-deriving the patches anywhere else would leave one of them unlifted)."""
    h = np.zeros((21, 21))
    features = [wt.Crater(10.0, 10.0, radius=3.0, depth=1.0)]
    xz = np.array([[10.0, 10.0], [9.3, 11.1], [11.6, 8.8], [2.0, 2.0]])
    before = wt.ray_heights(wt.Scene.from_heightmap(h, 1.0, features=features), xz, device="cpu")
    made = surface_grid.grid_patches

    def lifted(*args):
        for p in made(*args):
            v = p.vertices.copy()
            v[..., 1] += 0.25
            yield dataclasses.replace(p, vertices=v)

    monkeypatch.setattr(surface_grid, "grid_patches", lifted)
    scene = wt.Scene.from_heightmap(h, 1.0, features=features)
    by_grid = wt.ray_heights(scene, xz, device="cpu")
    by_mesh = wt.ray_heights(scene.with_ray_backend("mesh"), xz, device="cpu")
    np.testing.assert_allclose(by_grid, by_mesh, atol=1e-6)
    np.testing.assert_allclose(by_grid[:3] - before[:3], 0.25, atol=1e-6)
    assert by_grid[3] == before[3] == 0.0  # outside the patch


def test_a_scene_is_frozen_once_made(tmp_path):
    """A made scene's attributes are read-only (issue #22: the frozen model); copies made by
    with_ray_backend, pickling and saving keep working."""
    import pickle

    scene = wt.Scene.from_heightmap(np.zeros((5, 5)), 1.0, features=[wt.Crater(2, 2, 1.0, 0.2)])
    for name, value in (("heightfield", None), ("name", "x"), ("ray_backend", "mesh")):
        with pytest.raises(AttributeError, match=f"frozen: '{name}' cannot be set"):
            setattr(scene, name, value)
    assert scene.with_ray_backend("mesh").ray_backend == "mesh" and scene.ray_backend == "auto"
    again = pickle.loads(pickle.dumps(scene))
    assert again.heightfield[1] == 1.0
    with pytest.raises(AttributeError, match="frozen"):
        again.crater_cells = 4
    scene.save_toml(tmp_path / "s.toml")
    assert wt.Scene.load(tmp_path / "s.toml").features == scene.features
