"""Issue #13: sweep checkpoints you can trust (warp_terrain/distributed.py), without a cluster.

A chunk is loaded only when it proves to be this sweep's (identity + checksum); anything else is
run again with a CheckpointWarning. The Ray end-to-end cases are in tests/ray_cases.py.
"""

from __future__ import annotations

import errno
import json
import os
import zipfile

import numpy as np
import pytest
from sweep_fixtures import assert_same

import warp_terrain as wt
from warp_terrain import distributed as d
from warp_terrain.checks import remove_temporaries
from warp_terrain.options import SweepOptions

KW = dict(steps=12, dt=0.25, seed=7, record_every=3, device="cpu", workers=1)
BOUNDS = [(0, 5), (5, 10), (10, 12)]


@pytest.fixture(scope="module")
def scene() -> wt.Scene:
    return wt.Scene.load("flat_crater")


@pytest.fixture(scope="module")
def routes(scene) -> wt.Routes:
    return wt.Routes.random(scene, 12, seed=3, heading_noise_deg=4, block_turn_deg=30)


@pytest.fixture(scope="module")
def parts(scene, routes) -> list[wt.SweepResult]:
    return [wt.sweep(scene, routes[a:b], **KW) for a, b in BOUNDS]


def options(**change) -> SweepOptions:
    kw = {k: v for k, v in KW.items() if k not in ("device", "workers")}
    return SweepOptions(**kw | change)


def sweep_id(scene, routes, **change) -> str:
    params = d._sweep_params(scene, routes, options(**change))
    return d._digest_json(dict(params, device_kind="cpu", chunk_routes=5, chunks=3))


def write_chunks(folder, sid, parts) -> None:
    for i, part in enumerate(parts):
        d._save_chunk(folder, sid, i, BOUNDS[i], part)


def load(folder, sid, routes, **change):
    return d._load_chunks(folder, sid, routes, BOUNDS, options(**change))


def test_chunks_round_trip_bit_for_bit(tmp_path, scene, routes, parts):
    sid = sweep_id(scene, routes)
    write_chunks(tmp_path, sid, parts)
    done = load(tmp_path, sid, routes)
    assert sorted(done) == [0, 1, 2]
    for i, part in enumerate(parts):
        assert_same(part, done[i])
        assert (done[i].steps, done[i].seed, done[i].dt) == (12, 7, 0.25)
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def damage_truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def damage_zero(path):
    path.write_bytes(b"")


def damage_garbage(path):
    path.write_bytes(b"PK\x03\x04 this is not a zip file at all")


def damage_json(path):
    path.write_text(json.dumps({"route_id": [0, 1]}))


def damage_pickle(path):
    with open(path, "wb") as f:
        np.savez(f, identity=np.array([{"a": 1}], dtype=object))


def damage_values(path):
    """Same identity, one number changed: what a flipped bit or an edit does."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["distance"] = arrays["distance"].copy()
    arrays["distance"][0] += 1.0
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def damage_no_identity(path):
    """A chunk in the old (format 1) layout: columns only."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "identity"}
    with open(path, "wb") as f:
        np.savez(f, **arrays)


@pytest.mark.parametrize(
    "damage, why",
    [
        (damage_truncate, "is unreadable"),
        (damage_zero, "is unreadable"),
        (damage_garbage, "is unreadable"),
        (damage_json, "is unreadable"),
        (damage_pickle, "is unreadable"),
        (damage_values, "does not match its checksum"),
        (damage_no_identity, "has no identity"),
    ],
)
def test_damaged_chunk_is_run_again_and_said_so(tmp_path, scene, routes, parts, damage, why):
    sid = sweep_id(scene, routes)
    write_chunks(tmp_path, sid, parts)
    damage(d._chunk_path(tmp_path, 1))
    with pytest.warns(d.CheckpointWarning, match=f"chunk_00001.npz {why}"):
        done = load(tmp_path, sid, routes)
    assert sorted(done) == [0, 2]


def test_another_sweeps_chunk_is_never_loaded(tmp_path, scene, routes, parts):
    """The issue's case: seeds 0 and 1 shared a folder and the resumed sweep took 6,500 of
    8,000 rows from the other one."""
    other = sweep_id(scene, routes, seed=8)
    write_chunks(tmp_path, other, parts)  # the seed-8 sweep's chunks, same routes and ranges
    with pytest.warns(d.CheckpointWarning, match="3 checkpoint chunk.*another sweep"):
        assert load(tmp_path, sweep_id(scene, routes), routes) == {}


def test_chunk_moved_to_another_index_is_refused(tmp_path, scene, routes, parts):
    sid = sweep_id(scene, routes)
    write_chunks(tmp_path, sid, parts)
    os.replace(d._chunk_path(tmp_path, 0), d._chunk_path(tmp_path, 1))
    with pytest.warns(d.CheckpointWarning, match="chunk_00001.npz holds another route range"):
        assert sorted(load(tmp_path, sid, routes)) == [2]


def test_every_result_changing_parameter_changes_the_identity(scene, routes):
    base = sweep_id(scene, routes)
    for change in (
        dict(seed=8),
        dict(steps=13),
        dict(dt=0.3),
        dict(record_every=4),
        dict(samples=15),
        dict(tol=2e-4),
        dict(hull_check=True),
    ):
        assert sweep_id(scene, routes, **change) != base, change
    assert sweep_id(scene, routes, chunk_steps=5, max_record_bytes=10**9) == base
    for field, value in (("clearance", 0.3), ("max_pitch_deg", 20.0), ("speed", 4.0)):
        other = wt.Routes(**{k: routes.field(k) for k in ("cx", "cz", "heading_deg")},
                          **{field: value}, heading_noise_deg=4, block_turn_deg=30)  # fmt: skip
        assert sweep_id(scene, other) != base, field
    assert sweep_id(wt.Scene.load("flat_ridge"), routes) != base


def test_changed_parameters_are_all_named(tmp_path, scene, routes):
    old = d._sweep_params(scene, routes, options())
    changed = wt.Routes(**{k: routes.field(k) for k in ("cx", "cz", "heading_deg")},
                        clearance=0.3, max_pitch_deg=20.0, heading_noise_deg=4,
                        block_turn_deg=30)  # fmt: skip
    new = d._sweep_params(scene, changed, options(seed=9))
    with pytest.raises(ValueError, match="cannot resume") as e:
        d._check_params(old, new, tmp_path, resume=True)
    for name in ("seed", "route clearance", "route max_pitch_deg", "routes_sha256"):
        assert name in str(e.value), name
    assert "0.45" in str(e.value) and "0.3" in str(e.value)
    assert "route speed" not in str(e.value)
    with pytest.raises(ValueError, match="holds the checkpoint of another sweep.*seed"):
        d._check_params(old, new, tmp_path, resume=False)
    d._check_params(old, dict(old), tmp_path, resume=True)  # the same: no error


@pytest.mark.parametrize(
    "text", ["[1, 2, 3]", '"a string"', "{not json", "", '{"format": 2, "params": [1]}']
)
def test_damaged_manifest_is_said_and_not_trusted(tmp_path, text):
    (tmp_path / d.MANIFEST).write_text(text)
    for resume in (True, False):
        with pytest.warns(d.CheckpointWarning, match="manifest .* is damaged"):
            assert d._read_manifest(tmp_path, resume) is None


def test_manifest_of_another_format(tmp_path):
    (tmp_path / d.MANIFEST).write_text(json.dumps({"format": 1, "params": {}}))
    with pytest.raises(ValueError, match="format 1"):
        d._read_manifest(tmp_path, resume=True)
    with pytest.warns(d.CheckpointWarning, match="format 1"):
        assert d._read_manifest(tmp_path, resume=False) is None


def test_manifest_written_atomically(tmp_path):
    d._start_checkpoint(tmp_path, {"steps": 3}, "abc", keep_chunks=False)
    manifest = json.loads((tmp_path / d.MANIFEST).read_text())
    assert manifest == {"format": d.CHECKPOINT_FORMAT, "sweep_id": "abc", "params": {"steps": 3}}
    assert [p.name for p in tmp_path.iterdir()] == [d.MANIFEST]


def test_full_disk_while_saving_leaves_no_temporary(tmp_path, parts, monkeypatch):
    def full(file, **arrays):
        file.write(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    with pytest.raises(OSError, match="cannot save checkpoint chunk .*No space left"):
        d._save_chunk(tmp_path, "abc", 0, BOUNDS[0], parts[0])
    assert list(tmp_path.iterdir()) == []


def test_stale_temporaries_are_removed(tmp_path):
    (tmp_path / ".chunk_00003.npz.x1y2.tmp.npz").write_bytes(b"half")
    (tmp_path / ".manifest.json.abc.tmp.json").write_text("{")
    (tmp_path / "chunk_00001.npz").write_bytes(b"kept")
    assert remove_temporaries(tmp_path) == 2
    assert [p.name for p in tmp_path.iterdir()] == ["chunk_00001.npz"]


def test_npz_chunk_is_a_plain_zip_of_arrays(tmp_path, scene, routes, parts):
    """The documented format: readable with numpy alone, no pickles."""
    d._save_chunk(tmp_path, "abc", 0, BOUNDS[0], parts[0])
    path = d._chunk_path(tmp_path, 0)
    assert zipfile.is_zipfile(path)
    with np.load(path, allow_pickle=False) as z:
        identity = json.loads(str(z["identity"]))
        assert identity["start"] == 0 and identity["stop"] == 5 and identity["index"] == 0
        assert identity["sweep_id"] == "abc" and len(identity["checksum"]) == 64
        np.testing.assert_array_equal(z["route_id"], parts[0].route_id)
