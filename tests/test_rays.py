"""Vertical rays (SPEC §2) against a brute-force float64 oracle, on every bundled scene."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from spec_oracle import RayOracle

import warp_terrain as wt
from warp_terrain.bench import random_points

SMALL_SCENES = ["flat_ridge", "flat_crater", "ridge_and_crater"]


def check_against_oracle(scene: wt.Scene, xz: np.ndarray, heights: np.ndarray) -> None:
    expected = RayOracle(scene.vertices.astype(np.float64), scene.faces)(xz)
    np.testing.assert_array_equal(np.isnan(heights), np.isnan(expected))
    hit = ~np.isnan(expected)
    np.testing.assert_allclose(heights[hit], expected[hit], atol=2e-4)


@pytest.mark.parametrize("name", SMALL_SCENES)
def test_bundled_scene_rays_match_oracle(name, device):
    scene = wt.Scene.load(name)
    (x0, z0), (x1, z1) = scene.bounds
    rng = np.random.default_rng(0)
    # inside the terrain, on its border lines, and off it
    xz = np.concatenate(
        [
            random_points(scene, 20000).astype(np.float64),
            np.stack([rng.uniform(x0 - 20, x1 + 20, 2000), rng.uniform(z0 - 20, z1 + 20, 2000)], 1),
        ]
    )
    h = wt.ray_heights(scene, xz, device=device)
    assert h.dtype == np.float32 and h.shape == (len(xz),)
    check_against_oracle(scene, xz.astype(np.float32).astype(np.float64), h)


def test_proving_ground_rays_match_oracle(device):
    scene = wt.Scene.load("proving_ground")
    xz = random_points(scene, 20000, seed=3).astype(np.float64)
    check_against_oracle(scene, xz, wt.ray_heights(scene, xz, device=device))


def test_imported_mesh_file(tmp_path, device):
    """A mesh exported to a file and loaded back through trimesh casts the same heights."""
    import trimesh

    scene = wt.Scene.load("ridge_and_crater")
    path = tmp_path / "terrain.ply"
    scene.export(path)
    mesh = trimesh.load(path, process=False, force="mesh")
    back = wt.Scene.from_arrays(mesh.vertices, mesh.faces)
    xz = random_points(scene, 5000, seed=1).astype(np.float64)
    check_against_oracle(scene, xz, wt.ray_heights(back, xz, device=device))


def test_sorting_and_bvh_never_change_a_height(device):
    scene = wt.Scene.load("ridge_and_crater")
    xz = random_points(scene, 50000, seed=2)
    base = wt.ray_heights(scene, xz, device=device, sort=False)
    np.testing.assert_array_equal(wt.ray_heights(scene, xz, device=device, sort=True), base)
    bvhs = ["sah", "median"] + (["lbvh", "cubql"] if wp.get_device(device).is_cuda else [])
    for bvh in bvhs:
        h = wt.ray_heights(scene, xz, device=device, bvh=bvh)
        np.testing.assert_allclose(h, base, atol=1e-5, err_msg=bvh)


def test_device_array_path(device):
    scene = wt.Scene.load("flat_crater")
    xz = random_points(scene, 3000)
    arr = wp.array(xz, dtype=float, device=device)
    out = wp.empty(3000, dtype=float, device=device)
    got = wt.ray_heights_device(scene, arr, out=out)
    assert got is out and got.device == arr.device
    np.testing.assert_array_equal(got.numpy(), wt.ray_heights(scene, xz, device=device))


def test_dlpack_tensor_input(device):
    torch = pytest.importorskip("torch")
    scene = wt.Scene.load("flat_crater")
    xz = random_points(scene, 1000)
    t = torch.from_numpy(xz).to("cuda" if wp.get_device(device).is_cuda else "cpu")
    got = wt.ray_heights_device(scene, t)
    np.testing.assert_array_equal(got.numpy(), wt.ray_heights(scene, xz, device=device))


@pytest.mark.parametrize(
    "xz, match",
    [
        (np.zeros((5, 3)), "shape"),
        (np.array([[0.0, np.nan]]), "NaN"),
        (np.array([[np.inf, 0.0]]), "NaN or inf"),
        (np.array([["a", "b"]]), "numeric"),
    ],
)
def test_bad_points(xz, match):
    scene = wt.Scene.load("flat_crater")
    with pytest.raises((ValueError, TypeError), match=match):
        wt.ray_heights(scene, xz, device="cpu")


def test_bad_device_and_bvh():
    scene = wt.Scene.load("flat_crater")
    with pytest.raises(ValueError, match="device"):
        wt.ray_heights(scene, np.zeros((1, 2)), device="cuda:9")
    with pytest.raises(ValueError, match="bvh"):
        wt.ray_heights(scene, np.zeros((1, 2)), device="cpu", bvh="octree")


def test_empty_query():
    scene = wt.Scene.load("flat_crater")
    assert wt.ray_heights(scene, np.zeros((0, 2)), device="cpu").shape == (0,)
