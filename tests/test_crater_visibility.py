"""SPEC §6 revised — a crater is seen only by the vehicles it governs — against the float64
oracle on crowded random scenes: overlapping craters, craters with rims, craters under ridges
and ridges at any yaw, on rolling ground; every path (one kernel, multi-pass, CPU tiles,
sweep) and the hull check."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from spec_oracle import corner_points, crater_fill
from test_evaluate import compare_with_oracle, oracle_features, random_fleet

import warp_terrain as wt
from warp_terrain.scene.kinds import FeatureOverlapWarning


def crowded_scene(seed: int) -> wt.Scene:
    """Rolling ground with 8 craters (some overlapping, some with rims) and 3 ridges (one laid
    over a crater), on a 60 x 60 m heightfield."""
    rng = np.random.default_rng(seed)
    n = 121
    xs = np.linspace(0.0, 60.0, n)
    X, Z = np.meshgrid(xs, xs)
    heights = 0.6 * np.sin(X / 7.0 + seed) * np.cos(Z / 9.0) + 0.02 * X
    craters = []
    for k in range(8):
        if k % 3 == 2 and craters:  # overlap the previous crater
            prev = craters[-1]
            cx, cz = prev.cx + 0.8 * prev.radius, prev.cz + rng.uniform(-1, 1)
        else:
            cx, cz = rng.uniform(12, 48, 2)
        rim = rng.random() < 0.4
        craters.append(
            wt.Crater(
                float(cx), float(cz), float(rng.uniform(2.5, 5.0)), float(rng.uniform(0.5, 2.0)),
                rim_height=0.3 if rim else 0.0, rim_width=1.0 if rim else 0.0,
            )
        )  # fmt: skip
    ridges = [
        wt.Ridge(float(x), float(z), float(rng.uniform(0, 180)), 10.0, 2.0, 1.5, 3.0, 2.0)
        for x, z in rng.uniform(15, 45, (3, 2))
    ]
    # one ridge over a crater's disc (SPEC §6: the fill lifts the ridge there)
    ridges[0] = wt.Ridge(craters[0].cx + 2.0, craters[0].cz, 30.0, 10.0, 2.0, 1.5, 3.0, 2.0)
    features = [craters[0], ridges[0], *craters[1:], *ridges[1:]]
    with warnings.catch_warnings():  # the overlaps are the point here
        warnings.simplefilter("ignore", FeatureOverlapWarning)
        return wt.Scene.from_heightmap(heights, 0.5, features=features, name=f"crowded{seed}")


def test_a_ridge_over_a_crater_is_warned_about():
    """SPEC §6: scenes should not overlap a ridge with a crater's disc; builders may warn."""
    crater = wt.Crater(20.0, 20.0, 4.0, 1.0)
    near = wt.Ridge(26.0, 20.0, 0.0, 4.0, 2.0, 1.0, 1.0, 1.0)  # footprint x 23..29: 3 from 20
    far = wt.Ridge(29.5, 20.0, 0.0, 4.0, 2.0, 1.0, 1.0, 1.0)  # from 26.5: clear of the disc
    flat = np.zeros((81, 81))
    with pytest.warns(FeatureOverlapWarning, match=r"features\[1\] over features\[0\]"):
        wt.Scene.from_heightmap(flat, 0.5, features=[crater, near])
    with warnings.catch_warnings():
        warnings.simplefilter("error", FeatureOverlapWarning)
        wt.Scene.from_heightmap(flat, 0.5, features=[crater, far])


@pytest.mark.parametrize("seed", [1, 2])
def test_crowded_scenes_match_oracle(device, seed):
    scene = crowded_scene(seed)
    fleet = random_fleet(scene, 2500, seed=seed)
    r, oracle, clear = compare_with_oracle(scene, fleet, device, n_min_branches=6)
    # the rule matters here: many clear vehicles have a corner over a bowl filled back
    keys = ("cx", "cz", "heading_deg", "length", "width")
    corners = corner_points(*(np.asarray(fleet[k], np.float64) for k in keys))
    fill = crater_fill(oracle_features(scene), oracle["feature"][:, None], corners)
    assert (clear & (fill.max(axis=1) > 0.05)).sum() > 150


def test_crowded_scene_hull_check_matches_oracle(device):
    scene = crowded_scene(3)
    fleet = random_fleet(scene, 1500, seed=4)
    compare_with_oracle(scene, fleet, device, hull_check=True, hull_grid=4, n_min_branches=4)


def test_every_path_agrees_on_a_crowded_scene():
    """One kernel, multi-pass (the CUDA schedule's kernels on the CPU), CPU tiles: bit for bit."""
    scene = crowded_scene(5)
    fleet = random_fleet(scene, 40000, seed=6)
    base = wt.evaluate(scene, fleet, device="cpu", workers=1, sort=False)
    for kw in (dict(workers=2), dict(workers=1, multipass=True), dict(workers=2, multipass=True)):
        other = wt.evaluate(scene, fleet, device="cpu", **kw)
        for k in ("heights", "status", "branch", "feature", "rays"):
            np.testing.assert_array_equal(getattr(other, k), getattr(base, k), err_msg=str(kw))


def test_sweep_steps_see_the_ground_evaluate_sees():
    """A one-step sweep ends in the pose ``evaluate`` gives for the proposed position."""
    scene = crowded_scene(7)
    rng = np.random.default_rng(8)
    n = 400
    cx, cz, heading = rng.uniform(12, 48, n), rng.uniform(12, 48, n), rng.uniform(0, 360, n)
    routes = wt.Routes(cx=cx, cz=cz, heading_deg=heading, speed=1.0, length=6.5, width=3.3)
    res = wt.sweep(scene, routes, steps=1, dt=0.5, device="cpu", workers=1)
    psi = np.radians(heading.astype(np.float32))
    fleet = dict(
        cx=cx + 0.5 * np.cos(psi), cz=cz + 0.5 * np.sin(psi), heading_deg=heading,
        length=6.5, width=3.3, clearance=0.45,
    )  # fmt: skip
    r = wt.evaluate(scene, fleet, device="cpu")
    moved = res.blocked_steps == 0
    assert moved.sum() > 300
    np.testing.assert_allclose(res.final_y[moved], r.y[moved], atol=1e-4)
    np.testing.assert_allclose(res.final_pitch[moved], r.pitch[moved], atol=1e-5)
