"""The device path (``evaluate_device``, ``ray_heights_device``) and tensors on the host path
(issue #15 item 4, issue #13 ``out``/``previous`` lengths)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import warp as wp

import warp_terrain as wt
from warp_terrain.bench import random_fleet
from warp_terrain.fleet import FLEET_FIELDS

# The same fleet on both paths, with a pitch limit that turns some vehicles TOO_STEEP: the
# issue's bug was a host-path key (max_pitch_deg) silently ignored on the device path.
FIRST_CALL = """
import numpy as np
import warp_terrain as wt
from warp_terrain.bench import random_fleet

scene = wt.Scene.load("ridge_and_crater")
fleet = random_fleet(scene, 2000, seed=3)
dev = dict(fleet, max_pitch_deg=np.float32(12.0))
out = wt.evaluate_device(scene, dev)  # {api}: the first Warp call of this process
host = wt.evaluate(scene, fleet, device="cpu", max_pitch_deg=12.0)
status = out.status.numpy()
assert (status == wt.Status.TOO_STEEP).sum() > 5, (status == wt.Status.TOO_STEEP).sum()
assert np.array_equal(status, host.status)
assert np.array_equal(out.heights.numpy(), host.heights, equal_nan=True)
xz = np.stack([fleet["cx"], fleet["cz"]], 1)
h = wt.ray_heights_device(scene, xz).numpy()  # float64 NumPy through DLPack
assert np.array_equal(h, wt.ray_heights(scene, xz, device="cpu"), equal_nan=True)
print("ok")
"""


def _run_fresh(code: str) -> None:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-3000:]


def test_first_call_of_a_fresh_process_through_numpy_dlpack():
    """NumPy arrays go in through their own ``__dlpack__`` (zero-copy CPU ``wp.array``s)."""
    _run_fresh(FIRST_CALL.format(api="NumPy columns"))


def test_first_call_of_a_fresh_process_through_torch():
    pytest.importorskip("torch")
    code = FIRST_CALL.format(api="torch tensors").replace(  # format first: the code has {k: ...}
        "dev = dict(fleet, max_pitch_deg=np.float32(12.0))",
        "import torch\ndev = {k: torch.from_numpy(np.asarray(v)) for k, v in fleet.items()}\n"
        "dev['max_pitch_deg'] = 12.0",
    )
    assert "import torch" in code
    _run_fresh(code)


@pytest.fixture(scope="module")
def scene():
    return wt.Scene.load("ridge_and_crater")


def _arrays(fleet, device="cpu", dtype=wp.float32):
    return {k: wp.array(np.asarray(v), dtype=dtype, device=device) for k, v in fleet.items()}


def test_unknown_keys_name_the_allowed_ones(scene):
    fleet = _arrays(random_fleet(scene, 10))
    for key in ("max_pitch", "heading"):  # radians-era name, a typo
        with pytest.raises(ValueError, match=rf"unknown field\(s\) \['{key}'\]; did you mean "
                                             rf"'{key}_deg'.*max_pitch_deg"):  # fmt: skip
            wt.evaluate_device(scene, dict(fleet, **{key: 0.3}))


def test_limits_in_degrees_like_the_host_path(scene):
    fleet = random_fleet(scene, 1500, seed=5)
    host = wt.evaluate(scene, fleet, device="cpu", max_pitch_deg=10.0, max_roll_deg=15.0)
    assert {1, 3} <= set(np.unique(host.status))  # limits and strikes both matter here
    limits = dict(max_pitch_deg=np.full(1500, 10.0, np.float32), max_roll_deg=15.0)
    out = wt.evaluate_device(scene, dict(_arrays(fleet), **_arrays(limits)))
    np.testing.assert_array_equal(out.status.numpy(), host.status)
    np.testing.assert_array_equal(out.pitch.numpy(), host.pitch)


def test_scalars_broadcast_and_float64_is_cast(scene):
    fleet = random_fleet(scene, 800, seed=6)
    want = wt.evaluate(scene, dict(fleet, length=6.5, clearance=0.45), device="cpu")
    cols = _arrays(fleet, dtype=wp.float64)  # cast to float32 on the device
    cols.update(length=6.5, clearance=np.float64(0.45), width=np.asarray(fleet["width"]))
    out = wt.evaluate_device(scene, cols)
    np.testing.assert_array_equal(out.heights.numpy(), want.heights)
    np.testing.assert_array_equal(out.branch.numpy(), want.branch)
    with pytest.raises(ValueError, match="'length' must be > 0 m"):  # numbers are checked
        wt.evaluate_device(scene, dict(cols, length=-1.0))
    with pytest.raises(ValueError, match="no array field"):
        wt.evaluate_device(scene, {k: 1.0 for k in FLEET_FIELDS})


def test_a_position_given_as_a_number(scene):
    """A shared cx or cz as a number is put on the device as float32 (#22: it went as
    float64, the launch's check refused it)."""
    fleet = random_fleet(scene, 300, seed=8)
    want = wt.evaluate(scene, dict(fleet, cz=1.5), device="cpu")
    out = wt.evaluate_device(scene, dict(_arrays(fleet), cz=1.5))
    np.testing.assert_array_equal(out.heights.numpy(), want.heights)
    np.testing.assert_array_equal(out.status.numpy(), want.status)


def test_previous_of_float64_rows(scene):
    fleet = random_fleet(scene, 500, seed=7)
    prev = np.random.default_rng(0).uniform(0, 1, (500, 4))
    want = wt.evaluate(scene, fleet, device="cpu", previous=prev)
    out = wt.evaluate_device(scene, _arrays(fleet), previous=prev)
    np.testing.assert_array_equal(out.heights.numpy(), want.heights)


def test_out_and_previous_must_have_the_fleets_length(scene):
    """#13: an ``out`` longer than the fleet with ``previous`` read past the end (SIGSEGV);
    without it, rows were recycled (3 vehicles filled 7 rows) or truncated."""
    fleet = _arrays(random_fleet(scene, 3))
    prev = np.zeros((3, 4), np.float32)
    for n in (7, 2):
        with pytest.raises(ValueError, match=r"out.heights must be a \(3,\) vec4"):
            wt.evaluate_device(scene, fleet, out=wt.DeviceResult.allocate(n, "cpu"))
        with pytest.raises(ValueError, match=r"out.heights must be a \(3,\)"):
            wt.evaluate_device(scene, fleet, previous=prev, out=wt.DeviceResult.allocate(n, "cpu"))
    out = wt.DeviceResult.allocate(3, "cpu")
    out.status = wp.empty(3, dtype=wp.float32, device="cpu")
    with pytest.raises(ValueError, match=r"out.status must be a \(3,\) int32"):
        wt.evaluate_device(scene, fleet, out=out)
    with pytest.raises(ValueError, match="previous must hold 3 poses"):
        wt.evaluate_device(scene, fleet, previous=np.zeros((4, 4), np.float32))
    good = wt.DeviceResult.allocate(3, "cpu")
    assert wt.evaluate_device(scene, fleet, previous=prev, out=good) is good


class _Tensor:
    """A CPU tensor that is not a NumPy array: only the DLPack protocol (like torch's)."""

    def __init__(self, a: np.ndarray) -> None:
        self._a = np.ascontiguousarray(a)

    def __dlpack__(self, **kw):
        return self._a.__dlpack__(**kw)

    def __dlpack_device__(self):
        return self._a.__dlpack_device__()

    @property
    def size(self):  # torch's is a method: np.size(tensor) broke Fleet.from_any
        return self._a.shape.__len__


def test_host_evaluate_takes_tensors(scene):
    fleet = random_fleet(scene, 300, seed=8)
    want = wt.evaluate(scene, fleet, device="cpu")
    tensors = {k: _Tensor(v) for k, v in fleet.items()}
    tensors["length"] = wp.array(fleet["length"], device="cpu")
    got = wt.evaluate(scene, tensors, device="cpu", previous=_Tensor(want.heights))
    np.testing.assert_array_equal(got.heights, want.heights)


def test_short_reprs(scene):
    r = wt.evaluate(scene, random_fleet(scene, 5000), device="cpu")
    d = wt.evaluate_device(scene, _arrays(random_fleet(scene, 5000)))
    for text in (repr(r), repr(d)):
        assert "5,000 vehicles" in text and len(text) < 300 and "[" not in text, text
    assert textwrap.shorten(repr(r), 300) == repr(r)
