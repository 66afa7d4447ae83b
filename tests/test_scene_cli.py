"""``warp-terrain scene list | show | export`` through typer's CliRunner."""

import matplotlib.image as mpimg
import numpy as np
import trimesh
from typer.testing import CliRunner

from warp_terrain.cli import app

runner = CliRunner()


def test_scene_list():
    r = runner.invoke(app, ["scene", "list"])
    assert r.exit_code == 0, r.output
    for name in ("proving_ground", "flat_ridge", "flat_crater", "ridge_and_crater"):
        assert name in r.output


def test_scene_show_writes_a_picture(tmp_path):
    png = tmp_path / "s.png"
    r = runner.invoke(app, ["scene", "show", "ridge_and_crater", "--png", str(png),
                            "--resolution", "300"])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "63,756" in r.output and "crater" in r.output and "ridge" in r.output
    img = mpimg.imread(png)[..., :3]
    assert img.shape[0] > 500 and img.shape[1] > 500
    # not blank: many colours, real contrast, the terrain (not white) covers a good part
    assert img.std() > 0.1
    assert len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 500
    assert (img.sum(axis=2) < 2.9).mean() > 0.3


def test_scene_show_bad_name():
    r = runner.invoke(app, ["scene", "show", "no_such_scene"])
    assert r.exit_code == 2
    assert "bundled scenes" in r.output and "proving_ground" in r.output


def test_scene_export(tmp_path):
    out = tmp_path / "s.obj"
    r = runner.invoke(app, ["scene", "export", "flat_crater", str(out)])
    assert r.exit_code == 0, r.output
    assert len(trimesh.load(out, force="mesh", process=False).faces) > 10_000
    r = runner.invoke(app, ["scene", "export", "flat_crater", str(tmp_path / "s.nope")])
    assert r.exit_code == 2 and "unsupported" in r.output
