"""The host-array pipeline of the CUDA path (``warp_terrain/transfer.py``): pieces through
slots, pinned copies on streams. Its planning runs anywhere; the pipeline itself runs on the
CPU too (no streams, plain buffers: the same steps), where it must equal the chunked CPU path
bit for bit; on CUDA it must equal the device-array path."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import warp_terrain as wt
from warp_terrain import executor, schedules, transfer
from warp_terrain.bench import device_fleet, random_fleet
from warp_terrain.conversions import KERNEL_INPUTS
from warp_terrain.fleet import Fleet
from warp_terrain.result import OUTPUT_FIELDS, OUTPUTS, Result
from warp_terrain.scene import Scene
from warp_terrain.scene.bundled import noise_heights

N = 5000
#: A local origin off zero on every axis: the pipeline's world -> local and back.
ORIGIN = (1000.0, 25.0, -2000.0)

needs_cuda = pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")


def _moved_scene() -> Scene:
    h = noise_heights(81, 81, 0.5, (-20.0, -20.0), amplitude=0.6, wavelength=15.0, seed=3)
    feats = [
        wt.Ridge(cx=5.0 + ORIGIN[0], cz=-4.0 + ORIGIN[2], yaw_deg=30.0, top_length=8.0,
                 top_width=2.0, height=1.2, side_run=3.0, end_run=3.0, y_base=0.2 + ORIGIN[1]),
        wt.Crater(cx=-8.0 + ORIGIN[0], cz=7.0 + ORIGIN[2], radius=4.0, depth=0.9,
                  rim_height=0.3, rim_width=1.0),
    ]  # fmt: skip
    corner = (-20.0 + ORIGIN[0], -20.0 + ORIGIN[2])
    return Scene.from_heightmap(h + ORIGIN[1], 0.5, corner, feats, local_origin=ORIGIN)


def _moved_fleet(n: int = N) -> dict:
    rng = np.random.default_rng(5)
    return dict(
        cx=rng.uniform(-15, 15, n) + ORIGIN[0],
        cz=rng.uniform(-15, 15, n) + ORIGIN[2],
        heading_deg=rng.uniform(0, 360, n),
        length=rng.uniform(6.0, 7.0, n),
        width=3.3,  # shared columns cross once a piece
        clearance=0.45,
        max_pitch_deg=rng.uniform(10, 40, n),
    )


def _assert_same(b: Result, a: Result, exact: bool) -> None:
    for k in ("status", "branch", "flags", "feature", "rays"):
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k), err_msg=k)
    for k in ("heights", "y", "pitch", "roll"):
        if exact:
            np.testing.assert_array_equal(getattr(b, k), getattr(a, k), err_msg=k)
        else:
            np.testing.assert_allclose(getattr(b, k), getattr(a, k), atol=1e-5, rtol=0, err_msg=k)


# -- planning (pure Python) ----------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 7, 65536, 1_000_000, 100_000_000])
@pytest.mark.parametrize("chunk", [1, 700, 1 << 24])
def test_piece_bounds_cover_in_order_and_respect_the_caps(n, chunk):
    if n > 10**6 and chunk < 1000:
        pytest.skip("too many pieces to list")
    bounds = transfer.piece_bounds(n, chunk)
    assert bounds[0][0] == 0 and bounds[-1][1] == n
    assert all(a[1] == b[0] for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    sizes = [b - a for a, b in bounds]
    assert max(sizes) <= min(chunk, transfer.MAX_PIECE)
    assert all(s == sizes[0] for s in sizes[:-1])  # one size but the last (the slots' size)
    if n >= transfer.MIN_PIECES * transfer.MIN_PIECE and chunk >= n:
        assert len(bounds) >= transfer.MIN_PIECES  # copies have kernels to overlap


def test_piece_bounds_of_the_benchmark_sizes():
    assert len(transfer.piece_bounds(1_000_000, 1 << 24)) == 4  # 250 k each
    assert transfer.piece_bounds(1000, 1 << 24) == [(0, 1000)]  # below MIN_PIECE: one
    assert len(transfer.piece_bounds(100_000_000, 1 << 24)) == 24  # MAX_PIECE each
    assert transfer.piece_bounds(0, 10) == []


@pytest.mark.parametrize("m", [1, 1000, 65536, 200_000, 1 << 22])
@pytest.mark.parametrize("parts", [1, 3, 16])
def test_part_bounds_cover_with_few_small_parts(m, parts):
    ranges = executor.part_bounds(m, parts)
    assert ranges[0][0] == 0 and ranges[-1][1] == m
    assert all(a[1] == b[0] for a, b in zip(ranges[:-1], ranges[1:], strict=True))
    assert len(ranges) <= parts
    assert len(ranges) == 1 or min(b - a for a, b in ranges) >= executor.MIN_PART


def test_transfer_bytes_count_only_columns_that_cross():
    fleet = Fleet.from_any(_moved_fleet(10))
    inputs, outputs = transfer.transfer_bytes(fleet, previous=False)
    assert inputs == 4 * 5  # cx, cz, heading, length, max_pitch; width, clearance, roll shared
    assert transfer.transfer_bytes(fleet, previous=True)[0] == inputs + 16
    assert outputs == 16 + 3 * 4 + 6 * 4  # heights vec4, y/pitch/roll, six int32 (+ object)


# -- the pipeline on the CPU: the chunked CPU path's results, bit for bit --------------------


@pytest.mark.parametrize("chunk", [700, 1 << 20])  # 8 pieces (slots reused) / one piece
@pytest.mark.parametrize("with_previous", [False, True])
@pytest.mark.parametrize("threads", [1, 2])
def test_pipeline_on_the_cpu_equals_the_chunked_path(chunk, with_previous, threads):
    scene = _moved_scene()
    fleet = Fleet.from_any(_moved_fleet())
    ev = wt.Evaluator(scene, device="cpu", schedule=schedules.MultiPass(wait_for_count=False))
    base = ev.evaluate(fleet)
    prev = base.heights + 0.25 if with_previous else None
    expect = ev.evaluate(fleet, previous=prev) if with_previous else base
    got, seen = Result.empty(N), []
    local = None if prev is None else scene.height_to_local(prev)
    ev._run_pipelined(fleet, local, got, chunk, threads, seen.append)
    _assert_same(got, expect, exact=True)
    assert sum(seen) == N and len(seen) == len(transfer.piece_bounds(N, chunk))
    moved = ev.last_transfer
    per_in, per_out = transfer.transfer_bytes(fleet, with_previous)
    pieces = len(transfer.piece_bounds(N, chunk))
    assert moved["bytes_out"] == N * per_out
    # the shared columns cross once a piece: width, clearance, max_roll, override_diameter
    # and the SPEC §13 fields left off (y_ref, reach, hull_height)
    shared = {k for k, f in transfer.KERNEL_INPUTS.items() if len(getattr(fleet, f)) == 1}
    assert shared == {"width", "clearance", "max_roll", "override_diameter", "y_ref", "reach",
                      "hull_height"}  # fmt: skip
    assert moved["bytes_in"] == N * per_in + 4 * len(shared) * pieces


def one_sample_row_ahead(monkeypatch) -> list[bool]:
    """Make the multi-pass launch allocate one sample row ahead (so a second round runs) and
    return the list into which every ``Pending.finish`` appends whether it ran one."""
    monkeypatch.setattr(schedules, "MIN_SAMPLE_ROWS", 1)
    monkeypatch.setattr(schedules, "SAMPLE_ROWS_PER", 1 << 30)
    monkeypatch.setattr(schedules, "STRIDING_THREADS", 37)
    rounds: list[bool] = []
    finish = schedules.Pending.finish
    monkeypatch.setattr(
        schedules.Pending, "finish", lambda p, **kw: rounds.append(finish(p, **kw)) or rounds[-1]
    )
    return rounds


def test_pipeline_on_the_cpu_second_round(monkeypatch):
    """Sample rows allocated ahead for one special vehicle a launch: the pipeline's finish
    step runs the second round, and the results equal the counted schedule's."""
    scene = wt.Scene.load("ridge_and_crater")
    fleet = Fleet.from_any(random_fleet(scene, 6000, seed=14))
    counted = wt.Evaluator(scene, device="cpu", schedule=schedules.MultiPass(wait_for_count=True))
    base = counted.evaluate(fleet)
    rounds = one_sample_row_ahead(monkeypatch)
    ahead = wt.Evaluator(scene, device="cpu", schedule=schedules.MultiPass(wait_for_count=False))
    got = Result.empty(6000)
    ahead._run_pipelined(fleet, None, got, 1500, 2, lambda m: None)  # 4 pieces, 3 slots
    _assert_same(got, base, exact=True)
    # each slot's first piece outgrew its one row (later ones may fit the rows it grew to)
    assert len(rounds) == 4 and rounds[:3] == [True] * 3


# -- CUDA: the host path (pipelined) against the device path --------------------------------


def _device_path(scene, fleet: dict, previous=None, device="cuda:0") -> Result:
    """``Evaluator.launch`` on device arrays of the fleet's float32 columns, all at once."""
    n = len(fleet["cx"])
    ev = wt.Evaluator(scene, device=device)
    arrays = device_fleet(fleet, device)
    prev = None if previous is None else wp.array(previous, dtype=wp.vec4, device=device)
    out = ev.launch(arrays, wt.DeviceResult.allocate(n, device), prev)
    return Result(**{k: getattr(out, k).numpy() for k in OUTPUT_FIELDS})


@needs_cuda
@pytest.mark.parametrize("n, chunk_size", [(3000, None), (3000, 700), (300_000, None)])
def test_cuda_host_path_equals_device_path(n, chunk_size):
    """n < one piece; 5 pieces of 700 (more than the slots); 300 k in 4 pieces of 75 k."""
    scene = wt.Scene.load("ridge_and_crater")  # local origin 0: the same float32 inputs
    fleet = random_fleet(scene, n, seed=8)
    got = wt.evaluate(scene, fleet, device="cuda:0", chunk_size=chunk_size)
    _assert_same(got, _device_path(scene, fleet), exact=False)
    cpu = wt.evaluate(scene, fleet, device="cpu")
    same = (cpu.status == got.status) & (cpu.branch == got.branch)
    assert same.mean() > 0.999
    np.testing.assert_allclose(cpu.heights[same], got.heights[same], atol=1e-3)


@needs_cuda
def test_cuda_host_path_with_previous_and_progress():
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 4000, seed=2)
    fleet["clearance"] = np.full(4000, 0.05, np.float32)  # low bellies: some illegal
    first = wt.evaluate(scene, fleet, device="cuda:0")
    prev = np.where(np.isnan(first.heights), 1.5, first.heights + 0.5).astype(np.float32)
    seen = []
    got = wt.evaluate(scene, fleet, device="cuda:0", previous=prev, chunk_size=900,
                      progress=seen.append)  # fmt: skip
    assert seen[-1] == 4000 and len(seen) == 5 and seen == sorted(seen)
    _assert_same(got, _device_path(scene, fleet, prev), exact=False)


@needs_cuda
def test_cuda_host_path_moves_heights_to_world():
    """A scene with a local origin: the CPU path's poses (world), shared columns too."""
    scene, fleet = _moved_scene(), _moved_fleet()
    cpu = wt.evaluate(scene, fleet, device="cpu")
    for chunk_size in (None, 700):
        got = wt.evaluate(scene, fleet, device="cuda:0", chunk_size=chunk_size)
        same = (cpu.status == got.status) & (cpu.branch == got.branch)
        assert same.mean() > 0.999
        np.testing.assert_allclose(cpu.heights[same], got.heights[same], atol=1e-3)
        np.testing.assert_allclose(cpu.y[same], got.y[same], atol=1e-3)


@needs_cuda
def test_cuda_host_path_second_round(monkeypatch):
    """Rows allocated ahead for one special vehicle a launch: every piece's finish step runs
    the second round on its slot's stream and downloads again; the counted schedule's
    results."""
    scene = wt.Scene.load("ridge_and_crater")
    fleet = random_fleet(scene, 6000, seed=14)
    counted = wt.Evaluator(
        scene, device="cuda:0", schedule=schedules.MultiPass(wait_for_count=True)
    )
    base = counted.evaluate(fleet)
    rounds = one_sample_row_ahead(monkeypatch)
    ahead = wt.Evaluator(scene, device="cuda:0", schedule=schedules.MultiPass(wait_for_count=False))
    assert (base.feature >= 0).sum() > 100  # far more than the rows ahead
    for _ in range(2):  # the second call reuses the slots and their grown sample rows
        _assert_same(ahead.evaluate(fleet, chunk_size=1000), base, exact=False)
    # 6 pieces a call; each slot's first piece outgrew its one row
    assert len(rounds) == 12 and rounds[:3] == [True] * 3


@needs_cuda
def test_cuda_pipeline_is_kept_and_grown():
    scene = wt.Scene.load("ridge_and_crater")
    ev = wt.Evaluator(scene, device="cuda:0")
    small = random_fleet(scene, 2000, seed=1)
    ev.evaluate(small)
    first = ev._pipeline
    # out: 4 corner heights, y, pitch, roll (float32) and 6 int32 codes a vehicle (OUTPUTS)
    per_vehicle_out = sum(np.dtype(o.dtype).itemsize * int(np.prod(o.shape)) for o in OUTPUTS)
    assert per_vehicle_out == 7 * 4 + 6 * 4
    assert first.capacity == 2000 and ev.last_transfer["bytes_out"] == 2000 * per_vehicle_out
    # in: six float32 columns a vehicle; each shared field (length 1) once
    columns = Fleet.from_any(small)
    shared = [f for f in KERNEL_INPUTS.values() if len(getattr(columns, f)) == 1]
    assert len(shared) == len(KERNEL_INPUTS) - 6
    assert ev.last_transfer["bytes_in"] == 2000 * 6 * 4 + len(shared) * 4
    ev.evaluate(small, chunk_size=500)  # fits: the same slots
    assert ev._pipeline is first
    big = random_fleet(scene, 300_000, seed=1)
    a = ev.evaluate(big)
    assert ev._pipeline is not first and ev._pipeline.capacity == 75_000
    _assert_same(ev.evaluate(big), a, exact=True)  # the same device, the same bits
