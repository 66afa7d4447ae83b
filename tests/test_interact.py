"""Vehicles among vehicles (SPEC §12, ``sweep(..., interact=True)``; issue #24 item 3).

Oracles: shapely (float64) for the pair test and for the final footprints of a random
interacting sweep; hand-worked positions for the head-on and convoy cases.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import warp as wp
from shapely import affinity
from shapely.geometry import box as shapely_box
from sweep_fixtures import assert_same
from warp_terrain.kernels.collisions import vehicles_overlap_kernel

import warp_terrain as wt
from warp_terrain.distributed import sweep_ray
from warp_terrain.sweep import RESULT_COLUMNS

LENGTH, WIDTH = 7.0, 3.5


@pytest.fixture(scope="module")
def flat() -> wt.Scene:
    """Level ground, 200 x 200 m (x, z in [0, 200])."""
    return wt.Scene.from_heightmap(np.zeros((101, 101), np.float32), 2.0, name="flat")


def footprint(cx: float, cz: float, heading_deg: float, length=LENGTH, width=WIDTH):
    """The footprint rectangle as a shapely polygon (float64)."""
    r = shapely_box(-length / 2, -width / 2, length / 2, width / 2)
    return affinity.translate(affinity.rotate(r, heading_deg, origin=(0, 0)), cx, cz)


def overlaps_by_more_than(a, b, depth: float) -> bool:
    """Oracle of the rule: either rectangle shrunk by ``depth`` meets the other's interior
    (positive intersection area, the shrunk one being a proper rectangle)."""
    shrink = dict(join_style="mitre")
    return (
        a.buffer(-depth, **shrink).intersection(b).area > 0
        or b.buffer(-depth, **shrink).intersection(a).area > 0
    )


def head_on(flat, route_id=None, **kw) -> wt.SweepResult:
    """Two tanks on one line, facing each other, 1 m a step, no noise or turn."""
    routes = wt.Routes(cx=[89.75, 110.25], cz=[100.0, 100.0], heading_deg=[0.0, 180.0],
                       speed=1.0, length=LENGTH, width=WIDTH, heading_noise_deg=0.0,
                       block_turn_deg=0.0, route_id=route_id)  # fmt: skip
    return wt.sweep(flat, routes, steps=12, dt=1.0, device="cpu", **kw)


def test_pair_test_against_shapely():
    rng = np.random.default_rng(4)
    n, tol = 5_000, 0.05
    cx = rng.uniform(-6, 6, (n, 2))
    cz = rng.uniform(-4, 4, (n, 2))
    hd = rng.uniform(0, 360, (n, 2))
    ln = rng.uniform(2, 8, (n, 2))
    wd = rng.uniform(1, 4, (n, 2))
    arrays = [
        wp.array(a.astype(np.float32), dtype=float, device="cpu") for a in (cx, cz, hd, ln, wd)
    ]
    out = wp.zeros(n, dtype=int, device="cpu")
    wp.launch(vehicles_overlap_kernel, dim=n, inputs=[*arrays, tol], outputs=[out], device="cpu")
    got = out.numpy().astype(bool)
    agree = decided = 0
    for i in range(n):
        a = footprint(cx[i, 0], cz[i, 0], hd[i, 0], ln[i, 0], wd[i, 0])
        b = footprint(cx[i, 1], cz[i, 1], hd[i, 1], ln[i, 1], wd[i, 1])
        inside, outside = (
            overlaps_by_more_than(a, b, tol + 1e-3),
            overlaps_by_more_than(a, b, tol - 1e-3),
        )
        if inside != outside:
            continue  # within float32 noise of the tol band (SPEC §11): either answer
        decided += 1
        agree += got[i] == inside
    assert decided > 0.99 * n and agree == decided, (agree, decided)
    assert 0.2 < got.mean() < 0.8  # both answers well represented
    # touching is not overlapping; a hair more than tol is
    pair = np.array([[0.0, LENGTH]], np.float32)
    for gap, want in ((0.0, 0), (-0.5 * tol, 0), (-3 * tol, 1)):
        xs = pair + np.array([[0.0, gap]], np.float32)
        ins = [wp.array(a, dtype=float, device="cpu") for a in
               (xs, np.zeros_like(xs), np.zeros_like(xs), np.full_like(xs, LENGTH),
                np.full_like(xs, WIDTH))]  # fmt: skip
        wp.launch(vehicles_overlap_kernel, dim=1, inputs=[*ins, tol], outputs=[out], device="cpu")
        assert out.numpy()[0] == want, gap


def test_head_on_stop_apart_and_the_lower_id_goes_first(flat):
    # gap between the fronts: 13.5 m, closing 2 m a step. After 6 steps 1.5 m: the 7th
    # proposals overlap each other (by 0.5 m) but neither start, so only route 0 (lower id)
    # moves; from then on every proposal overlaps the other's start.
    res = head_on(flat, interact=True, record_every=1)
    assert res.distance.tolist() == [7.0, 6.0]
    assert res.blocked_collision.tolist() == [5, 6]
    assert res.blocked_steps.tolist() == res.blocked_collision.tolist()
    assert res.final_cx.tolist() == pytest.approx([96.75, 104.25], abs=1e-4)
    assert (res.last_status == wt.Status.COLLISION).all()
    gap = (res.trajectory.cx[1] - res.trajectory.cx[0]) - LENGTH
    assert gap.min() == pytest.approx(0.5, abs=1e-4)
    # the other priority: the same routes with their ids swapped
    swapped = head_on(flat, route_id=[1, 0], interact=True)
    assert swapped.distance.tolist() == [6.0, 7.0]
    # without interact they drive through each other
    apart = head_on(flat)
    assert apart.distance.tolist() == [12.0, 12.0] and apart.blocked_collision.sum() == 0


def convoy(flat, route_id, interact: bool) -> wt.SweepResult:
    """Five tanks on one road heading +x, 9 m apart (2 m gaps); the leader (front, x = 136)
    is slower, so the followers close up behind it."""
    speed = np.array([2.0, 2.0, 2.0, 2.0, 0.5])
    routes = wt.Routes(cx=100.0 + 9.0 * np.arange(5), cz=100.0, heading_deg=0.0, speed=speed,
                       length=LENGTH, width=WIDTH, heading_noise_deg=0.0, block_turn_deg=0.0,
                       route_id=route_id)  # fmt: skip
    return wt.sweep(flat, routes, steps=40, dt=0.5, device="cpu", interact=interact,
                    record_every=1)  # fmt: skip


def test_convoy_followers_never_overlap_the_leader(flat):
    # ids from the front: the leader goes first and never waits; each follower queues
    res = convoy(flat, [4, 3, 2, 1, 0], True)
    gaps = np.diff(res.trajectory.cx, axis=0) - LENGTH  # (4, steps) between neighbours
    assert gaps.min() >= -1e-4, gaps.min()
    assert res.blocked_collision[-1] == 0 and res.distance[-1] == pytest.approx(10.0)
    assert (res.blocked_collision[:-1] > 0).all()
    assert gaps[:, -1].max() <= 1.0 + 1e-4  # closed up: within one follower step
    # ids from the back: SPEC §12 is conservative: the leader yields to the proposal of the
    # follower behind it (lower id) even though that proposal is itself blocked; still no
    # footprints overlap
    held = convoy(flat, None, True)
    assert (np.diff(held.trajectory.cx, axis=0) - LENGTH).min() >= -1e-4
    assert held.blocked_collision[-1] > 0
    # the control: without interact the followers drive into the leader
    free = convoy(flat, None, False)
    assert (np.diff(free.trajectory.cx, axis=0) - LENGTH).min() < -5


def random_apart_routes(scene_side: float, n: int, seed: int) -> wt.Routes:
    """``n`` routes with random starts and headings whose footprints do not overlap (drawn
    one by one, rejected against the placed ones with shapely)."""
    rng = np.random.default_rng(seed)
    placed, rows = [], []
    while len(rows) < n:
        x, z = rng.uniform(30, scene_side - 30, 2)
        h = rng.uniform(0, 360)
        f = footprint(x, z, h)
        if all(f.distance(g) > 0.2 for g in placed):
            placed.append(f)
            rows.append((x, z, h))
    x, z, h = np.array(rows).T
    return wt.Routes(cx=x, cz=z, heading_deg=h, speed=4.0, length=LENGTH, width=WIDTH,
                     heading_noise_deg=20.0, block_turn_deg=60.0)  # fmt: skip


@pytest.fixture(scope="module")
def crowd(flat) -> wt.Routes:
    return random_apart_routes(200.0, 200, seed=2)


def test_no_two_final_footprints_overlap(flat, crowd):
    res = wt.sweep(flat, crowd, steps=150, dt=0.5, device="cpu", interact=True, seed=3)
    assert res.blocked_collision.sum() > 200  # the routes met (many times)
    feet = [
        footprint(*v)
        for v in zip(res.final_cx, res.final_cz, res.final_pose_heading_deg, strict=True)
    ]
    from shapely.strtree import STRtree

    tree = STRtree(feet)
    bad = [(i, int(j)) for i, f in enumerate(feet) for j in tree.query(f)
           if j > i and overlaps_by_more_than(f, feet[j], res_tol := 1e-4 + 1e-3)]  # fmt: skip
    assert not bad, (bad[:5], res_tol)
    # the control: the same routes without interact end overlapping
    free = wt.sweep(flat, crowd, steps=150, dt=0.5, device="cpu", seed=3)
    feet = [
        footprint(*v)
        for v in zip(free.final_cx, free.final_cz, free.final_pose_heading_deg, strict=True)
    ]
    tree = STRtree(feet)
    assert any(j > i and overlaps_by_more_than(f, feet[j], 0.1) for i, f in enumerate(feet)
               for j in tree.query(f))  # fmt: skip


def test_thread_count_never_changes_an_interacting_sweep(flat, crowd, monkeypatch):
    module = sys.modules["warp_terrain.sweep.interact"]
    monkeypatch.setattr(module, "MIN_THREAD_ROUTES", 16)  # 200 routes: a range a thread
    kw = dict(steps=60, dt=0.5, device="cpu", interact=True, seed=5, record_every=3)
    one = wt.sweep(flat, crowd, workers=1, **kw)
    assert one.blocked_collision.sum() > 0
    for workers in (2, 3):
        assert_same(wt.sweep(flat, crowd, workers=workers, chunk_steps=7, **kw), one)
    # nor does the routes' order (ids travel with them; the engine stores them spatially)
    perm = np.random.default_rng(0).permutation(len(crowd))
    assert_same(one, wt.sweep(flat, crowd[perm], workers=2, **kw), rows=perm)


def test_routes_that_never_meet_equal_the_non_interacting_sweep():
    # rolling ground: steps blocked by the terrain (too steep), routes 100 m apart that
    # travel at most 37.5 m, so they never come near each other
    scene = wt.Scene.load("proving_ground")
    g = np.arange(-700.0, 701.0, 100.0)
    cx, cz = (a.ravel() for a in np.meshgrid(g, g))
    # per-route waypoints within 20 m of each start (their rows move into storage order too)
    near = np.stack([cx, cz], 1)[:, None, :] + np.random.default_rng(4).uniform(
        -20, 20, (len(cx), 3, 2)
    )
    routes = wt.Routes(cx=cx, cz=cz, heading_deg=np.arange(len(cx)) * 37.0, speed=5.0,
                       max_pitch_deg=4.0, max_roll_deg=4.0, heading_noise_deg=15.0,
                       block_turn_deg=90.0, waypoints=near, waypoint_count=np.arange(len(cx)) % 4,
                       waypoint_radius=2.0)  # fmt: skip
    kw = dict(steps=30, dt=0.25, device="cpu", seed=9, record_every=2)
    inter = wt.sweep(scene, routes, interact=True, **kw)
    plain = wt.sweep(scene, routes, **kw)
    assert inter.blocked_collision.sum() == 0 and plain.blocked_steps.sum() > 50
    assert 0 < inter.reached_goal.sum() < len(cx)  # some waypoint lists done, some not
    assert (plain.final_pose_heading_deg != plain.final_heading_deg).any()  # turned, blocked
    assert_same(inter, plain)


def test_sharded_engines_refuse_interact(flat):
    routes = wt.Routes(cx=[50.0, 150.0], cz=100.0, heading_deg=0.0)
    kw = dict(steps=3, dt=0.5, interact=True)
    with pytest.raises(
        ValueError, match="interact=True cannot run on the Ray engine: interacting routes"
    ):
        sweep_ray(flat, routes, **kw)
    with pytest.raises(ValueError, match="cannot run on the Ray engine"):
        wt.sweep(flat, routes, engine="ray", **kw)
    with pytest.raises(
        ValueError, match="interact=True cannot run on 2 devices: .*cannot be sharded"
    ):
        wt.sweep(flat, routes, device=["cpu", "cpu"], **kw)


def test_overlapping_starts_are_refused(flat):
    routes = wt.Routes(cx=[50.0, 150.0, 154.0], cz=100.0, heading_deg=0.0, route_id=[7, 8, 9])
    with pytest.raises(
        ValueError, match=r"routes 8 and 9 \(indices 1 and 2\) start with overlapping"
    ):
        wt.sweep(flat, routes, steps=3, dt=0.5, device="cpu", interact=True)
    # 7 m apart: touching, allowed
    ok = wt.Routes(cx=[143.0, 150.0], cz=100.0, heading_deg=0.0, speed=0.0)
    assert wt.sweep(flat, ok, steps=2, dt=0.5, device="cpu", interact=True).blocked_steps.sum() == 0


def test_blocked_collision_in_files_summary_and_picture(flat, tmp_path):
    res = head_on(flat, interact=True)
    assert "blocked_collision" in RESULT_COLUMNS
    res.to_parquet(tmp_path / "s.parquet")
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "s.parquet")
    assert table.column("blocked_collision").to_pylist() == [5, 6]
    assert res.summary()["blocked_collision_pct"] == pytest.approx(45.8)  # 11 of 24 steps
    assert res.blocked_pct_by_cause()["COLLISION"] == pytest.approx(100 * 11 / 24)


def test_random_routes_apart(flat):
    routes = wt.Routes.random(flat, 300, seed=1, apart=True)
    feet = [footprint(*v) for v in zip(routes.cx, routes.cz, routes.heading_deg, strict=True)]
    from shapely.strtree import STRtree

    tree = STRtree(feet)
    assert not any(j > i and feet[i].intersection(feet[j]).area > 0
                   for i, f in enumerate(feet) for j in tree.query(f))  # fmt: skip
    res = wt.sweep(flat, routes, steps=5, dt=0.5, device="cpu", interact=True)
    assert res.steps_taken.sum() == 1500
    # 160 x 160 m of starts, cells of 7.90 m (1.01 diagonals): 20 x 20 fit
    with pytest.raises(ValueError, match=r"apart=True: at most 400 routes fit apart"):
        wt.Routes.random(flat, 401, apart=True)


def test_collision_over_the_tables_statuses_not_over_no_ground():
    # SPEC §12 precedence: a slope too steep for every pose (10 % grade, max pitch 1°); the
    # rear tank's proposal also enters the front tank: COLLISION, not TOO_STEEP
    x = np.arange(101) * 2.0
    slope = wt.Scene.from_heightmap(np.tile(0.1 * x, (101, 1)).astype(np.float32), 2.0)
    routes = wt.Routes(cx=[100.0, 107.5], cz=100.0, heading_deg=[0.0, 0.0], speed=1.0,
                       max_pitch_deg=1.0, heading_noise_deg=0.0, block_turn_deg=0.0)  # fmt: skip
    res = wt.sweep(slope, routes, steps=3, dt=1.0, device="cpu", interact=True)
    assert res.blocked_collision.tolist() == [3, 0]
    assert res.blocked_too_steep.tolist() == [0, 3]
    # off the map stays NO_GROUND: the proposal's front leaves the scene (x = 200) and enters
    # a parked tank across the edge (its start touches, at x = 199.5)
    edge = wt.Routes(cx=[196.0, 201.25], cz=100.0, heading_deg=[0.0, 90.0], speed=[1.0, 0.0],
                     heading_noise_deg=0.0, block_turn_deg=0.0)  # fmt: skip
    res = wt.sweep(slope, edge, steps=2, dt=1.0, device="cpu", interact=True)
    assert res.blocked_no_ground[0] == 2 and res.blocked_collision[0] == 0


def test_storage_order_helpers_equal_their_numpy_definitions():
    """spatial_order is the stable argsort of the Morton keys (ties in input order);
    take_rows is ``a[rows]`` for structured and multi-dimensional arrays (kernels/rows.py)."""
    from warp_terrain.kernels.sweep import RouteState

    from warp_terrain.sweep.interact import spatial_order, spread_bits, take_rows

    rng = np.random.default_rng(3)
    x = np.round(rng.uniform(0, 50, 5000), 0)  # many ties
    z = np.round(rng.uniform(0, 50, 5000), 0)
    span = max(np.ptp(x), np.ptp(z))
    ix = ((x - x.min()) * (65535.0 / span)).astype(np.uint64)
    iz = ((z - z.min()) * (65535.0 / span)).astype(np.uint64)
    keys = spread_bits(ix) | (spread_bits(iz) << np.uint64(1))
    np.testing.assert_array_equal(spatial_order(x, z), np.argsort(keys, kind="stable"))
    assert spatial_order(np.zeros(0), np.zeros(0)).shape == (0,)
    rows = rng.permutation(300)
    on_cpu = wp.array(rows.astype(np.int32), dtype=int, device="cpu")
    state = wp.zeros(300, dtype=RouteState, device="cpu").numpy()
    state["cx"] = np.arange(300)
    state["done"] = np.arange(300) % 2
    taken = take_rows(wp.array(state, dtype=RouteState, device="cpu"), on_cpu).numpy()
    assert taken.tobytes() == state[rows].tobytes()
    traj = rng.random((300, 4, 3)).astype(np.float32)
    np.testing.assert_array_equal(
        take_rows(wp.array(traj, device="cpu"), on_cpu).numpy(), traj[rows]
    )
    into = wp.zeros((300, 4), dtype=wp.uint8, device="cpu")  # into a given array
    flags = rng.integers(0, 2, (300, 4)).astype(np.uint8)
    take_rows(wp.array(flags, dtype=wp.uint8, device="cpu"), on_cpu, into)
    np.testing.assert_array_equal(into.numpy(), flags[rows])
