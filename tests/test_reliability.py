"""Issue #13: every input checked once at the boundary (API, CLI and Ray the same), bounded
caches and pools, I/O errors as one-line messages. Each case here was a crash, a hang or a
silently wrong answer before."""

from __future__ import annotations

import errno
import gc
import os
import threading
import time

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import warp_terrain as wt
from warp_terrain import checks, executor
from warp_terrain.bench import random_fleet
from warp_terrain.cli import app
from warp_terrain.evaluator import EVALUATOR_CACHE, MAX_CACHED_EVALUATORS
from warp_terrain.fleet import read_fleet_table

runner = CliRunner()


@pytest.fixture(scope="module")
def scene() -> wt.Scene:
    return wt.Scene.load("flat_crater")


@pytest.fixture(scope="module")
def fleet(scene) -> dict:
    return random_fleet(scene, 6, seed=2)


# -- options: bounded before they reach a kernel (Warp's int is int32) -------------------------


@pytest.mark.parametrize(
    "kw, error, match",
    [
        (dict(samples=2**31), ValueError, r"samples must be an integer in \[1, 4,096\]"),
        (dict(samples=4097), ValueError, "4,096"),
        (dict(samples=2.0), TypeError, "samples"),
        (dict(samples=True), TypeError, "samples"),
        (dict(hull_check=True, hull_grid=2**31), ValueError, r"hull_grid .*\[1, 64\]"),
        (dict(hull_check=True, hull_grid=65), ValueError, "64"),
        (dict(hull_check="yes"), TypeError, "hull_check"),
        (dict(tol=True), TypeError, "tol"),
        (dict(tol="0.1"), TypeError, "tol"),
        (dict(tol=-1.0), ValueError, "tol"),
        (dict(chunk_size=0), ValueError, r"chunk_size must be an integer in \[1, "),
        (dict(chunk_size=2**40), ValueError, "chunk_size"),
        (dict(workers=0), ValueError, "workers"),
        (dict(workers=10**6), ValueError, r"workers .*1,024"),
        (dict(sort="no"), TypeError, "sort"),
        (dict(previous=np.array([["a"] * 4] * 6)), TypeError, "previous .*numeric"),
        (dict(previous=[[0.0] * 4] * 5), ValueError, r"previous .*\(6, 4\)"),
    ],
)
def test_evaluate_options_are_bounded(scene, fleet, kw, error, match):
    with pytest.raises(error, match=match):
        wt.evaluate(scene, fleet, device="cpu", **kw)


def test_same_option_rules_on_evaluator_and_sweep(scene):
    with pytest.raises(ValueError, match="4,096"):
        wt.Evaluator(scene, device="cpu", samples=2**31)
    r = wt.Routes(cx=[0.0, 1.0], cz=0.0)
    with pytest.raises(ValueError, match="4,096"):
        wt.sweep(scene, r, steps=2, dt=0.1, device="cpu", samples=2**31)
    with pytest.raises(TypeError, match="tol"):
        wt.sweep(scene, r, steps=2, dt=0.1, device="cpu", tol=True)


def test_numpy_scalars_are_accepted(scene, fleet):
    a = wt.evaluate(scene, fleet, device="cpu", samples=np.int64(8), tol=np.float32(1e-4))
    b = wt.evaluate(scene, fleet, device="cpu", samples=8, tol=1e-4)
    np.testing.assert_array_equal(a.heights, b.heights)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(steps=2**31), r"steps must be an integer in \[0, 1,073,741,824\]"),
        (dict(steps=2**30 + 1), "1,073,741,824"),
        (dict(chunk_steps=2**31), "chunk_steps"),
        (dict(chunk_routes=2**31), "chunk_routes"),
        (dict(record_every=2**31, steps=10), "record_every"),
        (dict(workers=5000), "workers"),
        (dict(max_record_bytes=-1), "max_record_bytes"),
    ],
)
def test_sweep_integer_options_are_bounded(scene, kw, match):
    r = wt.Routes(cx=[0.0, 1.0], cz=0.0)
    kw = {"steps": 10, **kw}
    with pytest.raises(ValueError, match=match):
        wt.sweep(scene, r, dt=0.2, device="cpu", **kw)


def test_huge_route_count_refused_before_allocating(scene):
    with pytest.raises(ValueError, match="2,147,483,648"):
        wt.Routes.random(scene, 10**12)
    with pytest.raises(ValueError, match=r"n must be an integer in \[1, "):
        wt.Routes.random(scene, 0)


def test_scene_as_a_string_is_a_clear_type_error(fleet, scene):
    with pytest.raises(TypeError, match=r"Scene\.load\('flat_crater'\)"):
        wt.evaluate("flat_crater", fleet, device="cpu")
    with pytest.raises(TypeError, match=r"Scene\.load"):
        wt.sweep("flat_crater", wt.Routes(cx=0.0, cz=0.0), steps=1, dt=0.1, device="cpu")
    with pytest.raises(TypeError, match=r"Scene\.load"):
        wt.Evaluator("flat_crater", device="cpu")


def test_multi_device_sweep_with_fewer_routes_than_devices(scene):
    r = wt.Routes.random(scene, 2, seed=3, heading_noise_deg=2)
    one = wt.sweep(scene, r, steps=5, dt=0.2, device="cpu", record_every=1)
    many = wt.sweep(scene, r, steps=5, dt=0.2, device=["cpu"] * 4, record_every=1)
    np.testing.assert_array_equal(one.final_cx, many.final_cx)
    np.testing.assert_array_equal(one.trajectory.cz, many.trajectory.cz)
    assert list(many.route_id) == [0, 1]


# -- bounded caches and pools ------------------------------------------------------------------


def test_thread_pools_are_bounded():
    before = threading.active_count()
    for w in range(1, 40):
        list(executor.worker_pool(w).map(lambda x: x, range(w)))
    assert len(executor._pools) <= executor.MAX_POOLS
    gc.collect()
    deadline = time.time() + 10
    while threading.active_count() > before + sum(executor._pools) and time.time() < deadline:
        time.sleep(0.05)
    # the kept pools' threads, nothing from the dropped ones (before: 39 pools, 780 threads)
    assert threading.active_count() <= before + sum(executor._pools)


def test_pool_in_use_survives_eviction():
    pool = executor.worker_pool(3)
    for w in range(50, 50 + 2 * executor.MAX_POOLS):
        executor.worker_pool(w)
    assert list(pool.map(lambda x: 2 * x, range(5))) == [0, 2, 4, 6, 8]


def test_cached_evaluators_are_bounded(fleet):
    sc = wt.Scene.load("flat_crater")
    for k in range(MAX_CACHED_EVALUATORS + 5):
        wt.evaluate(sc, fleet, device="cpu", tol=1e-4 * (k + 1))
    cache = sc._device_cache[EVALUATOR_CACHE]
    assert len(cache) == MAX_CACHED_EVALUATORS
    # least recently used goes first: the newest are kept
    assert max(key[2] for key in cache) == pytest.approx(1e-4 * (MAX_CACHED_EVALUATORS + 5))


# -- fleet tables ------------------------------------------------------------------------------

HEADER = "cx,cz,heading_deg,length,width,clearance\n"


@pytest.mark.parametrize(
    "rows, line",
    [
        ("1,2,0,0.45,6.5,3.3,9\n0,0,0,6.5,3.3,0.45\n", 2),  # pandas took the 1st field as index
        ("0,0,0,6.5,3.3,0.45\n1,2,0,0.45,6.5,3.3,9\n", 3),
        ("0,0,0,6.5,3.3,0.45\n\n0,0,0,6.5,3.3\n", 4),  # fewer fields
    ],
)
def test_ragged_csv_rows_are_refused_with_the_line(tmp_path, rows, line):
    path = tmp_path / "fleet.csv"
    path.write_text(HEADER + rows)
    with pytest.raises(ValueError, match=f"line {line} has [0-9]+ fields, the header has 6"):
        read_fleet_table(path)
    res = runner.invoke(app, ["evaluate", "flat_crater", str(path), "--device", "cpu"])
    assert res.exit_code == 2 and f"line {line}" in res.output, res.output


def test_fleet_table_errors(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(ValueError, match="empty"):
        read_fleet_table(empty)
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"not parquet")
    with pytest.raises(ValueError, match="bad.parquet"):
        read_fleet_table(bad)
    good = tmp_path / "good.csv"
    good.write_text(HEADER + "0,0,0,6.5,3.3,0.45\n")
    assert len(read_fleet_table(good)) == 1


# -- command line: checked before any work, I/O errors one line, exit code non-zero -----------


def test_cli_refuses_absurd_sizes():
    res = runner.invoke(app, ["evaluate", "flat_crater", "--random", str(10**12)])
    assert res.exit_code == 2 and "--random" in res.output and "2,147,483,647" in res.output
    res = runner.invoke(app, ["evaluate", "flat_crater", "--random", "5", "--samples", "0"])
    assert res.exit_code == 2 and "samples" in res.output
    res = runner.invoke(app, ["sweep", "--steps", str(2**31), "--no-png"])
    assert res.exit_code == 2 and "1,073,741,824" in res.output.replace("\n", "")
    res = runner.invoke(app, ["sweep", "--routes", str(10**12), "--no-png"])
    assert res.exit_code == 2 and "2,147,483,648" in res.output.replace("\n", "")
    res = runner.invoke(app, ["bench", "--rays", str(10**13)])
    assert res.exit_code == 2 and "--rays" in res.output


def test_cli_unwritable_output_is_found_before_work(tmp_path, monkeypatch):
    import importlib

    sweep_module = importlib.import_module("warp_terrain.sweep")
    called = []
    monkeypatch.setattr(sweep_module, "sweep", lambda *a, **k: called.append(1))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out in (blocker, blocker / "sub", "/proc/x/out"):
        res = runner.invoke(app, ["sweep", "--scene", "flat_crater", "--out", str(out)])
        assert res.exit_code == 2, res.output
        assert "--out" in res.output and "Traceback" not in res.output
    for out in (blocker / "r.parquet", "/proc/x/o.parquet", tmp_path):
        res = runner.invoke(app, ["evaluate", "flat_crater", "--random", "5", "-o", str(out)])
        assert res.exit_code == 2, res.output
        assert "--output" in res.output
    assert not called


def test_cli_full_disk_is_one_line_and_nothing_claimed(tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    import pyarrow.parquet as pq

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    monkeypatch.setattr(pq, "write_table", full)  # result files are written through pyarrow
    out = tmp_path / "r.parquet"
    res = runner.invoke(app, ["evaluate", "flat_crater", "--random", "5", "--device", "cpu",
                              "-o", str(out)])  # fmt: skip
    assert res.exit_code == 1, res.output
    assert "No space left" in res.output and "wrote" not in res.output
    assert not out.exists() and not list(tmp_path.iterdir())  # no partial or temporary file

    res = runner.invoke(app, ["sweep", "--scene", "flat_crater", "--routes", "3", "--steps", "2",
                              "--no-png", "--no-progress", "--device", "cpu",
                              "--out", str(tmp_path / "s")])  # fmt: skip
    assert res.exit_code == 1, res.output
    assert "No space left" in res.output and "wrote" not in res.output
    assert list((tmp_path / "s").iterdir()) == []


def test_atomic_path_gives_the_file_an_ordinary_mode(tmp_path):
    # mkstemp creates 0600 files: a result file others cannot read was the bug
    target = tmp_path / "x.bin"
    with checks.atomic_path(target) as tmp:
        tmp.write_bytes(b"whole")
    mask = os.umask(0o022)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


def test_atomic_path_cleans_up_after_an_exception(tmp_path):
    target = tmp_path / "x.bin"
    with pytest.raises(RuntimeError), checks.atomic_path(target) as tmp:
        tmp.write_bytes(b"partial")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with checks.atomic_path(target) as tmp:
        tmp.write_bytes(b"whole")
    assert target.read_bytes() == b"whole" and list(tmp_path.iterdir()) == [target]


def test_scene_file_io_errors_are_one_line(tmp_path):
    res = runner.invoke(app, ["scene", "show", str(tmp_path)])  # a folder, not a file
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output
    res = runner.invoke(app, ["scene", "export", "flat_crater", "/proc/x/t.obj"])
    assert res.exit_code != 0 and "error" in res.output, res.output


# -- issue #23 item 4: absurd values refused where they enter, not answered ------------------


def test_heights_beyond_the_documented_limit_are_refused(tmp_path):
    from warp_terrain.scene import MAX_LOCAL_COORDINATE, MAX_WORLD_COORDINATE

    for h in (1e300, -2 * MAX_WORLD_COORDINATE):  # made y = inf with status OK before
        with pytest.raises(ValueError, match=r"height y reaches .*MAX_WORLD_COORDINATE"):
            wt.Scene.from_heightmap(np.full((5, 5), h), 1.0)
    with pytest.raises(ValueError, match=r"x reaches 2e\+08 m"):
        wt.Scene.from_heightmap(np.zeros((5, 5)), 1.0, origin=(2e8, 0.0))
    with pytest.raises(ValueError, match="from the local origin .*MAX_LOCAL_COORDINATE"):
        wt.Scene.from_heightmap(
            np.zeros((5, 5)), 1.0, local_origin=(0, 2 * MAX_LOCAL_COORDINATE, 0)
        )
    # inside the limit: heights far from 0 are fine (the local origin takes them)
    high = wt.Scene.from_heightmap(np.full((21, 21), 0.5 * MAX_WORLD_COORDINATE), 1.0)
    fleet = dict(cx=[10.0], cz=[10.0], heading_deg=0.0, length=6.5, width=3.3, clearance=0.45)
    res = wt.evaluate(high, fleet, device="cpu")
    assert res.status[0] == wt.Status.OK and res.y[0] == np.float32(0.5 * MAX_WORLD_COORDINATE)
    # through a file and the CLI: one line, exit code 2
    np.save(tmp_path / "big.npy", np.full((5, 5), 1e300))
    (tmp_path / "big.toml").write_text(
        '[terrain]\nkind = "heightmap"\npath = "big.npy"\ncell = 1.0\n'
    )
    with pytest.raises(ValueError, match=r"big\.npy': scene 'big': height y reaches 1e\+300 m"):
        wt.Scene.load(tmp_path / "big.npy", cell=1.0)  # a file's messages name the file
    res = runner.invoke(app, ["scene", "show", str(tmp_path / "big.toml")])
    assert res.exit_code == 2 and "height y reaches 1e+300 m" in res.output, res.output
    assert res.output.count("\n") == 1 and res.output.startswith("error:")


def test_previous_holds_poses_or_nan_rows(scene, fleet):
    n = len(fleet["cx"])
    first = wt.evaluate(scene, fleet, device="cpu")
    none = np.full((n, 4), np.nan)  # no previous pose: what an illegal vehicle reports
    np.testing.assert_array_equal(
        wt.evaluate(scene, fleet, device="cpu", previous=none).heights, first.heights
    )
    for bad in (np.inf, -np.inf, 1e300):  # inf was returned as a pose before
        prev = first.heights.astype(np.float64)
        prev[3, 1] = bad
        with pytest.raises(ValueError, match=r"previous heights of vehicle 3 are \[.*\] m"):
            wt.evaluate(scene, fleet, device="cpu", previous=prev)
    half = none.copy()
    half[2, :2] = 0.0
    with pytest.raises(ValueError, match=r"vehicle 2 are \[0.0, 0.0, nan, nan\] m"):
        wt.evaluate(scene, fleet, device="cpu", previous=half)


def test_field_messages_show_plain_numbers(scene, fleet):
    for field, value, shown in (("length", np.nan, "= nan"), ("width", -1.0, "= -1.0")):
        with pytest.raises(ValueError, match=f"first vehicle 0 {shown}$"):
            wt.evaluate(scene, dict(fleet, **{field: np.float32(value)}), device="cpu")
    with pytest.raises(ValueError, match="got nan$"):
        wt.evaluate(scene, fleet, device="cpu", tol=np.float32(np.nan))
    with pytest.raises(ValueError, match=r"got \(0.0, 0.0, nan, 1.0\)$"):
        wt.mobility_map(
            scene, wt.Vehicle(6.5, 3.3, 0.45), region=(0.0, 0.0, np.float32("nan"), 1.0)
        )


def test_launch_checks_its_arrays_before_any_kernel(scene, fleet):
    """Evaluator.launch with arrays that do not fit (an ``out`` longer with ``previous`` has
    segfaulted; a shorter one evaluated part of the fleet without a word)."""
    import warp as wp

    from warp_terrain.bench import device_fleet

    ev = wt.Evaluator(scene, device="cpu")
    n = len(fleet["cx"])
    arrays = device_fleet(fleet, "cpu")

    def out_of(m):
        out = wt.DeviceResult.allocate(m, "cpu")
        out.status.fill_(-7)  # a launch would overwrite it
        return out

    cases = [
        (arrays, out_of(n + 3), None, None, rf"'cx' must be a float32 array of length {n + 3} "
                                            rf"\(out's\) or 1 on cpu, got shape \({n},\)"),
        (arrays, out_of(n - 2), None, None, rf"length {n - 2} .*got shape \({n},\)"),
        (arrays, out_of(n), wp.zeros(n + 5, dtype=wp.vec4), None, rf"previous must be a \({n},\) vec4"),
        (arrays, out_of(n), wp.zeros((n, 4), dtype=float), None, "previous .*float32"),
        (dict(arrays, cz=wp.array(fleet["cz"], dtype=wp.float64)), out_of(n), None, None,
         "'cz' must be a float32 .*float64"),
        (dict(arrays, max_pitch_deg=arrays["max_pitch"]), out_of(n), None, None,
         r"exactly the fields .*unknown \['max_pitch_deg'\]"),
        ({k: v for k, v in arrays.items() if k != "width"}, out_of(n), None, None,
         r"missing \['width'\]"),
        (arrays, out_of(n), None, wp.zeros(n + 1, dtype=wp.int32), "order .*at most"),
        (arrays, out_of(n), None, wp.zeros(n, dtype=wp.int64), "order .*int32"),
    ]  # fmt: skip
    for fl, out, prev, order, match in cases:
        with pytest.raises(ValueError, match=match):
            ev.launch(fl, out, prev, order=order)
        assert (out.status.numpy() == -7).all()  # nothing ran
    out = out_of(n)
    out.y = wp.zeros(n, dtype=wp.float64)
    with pytest.raises(ValueError, match=rf"out.y must be a \({n},\) float32"):
        ev.launch(arrays, out)
    with pytest.raises(TypeError, match="DeviceResult"):
        ev.launch(arrays, {"y": out.y})
    good = ev.launch(arrays, out_of(n), wp.zeros(n, dtype=wp.vec4))
    np.testing.assert_array_equal(
        good.status.numpy(), wt.evaluate(scene, fleet, device="cpu").status
    )


def test_warp_running_out_of_memory_is_one_line(tmp_path, monkeypatch):
    """Warp's allocation failure (a RuntimeError from its allocator; on a GPU, device memory)
    was an 89-line traceback from ``warp-terrain map``."""
    from warp._src.context import CpuDefaultAllocator

    real = CpuDefaultAllocator.allocate

    def small(self, size_in_bytes):  # a device with 1 MiB free: Warp's own failure
        if size_in_bytes > 1 << 20:
            raise RuntimeError(f"Failed to allocate {size_in_bytes} bytes on device 'cpu'")
        return real(self, size_in_bytes)

    monkeypatch.setattr(CpuDefaultAllocator, "allocate", small)
    res = runner.invoke(app, ["map", "flat_crater", "--cell", "0.1", "--device", "cpu",
                              "--no-png", "--no-progress", "--out", str(tmp_path / "m")])  # fmt: skip
    assert res.exit_code == 1, res.output
    assert res.output.startswith("error: out of memory: Failed to allocate ")
    assert "--region" in res.output and "--cell" in res.output
    assert res.output.count("\n") == 1 and "Traceback" not in res.output
    import importlib

    def on_a_full_gpu(*args, **kwargs):
        raise RuntimeError("Failed to allocate 81920 bytes on device 'cuda:0'")

    monkeypatch.setattr(importlib.import_module("warp_terrain.evaluate"), "evaluate", on_a_full_gpu)
    res = runner.invoke(app, ["evaluate", "flat_crater", "--random", "10", "-o",
                              str(tmp_path / "e.parquet")])  # fmt: skip
    assert res.exit_code == 1 and "out of memory: Failed" in res.output and "fewer" in res.output
    other = RuntimeError("a kernel bug")  # any other RuntimeError is not hidden

    def broken(*args, **kwargs):
        raise other

    monkeypatch.setattr(importlib.import_module("warp_terrain.evaluate"), "evaluate", broken)
    res = runner.invoke(app, ["evaluate", "flat_crater", "--random", "10", "-o",
                              str(tmp_path / "e.parquet")])  # fmt: skip
    assert res.exception is other


def test_result_files_name_both_lengths_of_a_wrong_fleet(scene, fleet, tmp_path):
    res = wt.evaluate(scene, fleet, device="cpu")
    other = random_fleet(scene, 5, seed=3)
    for write in (res.to_parquet, res.to_csv):
        with pytest.raises(ValueError, match="fleet has 5 vehicles, this result 6"):
            write(tmp_path / "r.out", wt.Fleet.from_any(other))
    assert not list(tmp_path.iterdir())
    table = res.to_pandas(fleet)  # a dict of columns does too
    assert len(table) == 6 and (table["cx"].to_numpy() == fleet["cx"]).all()
