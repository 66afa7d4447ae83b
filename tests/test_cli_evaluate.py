"""`warp-terrain evaluate` and `warp-terrain bench` through typer's CliRunner."""

from __future__ import annotations

import numpy as np
import pandas as pd
from typer.testing import CliRunner

from warp_terrain.cli import app

runner = CliRunner()


def test_evaluate_random_fleet_writes_parquet(tmp_path):
    out = tmp_path / "r.parquet"
    res = runner.invoke(
        app, ["evaluate", "flat_crater", "--random", "500", "--seed", "3", "--device", "cpu",
              "-o", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    df = pd.read_parquet(out)
    assert len(df) == 500 and {"cx", "h0", "status", "branch"} <= set(df.columns)
    assert "OK" in res.output


def test_evaluate_fleet_csv(tmp_path):
    fleet = pd.DataFrame(
        dict(cx=[0.0, 2.0, 500.0], cz=[0.0, 1.0, 0.0], heading_deg=[0.0, 90.0, 10.0],
             length=6.5, width=3.3, clearance=0.45)
    )  # fmt: skip
    src, out = tmp_path / "fleet.csv", tmp_path / "out.csv"
    fleet.to_csv(src, index=False)
    res = runner.invoke(
        app, ["evaluate", "flat_crater", str(src), "--device", "cpu", "-o", str(out)]
    )
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out)
    assert list(df["status"]) == ["OK", "OK", "NO_GROUND"]
    assert np.isnan(df["h0"].iloc[2])


def test_evaluate_bad_input_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.csv"
    pd.DataFrame(dict(cx=[0.0], cz=[0.0], heading_deg=[float("nan")], length=6.0, width=3.0,
                      clearance=0.4)).to_csv(bad, index=False)  # fmt: skip
    cases = [
        (["evaluate", "flat_crater", str(bad)], "heading_deg"),
        (["evaluate", "flat_crater"], "either a FLEET file or --random"),
        (["evaluate", "no_such_scene", "--random", "5"], "no_such_scene"),
        (["evaluate", "flat_crater", "--random", "0"], "--random"),
        (["evaluate", "flat_crater", str(tmp_path / "missing.csv")], "does not exist"),
        (["evaluate", "flat_crater", "--random", "5", "-o", str(tmp_path / "x.txt")], ".parquet"),
        (["evaluate", "flat_crater", "--random", "5", "--device", "tpu"], "device"),
    ]
    for args, message in cases:
        res = runner.invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        assert message in res.output.replace("\n", ""), (args, res.output)


def test_bench_prints_rates():
    res = runner.invoke(
        app, ["bench", "--device", "cpu", "--scene", "flat_crater", "--rays", "20000",
              "--vehicles", "5000", "--repeats", "2"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "rays/s" in res.output and "vehicles/s" in res.output
    # each row says how rays were answered: a heightfield scene has no BVH (issue #23)
    assert res.output.count("rays=heightfield") == 3 and "bvh=" not in res.output
    assert "heightfield build" in res.output and "BVH build" not in res.output
    mesh = runner.invoke(
        app, ["--rays", "mesh", "bench", "--device", "cpu", "--scene", "flat_crater", "--rays",
              "2000", "--vehicles", "500", "--repeats", "1"],
    )  # fmt: skip
    assert mesh.output.count("bvh=sah") == 3 and "BVH build" in mesh.output, mesh.output
    assert runner.invoke(app, ["bench", "--rays", "0"]).exit_code == 2
