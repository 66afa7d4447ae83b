"""The local sweep engine: route shards on one device, CPU threads taking shards from a queue.

One Warp thread per route loops over a chunk of steps inside the kernel (``kernels/sweep.py``;
the step rule is documented there); the host launches chunk after chunk (a CUDA graph replayed
on GPUs) and updates a progress bar between them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import warp as wp

from ..blocks import block_dim
from ..conversions import to_host, to_kernel
from ..device_scene import device_scene
from ..executor import Executor, shard_bounds
from ..kernels.evaluate import AnyLevels, NoLevels
from ..kernels.sweep import (
    TRAJ_VALUES,
    RouteParams,
    RouteState,
    advance_kernel,
    init_kernel,
    route_keys_kernel,
    sweep_kernel,
)
from ..options import SweepOptions, check_workers
from ..ordering import morton_scale, routes_sort_pays
from ..progress import reporting
from ..scene import Scene
from ..vehicle import HEIGHT_FIELDS, kernel_columns
from .result import SweepResult, Trajectory
from .routes import Routes

#: Default routes per launch (bounds device memory: about 120 bytes a route + trajectory).
DEFAULT_CHUNK_ROUTES = {"cpu": 1 << 18, "cuda": 1 << 22}

#: Route shards per CPU worker thread, taken as threads come free (load balance); 1 = one
#: shard a thread (what benchmarks/cpu_scaling.py compares against).
SHARDS_PER_WORKER = 4
#: Fewest route-steps worth a shard (a shard costs about 1 ms of copies and launches).
MIN_SHARD_ROUTE_STEPS = 50_000


def run_local(
    scene: Scene,
    routes: Routes,
    device,
    options: SweepOptions,
    progress: bool | Callable[[int], Any] = False,
) -> SweepResult:
    """Sweep ``routes`` on one Warp ``device`` (checked ``options``; no provenance)."""
    dev = device
    steps, record_every = options.steps, options.record_every
    chunk_steps = min(options.chunk_steps, max(steps, 1))  # step + chunk stays in int32
    n = len(routes)
    chunk = options.chunk_routes or DEFAULT_CHUNK_ROUTES["cuda" if dev.is_cuda else "cpu"]
    n_workers = 1 if dev.is_cuda else check_workers(options.workers)

    host = _HostRoutes(routes, options.n_records, scene)
    plan = _Plan(
        scene=scene,
        device=dev,
        steps=steps,
        dt=options.dt,
        seed=options.kernel_seed,
        record_every=record_every,
        n_rec=options.n_records,
        chunk_steps=chunk_steps,
        table=options.kernel_struct(),
        levels=sweep_levels(host.params),
        sort_routes=routes_sort_pays(dev, options.sort),
    )
    device_scene(scene, dev)  # build the scene's BVHs before threads or capture
    for kernel in (init_kernel, sweep_kernel, advance_kernel, route_keys_kernel):
        wp.load_module(kernel.module, device=dev)

    bounds = shard_bounds(n, chunk, n_workers * _shards_per_worker(n * steps, n_workers))
    start_time = time.perf_counter()
    with reporting(progress, n * steps) as report:
        # Threads take shards as they come free (a blocked route ends early, so shards
        # differ in cost); each thread keeps one runner's buffers.
        Executor(n_workers, what="shard of routes").run(
            lambda runner, b: runner.run_shard(*b, report), bounds,
            state=lambda: _Runner(plan, host, bounds),
        )  # fmt: skip
        wp.synchronize_device(dev)
    seconds = time.perf_counter() - start_time
    return host.result(routes, plan, options.seed, dev.alias, seconds)


def _shards_per_worker(route_steps: int, n_workers: int) -> int:
    """Shards per CPU thread: up to ``SHARDS_PER_WORKER`` while each keeps
    ``MIN_SHARD_ROUTE_STEPS`` of work."""
    if n_workers <= 1:
        return 1
    return max(1, min(SHARDS_PER_WORKER, route_steps // (n_workers * MIN_SHARD_ROUTE_STEPS)))


def route_levels(routes: Routes, scene: Scene) -> np.ndarray:
    """(R,) int32: 1 where a route's steps stand at its last accepted ``y`` (SPEC §13,
    kernels/sweep.py): every route on a scene with levels (``Scene.has_levels``: a culvert or
    a mesh with overhangs), and a route that gives ``y_ref``. 0 elsewhere, so a plain scene's
    routes without ``y_ref`` run today's path, bit for bit. Decided per route (not per
    launch), so a route's result does not depend on which routes share its launch."""
    if scene.has_levels:
        return np.ones(len(routes), np.int32)
    return np.isfinite(routes.field("y_ref")).astype(np.int32)


def sweep_levels(params: np.ndarray) -> Any:
    """The sweep kernel's levels tag for routes ``params`` (``RouteParams`` rows):
    ``NoLevels()`` when no route stands on a level (``route_levels`` 0) nor gives ``y_ref`` or
    ``hull_height``, so the kernel compiled without the level path runs them (what the other
    one answers for such routes, bit for bit); else ``AnyLevels()``: each route tested."""
    v = params["vehicle"]
    levels = params["levels"].any() or np.isfinite(v["y_ref"]).any()
    return AnyLevels() if levels or np.isfinite(v["hull_height"]).any() else NoLevels()


@dataclass
class _Plan:
    scene: Scene
    device: Any
    steps: int
    dt: float
    seed: int
    record_every: int
    n_rec: int
    chunk_steps: int
    table: Any  # the kernels' TableOptions struct
    levels: Any = None  # the sweep kernel's tag (sweep_levels), once a call; interact: unused
    sort_routes: bool = False  # each chunk in the Morton order of the routes' centres


class _HostRoutes:
    """Kernel inputs broadcast to R routes, and host result buffers the runners fill."""

    def __init__(self, routes: Routes, n_rec: int, scene: Scene) -> None:
        n = len(routes)
        self.origin = origin = scene.local_origin
        params = np.zeros(n, dtype=RouteParams.numpy_dtype())
        params["route_id"] = routes.route_id.astype(np.int32)
        for k, name in (
            ("speed", "speed"),
            ("heading_noise", "heading_noise_deg"),
            ("block_turn", "block_turn_deg"),
            ("waypoint_radius", "waypoint_radius"),
        ):
            params[k] = routes.field(name)
        # the loop's edge: the vehicle record in the kernels' units (the vehicle table's
        # VehicleField.to_kernel, which conversions.to_kernel calls too); starts and waypoints
        # world -> the scene's local float32 frame (#15, conversions.to_kernel)
        for k, a in kernel_columns(routes.field).items():
            params["vehicle"][k] = to_kernel(k, a, origin) if k in HEIGHT_FIELDS else a
        params["waypoint_count"] = routes.field("waypoint_count")
        params["levels"] = route_levels(routes, scene)
        self.params = params
        start_x, start_z = (to_kernel(k, routes.field(k), origin) for k in ("cx", "cz"))
        self.start = np.ascontiguousarray(
            np.stack([start_x, start_z, routes.field("heading_deg")], axis=1), np.float32
        )
        self.waypoints = np.zeros((1, 1, 2), np.float32)
        if routes.waypoints is not None:
            wps = routes.waypoints
            self.waypoints = np.ascontiguousarray(
                np.stack([to_kernel("cx", wps[..., 0], origin),
                          to_kernel("cz", wps[..., 1], origin)], -1)
            )  # fmt: skip
        self.state = np.zeros(n, dtype=RouteState.numpy_dtype())
        self.traj = np.zeros((n, n_rec, TRAJ_VALUES), np.float32)
        self.traj_blocked = np.zeros((n, n_rec), np.uint8)
        self.views = _HostViews(self)

    def result(self, routes: Routes, plan: _Plan, seed: int, device: str, seconds: float):
        s, origin = self.state, self.origin  # local -> world at the loop's edge (#15)
        traj = None
        if plan.record_every:
            t = self.traj
            traj = Trajectory(
                record_every=plan.record_every,
                step=plan.record_every * np.arange(1, plan.n_rec + 1),
                cx=to_host("cx", t[:, :, 0], origin),
                cz=to_host("cz", t[:, :, 1], origin),
                y=to_host("y", t[:, :, 2], origin),
                pitch=np.ascontiguousarray(t[:, :, 3]),
                roll=np.ascontiguousarray(t[:, :, 4]),
                blocked=self.traj_blocked.astype(bool),
            )
        f32 = np.float32
        return SweepResult(
            route_id=routes.route_id.copy(),
            start_cx=routes.field("cx").copy(),
            start_cz=routes.field("cz").copy(),
            start_heading_deg=self.start[:, 2].copy(),
            distance=s["distance"].astype(f32),
            blocked_steps=s["blocked"].astype(np.int32),
            blocked_belly_strike=s["blocked_belly"].astype(np.int32),
            blocked_too_steep=s["blocked_steep"].astype(np.int32),
            blocked_no_ground=s["blocked_no_ground"].astype(np.int32),
            blocked_collision=s["blocked_collision"].astype(np.int32),
            blocked_headroom=s["blocked_headroom"].astype(np.int32),
            steps_taken=s["steps_taken"].astype(np.int32),
            max_abs_pitch=s["max_pitch"].astype(f32),
            max_abs_roll=s["max_roll"].astype(f32),
            final_cx=to_host("cx", s["cx"], origin),
            final_cz=to_host("cz", s["cz"], origin),
            final_heading_deg=s["heading"].astype(f32),
            final_pose_heading_deg=s["pose_heading"].astype(f32),
            final_y=to_host("y", s["y"], origin),
            final_pitch=s["pitch"].astype(f32),
            final_roll=s["roll"].astype(f32),
            last_status=s["status"].astype(np.int32),
            reached_goal=s["done"].astype(bool),
            trajectory=traj,
            steps=plan.steps,
            dt=plan.dt,
            seed=int(seed),
            device=device,
            seconds=seconds,
        )


class _HostViews:
    """CPU Warp arrays over the memory of a :class:`_HostRoutes`' numpy arrays (no copy), so a
    shard's inputs and results move with one ``wp.copy`` at an offset each. A numpy -> Warp
    conversion a shard (mostly the structs' dtype check, longer since RouteParams holds the
    Vehicle struct) cost more host time than the shard's launches, and a many-thread sweep's
    shards wait for each other's host time (the GIL): docs/notes.md, #22."""

    def __init__(self, host: _HostRoutes) -> None:
        self.params = _alias(host.params, RouteParams, host.params.shape)  # (n,)
        self.start = _alias(host.start, wp.vec3, host.start.shape[:1])  # (n,)
        self.waypoints = _alias(host.waypoints, wp.vec2, host.waypoints.shape[:2])  # (n or 1, W)
        self.state = _alias(host.state, RouteState, host.state.shape)  # (n,)
        self.traj = _alias(host.traj, float, host.traj.shape)  # (n, n_rec, TRAJ_VALUES)
        self.traj_blocked = _alias(host.traj_blocked, wp.uint8, host.traj_blocked.shape)


def _alias(a: np.ndarray, dtype, shape: tuple[int, ...]) -> wp.array:
    """The memory of C-contiguous ``a`` as a CPU Warp array of ``dtype`` and ``shape`` (no copy;
    no dtype check: ``a`` was made with that dtype's layout, here checked by its size). The
    caller keeps ``a`` alive."""
    nbytes = math.prod(shape) * wp.types.type_size_in_bytes(dtype)
    if not a.flags.c_contiguous or a.nbytes != nbytes:
        raise RuntimeError(f"cannot view a {a.dtype} array of shape {a.shape} as {shape} {dtype}")
    return wp.array(ptr=a.ctypes.data, dtype=dtype, shape=shape, device="cpu")


def _copy_rows(dest: wp.array, src: wp.array, dest_row: int, src_row: int, rows: int) -> None:
    """Copy ``rows`` rows (first-axis entries) of contiguous ``src`` from ``src_row`` into
    contiguous ``dest`` at ``dest_row`` (Warp's offsets count elements of the flat array)."""
    per_row = src.size // src.shape[0] if src.shape[0] else 0
    if rows and per_row:
        wp.copy(dest, src, dest_offset=dest_row * per_row, src_offset=src_row * per_row,
                count=rows * per_row)  # fmt: skip


class _Runner:
    """Device buffers for one worker; runs its route shards one after another.

    Buffers are allocated once at the largest shard's size and reused, so a CUDA graph
    captured for one shard size replays for every shard of that size.
    """

    def __init__(self, plan: _Plan, host: _HostRoutes, bounds: list[tuple[int, int]]) -> None:
        self.plan = plan
        self.host = host
        self.bounds = bounds
        dev = plan.device
        cap = max(b - a for a, b in bounds)
        self.params = wp.empty(cap, dtype=RouteParams, device=dev)
        self.start = wp.empty(cap, dtype=wp.vec3, device=dev)
        self.state = wp.empty(cap, dtype=RouteState, device=dev)
        rec = cap if plan.n_rec else 0
        self.traj = wp.empty((rec, plan.n_rec, TRAJ_VALUES), dtype=float, device=dev)
        self.traj_blocked = wp.empty((rec, plan.n_rec), dtype=wp.uint8, device=dev)
        self.step_begin = wp.zeros(1, dtype=int, device=dev)
        # Waypoints shared by all routes (one row) are uploaded once; per-route rows per shard.
        self.per_route_waypoints = len(host.waypoints) > 1
        if self.per_route_waypoints:
            self.waypoints = wp.empty((cap, host.waypoints.shape[1]), dtype=wp.vec2, device=dev)
        else:
            self.waypoints = wp.array(host.waypoints, dtype=wp.vec2, device=dev)
        self.graphs: dict[tuple[int, int | None], Any] = {}
        self.ds = device_scene(plan.scene, dev)
        # the Morton sort's keys and order (radix_sort_pairs: twice the length); empty: none
        sort_cap = 2 * cap if plan.sort_routes else 0
        self.keys = wp.empty(sort_cap, dtype=int, device=dev)
        self.order = wp.empty(sort_cap, dtype=int, device=dev)
        self.morton = morton_scale(plan.scene.local_bounds)

    def sort_routes(self, state: wp.array) -> None:
        """Put the ``state``'s routes in the Morton order of their centres (finished ones
        last) in ``self.order[:m]``: a chunk's threads then step neighbours on the ground
        together (coherent grid and object reads, similar branches)."""
        m = state.shape[0]
        wp.launch(route_keys_kernel, dim=m, inputs=[state, *self.morton],
                  outputs=[self.keys, self.order], device=state.device)  # fmt: skip
        wp.utils.radix_sort_pairs(self.keys, self.order, m)

    def run_shard(self, start: int, stop: int, report: Callable[[int], None]) -> None:
        plan, host, dev, m = self.plan, self.host, self.plan.device, stop - start
        # this shard's views, made once: a fresh view costs every launch that takes it
        params, start_pose, state = self.params[:m], self.start[:m], self.state[:m]
        _copy_rows(params, host.views.params, 0, start, m)
        _copy_rows(start_pose, host.views.start, 0, start, m)
        wps = self.waypoints
        if self.per_route_waypoints:
            wps = self.waypoints[:m]
            _copy_rows(wps, host.views.waypoints, 0, start, m)
        terrain = [self.ds.terrain, plan.table]
        wp.launch(
            init_kernel,
            dim=m,
            inputs=[*terrain, params, start_pose, wps],
            outputs=[state],
            device=dev,
        )
        self.step_begin.zero_()

        traj, traj_blocked = self.traj, self.traj_blocked  # empty without recording
        if plan.n_rec:
            traj, traj_blocked = self.traj[:m], self.traj_blocked[:m]
        order = self.order[:m] if plan.sort_routes else self.order
        sweep_inputs = [*terrain, plan.levels, plan.seed, plan.steps, plan.chunk_steps, plan.dt,
                        self.step_begin, plan.record_every, params, wps, state, order]  # fmt: skip
        sweep_block = block_dim("sweep", dev)

        def launch_sweep() -> None:
            wp.launch(
                sweep_kernel,
                dim=m,
                inputs=sweep_inputs,
                outputs=[traj, traj_blocked],
                device=dev,
                block_dim=sweep_block,
            )

        graph = step_begin = None
        if dev.is_cuda:
            key = (m, sweep_block)  # a graph holds its launches' block size
            graph = self.graphs.get(key)
            if graph is None:  # the module at that block size is loaded before the capture
                wp.load_module(sweep_kernel.module, device=dev, block_dim=key[1])
                with wp.ScopedCapture(device=dev) as capture:
                    launch_sweep()
                    wp.launch(advance_kernel, dim=1, inputs=[self.step_begin, plan.chunk_steps],
                              device=dev)  # fmt: skip
                graph = self.graphs[key] = capture.graph
        else:  # on the CPU the first step lives in host memory: set there, no advance launch
            step_begin = self.step_begin.numpy()
        for k0 in range(0, plan.steps, plan.chunk_steps):
            if plan.sort_routes:
                self.sort_routes(state)
            if graph is not None:
                wp.capture_launch(graph)
                wp.synchronize_device(dev)
            else:
                step_begin[0] = k0
                launch_sweep()
            report(m * (min(k0 + plan.chunk_steps, plan.steps) - k0))
        _copy_rows(host.views.state, state, start, 0, m)
        if plan.n_rec:
            _copy_rows(host.views.traj, traj, start, 0, m)
            _copy_rows(host.views.traj_blocked, traj_blocked, start, 0, m)
        if dev.is_cuda:
            wp.synchronize_device(dev)  # the copies into host memory have landed
