"""The one host loop (warp_terrain/executor.py) and its edge (warp_terrain/conversions.py):
results merged in input order whatever the threads, a failing piece named, per-thread state,
lanes, the slot stream; the conversions' bits against float64 NumPy."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import warp_terrain as wt
from warp_terrain import conversions
from warp_terrain.bench import random_fleet
from warp_terrain.executor import Executor, shard_bounds

WORKERS = [1, 2, 3, 8]


def _slow_square(piece: int) -> int:
    """Later pieces finish first (so a merge by completion would be out of order)."""
    time.sleep(0.002 * (10 - piece % 10))
    return piece * piece


@pytest.mark.parametrize("workers", WORKERS)
def test_results_merge_in_input_order(workers):
    pieces = list(range(23))
    assert Executor(workers).run(_slow_square, pieces) == [p * p for p in pieces]
    assert Executor(workers).map(_slow_square, iter(pieces)) == [p * p for p in pieces]
    assert Executor(workers).run(_slow_square, []) == []


@pytest.mark.parametrize("workers", WORKERS)
def test_bounds_run_as_one_thread_would(workers):
    """Each piece computed on its own: the concatenated results equal one thread's, bit for
    bit, for any thread count (float64 sums of each range)."""
    x = np.random.default_rng(1).normal(size=100_003)
    bounds = shard_bounds(len(x), 7_000, workers)
    got = Executor(workers).run(lambda b: np.cumsum(x[b[0] : b[1]]), bounds)
    want = [np.cumsum(x[a:b]) for a, b in shard_bounds(len(x), 7_000, workers)]
    assert len(got) == len(want) >= workers
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("workers", WORKERS)
def test_an_error_names_its_piece_and_keeps_its_type(workers):
    bounds = [(0, 10), (10, 20), (20, 30), (30, 40)]

    def fail_on_third(b):
        if b == (20, 30):
            raise ValueError(f"bad vehicle {b[0] + 3}")
        return b

    with pytest.raises(ValueError) as info:
        Executor(workers, what="shard of vehicles").run(fail_on_third, bounds)
    assert str(info.value) == "bad vehicle 23"  # the message itself unchanged
    assert info.value.__notes__ == ["(in shard of vehicles 2 of 4, counting from 0: [20, 30))"]


@pytest.mark.parametrize("workers", [2, 4])
def test_the_first_failed_piece_in_input_order_is_raised(workers):
    """Piece 1 fails late, piece 3 early: piece 1's error is raised, whatever finished first."""

    def fn(p: int) -> int:
        if p == 1:
            time.sleep(0.05)
            raise KeyError("one")
        if p == 3:
            raise KeyError("three")
        return p

    with pytest.raises(KeyError, match="one") as info:
        Executor(workers).run(fn, range(6))
    assert "piece 1 of 6" in info.value.__notes__[0]


def test_after_a_failure_no_piece_is_taken():
    ran = []

    def fn(p: int) -> None:
        ran.append(p)
        if p == 2:
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError):
        Executor(1).run(fn, range(10))
    assert ran == [0, 1, 2]


@pytest.mark.parametrize("workers", WORKERS)
def test_state_is_made_once_per_thread_and_handed_to_its_pieces(workers):
    made: list[tuple[int, int]] = []  # (thread, state id)
    lock = threading.Lock()

    def state() -> dict:
        s = {"thread": threading.get_ident()}
        with lock:
            made.append((s["thread"], id(s)))
        return s

    def fn(s: dict, p: int) -> tuple[int, int]:
        assert s["thread"] == threading.get_ident()  # the thread's own buffers
        time.sleep(0.001)
        return p, id(s)

    got = Executor(workers).run(fn, range(20), state=state)
    assert [p for p, _ in got] == list(range(20))
    assert {i for _, i in got} <= {i for _, i in made}
    assert len(made) == len({t for t, _ in made}) <= min(workers, 20)  # one a thread
    never: list = []
    assert Executor(workers).run(fn, [], state=lambda: never.append(1)) == [] and not never


@pytest.mark.parametrize("workers", WORKERS)
def test_progress_counts_every_nonempty_piece(workers):
    seen: list[int] = []
    lock = threading.Lock()

    def report(k: int) -> None:
        with lock:
            seen.append(k)

    sizes = [5, 0, 7, 3, 0, 11]
    Executor(workers).run(lambda s: s, sizes, size=lambda s: s, report=report)
    assert sorted(seen) == sorted(s for s in sizes if s)


def test_threads_used():
    assert Executor(1).threads(10) == 1
    assert Executor(4).threads(1) == 1
    assert Executor(4).threads(3) == 3
    assert Executor(4).threads(10) == 4


def test_lanes_run_their_pieces_in_order_and_each_other_at_once():
    """Pieces of a lane one after another on one thread; two lanes meet at a barrier (which
    would time out if they ran one after the other); results in input order."""
    barrier = threading.Barrier(2, timeout=10)
    lanes = ["cuda:0", "cpu", "cuda:0", "cpu", "cuda:0"]
    order: dict[str, list[int]] = {"cuda:0": [], "cpu": []}
    threads: dict[str, set[int]] = {"cuda:0": set(), "cpu": set()}

    def fn(i: int) -> str:
        lane = lanes[i]
        if i < 2:
            barrier.wait()
        order[lane].append(i)
        threads[lane].add(threading.get_ident())
        return f"{lane}:{i}"

    got = Executor().run_lanes(fn, range(5), lanes)
    assert got == [f"{lane}:{i}" for i, lane in enumerate(lanes)]
    assert order == {"cuda:0": [0, 2, 4], "cpu": [1, 3]}
    assert all(len(t) == 1 for t in threads.values())
    with pytest.raises(ValueError, match="3 pieces but 2 lanes"):
        Executor().run_lanes(fn, range(3), ["a", "b"])


def test_lanes_name_a_failing_piece():
    def fn(i: int) -> int:
        if i == 3:
            raise OSError("device lost")
        return i

    with pytest.raises(OSError, match="device lost") as info:
        Executor(what="device shard").run_lanes(fn, range(4), ["a", "b", "a", "b"])
    assert "device shard 3 of 4" in info.value.__notes__[0]


class _Slot:
    def __init__(self, name: str) -> None:
        self.name, self.piece = name, None


@pytest.mark.parametrize("workers", [1, 3])
@pytest.mark.parametrize("n", [0, 1, 3, 8])
def test_stream_cycles_the_slots_and_collects_in_order(workers, n):
    """Piece i in slot i % 3; a slot is refilled only once its piece is collected; pieces
    are collected in input order and at most three are in flight."""
    slots = [_Slot(s) for s in "abc"]
    log: list[tuple[str, int, str]] = []
    lock = threading.Lock()
    in_flight: list[int] = []

    def fill(slot, p):
        assert slot.piece is None  # collected first
        return [lambda: log.append(("fill", p, slot.name)) or None]

    def launch(slot, p):
        with lock:
            slot.piece = p
            in_flight.append(p)
            assert len(in_flight) <= len(slots)
        log.append(("launch", p, slot.name))

    def collect(slot, p):
        assert slot.piece == p
        slot.piece = None
        in_flight.remove(p)
        log.append(("collect", p, slot.name))
        return []

    reported: list[int] = []
    Executor(workers).stream(list(range(n)), slots, fill=fill, launch=launch, collect=collect,
                             size=lambda p: p + 1, report=reported.append)  # fmt: skip
    assert [p for step, p, _ in log if step == "collect"] == list(range(n))
    assert all(s == "abc"[p % 3] for _, p, s in log)
    assert reported == [p + 1 for p in range(n)]
    for p in range(3, n):  # slot reuse: collect p - 3 before filling p
        assert log.index(("collect", p - 3, "abc"[p % 3])) < log.index(("fill", p, "abc"[p % 3]))


def test_stream_names_the_piece_whose_step_failed():
    def launch(slot, piece):
        if piece == (15, 20):
            raise MemoryError("out of device memory")

    with pytest.raises(MemoryError) as info:
        Executor(2, what="piece of vehicles").stream(
            [(0, 5), (5, 9), (9, 12), (12, 15), (15, 20)], [_Slot("a"), _Slot("b")],
            fill=lambda s, p: [], launch=launch, collect=lambda s, p: [],
        )  # fmt: skip
    assert info.value.__notes__ == ["(in piece of vehicles 4 of 5, counting from 0: [15, 20))"]


# -- the evaluator's loops name the failing piece ---------------------------------------------


def test_evaluate_names_the_failing_shard(monkeypatch):
    scene = wt.Scene.load("flat_ridge")
    fleet = random_fleet(scene, 20_000, seed=3)
    ev = wt.Evaluator(scene, device="cpu", sort=False)
    arrays = ev._fleet_arrays

    def failing(fleet, start, stop, device):
        if start > 0:
            raise ValueError("no memory for the shard")
        return arrays(fleet, start, stop, device)

    monkeypatch.setattr(ev, "_fleet_arrays", failing)
    with pytest.raises(ValueError, match="no memory for the shard") as info:
        ev.evaluate(fleet, workers=2)
    assert info.value.__notes__ == [
        "(in shard of vehicles 1 of 2, counting from 0: [10000, 20000))"
    ]


# -- the edge: the conversions' bits ----------------------------------------------------------

ORIGIN = (512_345.5, 88.25, -4_012_345.75)


def test_to_kernel_positions_and_heights_are_float64_differences_rounded_once():
    rng = np.random.default_rng(4)
    x = ORIGIN[0] + rng.uniform(-3000, 3000, 10_000)
    y = (ORIGIN[1] + rng.uniform(-50, 50, 10_000)).astype(np.float32)
    for name, values, axis in (("cx", x, 0), ("cz", x - ORIGIN[0] + ORIGIN[2], 2), ("y", y, 1)):
        want = (values.astype(np.float64) - ORIGIN[axis]).astype(np.float32)
        got = conversions.to_kernel(name, values, ORIGIN)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got.view(np.int32), want.view(np.int32))
        out = np.empty(len(values), np.float32)
        assert conversions.to_kernel(name, values, ORIGIN, out=out) is out
        np.testing.assert_array_equal(out.view(np.int32), want.view(np.int32))
    back = conversions.to_host("cx", conversions.to_kernel("cx", x, ORIGIN), ORIGIN)
    assert back.dtype == np.float64 and np.abs(back - x).max() < 2.5e-4  # float32 at 3 km
    h = conversions.to_host("y", np.float32([1.5, np.nan]), ORIGIN)
    assert h.dtype == np.float32 and h[0] == np.float32(89.75) and np.isnan(h[1])


def test_a_zero_shift_never_touches_a_value():
    """-0.0 stays -0.0 (``-0.0 + 0.0`` is ``+0.0``); a float32 column is not copied."""
    zero = (0.0, 0.0, 0.0)
    a = np.float32([-0.0, 1.25, -3.0])
    assert conversions.to_kernel("cx", a, zero) is a
    out = np.empty(3, np.float32)
    conversions.to_host("y", a, zero, out=out)
    assert np.signbit(out[0]) and conversions.to_host("y", a, zero, out=a) is a


def test_to_kernel_limits_are_the_float32_radians():
    deg = np.float32([0, 30, 45.5, 90, 179.9, np.inf])
    rad = conversions.to_kernel("max_pitch_deg", deg, ORIGIN)
    assert rad.dtype == np.float32
    np.testing.assert_array_equal(rad, np.radians(deg))  # what the sweep made
    np.testing.assert_allclose(rad[:-1], np.deg2rad(deg[:-1].astype(np.float64)), rtol=1e-7)
    other = np.float32([3.0])
    assert conversions.to_kernel("heading_noise_deg", other, ORIGIN) is other  # the kernel's
