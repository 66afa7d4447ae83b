"""The host data model (#14): one options object per call, one table of outputs, one schedule
interface, and packages without import cycles."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from warp_terrain.kernels.evaluate import Outputs
from warp_terrain.kernels.ground import TableOptions as KernelTableOptions

import warp_terrain as wt
from warp_terrain.bench import random_fleet
from warp_terrain.options import EvaluateOptions, SweepOptions, TableOptions
from warp_terrain.result import OUTPUTS, RESULT_UNITS
from warp_terrain.schedules import MultiPass, OneKernel

PACKAGE = Path(wt.__file__).parent


def test_outputs_table_is_the_kernels_outputs_struct():
    """Result, DeviceResult, the table columns and units all come from OUTPUTS, whose names
    and dtypes are the kernels' Outputs struct's, in order."""
    kernel = {k: v.type.dtype for k, v in Outputs.vars.items()}
    assert list(kernel) == [o.name for o in OUTPUTS]
    assert all(kernel[o.name] == o.warp_dtype for o in OUTPUTS)
    assert [f.name for f in dataclasses.fields(wt.Result)] == [*kernel, "provenance"]
    assert [f.name for f in dataclasses.fields(wt.DeviceResult)] == list(kernel)
    empty = wt.Result.empty(3)
    assert empty.heights.shape == (3, 4) and empty.rays.dtype == np.int32
    assert list(RESULT_UNITS)[:5] == ["h0", "h1", "h2", "h3", "y"]
    assert RESULT_UNITS["pitch"] == "rad" and RESULT_UNITS["status"] is None
    assert "rays: (V,) int32 vertical rays" in wt.Result.__doc__


def test_table_columns_follow_the_outputs_table():
    scene = wt.Scene.load("flat_ridge")
    fleet = wt.Fleet.from_any(random_fleet(scene, 50, seed=1))
    df = wt.evaluate(scene, fleet, device="cpu").to_pandas(fleet)
    assert list(df.columns)[-len(RESULT_UNITS) :] == list(RESULT_UNITS)
    assert str(df["status"].dtype) == "category" and str(df["branch"].dtype) == "category"


def test_kernel_struct_is_filled_by_name():
    struct = TableOptions(samples=5, tol=0.25, hull_check=True, hull_grid=3).kernel_struct()
    assert (struct.samples, struct.tol, struct.hull_grid) == (5, 0.25, 3)
    assert TableOptions(hull_grid=3).kernel_struct().hull_grid == 0  # hull check off
    # every kernel field is an option of that name, or the property first_object (per class)
    names = {f.name for f in dataclasses.fields(TableOptions)} | {"first_object"}
    assert set(KernelTableOptions.vars) <= names
    assert isinstance(TableOptions.first_object, property)


def test_options_are_frozen_and_checked_once():
    o = EvaluateOptions(samples=np.int64(8), tol=np.float32(0.5))
    assert type(o.samples) is int and type(o.tol) is float
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.samples = 4
    with pytest.raises(ValueError, match=r"samples must be an integer in \[1, 4,096\]"):
        EvaluateOptions(samples=5000)
    with pytest.raises(TypeError, match="sort must be True or False or None"):
        EvaluateOptions(sort=1)
    with pytest.raises(ValueError, match="bvh must be one of"):
        EvaluateOptions(bvh="octree")
    with pytest.raises(ValueError, match="record_every=9 is more than steps=3"):
        SweepOptions(steps=3, dt=0.1, record_every=9)
    # equal keys for options the kernels cannot tell apart (hull_grid without the hull check)
    assert EvaluateOptions(hull_grid=3).key() == EvaluateOptions(hull_grid=9).key()


def test_options_object_or_keywords_not_both():
    scene = wt.Scene.load("flat_ridge")
    fleet = random_fleet(scene, 200, seed=2)
    by_keywords = wt.evaluate(scene, fleet, device="cpu", samples=5, hull_check=True)
    options = EvaluateOptions(samples=5, hull_check=True)
    by_object = wt.evaluate(scene, fleet, device="cpu", options=options)
    np.testing.assert_array_equal(by_object.heights, by_keywords.heights)
    assert by_object.provenance["options"] == by_keywords.provenance["options"]
    with pytest.raises(TypeError, match=r"not both: \['tol'\]"):
        wt.evaluate(scene, fleet, device="cpu", options=options, tol=0.5)
    with pytest.raises(TypeError, match="EvaluateOptions"):
        wt.evaluate(scene, fleet, device="cpu", options=TableOptions())
    routes = wt.Routes(cx=[0.0, 5.0], cz=0.0)
    a = wt.sweep(scene, routes, steps=4, dt=0.2, device="cpu", samples=5)
    b = wt.sweep(scene, routes, device="cpu", options=SweepOptions(steps=4, dt=0.2, samples=5))
    np.testing.assert_array_equal(a.final_cx, b.final_cx)
    assert a.provenance["options"] == b.provenance["options"]
    with pytest.raises(TypeError, match="sweep needs dt"):
        wt.sweep(scene, routes, steps=4, device="cpu")


def test_schedule_is_a_constructor_argument():
    scene = wt.Scene.load("ridge_and_crater")
    assert isinstance(wt.Evaluator(scene, device="cpu").schedule, OneKernel)
    ev = wt.Evaluator(scene, device="cpu", multipass=True)
    assert isinstance(ev.schedule, MultiPass) and ev.schedule.wait_for_count  # the CPU's
    queued = wt.Evaluator(scene, device="cpu", schedule=MultiPass(wait_for_count=False))
    assert queued.multipass and queued.provenance()["options"]["multipass"] is True
    with pytest.raises(ValueError, match="contradicts"):
        wt.Evaluator(scene, device="cpu", multipass=False, schedule=MultiPass(True))
    with pytest.raises(TypeError, match="schedule must be"):
        wt.Evaluator(scene, device="cpu", schedule="multipass")
    fleet = random_fleet(scene, 3000, seed=5)
    np.testing.assert_array_equal(
        queued.evaluate(fleet).heights, wt.evaluate(scene, fleet, device="cpu").heights
    )


#: Where each part of the package lives: the kernels sit beside warp_terrain/ in a source
#: checkout (warp_terrain/__init__.py adds them to its path) and inside it in a wheel.
SOURCES = {"warp_terrain.kernels": Path(wt.kernels.__file__).parent, "warp_terrain": PACKAGE}


def module_name(path: Path) -> str:
    """The dotted module name of a file of the package (``__init__.py`` names its package)."""
    for prefix, root in SOURCES.items():  # the kernels first: in a wheel they are under PACKAGE
        if path.is_relative_to(root):
            rel = path.relative_to(root).with_suffix("").parts
            return ".".join((prefix, *(rel[:-1] if rel[-1] == "__init__" else rel)))
    raise ValueError(f"{path} is not in the package")


def is_module(name: str) -> bool:
    """Whether the dotted ``name`` is a module or package of the source tree."""
    for prefix, root in SOURCES.items():
        if name == prefix or name.startswith(prefix + "."):
            base = root.joinpath(*name[len(prefix) :].split(".")[1:])
            return base.is_dir() or base.with_suffix(".py").is_file()
    return False


def module_imports(path: Path) -> set[tuple[str, int]]:
    """The warp_terrain modules ``path`` imports, as (module, line), at any depth: module
    level, inside functions and methods, relative and absolute, ``from . import x`` naming
    the module ``x``, the package face ``warp_terrain`` included."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # `from . import x` may name a module x rather than a name of the package
            subs = [f"{target}.{a.name}" for a in node.names]
            targets = [t for t in subs if is_module(t)] or [target]
        else:
            continue
        for t in targets:
            if (t == "warp_terrain" or t.startswith("warp_terrain.")) and t != name:
                found.add((t, node.lineno))
    return found


def import_graph() -> dict[str, dict[str, int]]:
    """Each module of the package, the kernels included, to the package's modules it imports
    at any depth, with the line of one such import."""
    paths = {p for root in SOURCES.values() for p in root.rglob("*.py")}
    return {module_name(p): dict(sorted(module_imports(p))) for p in sorted(paths)}


def find_cycle(graph: dict[str, dict[str, int]]) -> list[str] | None:
    """One import cycle of ``graph`` as a list of modules (first == last), or None."""
    state: dict[str, int] = {}

    def visit(m: str, stack: list[str]) -> list[str] | None:
        if state.get(m) == 1:
            return [*stack[stack.index(m) :], m]
        if state.get(m) == 2 or m not in graph:
            return None
        state[m] = 1
        for n in sorted(graph[m]):
            cycle = visit(n, [*stack, m])
            if cycle:
                return cycle
        state[m] = 2
        return None

    for m in sorted(graph):
        cycle = visit(m, [])
        if cycle:
            return cycle
    return None


def test_find_cycle_finds_one():
    """The checker itself: it reports a cycle through a function-level import."""
    assert find_cycle({"a": {"b": 1}, "b": {"c": 3}, "c": {"a": 9}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b": 1}, "b": {"c": 3}, "c": {}}) is None


def test_no_import_cycles():
    """Imports among warp_terrain's modules form no cycle, counting imports inside functions
    and methods and the package face itself (nothing below ``warp_terrain/__init__.py``
    imports it). The sweep package and the Ray engine, the CLI modules and their app, the
    scene and its files, the fleet and its results used to."""
    graph = import_graph()
    assert "warp_terrain.sweep.local" in graph["warp_terrain.distributed"]
    assert "warp_terrain.scene" in graph["warp_terrain"]
    assert "warp_terrain.enums" in graph["warp_terrain.kernels.tables"]
    assert "warp_terrain.kernels.ground" in graph["warp_terrain.options"]  # inside a method
    cycle = find_cycle(graph)
    if cycle:
        hops = [f"{a} (line {graph[a][b]})" for a, b in zip(cycle, cycle[1:], strict=False)]
        raise AssertionError("import cycle: " + " -> ".join([*hops, cycle[-1]]))


def imported_by(graph: dict[str, dict[str, int]], module: str) -> set[str]:
    """Every module ``module`` imports, directly or through others (any depth, any place)."""
    seen: set[str] = set()
    todo = [module]
    while todo:
        for n in graph.get(todo.pop(), {}):
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


#: The scene package's layers, bottom first (issue #22): a module imports only modules of its
#: own layer or below (within a layer the no-cycle test orders them).
#: A kind's module (``feature_*.py``, ``surface_*.py``) joins the bottom layer by its name.
SCENE_LAYERS = (
    # the frame, the limits and grid geometry, the kinds' one table (and the kinds)
    {"frame", "limits", "fields", "footprint", "grid", "kinds", "objects"},
    {"model"},
    {"build", "bundled", "io"},  # builders and files, above the model
)  # fmt: skip
KIND_PREFIXES = ("feature_", "surface_")
#: What the scene package may import from the rest of warp_terrain (beside the kernels): the
#: objects package is the scene's objects' records, files and packing (``scene/objects.py``).
SCENE_OUTSIDE = {
    "warp_terrain.checks", "warp_terrain.enums", "warp_terrain.gis", "warp_terrain.objects",
    "warp_terrain.objects.records", "warp_terrain.objects.pack", "warp_terrain.objects.io",
}  # fmt: skip


def scene_layer(module: str) -> int:
    """The layer index of a module of ``warp_terrain.scene`` (the face: above them all)."""
    if module == "warp_terrain.scene":
        return len(SCENE_LAYERS)
    short = module.removeprefix("warp_terrain.scene.")
    if short.startswith(KIND_PREFIXES):
        return 0
    return next(i for i, layer in enumerate(SCENE_LAYERS) if short in layer)


def test_scene_layers_cover_the_package():
    """Every module of warp_terrain/scene/ has its layer (a new kind module joins one)."""
    on_disk = {p.stem for p in (PACKAGE / "scene").glob("*.py")} - {"__init__"}
    kinds = {m for m in on_disk if m.startswith(KIND_PREFIXES)}
    assert {"feature_ridge", "feature_crater", "surface_mesh", "surface_grid"} <= kinds
    assert on_disk - kinds == set().union(*SCENE_LAYERS)


def test_arrows_run_one_way():
    """The scene package's arrows run one way (issue #22): the kinds and the frame at the
    bottom import nothing above them, the model never reaches its builders or files (nor the
    face, nor device code), the builders and I/O sit above the model and the face above all;
    the scene package reaches nothing of the package but the checks, enums, GIS frames and
    kernels. Beside it: the outputs table and the GIS frames sit below the fleet; the Ray
    engine below sweep()."""
    graph = import_graph()
    scene = {m for m in graph if m == "warp_terrain.scene" or m.startswith("warp_terrain.scene.")}
    for m in sorted(scene):
        for n in imported_by(graph, m) & scene:
            assert scene_layer(n) <= scene_layer(m), f"{m} (layer {scene_layer(m)}) reaches {n}"
        outside = imported_by(graph, m) - scene
        assert all(n in SCENE_OUTSIDE or n.startswith("warp_terrain.kernels") for n in outside), (
            m,
            outside - SCENE_OUTSIDE,
        )
    below_model = imported_by(graph, "warp_terrain.scene.model")
    assert not below_model & {
        "warp_terrain.scene",
        "warp_terrain.scene.build",
        "warp_terrain.scene.io",
        "warp_terrain.scene.bundled",
        "warp_terrain.device_scene",
    }, below_model
    for bottom in (
        "frame",
        "limits",
        "fields",
        "footprint",
    ):  # the very bottom: nothing of the scene
        assert not imported_by(graph, f"warp_terrain.scene.{bottom}") & scene
    # each feature kind stands alone: no feature module reaches another, nor the table
    kinds = {m for m in scene if m.startswith("warp_terrain.scene.feature_")}
    for k in kinds:
        assert not imported_by(graph, k) & (kinds | {"warp_terrain.scene.kinds"}) - {k}
    assert kinds <= imported_by(graph, "warp_terrain.scene.kinds")
    # the kernels' one dispatch reaches every kind's kernel module; nothing below it does
    kernel_kinds = {"ridge", "crater", "culvert"}
    assert {f"warp_terrain.kernels.{k}" for k in kernel_kinds} <= imported_by(
        graph, "warp_terrain.kernels.kinds"
    )
    for low in ("features", "ground", "tables", "heightfield"):
        assert "warp_terrain.kernels.kinds" not in imported_by(graph, f"warp_terrain.kernels.{low}")
    assert "warp_terrain.scene.model" in imported_by(graph, "warp_terrain.scene.build")
    assert "warp_terrain.scene.build" in imported_by(graph, "warp_terrain.scene.io")
    assert "warp_terrain.scene.io" in imported_by(graph, "warp_terrain.scene")
    assert "warp_terrain.fleet" not in imported_by(graph, "warp_terrain.outputs")
    assert "warp_terrain.fleet" not in imported_by(graph, "warp_terrain.gis")
    assert "warp_terrain.sweep.api" not in imported_by(graph, "warp_terrain.distributed")
    assert not any("warp_terrain" in imported_by(graph, m) for m in graph if m != "warp_terrain")


def test_arrow_checker_finds_a_wrong_way_import():
    """The layer rule itself: the model reaching the I/O module breaks it."""
    graph = {"warp_terrain.scene.model": {"warp_terrain.scene.io": 1}, "warp_terrain.scene.io": {}}
    m, n = "warp_terrain.scene.model", "warp_terrain.scene.io"
    assert n in imported_by(graph, m) and scene_layer(n) > scene_layer(m)


def test_scene_face_is_the_model_with_its_entry_points():
    """wt.Scene is a SceneModel whose constructors build the face class itself (so a loaded
    scene has save_toml/export), and the frame's names are importable from the face."""
    from warp_terrain import scene as scene_module
    from warp_terrain.scene.frame import CoordinatePrecisionWarning
    from warp_terrain.scene.model import SceneModel

    s = wt.Scene.load("flat_ridge")
    assert type(s) is wt.Scene and isinstance(s, SceneModel)
    flat = wt.Scene.from_heightmap(np.zeros((3, 3)), 1.0)
    assert type(flat) is wt.Scene and type(flat.with_ray_backend("mesh")) is wt.Scene
    assert scene_module.CoordinatePrecisionWarning is CoordinatePrecisionWarning
    assert "local_origin" in wt.Scene.__doc__


def test_one_default_tank():
    """Routes, routes at random and the map command take their vehicle size from
    ``fleet.DEFAULT_TANK`` (#22: the map's default was 6.9 x 3.4 m, the routes' 7.0 x 3.5 m)."""
    import inspect

    from typer.testing import CliRunner

    from warp_terrain.cli import app
    from warp_terrain.fleet import DEFAULT_TANK
    from warp_terrain.sweep import Routes

    for fn in (Routes, Routes.random):
        params = inspect.signature(fn).parameters
        assert {k: params[k].default for k in DEFAULT_TANK} == DEFAULT_TANK, fn
    lines = CliRunner().invoke(app, ["map", "--help"], terminal_width=200).output.splitlines()
    for k, v in DEFAULT_TANK.items():
        (line,) = [t for t in lines if t.strip().startswith(f"--{k} ")]
        assert line.rstrip().endswith(f"[default: {v}]"), line


def test_every_package_is_in_the_wheel():
    """pyproject.toml lists every package of the source tree (a missing one, such as the
    scene package once, would leave the wheel without its modules)."""
    pyproject = PACKAGE.parent / "pyproject.toml"
    if not pyproject.is_file():
        pytest.skip("not a source checkout")
    tomllib = pytest.importorskip("tomllib")
    listed = set(tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["packages"])
    found = {
        "warp_terrain." + ".".join(p.parent.relative_to(PACKAGE).parts)
        if p.parent != PACKAGE
        else "warp_terrain"
        for p in PACKAGE.rglob("__init__.py")
    }
    assert found <= listed, found - listed
