"""evaluate() against the worked examples and the independent float64 oracle (SPEC §1-§9)."""

from __future__ import annotations

import importlib
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import warp as wp
from spec_oracle import RayOracle, corner_points, evaluate_oracle

import warp_terrain as wt
from warp_terrain.bench import device_fleet
from warp_terrain.scene.kinds import feature_from_dict

EXAMPLES = Path(__file__).parent / "data" / "examples"
EXAMPLE_SCENES = ["flat_ridge", "flat_crater", "rolling_crater_rim", "tilted_ridge_crater"]
FLEET_KEYS = ("cx", "cz", "heading_deg", "length", "width", "clearance")


def load_example(name: str):
    mesh = np.load(EXAMPLES / f"{name}.npz")
    spec = json.loads((EXAMPLES / f"{name}.json").read_text())
    features = [feature_from_dict(f) for f in spec["features"]]
    scene = wt.Scene.from_arrays(mesh["vertices"], mesh["faces"], features, name=name)
    return scene, spec


@pytest.mark.parametrize("name", EXAMPLE_SCENES)
def test_worked_examples(name, device):
    """Every case of ../shared/examples: codes exact, pose to 1e-3 m / 1e-4 rad."""
    scene, spec = load_example(name)
    cases = spec["cases"]
    fleet = {k: [c["vehicle"][k] for c in cases] for k in FLEET_KEYS}
    r = wt.evaluate(scene, fleet, device=device, samples=spec["samples"], tol=spec["tol"])
    for i, case in enumerate(cases):
        e = case["expect"]
        got = (wt.Status(r.status[i]).name, wt.Branch(r.branch[i]).name, r.feature[i], r.flags[i])
        assert got == (e["status"], e["branch"], e["feature"], e["flags"]), f"case {i}"
        heights = np.array([np.nan if h is None else h for h in e["heights"]])
        np.testing.assert_allclose(r.heights[i], heights, atol=1e-3, err_msg=f"case {i}")
        for key, atol in (("y", 1e-3), ("pitch", 1e-4), ("roll", 1e-4)):
            exp = np.nan if e[key] is None else e[key]
            np.testing.assert_allclose(getattr(r, key)[i], exp, atol=atol, err_msg=f"case {i}")


def random_fleet(scene: wt.Scene, n: int, seed: int) -> dict[str, np.ndarray]:
    """Vehicles concentrated around the features (3/4) plus anywhere on the terrain (1/4)."""
    rng = np.random.default_rng(seed)
    (x0, z0), (x1, z1) = scene.bounds
    cx = rng.uniform(x0, x1, n)
    cz = rng.uniform(z0, z1, n)
    near = rng.random(n) < 0.75
    if scene.features:
        pick = rng.integers(0, len(scene.features), n)
        for k, f in enumerate(scene.features):
            sel = near & (pick == k)
            fx0, fz0, fx1, fz1 = f.footprint_aabb()
            pad = 3.0
            cx[sel] = rng.uniform(fx0 - pad, fx1 + pad, sel.sum())
            cz[sel] = rng.uniform(fz0 - pad, fz1 + pad, sel.sum())
    return {
        "cx": cx,
        "cz": cz,
        "heading_deg": rng.uniform(0, 360, n),
        "length": rng.uniform(4.0, 9.0, n),
        "width": rng.uniform(2.5, 3.6, n),
        "clearance": rng.uniform(0.15, 0.6, n),
    }


def oracle_features(scene: wt.Scene) -> list[dict]:
    return [{"kind": f.kind, **asdict(f)} for f in scene.features]


def compare_with_oracle(scene, fleet, device, *, n_min_branches=1, **options):
    """Status/branch agree on >= 99.9% of vehicles away from thresholds; heights to 1e-3 m."""
    oracle = evaluate_oracle(
        scene.vertices.astype(np.float64),
        scene.faces,
        oracle_features(scene),
        fleet,
        ray=RayOracle(scene.vertices.astype(np.float64), scene.faces),
        **options,
    )
    r = wt.evaluate(scene, fleet, device=device, **options)
    # SPEC §11: decisions closer than float32 noise may go either way; set those aside.
    clear = (oracle["margin_other"] >= 1e-3) & (oracle["margin_tol"] >= 5e-5)
    assert clear.mean() > 0.8, f"only {clear.mean():.1%} of vehicles are clear of thresholds"
    same = (r.status == oracle["status"]) & (r.branch == oracle["branch"])
    same &= (r.feature == oracle["feature"]) & (r.flags == oracle["flags"])
    agree = same[clear].mean()
    bad = np.flatnonzero(clear & ~same)[:5]
    assert agree >= 0.999, f"agreement {agree:.4%}; first disagreements at {bad}"
    both = clear & same
    np.testing.assert_allclose(r.heights[both], oracle["heights"][both], atol=1e-3)
    np.testing.assert_allclose(r.pitch[both], oracle["pitch"][both], atol=1e-4)
    np.testing.assert_allclose(r.roll[both], oracle["roll"][both], atol=1e-4)
    assert len(np.unique(r.branch[clear])) >= n_min_branches
    return r, oracle, clear


@pytest.mark.parametrize("name", EXAMPLE_SCENES)
def test_random_fleets_match_oracle(name, device):
    scene, spec = load_example(name)
    fleet = random_fleet(scene, 1500, seed=hash(name) % 1000)
    r, oracle, _ = compare_with_oracle(scene, fleet, device, n_min_branches=3)
    # the oracle counts the same rays as the kernel
    np.testing.assert_array_equal(r.rays, oracle["rays"])


@pytest.mark.parametrize("name", ["ridge_and_crater", "flat_ridge", "flat_crater"])
def test_bundled_scenes_match_oracle(name, device):
    scene = wt.Scene.load(name)
    compare_with_oracle(scene, random_fleet(scene, 1200, seed=7), device, n_min_branches=3)


def test_extensions_match_oracle(device):
    """SPEC §9: hull check and pitch/roll limits, on the same random vehicles."""
    scene, _ = load_example("tilted_ridge_crater")
    fleet = random_fleet(scene, 1200, seed=3)
    fleet["max_pitch_deg"] = np.full(1200, 8.0)
    fleet["max_roll_deg"] = np.full(1200, 10.0)
    r, oracle, clear = compare_with_oracle(scene, fleet, device, hull_check=True, hull_grid=3)
    assert (r.status[clear] == wt.Status.TOO_STEEP).any()
    assert (r.status[clear] == wt.Status.BELLY_STRIKE).any()


def test_previous_pose_matches_oracle(device):
    scene, _ = load_example("flat_ridge")
    fleet = random_fleet(scene, 800, seed=5)
    previous = np.random.default_rng(1).uniform(0, 1, (800, 4))
    r, oracle, clear = compare_with_oracle(scene, fleet, device, previous=previous)
    illegal = r.status != wt.Status.OK
    assert illegal.any()
    np.testing.assert_allclose(r.heights[illegal], previous[illegal].astype(np.float32))


def test_invariants(device):
    """Rectangle condition when flags == 0; settle-based branches never sink below ground."""
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 3000, seed=11)
    r = wt.evaluate(scene, fleet, device=device)
    ok = (r.status == wt.Status.OK) & (r.flags == 0)
    h = r.heights.astype(np.float64)
    np.testing.assert_allclose((h[ok, 0] + h[ok, 3]) - (h[ok, 1] + h[ok, 2]), 0.0, atol=1e-4)
    settled = ok & np.isin(
        r.branch, [wt.Branch.NORMAL, wt.Branch.CRATER_IN_0, wt.Branch.RIDGE_TOP_ALONG]
    )
    from warp_terrain.rays import ray_heights

    keys = ("cx", "cz", "heading_deg", "length", "width")
    corners = corner_points(*(np.asarray(fleet[k], np.float64) for k in keys))
    ground = ray_heights(scene, corners.reshape(-1, 2), device=device).reshape(-1, 4)
    assert (h[settled] >= ground[settled] - 1e-4 - 1e-5).all()
    np.testing.assert_allclose(r.y, h.mean(axis=1), atol=1e-5)


@pytest.mark.parametrize("slope", [(0.0, 0.0), (0.1, -0.05)])
def test_planes_give_exact_slope(device, slope):
    """A level plane gives zero pitch and roll; a tilted plane its exact slope (SPEC §8)."""
    gx, gz = slope
    xs = np.linspace(-50, 50, 21)
    X, Z = np.meshgrid(xs, xs)
    verts = np.stack([X.ravel(), gx * X.ravel() + gz * Z.ravel(), Z.ravel()], 1)
    idx = np.arange(21 * 21).reshape(21, 21)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([b, d, c], -1)]).reshape(-1, 3)
    scene = wt.Scene.from_arrays(verts, faces)
    rng = np.random.default_rng(0)
    n = 200
    heading = rng.uniform(0, 360, n)
    fleet = dict(
        cx=rng.uniform(-30, 30, n),
        cz=rng.uniform(-30, 30, n),
        heading_deg=heading,
        length=6.0,
        width=3.0,
        clearance=0.4,
    )
    r = wt.evaluate(scene, fleet, device=device)
    psi = np.radians(heading)
    fwd, right = np.stack([np.cos(psi), np.sin(psi)]), np.stack([-np.sin(psi), np.cos(psi)])
    grad = np.array([gx, gz])[:, None]
    exp_pitch = np.arctan((grad * fwd).sum(0))  # rise over run along the heading
    exp_roll = np.arctan(-(grad * right).sum(0))  # left side up positive
    assert (r.status == wt.Status.OK).all() and (r.branch == wt.Branch.NORMAL).all()
    np.testing.assert_allclose(r.pitch, exp_pitch, atol=2e-5)
    np.testing.assert_allclose(r.roll, exp_roll, atol=2e-5)


def test_split_and_order_never_change_results():
    """workers, chunk_size and Morton sorting change the schedule, never a result (bit for bit)."""
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 20000, seed=2)
    base = wt.evaluate(scene, fleet, device="cpu", workers=1, sort=False)
    for kw in (
        dict(workers=2),
        dict(workers=2, chunk_size=3001),
        dict(sort=True, workers=1),
    ):
        other = wt.evaluate(scene, fleet, device="cpu", **kw)
        for field in ("heights", "y", "pitch", "roll", "status", "branch", "flags", "feature"):
            np.testing.assert_array_equal(
                getattr(other, field), getattr(base, field), err_msg=str(kw)
            )


@pytest.mark.parametrize("sort", [True, False])
def test_multipass_never_changes_results(device, sort):
    """The multi-pass launch (CUDA default) gives the one-kernel path's results: bit for bit on
    the CPU; on CUDA the same decisions and floats to rounding (NVCC contracts the same
    expressions differently in different kernels: <= 8e-6 m on 1 M vehicles on the H100)."""
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 20000, seed=12)
    (x0, _), (x1, _) = scene.bounds
    fleet["cx"][:300] = x1 - 1.0  # hanging over the edge: NO_GROUND, some still governed
    fleet["cx"][300:400] = x0 - 50.0  # off the terrain
    f0 = scene.features[0]
    fleet["cx"][400:450], fleet["cz"][400:450] = f0.cx, f0.cz  # governed, corners off the edge
    fleet["length"][400:450] = 1e4
    shared = dict(fleet, width=np.array([3.2]), clearance=0.45)  # broadcast fields
    previous = np.random.default_rng(3).uniform(0, 2, (20000, 4)).astype(np.float32)
    for f, options, prev in (
        (fleet, {}, None),
        (shared, dict(hull_check=True, hull_grid=3), previous),
        (fleet, dict(samples=5), previous),
    ):
        one = wt.Evaluator(scene, device=device, sort=sort, multipass=False, **options)
        two = wt.Evaluator(scene, device=device, sort=sort, multipass=True, **options)
        a, b = one.evaluate(f, previous=prev), two.evaluate(f, previous=prev)
        assert (a.branch != wt.Branch.NORMAL).sum() > 100  # the special tables ran
        assert (a.status == wt.Status.NO_GROUND).sum() >= 400
        assert ((a.status == wt.Status.NO_GROUND) & (a.feature >= 0)).any()
        assert_same_results(b, a, exact=device == "cpu")
    via_api = wt.evaluate(scene, fleet, device=device, sort=sort, multipass=True)
    assert_same_results(via_api, wt.evaluate(scene, fleet, device=device), exact=device == "cpu")


def assert_same_results(b: wt.Result, a: wt.Result, exact: bool) -> None:
    """Equal decisions; floats bit for bit (``exact``) or within 1e-4 (m, rad), NaN alike."""
    for field in ("status", "branch", "flags", "feature", "rays"):
        np.testing.assert_array_equal(getattr(b, field), getattr(a, field), err_msg=field)
    for field in ("heights", "y", "pitch", "roll"):
        if exact:
            np.testing.assert_array_equal(getattr(b, field), getattr(a, field), err_msg=field)
        else:
            np.testing.assert_allclose(getattr(b, field), getattr(a, field), atol=1e-4, rtol=0)


def test_multipass_splits_large_sample_launches(device, monkeypatch):
    """A sample pass over the thread limit is launched in row slices; results do not change."""
    from warp_terrain.schedules import Scratch, SpecialList

    schedules = importlib.import_module("warp_terrain.schedules")
    scene = wt.Scene.load("ridge_and_crater")
    n = 3000
    fleet = random_fleet(scene, n, seed=13)
    arrays = device_fleet(fleet, device)  # no limits: inf
    ev = wt.Evaluator(scene, device=device, multipass=True)
    whole = ev.launch(arrays, wt.DeviceResult.allocate(n, device))
    monkeypatch.setattr(schedules, "MAX_LAUNCH_THREADS", 3 * 4 * 16 + 5)  # 3 rows a launch
    scratch = Scratch.allocate(n, device)
    scratch.special = SpecialList.allocate(n, device)
    # poison: a 1 km wall in every sample a slice fails to write
    scratch.special.sample_heights = wp.full((n, 4 * 16), 1000.0, dtype=float, device=device)
    sliced = ev.launch(arrays, wt.DeviceResult.allocate(n, device), scratch=scratch)
    assert (whole.branch.numpy() != wt.Branch.NORMAL).sum() > 30
    np.testing.assert_array_equal(sliced.heights.numpy(), whole.heights.numpy())
    np.testing.assert_array_equal(sliced.status.numpy(), whole.status.numpy())


@pytest.mark.parametrize("min_rows", [1, 1024])
def test_multipass_without_waiting_for_the_count(device, monkeypatch, min_rows):
    """The CUDA schedule (passes 3-4 over the sample rows there are, striding threads, a second
    round when the special count outgrew them) gives the counted schedule's results."""
    schedules = importlib.import_module("warp_terrain.schedules")
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 6000, seed=14)
    counted = wt.Evaluator(scene, device=device, schedule=schedules.MultiPass(wait_for_count=True))
    base = counted.evaluate(fleet)
    monkeypatch.setattr(schedules, "MIN_SAMPLE_ROWS", min_rows)  # 1: a second round
    monkeypatch.setattr(schedules, "STRIDING_THREADS", 37)  # threads stride many rows / rays
    ahead = wt.Evaluator(scene, device=device, schedule=schedules.MultiPass(wait_for_count=False))
    assert (base.branch != wt.Branch.NORMAL).sum() > 6000 // 16  # more than one round's rows
    for _ in range(2):  # the second call reuses the grown buffer
        assert_same_results(ahead.evaluate(fleet), base, exact=device == "cpu")


def test_cpu_and_cuda_agree(cuda_available):
    if not cuda_available:
        pytest.skip("no CUDA device")
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 20000, seed=4)
    a = wt.evaluate(scene, fleet, device="cpu")
    b = wt.evaluate(scene, fleet, device="cuda:0")
    same = (a.status == b.status) & (a.branch == b.branch)
    assert same.mean() > 0.999
    np.testing.assert_allclose(a.heights[same], b.heights[same], atol=1e-3)


def test_broadcast_fields_equal_full_columns(device):
    scene = wt.Scene.load("flat_ridge")
    fleet = random_fleet(scene, 500, seed=9)
    shared = dict(fleet, length=6.5, width=np.array([3.2]), clearance=0.45)
    full = dict(
        fleet, length=np.full(500, 6.5), width=np.full(500, 3.2), clearance=np.full(500, 0.45)
    )
    a, b = wt.evaluate(scene, shared, device=device), wt.evaluate(scene, full, device=device)
    np.testing.assert_array_equal(a.heights, b.heights)


def test_device_array_path_matches_host(device):
    """Evaluator.launch on device arrays (no host copies) gives the host path's answers."""
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 3000, seed=8)
    host = wt.evaluate(scene, fleet, device=device)
    ev = wt.Evaluator(scene, device=device)
    arrays = device_fleet(fleet, device)  # float32, no limits: inf
    out = ev.launch(arrays, wt.DeviceResult.allocate(3000, device))
    np.testing.assert_array_equal(out.heights.numpy(), host.heights)
    np.testing.assert_array_equal(out.status.numpy(), host.status)


def test_result_table(tmp_path):
    scene = wt.Scene.load("flat_crater")
    fleet = wt.Fleet(**random_fleet(scene, 50, seed=1))
    r = wt.evaluate(scene, fleet, device="cpu")
    df = r.to_pandas(fleet)
    assert len(df) == 50 and {"cx", "h0", "status", "branch", "pitch"} <= set(df.columns)
    path = r.to_parquet(tmp_path / "r.parquet", fleet)
    import pandas as pd

    back = pd.read_parquet(path)
    np.testing.assert_array_equal(back["h3"].to_numpy(), r.heights[:, 3])
    assert list(back["status"].astype(str)) == [wt.Status(s).name for s in r.status]


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(heading_deg=np.nan), "heading_deg"),
        (dict(cx=np.inf), "cx"),
        (dict(length=0.0), "length"),
        (dict(width=-1.0), "width"),
        (dict(clearance=-0.1), "clearance"),
        (dict(cz=np.zeros(3)), "mismatched"),
        (dict(heading_deg="north"), "heading_deg"),
        (dict(max_pitch_deg=-np.inf), "max_pitch_deg"),
        (dict(max_roll_deg=np.nan), "max_roll_deg"),
        (dict(length=np.inf), "length"),
    ],
)
def test_bad_fleets_name_the_field(change, match):
    scene = wt.Scene.load("flat_crater")
    fleet = dict(random_fleet(scene, 5, seed=0), **change)
    with pytest.raises((ValueError, TypeError), match=match):
        wt.evaluate(scene, fleet, device="cpu")


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("width", np.nan, "'width' must be finite"),
        ("clearance", -0.5, "'clearance' must be >= 0"),
        ("max_pitch_deg", 0.0, "'max_pitch_deg' must be > 0"),
    ],
)
def test_long_fleets_are_checked_on_threads_alike(field, value, match):
    """Fleets of PARALLEL_CHECK_MIN vehicles or more are checked on worker threads: the same
    arrays and the same errors (field, rule, first bad vehicle) as one thread."""
    from warp_terrain import fleet as fleet_module

    n = fleet_module.PARALLEL_CHECK_MIN
    scene = wt.Scene.load("flat_crater")
    columns = dict(random_fleet(scene, n, seed=2), max_pitch_deg=np.full(n, 30.0))
    threaded = wt.Fleet.from_any(columns, workers=3)
    serial = wt.Fleet.from_any(columns, workers=1)
    for name in fleet_module.FLEET_FIELDS + fleet_module.LIMIT_FIELDS:
        np.testing.assert_array_equal(getattr(threaded, name), getattr(serial, name))
    bad = dict(columns, **{field: np.array(columns.get(field, np.ones(n)), dtype=float)})
    bad[field][[70_000, 90_000]] = value
    for workers in (1, 3):
        with pytest.raises(ValueError, match=match + r".*2 bad value\(s\), first vehicle 70000"):
            wt.Fleet.from_any(bad, workers=workers)


def test_limits_may_be_off():
    """+inf pitch/roll limits mean "no limit" (SPEC §9); only those two fields allow inf."""
    scene = wt.Scene.load("flat_crater")
    fleet = dict(random_fleet(scene, 5, seed=0), max_pitch_deg=np.inf, max_roll_deg=[np.inf])
    assert (wt.evaluate(scene, fleet, device="cpu").status != wt.Status.TOO_STEEP).all()


def test_bad_options():
    scene = wt.Scene.load("flat_crater")
    fleet = random_fleet(scene, 5, seed=0)
    with pytest.raises(ValueError, match="samples"):
        wt.evaluate(scene, fleet, device="cpu", samples=0)
    with pytest.raises(ValueError, match="tol"):
        wt.evaluate(scene, fleet, device="cpu", tol=float("nan"))
    with pytest.raises(ValueError, match="previous"):
        wt.evaluate(scene, fleet, device="cpu", previous=np.zeros((4, 4)))
    with pytest.raises(ValueError, match="missing"):
        wt.evaluate(scene, {"cx": [0.0]}, device="cpu")
    with pytest.raises(ValueError, match="device"):
        wt.evaluate(scene, fleet, device="tpu:7")


def test_off_terrain_is_no_ground_not_an_error(device):
    scene = wt.Scene.load("flat_crater")
    (x0, z0), (x1, z1) = scene.bounds
    fleet = dict(
        cx=[x1 + 100.0, x1 - 1.0],
        cz=[0.0, 0.0],
        heading_deg=0.0,
        length=6.0,
        width=3.0,
        clearance=0.4,
    )
    r = wt.evaluate(scene, fleet, device=device)
    assert list(r.status) == [wt.Status.NO_GROUND, wt.Status.NO_GROUND]
    assert np.isnan(r.heights).all() and np.isnan(r.pitch).all()


def test_evaluate_device_matches_host(device):
    """evaluate_device on wp.arrays (shared length-1 fields, (V,4) previous) = evaluate()."""
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 2000, seed=12)
    previous = np.random.default_rng(0).uniform(0, 1, (2000, 4)).astype(np.float32)
    host = wt.evaluate(scene, dict(fleet, length=6.0), device=device, previous=previous)
    arrays = {k: wp.array(np.asarray(fleet[k], np.float32), device=device) for k in FLEET_KEYS}
    arrays["length"] = wp.array([6.0], dtype=float, device=device)
    out = wt.evaluate_device(scene, arrays, previous=wp.array(previous, device=device))
    np.testing.assert_array_equal(out.heights.numpy(), host.heights)
    np.testing.assert_array_equal(out.branch.numpy(), host.branch)
    with pytest.raises(ValueError, match="'cx' must be a 1-D array of length 2000 or 1"):
        bad = dict(arrays, cx=wp.array(np.zeros((2000, 2)), dtype=float, device=device))
        wt.evaluate_device(scene, bad)


def test_ten_thousand_features_lookup(device):
    """SPEC §7 with 10,000 overlapping craters: the grid lookup finds the first that holds the
    centre, as a brute-force scan of every feature does."""
    xs = np.linspace(-520, 520, 53)
    X, Z = np.meshgrid(xs, xs)
    verts = np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], 1)
    idx = np.arange(X.size).reshape(X.shape)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([b, d, c], -1)]).reshape(-1, 3)
    rng = np.random.default_rng(5)
    centres = rng.uniform(-480, 480, (10_000, 2))
    radii = rng.uniform(2.0, 12.0, 10_000)
    craters = [
        wt.Crater(cx=x, cz=z, radius=r, depth=0.5) for (x, z), r in zip(centres, radii, strict=True)
    ]
    scene = wt.Scene.from_arrays(verts, faces, craters)
    n = 20_000
    fleet = dict(cx=rng.uniform(-490, 490, n), cz=rng.uniform(-490, 490, n),
                 heading_deg=rng.uniform(0, 360, n), length=6.0, width=3.0, clearance=0.4)  # fmt: skip
    r = wt.evaluate(scene, fleet, device=device)
    expected = np.full(n, -1)
    near_edge = np.zeros(n, bool)
    for start in range(0, n, 2000):
        sl = slice(start, start + 2000)
        dist = np.hypot(
            fleet["cx"][sl, None] - centres[:, 0], fleet["cz"][sl, None] - centres[:, 1]
        )
        inside = dist < radii
        first = np.where(inside.any(1), inside.argmax(1), -1)
        expected[sl] = first
        near_edge[sl] = (np.abs(dist - radii) < 1e-3).any(1)
    assert (expected >= 0).mean() > 0.3  # many vehicles are governed, often by overlaps
    np.testing.assert_array_equal(r.feature[~near_edge], expected[~near_edge])


def test_progress_counts_every_vehicle():
    scene = wt.Scene.load("flat_crater")
    fleet = random_fleet(scene, 10_000, seed=3)
    seen = []
    wt.evaluate(scene, fleet, device="cpu", chunk_size=3000, workers=2, progress=seen.append)
    assert seen and max(seen) == 10_000
    with pytest.raises(TypeError, match="progress"):
        wt.evaluate(scene, fleet, device="cpu", progress="yes")


def test_chunks_on_every_device(device):
    """Batches split into several launches (the path that lets 100 M vehicles through a
    fixed-size device buffer) give the single launch's answers, on CPU and CUDA."""
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 12_000, seed=6)
    previous = np.random.default_rng(2).uniform(0, 1, (12_000, 4))
    one = wt.evaluate(scene, fleet, device=device, previous=previous)
    chunked = wt.evaluate(scene, fleet, device=device, previous=previous, chunk_size=2_500)
    for field in ("heights", "pitch", "status", "branch", "feature", "rays"):
        np.testing.assert_array_equal(getattr(chunked, field), getattr(one, field), err_msg=field)
