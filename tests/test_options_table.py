"""Options once (issue #22 item 2): the options dataclasses' fields are the one table that the
CLI flags, their help and the public functions' keyword shortcuts come from."""

from __future__ import annotations

import dataclasses
import inspect
import json
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import warp_terrain as wt
from warp_terrain.cli import app
from warp_terrain.distributed import sweep_ray
from warp_terrain.options import EvaluateOptions, SweepOptions, TableOptions, option_help

runner = CliRunner()

#: Each command and the options class whose every field it has a flag for.
COMMANDS = {"evaluate": EvaluateOptions, "bench": TableOptions, "map": TableOptions,
            "sweep": SweepOptions}  # fmt: skip

#: A valid value other than the default, for every field.
OTHER = dict(samples=2, tol=0.25, hull_check=True, hull_grid=2, sort=True, bvh="median",
             multipass=True, steps=7, dt=0.3, seed=5, record_every=7, workers=1, chunk_steps=3,
             chunk_routes=8, max_record_bytes=10**6, interact=True)  # fmt: skip

#: A value each field refuses.
BAD = dict(samples=0, tol=-1.0, hull_grid=65, bvh="bogus", steps=2**31, dt=0.0, seed=None,
           record_every=-1, workers=0, chunk_steps=0, chunk_routes=0, max_record_bytes=-1)  # fmt: skip

#: The sweep command's own defaults (``SweepOptions`` needs steps and dt).
SWEEP_DEFAULTS = dict(steps=500, dt=0.2, record_every=10)


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def flag_args(values: dict) -> list[str]:
    """Command-line arguments setting ``values`` by field name."""
    args = []
    for name, v in values.items():
        if isinstance(v, bool):
            args.append(flag(name) if v else "--no-" + flag(name)[2:])
        else:
            args += [flag(name), str(v)]
    return args


def fields_of(cls) -> list[dataclasses.Field]:
    return list(dataclasses.fields(cls))


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_a_flag_per_field_with_its_unit_and_limits(command):
    res = runner.invoke(app, [command, "--help"], terminal_width=1000)
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    for f in fields_of(COMMANDS[command]):
        assert flag(f.name) in text, (command, f.name)
        assert option_help(f) in text, (command, f.name, option_help(f))
        if f.metadata["unit"]:
            assert f"[{f.metadata['unit']}]" in option_help(f)
    assert "[m]" in text  # tol's unit, in every command


def test_help_names_unit_and_limits():
    # the table's words, checked once by hand (the generated help above repeats them)
    field = {f.name: f for f in fields_of(SweepOptions)}
    assert option_help(field["tol"]).endswith("[m]; a finite number >= 0")
    assert option_help(field["samples"]).endswith("an integer in [1, 4,096]")
    assert option_help(field["dt"]).endswith("[s]; a finite number > 0")
    assert option_help(field["max_record_bytes"]).endswith("[bytes]; an integer >= 0")
    bvh = next(f for f in fields_of(EvaluateOptions) if f.name == "bvh")
    assert "sah" in option_help(bvh) and "lbvh" in option_help(bvh)


def _spy(monkeypatch, module: str, name: str, seen: list) -> None:
    """Record the keyword arguments of ``module.name`` on each call (and make the call)."""
    mod = sys.modules[module]
    real = getattr(mod, name)

    def spy(*args, **kwargs):
        seen.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(mod, name, spy)


def _options_meta(path) -> dict:
    return json.loads(pq.read_schema(path).metadata[b"warp_terrain.options"])


def test_evaluate_flags_reach_the_kernels(tmp_path):
    values = {f.name: OTHER[f.name] for f in fields_of(EvaluateOptions)}
    out = tmp_path / "e.parquet"
    base = ["evaluate", "ridge_and_crater", "--random", "300", "--device", "cpu", "-o", str(out)]
    res = runner.invoke(app, base + flag_args(values))
    assert res.exit_code == 0, res.output
    meta = _options_meta(out)
    assert {k: meta[k] for k in ("samples", "tol", "hull_check", "hull_grid", "multipass")} == {
        k: values[k] for k in ("samples", "tol", "hull_check", "hull_grid", "multipass")
    }
    # what the kernels did: fewer obstruction samples and a larger hull lattice change the
    # rays each vehicle cast
    rays = {}
    for name, extra in (("default", []), ("samples", ["--samples", "2"]),
                        ("hull", ["--hull-check", "--hull-grid", "3"])):  # fmt: skip
        path = tmp_path / f"{name}.parquet"
        base[-1] = str(path)
        assert runner.invoke(app, base + extra).exit_code == 0
        rays[name] = pq.read_table(path).column("rays").to_numpy().astype(np.int64)
    assert rays["samples"].sum() < rays["default"].sum()
    # hull_grid² more rays a vehicle the hull check reaches (none for one illegal before it)
    more = rays["hull"] - rays["default"]
    assert set(np.unique(more)) <= {0, 9} and (more == 9).mean() > 0.5, np.unique(more)


def _seen_options(seen: list):
    """The options object of the last spied call."""
    return seen[-1]["options"]


def test_evaluate_passes_one_options_object(tmp_path, monkeypatch):
    seen = []
    mod = sys.modules["warp_terrain.evaluate"]
    real = mod.cached_evaluator

    def spy(scene, device, options):
        seen.append(options)
        return real(scene, device, options)

    monkeypatch.setattr(mod, "cached_evaluator", spy)
    values = {f.name: OTHER[f.name] for f in fields_of(EvaluateOptions)}
    args = ["evaluate", "flat_crater", "--random", "50", "--device", "cpu"]
    res = runner.invoke(app, args + ["-o", str(tmp_path / "e.parquet")] + flag_args(values))
    assert res.exit_code == 0, res.output
    assert seen == [EvaluateOptions(**values)]


def test_map_flags_reach_mobility_map(tmp_path, monkeypatch):
    seen = []
    _spy(monkeypatch, "warp_terrain.mobility", "mobility_map", seen)
    values = {f.name: OTHER[f.name] for f in fields_of(TableOptions)}
    args = ["map", "flat_crater", "--cell", "6", "--headings", "2", "--device", "cpu",
            "--no-png", "--no-progress", "--out", str(tmp_path)]  # fmt: skip
    res = runner.invoke(app, args + flag_args(values))
    assert res.exit_code == 0, res.output
    assert _seen_options(seen) == TableOptions(**values)
    meta = _options_meta(tmp_path / "map_summary.parquet")
    assert {k: meta[k] for k in values} == values


def test_sweep_flags_reach_the_sweep(tmp_path, monkeypatch):
    seen = []
    _spy(monkeypatch, "warp_terrain.sweep", "sweep", seen)
    values = {f.name: OTHER[f.name] for f in fields_of(SweepOptions)}
    # 4 routes: as many as fit apart (--interact) in flat_crater's 20 x 20 m of random starts
    args = ["sweep", "--scene", "flat_crater", "--routes", "4", "--device", "cpu",
            "--no-png", "--no-progress", "--out", str(tmp_path)]  # fmt: skip
    res = runner.invoke(app, args + flag_args(values))
    assert res.exit_code == 0, res.output
    assert _seen_options(seen) == SweepOptions(**values)
    meta = _options_meta(tmp_path / "sweep.parquet")
    kernel = ("samples", "tol", "hull_check", "hull_grid", "steps", "dt", "record_every")
    assert {k: meta[k] for k in kernel} == {k: values[k] for k in kernel}
    assert json.loads(pq.read_schema(tmp_path / "sweep.parquet").metadata[b"warp_terrain.seed"])
    # the recorded trajectory follows --steps and --record-every
    assert pq.read_table(tmp_path / "sweep.parquet").num_rows == 4


def test_bench_flags_reach_its_evaluator(monkeypatch):
    seen = []
    _spy(monkeypatch, "warp_terrain.bench", "bench_evaluate", seen)
    values = {f.name: OTHER[f.name] for f in fields_of(TableOptions)}
    args = ["bench", "--device", "cpu", "--scene", "flat_crater", "--rays", "1000",
            "--vehicles", "200", "--repeats", "1"]  # fmt: skip
    res = runner.invoke(app, args + flag_args(values), terminal_width=1000)
    assert res.exit_code == 0, res.output
    assert _seen_options(seen) == TableOptions(**values)
    words = res.output.split()
    assert words.count("K=2,") == 2 and words.count("hull_grid=2,") == 2, res.output


def _message(cls, name: str, value) -> str:
    """The options' own message for ``name=value``."""
    base = SWEEP_DEFAULTS if cls is SweepOptions else {}
    with pytest.raises((ValueError, TypeError)) as e:
        cls(**{**base, name: value})
    return str(e.value)


@pytest.mark.parametrize("command", COMMANDS)
def test_bad_flag_values_give_the_options_message(command, tmp_path):
    cls = COMMANDS[command]
    lead = {"evaluate": ["evaluate", "flat_crater", "--random", "5", "-o",
                         str(tmp_path / "e.parquet")],
            "bench": ["bench", "--scene", "flat_crater"],
            "map": ["map", "flat_crater", "--out", str(tmp_path)],
            "sweep": ["sweep", "--scene", "flat_crater", "--out", str(tmp_path)]}[command]  # fmt: skip
    checked = 0
    for f in fields_of(cls):
        if f.name not in BAD or BAD[f.name] is None:
            continue
        if command == "sweep" and f.name in ("steps", "record_every"):
            continue  # the command's own checks of these name the flag (--steps, ...)
        res = runner.invoke(app, lead + [flag(f.name), str(BAD[f.name])])
        assert res.exit_code == 2, (command, f.name, res.output)
        text = " ".join(res.output.split())
        assert _message(cls, f.name, BAD[f.name]) in text, (command, f.name, res.output)
        checked += 1
    assert checked >= 3


#: Each public function with keyword shortcuts, the options class they build and where its
#: arguments are documented.
PUBLIC = [
    (wt.evaluate, EvaluateOptions, wt.evaluate),
    (wt.evaluate_device, EvaluateOptions, wt.evaluate_device),
    (wt.Evaluator.__init__, EvaluateOptions, wt.Evaluator),
    (wt.mobility_map, TableOptions, wt.mobility_map),
    (wt.sweep, SweepOptions, wt.sweep),
    (sweep_ray, SweepOptions, wt.sweep),  # "Arguments as for sweep"
]


@pytest.mark.parametrize("fn, cls, doc", PUBLIC, ids=lambda x: getattr(x, "__qualname__", ""))
def test_public_keywords_are_the_options_fields(fn, cls, doc):
    params = inspect.signature(fn).parameters
    assert params["options"].default is None
    for f in fields_of(cls):
        p = params.get(f.name)
        assert p is not None and p.kind is p.KEYWORD_ONLY, (fn.__qualname__, f.name)
        default = None if f.default is dataclasses.MISSING else f.default
        assert p.default == default and type(p.default) is type(default), (fn, f.name)
        assert f.name in inspect.getdoc(doc), (fn.__qualname__, f.name, "not documented")
    # and no table option of another class crept in
    others = {f.name for c in (EvaluateOptions, SweepOptions) for f in fields_of(c)}
    own = {f.name for f in fields_of(cls)}
    extra = (others - own) & set(params)
    allowed = {"workers"}  # evaluate's and mobility_map's CPU threads (not a table option)
    assert extra <= allowed, (fn.__qualname__, extra)


def test_mobility_map_options_equals_keywords():
    scene = wt.Scene.load("flat_crater")
    v = wt.Vehicle(6.9, 3.4, 0.45)
    kw = dict(samples=3, tol=0.01, hull_check=True, hull_grid=2)
    common = dict(cell=6.0, headings=4, device="cpu")
    by_kw = wt.mobility_map(scene, v, **common, **kw)
    by_obj = wt.mobility_map(scene, v, **common, options=TableOptions(**kw))
    default = wt.mobility_map(scene, v, **common)
    for name, layer in by_kw.layers().items():
        np.testing.assert_array_equal(layer, by_obj.layers()[name], err_msg=name)
    assert by_kw.provenance["options"] == by_obj.provenance["options"]
    assert by_obj.provenance["options"]["hull_grid"] == 2
    assert default.provenance["options"]["samples"] == 16
    with pytest.raises(TypeError, match="not both"):
        wt.mobility_map(scene, v, **common, samples=3, options=TableOptions())
    with pytest.raises(TypeError, match="TableOptions"):
        wt.mobility_map(scene, v, **common, options=dict(samples=3))


def test_option_flags_refuses_a_name_that_is_no_field():
    from warp_terrain.cli.common import option_flags

    with pytest.raises(ValueError, match="stepz"):
        option_flags(SweepOptions, defaults={"stepz": 5})
