"""The interacting sweep engine (SPEC §12 "vehicles among vehicles", ``interact=True``).

Every route lives in one set of buffers on one device (interacting routes cannot be sharded)
and the host runs one round of launches a step (``kernels/interact.py``): propose, a
``wp.HashGrid`` over the starts, resolve. On the CPU each launch is split into
``workers`` contiguous route ranges run on threads; every thread writes only its own routes,
so the result is bit for bit the same for any ``workers``. The routes are stored in the Morton
order of their starts (:func:`spatial_order`), so that a route's neighbours in the hash grid
are near it in memory too (random order made the collision pass 3-4 x slower on the CPU);
the rows are put into that order and back on the device (``kernels/rows.py``), the result
comes back in the routes' order, and the storage order changes nothing else. Each step's
launches are recorded once (``wp.launch(record_cmd=True)``) and replayed with the step number
set: a launch's argument packing cost more host time than its GPU time.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import warp as wp

from ..device_scene import device_scene
from ..executor import Executor, shard_bounds
from ..kernels.interact import (
    propose_kernel,
    resolve_kernel,
    start_overlap_kernel,
    start_points_kernel,
)
from ..kernels.rows import take_rows_2d_kernel, take_rows_kernel
from ..kernels.sweep import TRAJ_VALUES, Proposal, RouteState, init_kernel
from ..options import SweepOptions, check_workers
from ..progress import reporting
from ..scene import Scene
from .local import _HostRoutes, _Plan
from .result import SweepResult
from .routes import Routes

#: Most cells of the hash grid along x and z (points hash into it modulo its size).
MAX_HASH_GRID_DIM = 1024
#: Fewest routes worth a CPU thread of one launch.
MIN_THREAD_ROUTES = 2_000


def contact_radius(host: _HostRoutes, dt: float) -> float:
    """The hash grid's cell and query radius [m] around a start: the largest footprint
    diagonal (two footprints whose centres are farther apart than the mean of their
    diagonals cannot overlap) plus the longest step v·dt (a proposal lies within a step of
    its start), widened by 0.1 % against float32 rounding; > 0."""
    v = host.params["vehicle"]
    diag = np.hypot(v["length"].astype(np.float64), v["width"].astype(np.float64))
    step = host.params["speed"].astype(np.float64) * dt
    return float(diag.max() + step.max()) * 1.001 if len(diag) else 1.0


def spread_bits(v: np.ndarray) -> np.ndarray:
    """The low 16 bits of ``v`` (uint64) spread to the even bits (a Morton code's half)."""
    v = v & 0xFFFF
    for shift, mask in ((8, 0x00FF00FF), (4, 0x0F0F0F0F), (2, 0x33333333), (1, 0x55555555)):
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def spatial_order(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(R,) int64 indices that visit the points (x, z) [m] in Morton (Z-curve) order on a
    grid of 65,536 cells a side over their extent; ties in input order (a stable argsort,
    made as one sort of the distinct ranks ``key << 32 | index``: 1.3 ms instead of 7.7 ms
    for 100 k points)."""
    if len(x) == 0:
        return np.zeros(0, np.int64)
    span = max(float(np.ptp(x)), float(np.ptp(z)), 1e-9)
    ix = ((x - x.min()) * (65535.0 / span)).astype(np.uint64)
    iz = ((z - z.min()) * (65535.0 / span)).astype(np.uint64)
    key = spread_bits(ix) | (spread_bits(iz) << np.uint64(1))
    ranks = np.sort((key << np.uint64(32)) | np.arange(len(x), dtype=np.uint64))
    return (ranks & np.uint64(0xFFFFFFFF)).astype(np.int64)


def take_rows(src: wp.array, rows: wp.array, dst: wp.array | None = None) -> wp.array:
    """``src[rows]`` along the first axis on ``rows``' device (``src`` copied there first when
    it lives elsewhere), into ``dst`` when given (same dtype and row shape, ``rows``' length,
    on that device); 1-D arrays of any dtype and 2-D or 3-D arrays (their trailing axes as
    one)."""
    dev = rows.device
    if src.device != dev:
        src = wp.clone(src, device=dev)
    n = rows.shape[0]
    if dst is None:
        dst = wp.empty((n, *src.shape[1:]), dtype=src.dtype, device=dev)
    if src.ndim == 1:
        wp.launch(take_rows_kernel, dim=n, inputs=[src, rows], outputs=[dst], device=dev)
    else:
        cols = math.prod(src.shape[1:])
        flat = (src.reshape((src.shape[0], cols)), rows)
        wp.launch(take_rows_2d_kernel, dim=(n, cols), inputs=flat,
                  outputs=[dst.reshape((n, cols))], device=dev)  # fmt: skip
    return dst


def priority(route_id: np.ndarray) -> np.ndarray:
    """(R,) int32 rank of each route in the order proposals go first (SPEC §12: the lower
    route id; equal ids: the lower index)."""
    order = np.argsort(route_id, kind="stable")
    rank = np.empty(len(route_id), np.int32)
    rank[order] = np.arange(len(route_id), dtype=np.int32)
    return rank


def hash_grid_dim(scene: Scene, radius: float) -> int:
    """Cells of the hash grid along x and z: enough to cover the scene with cells of side
    ``radius`` [m] (no two cells of the scene share a bucket), at most ``MAX_HASH_GRID_DIM``."""
    (x0, z0), (x1, z1) = scene.bounds
    extent = max(x1 - x0, z1 - z0, radius)
    return int(min(MAX_HASH_GRID_DIM, np.ceil(extent / radius) + 2))


def run_interacting(
    scene: Scene,
    routes: Routes,
    device,
    options: SweepOptions,
    progress: bool | Callable[[int], Any] = False,
) -> SweepResult:
    """Sweep ``routes`` on one Warp ``device`` with routes among routes (checked ``options``;
    no provenance). ValueError when two routes start with overlapping footprints."""
    dev, n = device, len(routes)
    host = _HostRoutes(routes, options.n_records, scene)
    plan = _Plan(
        scene=scene,
        device=dev,
        steps=options.steps,
        dt=options.dt,
        seed=options.kernel_seed,
        record_every=options.record_every,
        n_rec=options.n_records,
        chunk_steps=min(options.chunk_steps, max(options.steps, 1)),
        table=options.kernel_struct(),
    )
    start_time = time.perf_counter()
    if n:
        order = spatial_order(routes.field("cx"), routes.field("cz"))
        with reporting(progress, n * plan.steps) as report:
            _Stepper(plan, host, options, routes, order).run(report)
    return host.result(routes, plan, options.seed, dev.alias, time.perf_counter() - start_time)


class _Stepper:
    """Device buffers of every route, in storage (Morton) order, and the step loop."""

    def __init__(
        self,
        plan: _Plan,
        host: _HostRoutes,
        options: SweepOptions,
        routes: Routes,
        order: np.ndarray,
    ):
        """``host`` and ``routes`` in the caller's order; ``order`` (R,) the caller's index of
        each stored route (:func:`spatial_order`)."""
        dev, n = plan.device, len(routes)
        self.plan, self.host, self.routes, self.n, self.index = plan, host, routes, n, order
        self.tol = float(options.tol)
        self.radius = contact_radius(host, plan.dt)
        workers = 1 if dev.is_cuda else check_workers(options.workers)
        self.ranges = shard_bounds(n, n, workers, MIN_THREAD_ROUTES)
        self.executor = Executor(workers, what="range of interacting routes")
        self.terrain = [device_scene(plan.scene, dev).terrain, plan.table]
        self.stored = wp.array(order.astype(np.int32), dtype=int, device=dev)  # storage -> caller
        back = np.empty_like(order)
        back[order] = np.arange(n)
        self.back = wp.array(back.astype(np.int32), dtype=int, device=dev)  # caller -> storage
        views = host.views  # the host rows as CPU Warp arrays: no dtype checks, no copies
        self.params = take_rows(views.params, self.stored)
        self.start = take_rows(views.start, self.stored)
        self.per_route = host.waypoints.shape[0] == n  # else one row for every route
        wps = views.waypoints
        self.waypoints = take_rows(wps, self.stored) if self.per_route else wp.clone(wps, dev)
        self.state = [wp.empty(n, dtype=RouteState, device=dev) for _ in range(2)]
        self.proposals = wp.empty(n, dtype=Proposal, device=dev)
        self.points = wp.empty(n, dtype=wp.vec3, device=dev)
        self.poses = wp.empty(2 * n, dtype=wp.vec4, device=dev)
        self.reach = wp.empty(2 * n, dtype=float, device=dev)
        v = host.params["vehicle"]
        sizes = np.stack([v["length"], v["width"]], axis=1).astype(np.float32)[order]
        self.sizes = wp.array(sizes, dtype=wp.vec2, device=dev)
        self.priority = wp.array(priority(routes.route_id)[order], dtype=int, device=dev)
        rec = n if plan.n_rec else 0
        self.traj = wp.zeros((rec, plan.n_rec, TRAJ_VALUES), dtype=float, device=dev)
        self.traj_blocked = wp.zeros((rec, plan.n_rec), dtype=wp.uint8, device=dev)
        dim = hash_grid_dim(plan.scene, self.radius)
        self.grid = wp.HashGrid(dim, 1, dim, device=dev)

    def run(self, report: Callable[[int], None]) -> None:
        """Every step, then the final states (and trajectories) into the host's rows."""
        plan, n = self.plan, self.n

        def init(bounds: tuple[int, int]) -> None:  # a range's views: init_kernel indexes from 0
            a, b = bounds
            wps = self.waypoints[a:b] if self.per_route else self.waypoints
            wp.launch(init_kernel, dim=b - a, inputs=[*self.terrain, self.params[a:b],
                      self.start[a:b], wps], outputs=[self.state[0][a:b]], device=plan.device)  # fmt: skip

        self.executor.map(init, self.ranges)
        self.check_starts()
        steps = [self.recorded_step(parity) for parity in (0, 1)]
        for k in range(plan.steps):
            self.replay(steps[k % 2], k)
            if (k + 1) % plan.chunk_steps == 0 or k + 1 == plan.steps:
                if plan.device.is_cuda:
                    wp.synchronize_device(plan.device)
                report(n * ((k % plan.chunk_steps) + 1))
        self.to_host(self.state[plan.steps % 2], self.host.views.state)
        if plan.n_rec:
            self.to_host(self.traj, self.host.views.traj)
            self.to_host(self.traj_blocked, self.host.views.traj_blocked)

    def recorded_step(self, parity: int) -> list[tuple[wp.Launch, wp.Launch]]:
        """One step from ``state[parity]`` into the other buffer, per route range: its
        propose and resolve launches, recorded with step 0 (:meth:`replay` sets it)."""
        plan, dev = self.plan, self.plan.device
        cur, nxt = self.state[parity], self.state[1 - parity]
        launches = []
        for a, b in self.ranges:
            propose = wp.launch(propose_kernel, dim=b - a, inputs=[
                *self.terrain, plan.seed, 0, plan.dt, a, self.params, self.waypoints, cur,
                self.proposals, self.points, self.poses, self.reach],
                device=dev, record_cmd=True)  # fmt: skip
            resolve = wp.launch(resolve_kernel, dim=b - a, inputs=[
                self.grid.id, self.radius, self.tol, 0, plan.dt, plan.record_every, a,
                self.params, self.waypoints, cur, self.proposals, self.poses, self.reach,
                self.sizes, self.priority, nxt, self.traj, self.traj_blocked],
                device=dev, record_cmd=True)  # fmt: skip
            launches.append((propose, resolve))
        return launches

    def replay(self, launches: list[tuple[wp.Launch, wp.Launch]], step: int) -> None:
        """Step ``step``: every range's proposals, the hash grid over the starts, then every
        range's resolve (each kernel over all ranges before the next: they read each other's
        routes)."""

        def run(which: int, cmd: tuple[wp.Launch, wp.Launch]) -> None:
            cmd[which].set_param_by_name("step", step)
            cmd[which].launch()

        self.executor.map(functools.partial(run, 0), launches)
        self.grid.build(self.points, self.radius)
        self.executor.map(functools.partial(run, 1), launches)

    def to_host(self, stored: wp.array, rows: wp.array) -> None:
        """The stored rows ``stored`` into the host rows ``rows`` (a CPU view) in the caller's
        order: gathered on the device, then one copy (on the CPU straight into ``rows``)."""
        if self.plan.device.is_cpu:
            take_rows(stored, self.back, rows)
        else:
            wp.copy(rows, take_rows(stored, self.back))

    def launch_ranges(self, kernel, inputs: Callable[[int], list]) -> None:
        """``kernel`` over every route, one contiguous range a thread (``inputs(offset)``)."""
        dev = self.plan.device

        def launch(bounds: tuple[int, int]) -> None:
            wp.launch(kernel, dim=bounds[1] - bounds[0], inputs=inputs(bounds[0]), device=dev)

        self.executor.map(launch, self.ranges)

    def check_starts(self) -> None:
        """ValueError naming two routes whose start footprints overlap (SPEC §12 by ``tol``)."""
        dev, n = self.plan.device, self.n
        self.launch_ranges(start_points_kernel, lambda off: [off, self.state[0], self.points])
        self.grid.build(self.points, self.radius)
        other = wp.empty(n, dtype=int, device=dev)
        self.launch_ranges(start_overlap_kernel, lambda off: [
            self.grid.id, self.radius, self.tol, off, self.sizes, self.state[0], other])  # fmt: skip
        other = other.numpy()
        bad = np.flatnonzero(other >= 0)
        if len(bad):
            first = bad[np.argmin(self.index[bad])]  # the lowest index of the caller's
            i, j = sorted((self.index[first], self.index[other[first]]))
            rid = self.routes.route_id
            raise ValueError(
                f"interact=True: routes {rid[i]} and {rid[j]} (indices {i} and {j}) start with "
                f"overlapping footprints ({len(bad)} of {n} routes overlap another's start, by "
                f"more than tol={self.tol:g} m); place the starts apart"
            )
