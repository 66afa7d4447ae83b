"""Shared by the sweep tests: a mixed route set and bit-for-bit result comparison."""

from __future__ import annotations

import numpy as np

import warp_terrain as wt
from warp_terrain.sweep import RESULT_COLUMNS


def mixed_routes(scene: wt.Scene, route_id: np.ndarray | None = None) -> wt.Routes:
    """51 routes: 48 random starts plus 3 aimed at ridge_and_crater's ridge and crater, noisy,
    turning when blocked, speeds 2-6 m/s."""
    r = wt.Routes.random(scene, 48, seed=1, margin=5.0, heading_noise_deg=6.0, block_turn_deg=90.0)
    aimed = dict(cx=[-12.0, 15.0, -20.0], cz=[0.0, -22.0, 10.0], heading_deg=[90.0, 90.0, 0.0])
    cols = {k: np.concatenate([r.field(k), aimed[k]]) for k in aimed}
    extra = {} if route_id is None else {"route_id": route_id}
    return wt.Routes(
        **cols,
        speed=np.linspace(2.0, 6.0, 51),
        clearance=0.3,
        max_pitch_deg=25.0,
        heading_noise_deg=6.0,
        block_turn_deg=90.0,
        **extra,
    )


def assert_same(a: wt.SweepResult, b: wt.SweepResult, rows=None) -> None:
    """Bit-for-bit equality of every per-route column and of the trajectories (``a[rows]``)."""
    rows = slice(None) if rows is None else rows
    for k in RESULT_COLUMNS:
        x, y = getattr(a, k)[rows], getattr(b, k)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), k
    assert (a.trajectory is None) == (b.trajectory is None)
    if a.trajectory is not None:
        for k in ("cx", "cz", "y", "pitch", "roll", "blocked"):
            x, y = getattr(a.trajectory, k)[rows], getattr(b.trajectory, k)
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f"trajectory.{k}"
