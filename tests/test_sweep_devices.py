"""One sweep over several devices (issue: multi-GPU sweep): shards per device, merged result
identical to a one-device run. Exercised with several CPU "devices" (and CUDA when present)."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import warp_terrain as wt
from warp_terrain.sweep import RESULT_COLUMNS


@pytest.fixture(scope="module")
def scene():
    return wt.Scene.load("ridge_and_crater")


def assert_same(a, b):
    for k in RESULT_COLUMNS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    if a.trajectory is not None:
        np.testing.assert_array_equal(a.trajectory.cz, b.trajectory.cz)


def test_several_cpu_devices_equal_one(scene):
    routes = wt.Routes.random(scene, 301, seed=4, heading_noise_deg=3, block_turn_deg=40)
    kw = dict(steps=60, dt=0.2, seed=9, record_every=10)
    one = wt.sweep(scene, routes, device="cpu", workers=1, **kw)
    seen = []
    many = wt.sweep(scene, routes, device=["cpu", "cpu", "cpu"], progress=seen.append, **kw)
    assert_same(many, one)
    assert many.device == "cpu,cpu,cpu"
    assert seen and seen[-1] == 301 * 60  # progress adds up over the shards


def test_device_list_errors(scene):
    routes = wt.Routes.random(scene, 10, seed=0)
    with pytest.raises(ValueError, match="empty"):
        wt.sweep(scene, routes, steps=5, dt=0.2, device=[])
    with pytest.raises(ValueError, match="device"):
        wt.sweep(scene, routes, steps=5, dt=0.2, device=["cpu", "cuda:7"])
    if not wp.is_cuda_available():
        with pytest.raises(ValueError, match="no CUDA device"):
            wt.sweep(scene, routes, steps=5, dt=0.2, device="cuda:all")


def test_all_cuda_devices_equal_one(scene, cuda_available):
    if not cuda_available:
        pytest.skip("no CUDA device")
    routes = wt.Routes.random(scene, 2000, seed=1, heading_noise_deg=2)
    one = wt.sweep(scene, routes, steps=50, dt=0.2, device="cuda:0")
    assert_same(wt.sweep(scene, routes, steps=50, dt=0.2, device="cuda:all"), one)
    assert_same(wt.sweep(scene, routes, steps=50, dt=0.2, device=["cuda:0", "cuda:0"]), one)
