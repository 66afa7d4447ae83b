"""Traceable outputs (issue #15 items 5-7): pass-through fleet columns, Parquet provenance and
units, off limits as null, blocked steps by cause, CLI help/version/quiet, pictures."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import warp_terrain as wt
from warp_terrain.bench import random_fleet
from warp_terrain.cli import app

runner = CliRunner()


def _meta(path) -> dict:
    schema = pq.read_schema(path)
    return {
        k.decode().removeprefix("warp_terrain."): json.loads(v)
        for k, v in schema.metadata.items()
        if k.startswith(b"warp_terrain.")
    }


def test_fleet_csv_ids_and_labels_pass_through(tmp_path):
    fleet = pd.DataFrame(
        dict(id=[17, 4, 9], label=["a", "b", "c"], cx=[0.0, 2.0, 500.0], cz=[0.0, 1.0, 0.0],
             heading_deg=[0.0, 90.0, 10.0], length=6.5, width=3.3, clearance=0.45,
             max_pitch_deg=[30.0, np.nan, 20.0])
    )  # fmt: skip
    src, out = tmp_path / "fleet.csv", tmp_path / "out.parquet"
    fleet.to_csv(src, index=False)
    res = runner.invoke(
        app, ["evaluate", "flat_crater", str(src), "--device", "cpu", "-o", str(out)]
    )
    assert res.exit_code == 0, res.output
    df = pd.read_parquet(out)
    assert list(df.columns[:3]) == ["id", "label", "cx"]
    assert df["id"].tolist() == [17, 4, 9] and df["label"].tolist() == ["a", "b", "c"]
    assert list(df["status"]) == ["OK", "OK", "NO_GROUND"]
    # an empty limit cell is off; off limits are written as null, not inf
    assert df["max_pitch_deg"].isna().tolist() == [False, True, False]
    assert df["max_roll_deg"].isna().all()
    table = pq.read_table(out)
    assert table.column("max_roll_deg").null_count == 3
    units = {f.name: (f.metadata or {}).get(b"unit") for f in table.schema}
    assert units["cx"] == b"m" and units["heading_deg"] == b"deg" and units["pitch"] == b"rad"
    assert units["h0"] == b"m" and units["id"] is None and units["status"] is None
    meta = _meta(out)
    assert meta["scene"] == "flat_crater" and re.fullmatch("[0-9a-f]{64}", meta["scene_sha256"])
    assert meta["device"] == "cpu" and meta["version"] == wt.__version__
    assert meta["options"]["samples"] == 16 and meta["options"]["tol"] == pytest.approx(1e-4)


def test_misspelt_vehicle_fields_are_refused_not_carried():
    scene = wt.Scene.load("flat_crater")
    fleet = random_fleet(scene, 4)
    for name, near in (("max_pitch", "max_pitch_deg"), ("heading", "heading_deg"), ("CX", "cx")):
        with pytest.raises(ValueError, match=f"did you mean '{near}'"):
            wt.evaluate(scene, dict(fleet, **{name: 1.0}), device="cpu")
    # the field replaced by a unit-less name (issue #23: 'heading' got "missing heading_deg")
    for name, near in (("heading", "heading_deg"), ("pitch", "max_pitch_deg"),
                       ("roll_deg", "max_roll_deg"), ("length_m", "length")):  # fmt: skip
        renamed = {(name if k == near else k): v for k, v in dict(fleet, **{near: 5.0}).items()}
        with pytest.raises(ValueError, match=rf"'{name}' is not a vehicle field; did you mean "
                                             rf"'{near}' \[(m|deg)\]\?"):  # fmt: skip
            wt.evaluate(scene, renamed, device="cpu")
    table = pd.DataFrame(dict(fleet, label="a", id=np.arange(4), yaw_rate=0.0))
    assert len(wt.evaluate(scene, table, device="cpu")) == 4  # names like no field: carried
    with pytest.raises(ValueError, match="'status' has the name of a result"):
        wt.evaluate(scene, dict(fleet, status=np.zeros(4)), device="cpu")
    with pytest.raises(ValueError, match="'id' must be 1-D of the fleet's length 4"):
        wt.evaluate(scene, dict(fleet, id=np.arange(3)), device="cpu")


def test_random_fleet_file_records_its_seed(tmp_path):
    out = tmp_path / "r.parquet"
    res = runner.invoke(
        app, ["evaluate", "flat_crater", "--random", "50", "--seed", "7", "-o", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert _meta(out)["seed"] == 7


def wall_scene() -> wt.Scene:
    """Flat ground 60 m square with a 2 m high, 2 m thick wall across z in [0, 2]."""
    z = -30.0 + 0.5 * np.arange(121)
    h = np.zeros((121, 121))
    h[(z >= 0) & (z <= 2), :] = 2.0
    return wt.Scene.from_heightmap(h, 0.5, (-30.0, -30.0), name="wall")


def test_blocked_steps_are_counted_by_cause(tmp_path):
    """Route 0 runs into the wall (belly strike), route 1 off the map edge (no ground), route 2
    into the wall with a 1 deg pitch limit (too steep: the nose-up pose at its foot)."""
    r = wt.Routes(
        cx=[0.0, 10.0, -10.0], cz=-10.0, heading_deg=[90.0, 270.0, 90.0], speed=1.0,
        clearance=0.3, max_pitch_deg=[np.inf, np.inf, 1.0],
    )  # fmt: skip
    res = wt.sweep(wall_scene(), r, steps=30, dt=1.0, device="cpu", hull_check=True)
    by_cause = np.stack([res.blocked_belly_strike, res.blocked_no_ground, res.blocked_too_steep])
    assert np.all(res.blocked_steps > 0)
    np.testing.assert_array_equal(by_cause, np.diag(res.blocked_steps))
    s = res.summary()
    total = 100 * res.blocked_steps / res.route_steps
    assert s["blocked_belly_strike_pct"] == pytest.approx(total[0], rel=1e-2)
    assert s["blocked_no_ground_pct"] == pytest.approx(total[1], rel=1e-2)
    res.to_parquet(tmp_path / "s.parquet")
    df = pd.read_parquet(tmp_path / "s.parquet")
    assert df["blocked_too_steep"].tolist() == [0, 0, res.blocked_steps[2]]
    meta = _meta(tmp_path / "s.parquet")
    assert meta["scene"] == "wall" and meta["seed"] == 0 and meta["steps"] == 30
    assert meta["options"]["max_pitch_deg"] == "per route" and meta["options"]["hull_check"]
    assert pq.read_schema(tmp_path / "s.parquet").field("distance").metadata == {b"unit": b"m"}
    assert "blocked" in repr(res) and len(repr(res)) < 200 and "[" not in repr(res)


def test_help_shows_units_and_defaults():
    for cmd, wanted in (
        ("sweep", ("[m/s]", "[deg]", "[s]", "[default: 500]")),
        ("evaluate", ("[m]", "max_pitch_deg")),
    ):
        res = runner.invoke(app, [cmd, "--help"], terminal_width=200)
        assert res.exit_code == 0
        for w in wanted:
            assert w in res.output, (cmd, w, res.output)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "warp_terrain", *args], capture_output=True, text=True, timeout=300
    )


def test_version_and_module_entry_point():
    done = _cli("--version")
    assert done.returncode == 0 and done.stdout.startswith(f"warp-terrain {wt.__version__}")


def test_warp_lines_and_progress_bars_only_when_asked(tmp_path):
    args = ["sweep", "--scene", "flat_crater", "--routes", "20", "--steps", "10", "--no-png"]
    quiet = _cli(*args, "--out", str(tmp_path / "a"))
    assert quiet.returncode == 0, quiet.stderr
    text = quiet.stdout + quiet.stderr
    assert "Warp" not in text and "Module" not in text  # no banner, CUDA warning or loads
    assert "\r" not in text and "route-step/s" not in text  # no bar off a terminal
    assert "belly strike" in text and "no ground" in text  # blocked steps by cause
    loud = _cli("--verbose", *args, "--out", str(tmp_path / "b"))
    assert loud.returncode == 0 and "Warp " in loud.stdout + loud.stderr


def test_pictures_are_true_top_views_from_the_projects_rays(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from warp_terrain import plot
    from warp_terrain.scene import surface_mesh
    from warp_terrain.sweep_plot import sweep_png

    def no_numpy_caster(*a, **k):
        raise AssertionError("pictures must use wt.ray_heights")

    monkeypatch.setattr(surface_mesh, "DownRays", no_numpy_caster)
    scene = wt.Scene.load("flat_crater")
    xs, zs, H = plot.sample_heights(scene, resolution=40)
    gx, gz = np.meshgrid(xs, zs)
    want = wt.ray_heights(scene, np.stack([gx.ravel(), gz.ravel()], 1), device="cpu")
    np.testing.assert_array_equal(H.ravel(), want)
    ax = Figure().add_subplot()
    plot.draw_terrain(ax, scene, resolution=40)
    (x0, z0), (x1, z1) = scene.bounds
    assert ax.get_xlim() == (x0, x1) and ax.get_ylim() == (z1, z0)  # z down the page
    routes = wt.Routes.random(scene, 2000, seed=1, heading_noise_deg=2, block_turn_deg=45)
    res = wt.sweep(scene, routes, steps=40, dt=0.2, device="cpu", record_every=5)
    sweep_png(scene, res, tmp_path / "s.png")
    plot.scene_png(scene, tmp_path / "scene.png")
    for name in ("s.png", "scene.png"):
        assert 10_000 < (tmp_path / name).stat().st_size < 1_000_000


# -- issue #23 item 5: Warp quiet in the API too; messages printed as they are -----------------

API_SCRIPT = """
import numpy as np
import warp_terrain as wt
scene = wt.Scene.load("flat_crater")
fleet = dict(cx=[0.0, 3.0], cz=[0.0, 1.0], heading_deg=0.0, length=6.5, width=3.3, clearance=0.45)
wt.evaluate(scene, fleet, device=None)
wt.ray_heights(scene, np.zeros((2, 2)))
"""


def _python(script: str, **env: str) -> subprocess.CompletedProcess:
    import os

    environ = {k: v for k, v in os.environ.items() if k != "WARP_TERRAIN_VERBOSE"}
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, env={**environ, **env})  # fmt: skip


def test_the_api_prints_nothing_unless_asked():
    quiet = _python(API_SCRIPT)
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stdout == "" and quiet.stderr == ""  # no banner, module loads, CUDA warning
    loud = _python(API_SCRIPT, WARP_TERRAIN_VERBOSE="1")
    assert loud.returncode == 0, loud.stderr
    assert "Warp " in loud.stdout + loud.stderr and "Module " in loud.stdout + loud.stderr


def test_a_log_level_set_before_import_is_kept():
    script = "import warp as wp\nwp.config.log_level = wp.LOG_DEBUG\nimport warp_terrain\n"
    done = _python(script + "print(wp.config.log_level == wp.LOG_DEBUG)")
    # (Warp's own debug lines, asked for, may come first: e.g. the import's kernel overloads)
    assert done.stdout.strip().splitlines()[-1] == "True", done.stdout + done.stderr


def test_bracketed_text_is_printed_intact(tmp_path):
    """rich markup would eat "[ms]", "[deg]" and any bracketed file name (issue #23)."""
    res = runner.invoke(app, ["bench", "--device", "cpu", "--scene", "flat_crater", "--rays",
                              "1000", "--vehicles", "1000", "--repeats", "1"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "median [ms]" in res.output
    res = runner.invoke(app, ["evaluate", "[red]scene[/red].toml", "--random", "3"])
    assert res.exit_code == 2 and "[red]scene[/red].toml" in res.output, res.output
    res = runner.invoke(app, ["scene", "show", "flat_crater"])
    assert "bounds x [m]" in res.output and "\\[" not in res.output
    fleet = tmp_path / "fleet.csv"
    fleet.write_text("cx,cz,heading_deg,length,width,clearance,max_pitch\n0,0,0,6.5,3.3,0.45,20\n")
    res = runner.invoke(app, ["evaluate", "flat_crater", str(fleet), "--device", "cpu"])
    assert res.exit_code == 2 and "did you mean 'max_pitch_deg' [deg]?" in res.output, res.output
