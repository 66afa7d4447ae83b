"""``sweep(scene, routes, steps=..., dt=...)``: the entry point, which checks every argument
and hands the routes to an engine (this process on one device or several, or Ray)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..distributed import sweep_ray
from ..options import (
    DEFAULT_CHUNK_STEPS,
    DEFAULT_MAX_RECORD_BYTES,
    SweepOptions,
    check_scene,
    sweep_options,
)
from ..scene import Scene
from .devices import device_list, sweep_devices
from .interact import run_interacting
from .local import run_local
from .result import SweepResult, with_provenance
from .routes import Routes


def sweep(
    scene: Scene,
    routes: Routes,
    *,
    steps: int | None = None,
    dt: float | None = None,
    device: str | None = None,
    seed: int = 0,
    record_every: int = 0,
    workers: int | None = None,
    chunk_steps: int = DEFAULT_CHUNK_STEPS,
    chunk_routes: int | None = None,
    samples: int = 16,
    tol: float = 1e-4,
    hull_check: bool = False,
    hull_grid: int = 4,
    max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES,
    interact: bool = False,
    sort: bool | None = None,
    progress: bool | Callable[[int], Any] = False,
    engine: str = "local",
    address: str | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
    max_retries: int = 3,
    options: SweepOptions | None = None,
) -> SweepResult:
    """Step every route ``steps`` times (SPEC §10), all routes in parallel.

    Each step aims at the current waypoint (if any), adds the seeded heading noise, proposes
    ``c + v·dt·(cos ψ, sin ψ)`` and evaluates it like :func:`warp_terrain.evaluate`. A legal
    proposal is accepted; an illegal one keeps the previous centre, pose *and heading (before
    this step's noise)*, counts a blocked step and, with ``block_turn_deg``, turns the heading
    by a seeded U(-b, b) that the next try uses as is (no re-aiming). Passing the last waypoint
    stops the route. Full rule: ``kernels/sweep.py``.

    Args:
        scene: the terrain.
        routes: :class:`Routes` (starts, vehicles, steering).
        steps: steps per route, 0..2**30. dt: step duration [s], > 0 (both needed, unless
            ``options`` holds them). Every option is checked by
            :class:`~warp_terrain.options.SweepOptions` before anything runs.
        device: ``"cpu"``, ``"cuda:N"`` or ``None`` (CUDA if present, else CPU).
        seed: the sweep's seed (any int; taken mod 2**32). With the route ids it fixes every
            random draw.
        record_every: record the pose every this many steps (0: no trajectory).
        workers: CPU threads (default all cores). Never changes a result.
        chunk_steps: steps per launch (the progress bar moves between launches).
        chunk_routes: routes per launch (bounds device memory).
        samples, tol, hull_check, hull_grid: as for :func:`warp_terrain.evaluate`.
        max_record_bytes: trajectory memory limit, checked before anything runs.
        interact: routes among routes (SPEC §12): each step, a terrain-legal proposal that
            overlaps another route's footprint at the start of the step, or the proposal of
            a route of lower id, is blocked with cause ``blocked_collision``
            (``kernels/interact.py``). All routes then run on one device (not on several,
            nor on the Ray engine: ValueError) and must start apart (ValueError naming two
            that overlap). Off: routes never see each other.
        sort: step the routes in the Morton order of their centres, re-sorted before each
            chunk of steps, so neighbouring threads read neighbouring terrain (``None``:
            where it pays, on CUDA: 1.19-1.27x on an H100, 1.30-1.40x among objects; on the CPU it
            gained nothing). Results
            never depend on it.
        progress: ``True`` for a tqdm bar, or a callable given the route-steps done so far
            after every launch.
        engine: ``"local"`` (this process) or ``"ray"``: chunks of ``chunk_routes`` routes run
            as Ray tasks, one CPU core (``workers`` cores) or one GPU each, merged into the
            same result (:func:`warp_terrain.distributed.sweep_ray`; needs
            ``pip install "warp-terrain[ray]"``).
        address, checkpoint_dir, resume, max_retries: Ray engine only: the cluster to connect
            to, the folder finished chunks are saved to, load those and run only the missing
            ones, task retries after a worker died.
        options: ``steps, dt, seed, record_every, workers, chunk_steps, chunk_routes,
            samples, tol, hull_check, hull_grid, max_record_bytes, interact, sort`` as one
            :class:`~warp_terrain.options.SweepOptions` (then leave those keywords unset).

    Returns:
        :class:`SweepResult` with numpy arrays in the routes' order.
    """
    check_scene(scene)
    if not isinstance(routes, Routes):
        raise TypeError(f"routes must be a warp_terrain.Routes, got {type(routes).__name__}")
    if engine not in ("local", "ray"):
        raise ValueError(f'engine must be "local" or "ray", got {engine!r}')
    # the options every engine and device shard passes on unchanged
    options = sweep_options(options, steps=steps, dt=dt, seed=seed, record_every=record_every,
                            workers=workers, chunk_steps=chunk_steps, chunk_routes=chunk_routes,
                            samples=samples, tol=tol, hull_check=hull_check, hull_grid=hull_grid,
                            max_record_bytes=max_record_bytes, interact=interact,
                            sort=sort)  # fmt: skip
    options.check_record_memory(len(routes))
    if engine == "ray":
        result = sweep_ray(
            scene,
            routes,
            device=device,
            progress=progress,
            address=address,
            checkpoint_dir=checkpoint_dir,
            resume=resume,
            max_retries=max_retries,
            options=options,
        )
        return with_provenance(result, scene, routes, options, engine)
    if address is not None or checkpoint_dir is not None or resume:
        raise ValueError('address, checkpoint_dir and resume need engine="ray"')
    devices = device_list(device)
    if len(devices) > 1:
        result = sweep_devices(scene, routes, devices, progress, options)
    elif options.interact:
        result = run_interacting(scene, routes, devices[0], options, progress)
    else:
        result = run_local(scene, routes, devices[0], options, progress)
    return with_provenance(result, scene, routes, options)
