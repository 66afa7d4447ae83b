"""Monte-Carlo route sweeps (SPEC §10): reproducibility, blocking, waypoints, picture, CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp
from sweep_fixtures import assert_same, mixed_routes

import warp_terrain as wt
from warp_terrain.sweep import RESULT_COLUMNS

STEPS = 60


@pytest.fixture(scope="module")
def scene() -> wt.Scene:
    return wt.Scene.load("ridge_and_crater")


@pytest.fixture(scope="module")
def routes(scene) -> wt.Routes:
    return mixed_routes(scene)


def run(scene, routes, device, **kw):
    kw.setdefault("steps", STEPS)
    kw.setdefault("dt", 0.25)
    kw.setdefault("seed", 7)
    kw.setdefault("record_every", 4)
    return wt.sweep(scene, routes, device=device, **kw)


def test_reproducible_across_runs_chunks_and_workers(scene, routes, device):
    base = run(scene, routes, device)
    assert base.route_steps == len(routes) * STEPS
    assert base.blocked_steps.sum() > 0  # the case matters: some routes do get blocked
    assert np.all(base.distance > 0)
    assert_same(base, run(scene, routes, device))
    assert_same(base, run(scene, routes, device, chunk_routes=7))
    assert_same(base, run(scene, routes, device, chunk_steps=1))
    assert_same(base, run(scene, routes, device, chunk_steps=13, chunk_routes=20))
    assert_same(base, run(scene, routes, device, workers=1))
    assert_same(base, run(scene, routes, device, workers=2, chunk_steps=9))
    other = run(scene, routes, device, seed=8)
    assert not np.array_equal(other.final_cx, base.final_cx)


def test_shard_queue_never_changes_results(scene, routes, monkeypatch):
    """CPU threads taking many small shards from the queue give the one-thread result."""
    import importlib

    sweep_module = importlib.import_module("warp_terrain.sweep.local")
    base = run(scene, routes, "cpu", workers=1)
    monkeypatch.setattr(sweep_module, "MIN_SHARD_ROUTE_STEPS", 1)
    assert sweep_module._shards_per_worker(len(routes) * STEPS, 3) == 4
    assert_same(base, run(scene, routes, "cpu", workers=3, chunk_steps=7))


def test_each_shard_moves_its_own_rows(scene, device):
    """Shards of 1 and 4 routes (per-route waypoints, trajectories recorded) read their own
    routes' parameters, starts and waypoints and write their own results and trajectory rows
    (the runner's row copies at offsets): every route's bits are those of it swept alone."""
    base = mixed_routes(scene)
    n = len(base)
    r = wt.Routes(
        cx=base.field("cx"),
        cz=base.field("cz"),
        heading_deg=base.field("heading_deg"),
        speed=np.linspace(2.0, 6.0, n),
        clearance=0.3,
        heading_noise_deg=4.0,
        waypoints=np.random.default_rng(2).uniform(-25.0, 25.0, (n, 3, 2)),
        waypoint_count=np.arange(n) % 4,
        waypoint_radius=1.5,
    )
    alone = {i: run(scene, r[i : i + 1], device) for i in (0, 1, 6, n - 1)}
    for chunk in (1, 4):
        res = run(scene, r, device, chunk_routes=chunk, workers=2)
        for i, one in alone.items():
            assert_same(res, one, rows=slice(i, i + 1))


def test_routes_without_levels_run_the_kernel_without_the_level_path(scene, routes, device):
    """SPEC §13 off costs nothing (#25): a sweep whose routes give neither ``y_ref`` nor
    ``hull_height`` (on a scene without levels) runs the sweep kernel's ``NoLevels`` variant
    (``local.sweep_levels``), any level makes it ``AnyLevels``, and a plain route's result in
    the first is the one it gets in the second beside a route with ``y_ref``, bit for bit."""
    from warp_terrain.kernels.evaluate import AnyLevels, NoLevels

    from warp_terrain.sweep.local import _HostRoutes, sweep_levels

    n = len(routes)

    def like_routes(**fields) -> wt.Routes:
        start = {k: routes.field(k) for k in ("cx", "cz", "heading_deg")}
        return wt.Routes(**start, speed=4.0, heading_noise_deg=3.0, **fields)

    def levels(r: wt.Routes, edit=None):
        params = _HostRoutes(r, 0, scene).params
        if edit:
            edit(params)
        return sweep_levels(params).cls  # the struct's Python class

    one = np.full(n, np.nan)
    one[-1] = 0.5
    plain, one_level = like_routes(), like_routes(y_ref=one)
    assert levels(plain) is NoLevels.cls
    assert levels(one_level) is AnyLevels.cls
    assert levels(like_routes(hull_height=np.where(np.isnan(one), np.nan, 3.0))) is AnyLevels.cls
    assert levels(plain, lambda p: p["levels"].fill(1)) is AnyLevels.cls  # a scene with levels
    alone = run(scene, plain[: n - 1], device)
    beside = run(scene, one_level, device)
    assert_same(beside, alone, rows=slice(0, n - 1))


def test_a_sweep_scans_for_any_object_an_evaluation_for_the_first():
    """SPEC §12's ``object`` (the first in scene order) is an evaluation's output; a sweep
    counts only the status, so its kernels' scan ends at any hit (``first_object`` 0; the
    scan itself: tests/test_objects.py against shapely; results bit for bit: notes)."""
    from warp_terrain.options import EvaluateOptions, SweepOptions, TableOptions

    assert SweepOptions(steps=1, dt=1.0).kernel_struct().first_object == 0
    assert EvaluateOptions().kernel_struct().first_object == 1
    assert TableOptions().kernel_struct().first_object == 1  # maps and Evaluator


def test_shards_per_worker_keeps_shards_large():
    from warp_terrain.sweep.local import (
        MIN_SHARD_ROUTE_STEPS,
        SHARDS_PER_WORKER,
        _shards_per_worker,
    )

    assert _shards_per_worker(10**9, 1) == 1
    assert _shards_per_worker(10**9, 16) == SHARDS_PER_WORKER
    assert _shards_per_worker(16 * 2 * MIN_SHARD_ROUTE_STEPS, 16) == 2
    assert _shards_per_worker(1000, 16) == 1


def test_route_alone_equals_route_in_batch(scene, routes, device):
    base = run(scene, routes, device)
    for sel in (slice(17, 18), [3, 40, 50], np.arange(len(routes)) % 5 == 0):
        assert_same(base, run(scene, routes[sel], device), rows=sel)


def wall_scene() -> wt.Scene:
    """Flat ground with a 2 m high, 2 m thick wall across z in [0, 2]."""
    z = -30.0 + 0.5 * np.arange(121)
    h = np.zeros((121, 121))
    h[(z >= 0) & (z <= 2), :] = 2.0
    return wt.Scene.from_heightmap(h, 0.5, (-30.0, -30.0), name="wall")


def test_belly_strike_blocks_and_keeps_the_previous_state(device):
    r = wt.Routes(
        cx=[0.0, 10.0], cz=-10.0, heading_deg=[90.0, 270.0], speed=[1.0, 0.5], clearance=0.3
    )
    res = wt.sweep(
        wall_scene(), r, steps=20, dt=1.0, device=device, record_every=1, hull_check=True
    )
    t = res.trajectory
    # route 0 drives into the wall: it stops short of it and stays put, blocked from then on
    assert res.last_status[0] == wt.Status.BELLY_STRIKE
    first = int(np.argmax(t.blocked[0]))
    assert first > 0 and t.blocked[0, first:].all() and not t.blocked[0, :first].any()
    assert res.blocked_steps[0] == 20 - first
    assert res.steps_taken[0] == 20
    assert res.distance[0] == pytest.approx(first)
    assert res.final_cz[0] == pytest.approx(-10.0 + first) and res.final_cz[0] < 0
    assert np.all(t.cz[0, first:] == res.final_cz[0])
    assert res.final_heading_deg[0] == pytest.approx(90.0)
    # the pose is the last legal one (nose up on the wall's foot), kept while blocked
    assert math.isfinite(res.final_y[0]) and res.final_pitch[0] > 0
    assert np.all(t.y[0, first - 1 :] == res.final_y[0])
    assert np.all(t.pitch[0, first - 1 :] == res.final_pitch[0])
    # route 1 drives away from it: never blocked
    assert res.blocked_steps[1] == 0 and res.last_status[1] == wt.Status.OK
    assert res.final_cz[1] == pytest.approx(-20.0) and res.distance[1] == pytest.approx(10.0)


def test_waypoints_are_followed_to_the_goal(device):
    flat = wt.Scene.from_heightmap(np.zeros((101, 101)), 2.0, (-100.0, -100.0), name="flat")
    wps = np.array(
        [
            [[0.0, -50.0], [0.0, 0.0], [40.0, 30.0]],
            [[-60.0, 60.0], [0.0, 0.0], [0.0, 0.0]],  # two waypoints used
            [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],  # none: plain noise steering
        ]
    )
    r = wt.Routes(
        cx=-50.0,
        cz=-50.0,
        heading_deg=0.0,
        speed=2.0,
        heading_noise_deg=[3.0, 0.0, 3.0],
        waypoints=wps,
        waypoint_count=[3, 2, 0],
        waypoint_radius=2.0,
    )
    res = wt.sweep(flat, r, steps=400, dt=0.5, device=device, record_every=10)
    assert res.reached_goal.tolist() == [True, True, False]
    assert np.all(res.blocked_steps[:2] == 0)  # route 2 drives off the edge at x = 100 m
    assert res.steps_taken[0] < 400 and res.steps_taken[1] < 400 and res.steps_taken[2] == 400
    for i, goal in ((0, (40.0, 30.0)), (1, (0.0, 0.0))):
        d = math.hypot(res.final_cx[i] - goal[0], res.final_cz[i] - goal[1])
        assert d <= 2.0 + 1e-4
    # route 1 flies straight: (-50,-50) -> (-60,60) -> (0,0), about 110.5 + 84.9 m less the radii
    assert 190.0 < res.distance[1] < 197.0
    assert res.distance[0] == pytest.approx(res.steps_taken[0] * 1.0)
    # after the goal the trajectory stays at the final position
    t = res.trajectory
    assert t.cx[0, -1] == res.final_cx[0] and t.cz[0, -1] == res.final_cz[0]


def test_sweep_png_is_drawn(tmp_path, scene, routes):
    from matplotlib.image import imread

    from warp_terrain.sweep_plot import sweep_png

    res = run(scene, routes, "cpu")
    for r in (res, run(scene, routes, "cpu", record_every=0)):
        path = tmp_path / f"sweep{r.trajectory is None}.png"
        sweep_png(scene, r, path, resolution=120, dpi=50)
        img = imread(path)
        assert img.ndim == 3 and img.shape[0] > 100 and img[..., :3].std() > 0.05


def test_results_table(tmp_path, scene, routes):
    import pandas as pd

    res = run(scene, routes, "cpu", record_every=0)
    res.to_parquet(tmp_path / "s.parquet")
    df = pd.read_parquet(tmp_path / "s.parquet")
    assert list(df.columns) == list(RESULT_COLUMNS) and len(df) == len(routes)
    assert set(df["last_status"]) <= {s.name for s in wt.Status}
    s = res.summary()
    assert s["routes"] == len(routes) and s["route_steps"] == len(routes) * STEPS
    assert 0 <= s["blocked_pct"] <= 100 and s["max_pitch_p50_deg"] <= s["max_pitch_p100_deg"]
    assert np.all(np.degrees(res.max_abs_pitch) <= 25.0 + 1e-3)  # max_pitch_deg is a limit


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(steps=-1), "steps"),
        (dict(steps=10, dt=0.0), "dt"),
        (dict(steps=10, dt=math.nan), "dt"),
        (dict(steps=10, record_every=11), "record_every"),
        (dict(steps=10, record_every=1, max_record_bytes=100), "record_every=1 .* bytes"),
        (dict(steps=10, workers=0), "workers"),
        (dict(steps=10, chunk_steps=0), "chunk_steps"),
        (dict(steps=10, chunk_routes=0), "chunk_routes"),
        (dict(steps=10, device="cuda:77"), "device"),
    ],
)
def test_bad_sweep_options(scene, kw, match):
    kw.setdefault("dt", 0.5)
    r = wt.Routes(cx=[0.0, 1.0], cz=0.0)
    with pytest.raises(ValueError, match=match):
        wt.sweep(scene, r, device=kw.pop("device", "cpu"), **kw)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(cx=[0.0, 1.0], cz=[0.0, 1.0, 2.0]), "mismatched"),
        (dict(cx=0.0, cz=0.0, speed=-1.0), "speed"),
        (dict(cx=0.0, cz=0.0, length=0.0), "length"),
        (dict(cx=0.0, cz=0.0, block_turn_deg=200.0), "block_turn_deg"),
        (dict(cx=0.0, cz=math.nan), "cz"),
        (dict(cx=0.0, cz=0.0, waypoints=np.zeros((1, 2, 2)), waypoint_count=3), "waypoint_count"),
        (dict(cx=0.0, cz=0.0, waypoints=np.zeros((1, 2, 3))), "waypoints"),
        (dict(cx=0.0, cz=0.0, route_id=-1), "route_id"),
    ],
)
def test_bad_routes(kw, match):
    with pytest.raises(ValueError, match=match):
        wt.Routes(**kw)


def test_bad_route_types(scene):
    with pytest.raises(TypeError, match="Routes"):
        wt.sweep(scene, {"cx": [0.0]}, steps=1, dt=1.0, device="cpu")
    with pytest.raises(TypeError, match="steps"):
        wt.sweep(scene, wt.Routes(cx=0.0, cz=0.0), steps=1.5, dt=1.0, device="cpu")
    with pytest.raises(ValueError, match="margin"):
        wt.Routes.random(scene, 3, margin=1000.0)


def test_cli_sweep(tmp_path, device):
    import pandas as pd
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    out = tmp_path / "res"
    args = ["sweep", "--scene", "flat_crater", "--routes", "20", "--steps", "30"]
    args += ["--out", str(out), "--no-progress", "--device", device, "--record-every", "5"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "route-steps/s" in res.output
    assert len(pd.read_parquet(out / "sweep.parquet")) == 20
    assert (out / "sweep.png").stat().st_size > 10_000
    for bad, word in (
        (["--routes", "-5"], "routes"),
        (["--steps", "0"], "steps"),
        (["--scene", "no_such_scene"], "no_such_scene"),
        (["--dt", "-1"], "dt"),
    ):
        r = CliRunner().invoke(app, ["sweep", "--out", str(out), "--no-progress", *bad])
        assert r.exit_code == 2, r.output
        assert word in r.output


def test_cuda_graph_path_matches_cpu_structure():
    """On CUDA the chunk launch is a captured graph; results must still be step-chunk free."""
    if not wp.is_cuda_available():
        pytest.skip("no CUDA device")
    scene = wt.Scene.load("flat_crater")
    r = wt.Routes.random(scene, 300, seed=3, margin=5.0, heading_noise_deg=5.0)
    a = wt.sweep(scene, r, steps=40, dt=0.3, device="cuda:0", chunk_steps=40)
    b = wt.sweep(scene, r, steps=40, dt=0.3, device="cuda:0", chunk_steps=3, chunk_routes=128)
    assert_same(a, b)


def test_routes_stepped_in_morton_order_give_the_same_bits(scene, device, monkeypatch):
    """Each chunk of steps may visit the routes in the Morton order of their centres
    (``sort``; by default on CUDA, ``ordering.routes_sort_pays``; finished routes last):
    thread t then steps route ``order[t]``, and every route's result is that of input order,
    bit for bit."""
    from warp_terrain.kernels.sweep import DONE_KEY

    from warp_terrain.ordering import routes_sort_pays
    from warp_terrain.sweep import local

    base_routes = mixed_routes(scene)
    n = len(base_routes)
    start = np.stack([base_routes.field("cx"), base_routes.field("cz")], -1)
    r = wt.Routes(  # a waypoint 4 m ahead-ish for every other route: those finish
        cx=start[:, 0], cz=start[:, 1], heading_deg=base_routes.field("heading_deg"),
        speed=3.0, heading_noise_deg=4.0, waypoints=(start + 4.0)[:, None, :],
        waypoint_count=np.arange(n) % 2, waypoint_radius=3.0,
    )  # fmt: skip
    seen = []
    sort_routes = local._Runner.sort_routes

    def spy(self, state):
        sort_routes(self, state)
        m = state.shape[0]
        seen.append((self.keys.numpy()[:m].copy(), self.order.numpy()[:m].copy(),
                     state.numpy()["done"].copy()))  # fmt: skip

    assert routes_sort_pays(wp.get_device(device)) == wp.get_device(device).is_cuda
    monkeypatch.setattr(local._Runner, "sort_routes", spy)
    base = run(scene, r, device, chunk_steps=10, sort=False)
    assert not seen  # sort=False: input order, never sorted
    assert_same(run(scene, r, device, chunk_steps=10, sort=True), base)
    one_shard = dict(chunk_steps=10, chunk_routes=len(r), workers=1)
    assert_same(run(scene, r, device, sort=True, **one_shard), base)
    seen = seen[-STEPS // 10 :]  # the one shard's chunks
    assert all(len(order) == len(r) for _, order, _ in seen)
    for keys, order, done in seen:
        assert sorted(order) == list(range(len(r)))  # a permutation of the routes
        assert np.all(np.diff(keys) >= 0) and not np.array_equal(order, np.arange(len(r)))
        assert np.array_equal(keys == DONE_KEY, done[order] != 0)  # finished routes last
    assert seen[-1][2].any()  # some route finished: the last case is exercised
