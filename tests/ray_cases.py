"""Route sweeps on a local Ray cluster: same result as one process, worker death, resume."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

ray = pytest.importorskip(
    "ray", reason='Ray is not installed (pip install "warp-terrain[ray]"): no Ray engine tests'
)

from sweep_fixtures import assert_same as assert_same_columns  # noqa: E402
from sweep_fixtures import mixed_routes  # noqa: E402

import warp_terrain as wt  # noqa: E402
from warp_terrain.distributed import sweep_ray  # noqa: E402

KW = dict(steps=40, dt=0.25, seed=7, record_every=4, device="cpu")
CHUNK = 9  # 51 routes -> 6 chunks


@pytest.fixture(scope="module")
def cluster():
    """A 2-CPU Ray instance on loopback for this module."""
    if ray.is_initialized():
        ray.shutdown()
    ray.init(
        address="local",  # a new instance, even where `ray start` left a cluster file
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
        _node_ip_address="127.0.0.1",
    )
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def scene() -> wt.Scene:
    return wt.Scene.load("ridge_and_crater")


@pytest.fixture(scope="module")
def routes(scene) -> wt.Routes:
    return mixed_routes(scene, route_id=np.arange(51) * 3 + 100)  # ids that are not positions


@pytest.fixture(scope="module")
def local(scene, routes) -> wt.SweepResult:
    return wt.sweep(scene, routes, **KW)


def assert_same(a: wt.SweepResult, b: wt.SweepResult) -> None:
    assert_same_columns(a, b)
    if a.trajectory is not None:
        assert a.trajectory.step.tobytes() == b.trajectory.step.tobytes()
    assert (a.steps, a.dt, a.seed, a.device) == (b.steps, b.dt, b.seed, b.device)


def test_ray_sweep_equals_local(cluster, scene, routes, local):
    assert local.blocked_steps.sum() > 0  # the case matters: some routes get blocked
    got = wt.sweep(scene, routes, engine="ray", chunk_routes=CHUNK, **KW)
    assert_same(local, got)
    assert got.extra["chunks"] == 6 and got.extra["chunks_run"] == 6
    # default chunking, no trajectory, a workers=2 task, a permuted subset keeping its ids
    assert_same(
        wt.sweep(scene, routes, **{**KW, "record_every": 0}),
        wt.sweep(scene, routes, engine="ray", workers=2, **{**KW, "record_every": 0}),
    )
    sel = np.array([50, 3, 17, 4, 33])
    assert_same(
        wt.sweep(scene, routes[sel], **KW),
        sweep_ray(scene, routes[sel], chunk_routes=2, **KW),
    )


def test_worker_death_is_retried(cluster, scene, routes, local, tmp_path):
    marker = tmp_path / "died"

    def die_once(index: int) -> None:  # runs in the worker; pickled by value
        if index == 2 and not marker.exists():
            marker.touch()
            os._exit(1)

    got = sweep_ray(scene, routes, chunk_routes=CHUNK, _before_chunk=die_once, **KW)
    assert marker.exists()  # a worker did die
    assert_same(local, got)

    marker.unlink()
    with pytest.raises(ray.exceptions.RayError):
        sweep_ray(scene, routes, chunk_routes=CHUNK, max_retries=0, _before_chunk=die_once, **KW)


def test_resume_runs_only_missing_chunks(cluster, scene, routes, local, tmp_path):
    out = tmp_path / "out"
    first: list[int] = []

    class Stop(Exception):
        pass

    def stop_after_3(index: int, part) -> None:
        first.append(index)
        if len(first) == 3:
            raise Stop

    with pytest.raises(Stop):
        sweep_ray(
            scene, routes, chunk_routes=CHUNK, checkpoint_dir=out, on_chunk=stop_after_3, **KW
        )
    chunks = out / "chunks"
    saved = sorted(int(p.stem.split("_")[1]) for p in chunks.glob("chunk_*.npz"))
    assert saved == sorted(first)
    manifest = json.loads((chunks / "manifest.json").read_text())
    assert manifest["params"]["steps"] == KW["steps"] and manifest["params"]["chunks"] == 6

    second: list[int] = []
    got = sweep_ray(
        scene,
        routes,
        checkpoint_dir=out,
        resume=True,
        on_chunk=lambda i, part: second.append(i),
        **KW,
    )  # chunk_routes comes from the manifest
    assert_same(local, got)
    assert sorted(second) == sorted(set(range(6)) - set(first))
    assert got.extra["chunks_loaded"] == 3 and got.extra["chunks_run"] == 3

    # everything saved now: a second resume runs nothing and gives the same result
    again = wt.sweep(scene, routes, engine="ray", checkpoint_dir=out, resume=True, **KW)
    assert again.extra["chunks_run"] == 0
    assert_same(local, again)

    # other parameters are refused, naming what changed
    for change, word in (({"steps": 41}, "steps"), ({"seed": 8}, "seed")):
        with pytest.raises(ValueError, match=f"other parameters.*{word}"):
            wt.sweep(scene, routes, engine="ray", checkpoint_dir=out, resume=True, **KW | change)
    with pytest.raises(ValueError, match="routes_sha256"):
        wt.sweep(scene, routes[:50], engine="ray", checkpoint_dir=out, resume=True, **KW)
    with pytest.raises(ValueError, match="chunk_routes"):
        wt.sweep(scene, routes, engine="ray", checkpoint_dir=out, resume=True, chunk_routes=5, **KW)


def test_options_and_cli(cluster, tmp_path):
    import pandas as pd
    from typer.testing import CliRunner

    from warp_terrain.cli import app

    sc = wt.Scene.load("flat_crater")
    r = wt.Routes.random(sc, 4)
    with pytest.raises(ValueError, match="engine"):
        wt.sweep(sc, r, steps=2, dt=0.1, engine="dask")
    with pytest.raises(ValueError, match='engine="ray"'):
        wt.sweep(sc, r, steps=2, dt=0.1, resume=True)
    with pytest.raises(ValueError, match="checkpoint_dir"):
        sweep_ray(sc, r, steps=2, dt=0.1, resume=True)
    with pytest.raises(ValueError, match="no GPUs"):
        sweep_ray(sc, r, steps=2, dt=0.1, device="cuda")

    out = tmp_path / "res"
    args = ["sweep", "--scene", "flat_crater", "--routes", "30", "--steps", "20", "--no-png"]
    args += ["--out", str(out), "--no-progress", "--device", "cpu", "--engine", "ray"]
    args += ["--chunk-routes", "8"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "ray chunks" in res.output
    table = pd.read_parquet(out / "sweep.parquet")
    assert len(table) == 30 and len(list((out / "chunks").glob("chunk_*.npz"))) == 4
    res = CliRunner().invoke(app, [*args, "--resume"])
    assert res.exit_code == 0, res.output
    assert pd.read_parquet(out / "sweep.parquet").equals(table)
    res = CliRunner().invoke(app, [*args, "--resume", "--seed", "3"])
    assert res.exit_code == 2 and "other parameters" in res.output
    res = CliRunner().invoke(app, [*args[:-4], "--resume"])
    assert res.exit_code == 2 and "--engine ray" in res.output


def test_checkpoints_are_trusted_only_when_they_prove_it(cluster, scene, routes, tmp_path):
    """Issue #13: two sweeps sharing a folder, damaged chunks, a damaged manifest, changed
    route parameters. Nothing of another sweep is ever loaded; everything unusable is run again
    and said so."""
    import shutil

    from typer.testing import CliRunner

    from warp_terrain.cli import app
    from warp_terrain.distributed import CheckpointWarning

    a, b = tmp_path / "a", tmp_path / "b"
    kw8 = KW | {"seed": 8}
    sweep_ray(scene, routes, chunk_routes=CHUNK, checkpoint_dir=a, **KW)
    ran: list[int] = []
    with pytest.raises(ValueError, match="holds the checkpoint of another sweep.*seed"):
        sweep_ray(scene, routes, chunk_routes=CHUNK, checkpoint_dir=a,
                  on_chunk=lambda i, part: ran.append(i), **kw8)  # fmt: skip
    assert ran == [] and len(list((a / "chunks").glob("chunk_*.npz"))) == 6  # nothing touched

    class Stop(Exception):
        pass

    def stop_after_2(index: int, part) -> None:
        ran.append(index)
        if len(ran) == 2:
            raise Stop

    with pytest.raises(Stop):
        sweep_ray(scene, routes, chunk_routes=CHUNK, checkpoint_dir=b, on_chunk=stop_after_2, **kw8)
    # what two sweeps writing one folder left: the other sweep's chunks where ours are missing
    for path in (a / "chunks").glob("chunk_*.npz"):
        if not (b / "chunks" / path.name).exists():
            shutil.copy(path, b / "chunks" / path.name)
    (b / "chunks" / f"chunk_{ran[0]:05d}.npz").write_bytes(b"")  # a power loss's zero bytes
    (b / "chunks" / ".chunk_00009.npz.dead.tmp.npz").write_bytes(b"half")  # a killed writer's
    with pytest.warns(CheckpointWarning, match="5 checkpoint chunk.*another sweep"):
        got = sweep_ray(scene, routes, checkpoint_dir=b, resume=True, **kw8)
    assert_same(wt.sweep(scene, routes, **kw8), got)
    assert got.extra["chunks_loaded"] == 1 and got.extra["chunks_run"] == 5
    assert not list((b / "chunks").glob(".*"))  # no temporaries left

    (b / "chunks" / "manifest.json").write_text("[1, 2, 3]")  # valid JSON, not an object
    with pytest.warns(CheckpointWarning, match="manifest .* is damaged"):
        again = sweep_ray(scene, routes, chunk_routes=CHUNK, checkpoint_dir=b, resume=True, **kw8)
    assert again.extra["chunks_loaded"] == 6
    assert_same(got, again)

    changed = wt.Routes(**{k: routes.field(k) for k in ("cx", "cz", "heading_deg", "speed")},
                        clearance=0.5, max_pitch_deg=20.0, heading_noise_deg=6.0,
                        block_turn_deg=90.0, route_id=routes.route_id)  # fmt: skip
    with pytest.raises(ValueError, match="route clearance.*route max_pitch_deg"):
        sweep_ray(scene, changed, checkpoint_dir=b, resume=True, **kw8)

    # the command line: a truncated chunk is one warning line, rerun, rc 0
    out = tmp_path / "cli"
    args = ["sweep", "--scene", "flat_crater", "--routes", "20", "--steps", "10", "--no-png",
            "--out", str(out), "--no-progress", "--device", "cpu", "--engine", "ray",
            "--chunk-routes", "8"]  # fmt: skip
    assert CliRunner().invoke(app, args).exit_code == 0
    chunk = out / "chunks" / "chunk_00001.npz"
    chunk.write_bytes(chunk.read_bytes()[:100])
    res = CliRunner().invoke(app, [*args, "--resume"])
    assert res.exit_code == 0, res.output
    assert "warning" in res.output and "chunk_00001.npz is unreadable" in res.output
    res = CliRunner().invoke(app, [*args, "--seed", "5"])  # a new sweep into a used folder
    assert res.exit_code == 2 and "another sweep" in res.output, res.output
