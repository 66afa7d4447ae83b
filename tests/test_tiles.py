"""Spatial tiles for CPU worker threads (warp_terrain/tiles.py) and the evaluate path using them."""

from __future__ import annotations

import importlib
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import warp as wp

import warp_terrain as wt
from warp_terrain.ordering import morton_scale
from warp_terrain.outputs import OUTPUT_FIELDS
from warp_terrain.tiles import guided_weights, spatial_tiles

evaluator_module = importlib.import_module("warp_terrain.evaluator")

BOUNDS = ((0.0, 0.0), (100.0, 100.0))


def morton_keys(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Independent numpy Morton codes (15 bits per axis, x in the even bits)."""
    x0, z0, inv_cell = morton_scale(BOUNDS)
    ix = np.clip((x - x0) * inv_cell, 0, 32767).astype(np.int64)
    iz = np.clip((z - z0) * inv_cell, 0, 32767).astype(np.int64)
    key = np.zeros_like(ix)
    for b in range(15):
        key |= ((ix >> b) & 1) << (2 * b) | ((iz >> b) & 1) << (2 * b + 1)
    return key


def cut(x: np.ndarray, z: np.ndarray, tiles: int, runs: int, weights=None):
    xs = wp.array(x.astype(np.float32), dtype=float, device="cpu")
    zs = wp.array(z.astype(np.float32), dtype=float, device="cpu")
    weights = np.ones(tiles) if weights is None else weights
    with ThreadPoolExecutor(runs) as pool:
        return spatial_tiles(xs, zs, BOUNDS, weights=weights, runs=runs, parallel_map=pool.map)


@pytest.mark.parametrize("n, tiles, runs", [(50_000, 12, 3), (9_999, 7, 2), (100, 4, 4)])
def test_tiles_partition_the_batch_into_equal_morton_ranges(n, tiles, runs):
    rng = np.random.default_rng(n)
    x, z = rng.uniform(0, 100, n), rng.uniform(0, 100, n)
    keys = morton_keys(x.astype(np.float32), z.astype(np.float32))
    result = cut(x, z, tiles, runs)
    orders = [t.order("cpu").numpy() for t in result]
    assert len(result) == tiles
    # every vehicle exactly once
    np.testing.assert_array_equal(np.sort(np.concatenate(orders)), np.arange(n))
    # each tile in Morton order, and the tiles are consecutive key ranges
    for o in orders:
        assert (np.diff(keys[o]) >= 0).all()
    nonempty = [o for o in orders if len(o)]
    for a, b in zip(nonempty[:-1], nonempty[1:], strict=True):
        assert keys[a].max() <= keys[b].min()
    # about equal sizes (regular sampling: within n / (samples per run) of n / tiles)
    sizes = np.array([len(o) for o in orders])
    assert abs(sizes - n / tiles).max() <= max(0.15 * n / tiles, 2 * n / (1024 * runs) + runs)


def test_guided_tiles_halve_round_by_round():
    """``guided_weights``: rounds of one tile a worker, each round half the last one's size."""
    n, workers = 200_000, 4
    weights = guided_weights(workers, rounds=3)
    np.testing.assert_array_equal(weights, np.repeat([1.0, 0.5, 0.25], workers))
    rng = np.random.default_rng(9)
    result = cut(rng.uniform(0, 100, n), rng.uniform(0, 100, n), len(weights), workers, weights)
    sizes = np.array([len(t) for t in result])
    assert sizes.sum() == n
    np.testing.assert_allclose(sizes / n, weights / weights.sum(), rtol=0.05)


def test_vehicles_at_one_spot_still_split_evenly():
    """Equal Morton keys are told apart by input index, so one spot still fills every tile."""
    n = 40_000
    result = cut(np.full(n, 37.0), np.full(n, 61.0), tiles=8, runs=4)
    sizes = [len(t) for t in result]
    assert max(sizes) - min(sizes) <= n // 50, sizes


def fleet_with_limits(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    scene = wt.Scene.load("ridge_and_crater")
    (x0, z0), (x1, z1) = scene.bounds
    return {
        "cx": rng.uniform(x0 - 5, x1 + 5, n),  # some off the terrain
        "cz": rng.uniform(z0 - 5, z1 + 5, n),
        "heading_deg": rng.uniform(0, 360, n),
        "length": rng.uniform(4.0, 9.0, n),
        "width": rng.uniform(2.5, 3.6, n),
        "clearance": rng.uniform(0.2, 0.6, n),
        "max_pitch_deg": rng.uniform(5, 40, n),
        "max_roll_deg": 25.0,
    }


def test_tiled_threads_match_one_thread_bit_for_bit():
    """The tiled CPU path (workers > 1, Morton sort on) against one thread, with per-vehicle
    pitch limits, a shared roll limit and a previous pose, over several chunks."""
    scene = wt.Scene.load("ridge_and_crater")
    n = 30_000
    fleet = fleet_with_limits(n, seed=4)
    previous = np.random.default_rng(5).uniform(0.0, 2.0, (n, 4))
    ev = wt.Evaluator(scene, device="cpu", sort=True)  # a heightfield sorts on request only
    assert ev._tiles_pay(n, 3)
    base = ev.evaluate(fleet, previous=previous, workers=1)
    for kw in (dict(workers=3), dict(workers=2, chunk_size=17_000)):
        other = ev.evaluate(fleet, previous=previous, **kw)
        for field in OUTPUT_FIELDS:
            np.testing.assert_array_equal(getattr(other, field), getattr(base, field), str(kw))
    assert (base.status == wt.Status.TOO_STEEP).any() and (base.status == wt.Status.NO_GROUND).any()
    # the multi-pass launch over a tile visits just the tile's vehicles
    passes = wt.Evaluator(scene, device="cpu", multipass=True, sort=True).evaluate(
        fleet, previous=previous, workers=3
    )
    for field in ("heights", "y", "pitch", "roll", "status", "branch", "flags", "feature"):
        np.testing.assert_array_equal(getattr(passes, field), getattr(base, field), field)


def test_tiles_are_used_only_where_they_pay(monkeypatch):
    scene = wt.Scene.load("ridge_and_crater")
    ev = wt.Evaluator(scene.with_ray_backend("mesh"), device="cpu")
    assert ev._tiles_pay(100_000, 4)
    assert not ev._tiles_pay(20_000, 4)  # under two MIN_SHARDs a worker
    assert not wt.Evaluator(scene, device="cpu", sort=False)._tiles_pay(100_000, 4)
    # a heightfield lookup is O(1): on the CPU its batches are not sorted unless asked
    assert not wt.Evaluator(scene, device="cpu")._tiles_pay(100_000, 4)
    assert wt.Evaluator(scene, device="cpu", sort=True)._tiles_pay(100_000, 4)
    monkeypatch.setattr(evaluator_module, "TILES_PER_WORKER", 0)
    assert not ev._tiles_pay(100_000, 4)


def test_a_forked_child_gets_its_own_worker_threads():
    """The kept thread pool does not survive a fork: a child process evaluating with workers
    after its parent did must start threads of its own, not wait on the parent's forever."""
    import multiprocessing

    scene = wt.Scene.load("ridge_and_crater")
    fleet = fleet_with_limits(30_000, seed=6)
    base = wt.evaluate(scene, fleet, device="cpu", workers=2)  # the parent's pool exists now
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        child = pool.apply_async(_evaluate_heights, (fleet,)).get(timeout=60)
    np.testing.assert_array_equal(child, base.heights)


def _evaluate_heights(fleet) -> np.ndarray:
    scene = wt.Scene.load("ridge_and_crater")
    return wt.evaluate(scene, fleet, device="cpu", workers=2).heights


def test_sort_pays_where_the_sort_buys_coherence():
    from types import SimpleNamespace

    from warp_terrain.ordering import SORT_MIN_COUNT, sort_pays

    cpu = SimpleNamespace(is_cpu=True, is_cuda=False)
    cuda = SimpleNamespace(is_cpu=False, is_cuda=True)
    big, small = SORT_MIN_COUNT, SORT_MIN_COUNT - 1
    assert sort_pays(big, None, cpu, heightfield=False)  # a BVH walk gains coherence
    assert sort_pays(big, None, cuda, heightfield=False)
    assert not sort_pays(big, None, cpu, heightfield=True)  # an O(1) lookup gains nothing
    assert not sort_pays(big, None, cuda, heightfield=True)  # the sort costs more on a GPU
    assert sort_pays(big, None, cuda, True, one_kernel=True)  # ... but groups table branches
    assert not sort_pays(big, None, cpu, True, one_kernel=True)
    assert not sort_pays(small, None, cuda, heightfield=False)
    assert sort_pays(small, True, cpu, heightfield=True) and not sort_pays(1, True, cpu, False)
    assert not sort_pays(big, False, cuda, heightfield=False)
    # objects (#24): the collision test's grid reads gain coherence on the CPU
    assert sort_pays(big, None, cpu, heightfield=True, objects=True)
    assert not sort_pays(big, None, cuda, heightfield=True, objects=True)  # not measured there
    assert not sort_pays(small, None, cpu, heightfield=True, objects=True)
    assert not sort_pays(big, False, cpu, heightfield=True, objects=True)


def test_tile_copies_move_every_column_bit_for_bit():
    """``tile_copies.TileCopies``: a tile's rows of every gathered column (float32 with NaN
    payloads, vec4 previous heights) land in rows 0.. of the copies in the tile's order, shared
    (length-1) columns stay the chunk's own, and ``put`` writes each output row back to its
    vehicle's row and no other."""
    from warp_terrain.result import DeviceResult
    from warp_terrain.schedules import KERNEL_FLEET_FIELDS
    from warp_terrain.tile_copies import Columns, TileCopies

    rng = np.random.default_rng(3)
    n, m = 1000, 300
    bits = rng.integers(0x7F800001, 0x7FFFFFFF, n, dtype=np.uint32)  # NaNs with payloads
    fleet = {}
    for i, k in enumerate(KERNEL_FLEET_FIELDS):
        if i % 3 == 2:
            fleet[k] = wp.array(np.float32([1.5]), dtype=float, device="cpu")  # shared
        else:
            column = rng.normal(size=n).astype(np.float32)
            column[::7] = bits[::7].view(np.float32)
            fleet[k] = wp.array(column, dtype=float, device="cpu")
    previous = wp.array(rng.normal(size=(n, 4)).astype(np.float32), dtype=wp.vec4, device="cpu")
    out = DeviceResult.allocate(n, "cpu")
    for k in OUTPUT_FIELDS:
        getattr(out, k).zero_()
    copies = TileCopies(fleet, out, previous, m, "cpu")
    rows = rng.permutation(n)[:m].astype(np.int32)
    copies.take(wp.array(rows, dtype=int, device="cpu"))
    for k in KERNEL_FLEET_FIELDS:
        if fleet[k].shape[0] == 1:
            assert copies.fleet[k] is fleet[k]
        else:
            got = copies.fleet[k].numpy()[:m].view(np.uint32)
            np.testing.assert_array_equal(got, fleet[k].numpy()[rows].view(np.uint32), k)
    np.testing.assert_array_equal(copies.previous.numpy()[:m], previous.numpy()[rows])
    for k in OUTPUT_FIELDS:  # outputs: distinct values, put back by row
        a = getattr(copies.out, k).numpy()
        a[...] = (np.arange(1, a.size + 1).reshape(a.shape)).astype(a.dtype)
    copies.put(wp.array(rows, dtype=int, device="cpu"))
    untouched = np.setdiff1d(np.arange(n), rows)
    for k in OUTPUT_FIELDS:
        back, mine = getattr(out, k).numpy(), getattr(copies.out, k).numpy()
        np.testing.assert_array_equal(back[rows], mine[:m], k)
        assert not back[untouched].any(), k
    with pytest.raises(TypeError, match="vec4 or 4-byte"):
        Columns([wp.zeros(3, dtype=wp.float64, device="cpu")], "cpu")
