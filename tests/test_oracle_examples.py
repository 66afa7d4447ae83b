"""The float64 SPEC oracle (tests/spec_oracle.py) against the worked examples and against
analytic planes; its vertical ray against brute force."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

try:  # tests/ is on sys.path under pytest's default (prepend) import mode
    from spec_oracle import RayOracle, evaluate_oracle, ray_heights_bruteforce, ray_heights_oracle
except ImportError:  # tests/ is a package
    from tests.spec_oracle import (
        RayOracle,
        evaluate_oracle,
        ray_heights_bruteforce,
        ray_heights_oracle,
    )

from warp_terrain.enums import Branch, Flags, Status  # noqa: E402 (after the oracle's path fix)

EXAMPLES = Path(__file__).parent / "data" / "examples"
SCENES = sorted(p.stem for p in EXAMPLES.glob("*.json"))


def grid_mesh(x0, x1, z0, z1, n, height):
    """Regular triangulated heightfield y = height(x, z) on an n x n grid of cells."""
    xs = np.linspace(x0, x1, n + 1)
    zs = np.linspace(z0, z1, n + 1)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    V = np.stack([X.ravel(), height(X, Z).ravel(), Z.ravel()], 1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()
    F = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return V, F


def fleet(n, rng, lo=-20.0, hi=20.0, **fixed):
    v = {
        "cx": rng.uniform(lo, hi, n),
        "cz": rng.uniform(lo, hi, n),
        "heading_deg": rng.uniform(0.0, 360.0, n),
        "length": rng.uniform(6.0, 10.0, n),
        "width": rng.uniform(3.0, 3.6, n),
        "clearance": rng.uniform(0.4, 0.5, n),
    }
    v.update(fixed)
    return v


# ---------------------------------------------------------------------------------------
# vertical ray
# ---------------------------------------------------------------------------------------
def test_ray_oracle_matches_bruteforce():
    rng = np.random.default_rng(7)
    # overlapping random triangles of mixed sizes, plus a degenerate (zero xz-area) one
    centres = rng.uniform(-10, 10, (300, 1, 3))
    sizes = rng.choice([0.3, 1.0, 6.0], (300, 1, 1))
    tris = centres + sizes * rng.normal(size=(300, 3, 3))
    tris = np.concatenate([tris, [[[0, 50, 0], [1, 50, 1], [2, 50, 2]]]])
    V = tris.reshape(-1, 3)
    F = np.arange(len(V)).reshape(-1, 3)
    q = np.concatenate(
        [
            rng.uniform(-25, 25, (3000, 2)),
            V[:60][:, [0, 2]],  # exactly on vertices
            0.5 * (V[0:60:3][:, [0, 2]] + V[1:60:3][:, [0, 2]]),  # on edges
            [[1.0, 1.0], [1e6, 0.0], [np.nan, 0.0]],
        ]
    )
    got = RayOracle(V, F)(q)
    want = ray_heights_bruteforce(V, F, q)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, equal_nan=True)
    assert np.isnan(got[-2:]).all()
    assert (~np.isnan(got)).sum() > 1000


def test_ray_oracle_heightfield_exact():
    V, F = grid_mesh(-5, 5, -5, 5, 20, lambda x, z: 0.3 * x - 0.2 * z + 1.0)
    q = np.random.default_rng(3).uniform(-6, 6, (2000, 2))
    h = ray_heights_oracle(V, F, q)
    inside = (np.abs(q) <= 5).all(1)
    np.testing.assert_allclose(h[inside], 0.3 * q[inside, 0] - 0.2 * q[inside, 1] + 1.0, atol=1e-12)
    assert np.isnan(h[~inside]).all()


# ---------------------------------------------------------------------------------------
# worked examples
# ---------------------------------------------------------------------------------------
def _none_nan(x):
    return np.nan if x is None else float(x)


@pytest.mark.parametrize("scene", SCENES)
def test_examples(scene):
    meta = json.loads((EXAMPLES / f"{scene}.json").read_text())
    mesh = np.load(EXAMPLES / meta["mesh"])
    cases = meta["cases"]
    veh = {k: np.array([c["vehicle"][k] for c in cases]) for k in cases[0]["vehicle"]}
    r = evaluate_oracle(
        mesh["vertices"],
        mesh["faces"],
        meta["features"],
        veh,
        samples=meta["samples"],
        tol=meta["tol"],
    )
    bad = []
    for i, case in enumerate(cases):
        e = case["expect"]
        got = (
            Status(r["status"][i]).name,
            Branch(r["branch"][i]).name,
            int(r["feature"][i]),
            int(r["flags"][i]),
        )
        if got != (e["status"], e["branch"], e["feature"], e["flags"]):
            bad.append((i, "codes", got, e))
            continue
        eh = np.array([_none_nan(x) for x in e["heights"]])
        close = np.allclose(r["heights"][i], eh, rtol=0, atol=1e-3, equal_nan=True)
        close &= np.allclose(r["y"][i], _none_nan(e["y"]), rtol=0, atol=1e-3, equal_nan=True)
        for k in ("pitch", "roll"):
            close &= np.allclose(r[k][i], _none_nan(e[k]), rtol=0, atol=1e-4, equal_nan=True)
        if not close:
            bad.append((i, "pose", r["heights"][i], e))
    assert not bad, bad
    # The README promises every example is far from every threshold. Our oracle also counts
    # the settle rule's tie-breaks, which are continuous (either choice moves the heights by
    # at most the margin itself): on ground filled back by SPEC §6 (within millimetres of a
    # plane) those margins are millimetres, still ten times SPEC §11's float32 noise.
    assert r["margin_tol"].min() >= 0.015
    assert r["margin_other"].min() >= 1e-3


# ---------------------------------------------------------------------------------------
# analytic planes
# ---------------------------------------------------------------------------------------
def test_level_plane():
    V, F = grid_mesh(-30, 30, -30, 30, 12, lambda x, z: np.full_like(x, 2.5))
    veh = fleet(200, np.random.default_rng(0))
    r = evaluate_oracle(V, F, [], veh)
    assert (r["status"] == Status.OK).all()
    assert (r["branch"] == Branch.NORMAL).all()
    assert (r["feature"] == -1).all()
    assert (r["rays"] == 4).all()
    np.testing.assert_allclose(r["heights"], 2.5, atol=1e-12)
    np.testing.assert_allclose(r["y"], 2.5, atol=1e-12)
    np.testing.assert_allclose(r["pitch"], 0.0, atol=1e-12)
    np.testing.assert_allclose(r["roll"], 0.0, atol=1e-12)


def test_tilted_plane_pitch_roll():
    gx, gz = 0.15, -0.08
    V, F = grid_mesh(-30, 30, -30, 30, 9, lambda x, z: gx * x + gz * z + 1.0)
    veh = fleet(300, np.random.default_rng(1))
    r = evaluate_oracle(V, F, [], veh)
    assert (r["status"] == Status.OK).all()
    psi = np.radians(veh["heading_deg"])
    slope_f = gx * np.cos(psi) + gz * np.sin(psi)  # gradient . f
    slope_s = -gx * np.sin(psi) + gz * np.cos(psi)  # gradient . s (s = driver's right)
    np.testing.assert_allclose(r["pitch"], np.arctan(slope_f), atol=1e-12)
    np.testing.assert_allclose(r["roll"], np.arctan(-slope_s), atol=1e-12)  # left up +
    np.testing.assert_allclose(r["y"], gx * veh["cx"] + gz * veh["cz"] + 1.0, atol=1e-12)
    h = r["heights"]
    np.testing.assert_allclose(h[:, 0] + h[:, 3], h[:, 1] + h[:, 2], atol=1e-12)
    # heading +X up a pure X slope: pitch is exactly the slope angle, roll zero
    one = evaluate_oracle(
        *grid_mesh(-30, 30, -30, 30, 4, lambda x, z: 0.2 * x),
        [],
        {"cx": 0.0, "cz": 0.0, "heading_deg": 0.0, "length": 8.0, "width": 3.4, "clearance": 0.45},
    )
    assert one["pitch"][0] == pytest.approx(math.atan(0.2), abs=1e-12)
    assert one["roll"][0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(one["heights"][0], [0.8, 0.8, -0.8, -0.8], atol=1e-12)


def test_too_steep_and_previous_pose():
    V, F = grid_mesh(-20, 20, -20, 20, 8, lambda x, z: 0.2 * x)  # 11.3° slope along X
    veh = {
        "cx": np.array([0.0, 0.0, 0.0, 19.0]),
        "cz": np.array([0.0, 0.0, 0.0, 0.0]),
        "heading_deg": np.array([0.0, 0.0, 90.0, 0.0]),
        "length": 8.0,
        "width": 3.4,
        "clearance": 0.45,
        "max_pitch_deg": np.array([10.0, 12.0, 10.0, 10.0]),
        "max_roll_deg": np.array([np.inf, np.inf, 11.0, np.inf]),
    }
    prev = np.arange(16, dtype=float).reshape(4, 4)
    r = evaluate_oracle(V, F, [], veh, previous=prev)
    assert list(r["status"]) == [Status.TOO_STEEP, Status.OK, Status.TOO_STEEP, Status.NO_GROUND]
    np.testing.assert_array_equal(r["heights"][[0, 2, 3]], prev[[0, 2, 3]])
    np.testing.assert_allclose(r["heights"][1], [0.8, 0.8, -0.8, -0.8], atol=1e-12)
    r2 = evaluate_oracle(V, F, [], veh)
    assert np.isnan(r2["heights"][[0, 2, 3]]).all() and np.isnan(r2["pitch"][[0, 2, 3]]).all()


def test_hull_check_bump():
    # level ground with one narrow 1 m spike under the middle of the hull
    def bump(x, z):
        return np.where((np.abs(x) < 1e-9) & (np.abs(z) < 1e-9), 1.0, 0.0)

    V, F = grid_mesh(-20, 20, -20, 20, 40, bump)
    veh = {"cx": 0.0, "cz": 0.0, "heading_deg": 30.0, "length": 8.0, "width": 3.4}
    veh["clearance"] = 0.45
    plain = evaluate_oracle(V, F, [], veh)
    assert plain["status"][0] == Status.OK
    hull = evaluate_oracle(V, F, [], veh, hull_check=True, hull_grid=5)  # centre is sampled
    assert hull["status"][0] == Status.BELLY_STRIKE
    assert np.isnan(hull["heights"][0]).all()
    assert hull["flags"][0] == Flags.NONE


def test_random_fleet_invariants():
    """Rectangle condition and no corner below its ground for OK vehicles, every table."""
    meta = json.loads((EXAMPLES / "tilted_ridge_crater.json").read_text())
    mesh = np.load(EXAMPLES / meta["mesh"])
    ray = RayOracle(mesh["vertices"], mesh["faces"])
    rng = np.random.default_rng(11)
    veh = fleet(1500, rng, lo=-22.0, hi=22.0)
    r = evaluate_oracle(mesh["vertices"], mesh["faces"], meta["features"], veh, ray=ray)
    ok = r["status"] == Status.OK
    h = r["heights"][ok]
    np.testing.assert_allclose(h[:, 0] + h[:, 3], h[:, 1] + h[:, 2], atol=1e-9)
    assert len(set(r["branch"].tolist())) >= 10
    normal = ok & (r["branch"] == Branch.NORMAL)
    psi = np.radians(veh["heading_deg"])
    f = np.stack([np.cos(psi), np.sin(psi)], 1)
    s = np.stack([-np.sin(psi), np.cos(psi)], 1)
    c = np.stack([veh["cx"], veh["cz"]], 1)
    hl, hw = veh["length"][:, None] / 2, veh["width"][:, None] / 2
    corners = np.stack([c + hl * f - hw * s, c + hl * f + hw * s, c - hl * f - hw * s,
                        c - hl * f + hw * s], 1)  # fmt: skip
    g = ray(corners.reshape(-1, 2)).reshape(-1, 4)
    assert (r["heights"][normal] >= g[normal] - 1e-9).all()
    assert (r["rays"][normal] == 4).all()
    assert (r["rays"] >= 4).all()
