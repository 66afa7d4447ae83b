"""Smoke runs of the benchmark scripts on tiny batches: they must keep working (not timed)."""

from __future__ import annotations

import importlib
import json


def run_main(module: str, argv: list[str]) -> int:
    return importlib.import_module(module).main(argv)


def test_cpu_scaling_compares_every_split(capsys):
    evaluate_module = importlib.import_module("warp_terrain.evaluate")
    sweep_module = importlib.import_module("warp_terrain.sweep")
    defaults = (evaluate_module.TILES_PER_WORKER, sweep_module.SHARDS_PER_WORKER)
    argv = ["--workers", "1", "2", "--vehicles", "3000", "--routes", "40", "--steps", "5"]
    argv += ["--tiles", "6"]
    assert (
        run_main("benchmarks.cpu_scaling", [*argv, "--repeats", "1", "--compare", "--ceiling"]) == 0
    )
    printed = capsys.readouterr().out
    labels = ("default", "tiles, multi-pass", "tiles, one kernel", "input ranges", "6 tiles a")
    for label in (*labels, "ceiling"):
        assert label in printed
    # the splits it tried are undone
    assert (evaluate_module.TILES_PER_WORKER, sweep_module.SHARDS_PER_WORKER) == defaults


def test_gpu_diagnose_runs_on_the_cpu(tmp_path, capsys):
    argv = ["--device", "cpu", "--vehicles", "3000", "--repeats", "1", "--quick"]
    assert run_main("benchmarks.gpu_diagnose", [*argv, "--out", str(tmp_path)]) == 0
    assert "bare rays" in capsys.readouterr().out
    rows = json.loads((tmp_path / "diagnose.json").read_text())
    found = json.dumps(rows)
    assert "multipass=True" in found and "bare rays" in found


def test_cpu_timeline_traces_a_threaded_call(capsys):
    argv = ["--workers", "2", "--vehicles", "20000", "--repeats", "1"]
    assert run_main("benchmarks.cpu_timeline", argv) == 0
    printed = capsys.readouterr().out
    for step in ("prelude", "validate", "cut", "epilogue", "threads in launch"):
        assert step in printed
    # the wrappers are undone, a classmethod as a classmethod
    evaluate_module = importlib.import_module("warp_terrain.evaluate")
    assert evaluate_module.Evaluator._launch_one_kernel.__name__ == "_launch_one_kernel"
    assert isinstance(vars(evaluate_module.Fleet)["from_any"], classmethod)
