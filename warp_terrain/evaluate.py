"""Terrain matching for a whole fleet in one call: ``evaluate(scene, fleet) -> Result``, and
``evaluate_device`` on device arrays.

The public entry points only: arguments are checked here (options by
:class:`~warp_terrain.options.EvaluateOptions`), then a cached
:class:`~warp_terrain.evaluator.Evaluator` (chunks, transfers, CPU threads) runs a launch
schedule (:mod:`warp_terrain.schedules`) of the kernels.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import warp as wp

from .device_arrays import as_float32, device_array, device_fleet, host_array
from .evaluator import cached_evaluator
from .fleet import FLEET_FIELDS, Fleet
from .options import (
    EvaluateOptions,
    check_chunk_size,
    check_scene,
    check_workers,
    resolve_options,
)
from .result import DeviceResult, Result
from .scene import Scene


def evaluate(
    scene: Scene,
    fleet: Fleet | dict | Any,
    *,
    device: str | None = None,
    samples: int = 16,
    tol: float = 1e-4,
    previous: Result | np.ndarray | None = None,
    hull_check: bool = False,
    hull_grid: int = 4,
    max_pitch_deg: float | None = None,
    max_roll_deg: float | None = None,
    sort: bool | None = None,
    chunk_size: int | None = None,
    workers: int | None = None,
    bvh: str | None = None,
    progress: bool | Any = False,
    multipass: bool | None = None,
    options: EvaluateOptions | None = None,
) -> Result:
    """Fit every vehicle of ``fleet`` to the terrain (SPEC §1-§9), all in parallel.

    Every argument is checked here, before anything runs (TypeError for a wrong type,
    ValueError naming the value and the bound).

    Args:
        scene: the terrain and its features, a :class:`Scene` (a name or path is a TypeError:
            load it once with ``Scene.load`` and pass the Scene).
        fleet: a :class:`Fleet`, a dict of columns or a DataFrame with ``cx, cz, heading_deg,
            length, width, clearance`` (optional ``max_pitch_deg, max_roll_deg``); a scalar or
            length-1 column is shared by all vehicles.
        device: ``"cpu"``, ``"cuda:N"`` or ``None`` (CUDA if present, else CPU).
        samples: K obstruction samples per corner pair, 1..4096. tol: height tolerance [m],
            a finite number >= 0 (not a bool).
        previous: an earlier :class:`Result` or (V, 4) heights; illegal vehicles report it.
        hull_check: SPEC §9 hull-strike check on a ``hull_grid`` x ``hull_grid`` lattice
            (``hull_grid`` 1..64).
        max_pitch_deg, max_roll_deg: fleet-wide limits [deg] (SPEC §9), unless the fleet has
            its own columns.
        sort: Morton-order processing (``None``: automatic). Results are in input order.
        chunk_size: vehicles per launch, 1..2**29 (bounds memory; default 1M on CPU, 16M on
            CUDA, where the host-array pipeline cuts pieces of at most 4M so that copies
            overlap kernels: ``warp_terrain.transfer``).
        workers: CPU threads, 1..1024 (default: all cores; 1 = one thread). Results never
            depend on it.
        bvh: terrain BVH constructor.
        progress: ``True`` for a progress bar over the chunks, or a callable given the number
            of vehicles done so far.
        multipass: the multi-pass launch (``None``: on CUDA); see :class:`~warp_terrain.Evaluator`.
        options: ``samples, tol, hull_check, hull_grid, sort, bvh, multipass`` as one
            :class:`~warp_terrain.options.EvaluateOptions` (then leave those keywords unset).

    Returns:
        :class:`Result` with numpy arrays in the fleet's order.
    """
    check_scene(scene)
    keywords = dict(samples=samples, tol=tol, hull_check=hull_check, hull_grid=hull_grid,
                    sort=sort, bvh=bvh, multipass=multipass)  # fmt: skip
    options = resolve_options(EvaluateOptions, options, keywords)
    check_chunk_size(chunk_size)
    n_workers = check_workers(workers)
    if isinstance(fleet, Mapping):  # torch / JAX / wp.array columns: NumPy on the host
        fleet = {k: host_array(v) for k, v in fleet.items()}
    if previous is not None and not isinstance(previous, Result):
        previous = host_array(previous)
    fleet = Fleet.from_any(fleet, workers=n_workers)
    if max_pitch_deg is not None or max_roll_deg is not None:
        cols = {k: getattr(fleet, k) for k in FLEET_FIELDS}
        cols["max_pitch_deg"] = fleet.max_pitch_deg if max_pitch_deg is None else max_pitch_deg
        cols["max_roll_deg"] = fleet.max_roll_deg if max_roll_deg is None else max_roll_deg
        extra, fleet = fleet.extra, Fleet.from_any(cols, workers=n_workers)
        fleet._set_extra(extra)
    ev = cached_evaluator(scene, device, options)
    return ev.evaluate(
        fleet, previous=previous, chunk_size=chunk_size, workers=workers, progress=progress
    )


def evaluate_device(
    scene: Scene,
    fleet: Mapping[str, Any],
    *,
    previous: Any | None = None,
    out: DeviceResult | None = None,
    samples: int = 16,
    tol: float = 1e-4,
    hull_check: bool = False,
    hull_grid: int = 4,
    sort: bool | None = None,
    bvh: str | None = None,
    multipass: bool | None = None,
    options: EvaluateOptions | None = None,
) -> DeviceResult:
    """:func:`evaluate` on device arrays, without host copies of the fleet or the results
    (see :meth:`~warp_terrain.Evaluator.launch` for the one count the CUDA launch reads back).

    Works as the first Warp call of a process (Warp is initialised here).

    Args:
        fleet: ``cx, cz, heading_deg, length, width, clearance`` and optional
            ``max_pitch_deg, max_roll_deg`` [deg] (SPEC §9; inf = off), the same fields and
            units as :func:`evaluate`; any other key is an error. Each is a 1-D ``wp.array``
            or DLPack tensor (torch, JAX, CuPy, NumPy) of length V or 1, all on one device
            (which the call runs on), or a Python/NumPy number (shared by all vehicles, put on
            that device). float32 arrays are used in place; other numeric dtypes (float64,
            integers) are cast to a float32 copy on the device, as the limits are converted to
            radians. Numbers are checked like :func:`evaluate`'s; array values are not (that
            would need a host copy): use :func:`evaluate` for validated input.
            Device arrays are in the scene's **local** coordinates: ``cx - x0``, ``cz - z0``
            with ``(x0, y0, z0) = scene.local_origin`` (float32 cannot hold UTM-size world
            coordinates; ``scene.to_local`` converts), and so are the heights returned
            (``scene.height_to_world`` adds ``y0``) and ``previous``. With the default
            ``local_origin`` a scene near the world origin has ``(0, 0, 0)``: no change.
        previous: optional (V, 4) float tensor / (V,) vec4 array of previous heights [m].
        out: optional preallocated :class:`DeviceResult` whose arrays are exactly V long,
            of :attr:`DeviceResult.DTYPES` and on the fleet's device.
        multipass: the multi-pass launch (``None``: on CUDA); see :class:`~warp_terrain.Evaluator`.
        options: the options as one :class:`~warp_terrain.options.EvaluateOptions` (then
            leave ``samples, tol, hull_check, hull_grid, sort, bvh, multipass`` unset).

    Returns:
        :class:`DeviceResult` of ``wp.array`` on the fleet's device (``wp.to_torch`` /
        ``wp.to_jax`` or DLPack to hand them back).
    """
    arrays = device_fleet(fleet)
    dev = arrays["cx"].device
    n = max(a.shape[0] for a in arrays.values())
    prev = None
    if previous is not None:
        prev = device_array("previous", previous)
        if prev.dtype != wp.vec4:
            if prev.ndim != 2 or prev.shape[1] != 4:
                raise ValueError(f"previous must hold {n} poses (V, 4), got shape {prev.shape}")
            prev = as_float32("previous", prev).view(wp.vec4)  # (V, 4) -> (V,) vec4, no copy
        if prev.shape[0] != n or prev.device != dev:
            raise ValueError(
                f"previous must hold {n} poses on {dev}, got shape {prev.shape} on {prev.device}"
            )
    if out is None:
        out = DeviceResult.allocate(n, dev)
    else:
        out.check(n, dev)
    keywords = dict(samples=samples, tol=tol, hull_check=hull_check, hull_grid=hull_grid,
                    sort=sort, bvh=bvh, multipass=multipass)  # fmt: skip
    options = resolve_options(EvaluateOptions, options, keywords)
    return cached_evaluator(scene, dev, options).launch(arrays, out, prev)
