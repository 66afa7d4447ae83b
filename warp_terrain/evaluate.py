"""Terrain matching for a whole fleet in one call: ``evaluate(scene, fleet) -> Result``."""

from __future__ import annotations

import math
import os
import threading
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import warp as wp

from .checks import (
    MAX_CHUNK_VEHICLES,
    MAX_HULL_GRID,
    MAX_SAMPLES,
    MAX_WORKERS,
    bool_option,
    int_option,
)
from .device_arrays import DEG_TO_RAD, as_float32, device_array, host_array, is_scalar
from .device_scene import DeviceScene, device_scene, resolve_device
from .fleet import OPTIONAL as LIMIT_FIELDS
from .fleet import Fleet, check_rule, numeric_field
from .kernels import pipeline
from .kernels.evaluate import FleetArrays, Outputs, evaluate_kernel
from .kernels.ground import TableOptions
from .ordering import SORT_MIN_COUNT, morton_order
from .progress import progress_reporter
from .result import Result, provenance
from .scene import Scene
from .shards import shard_bounds, worker_pool
from .tiles import Tile, guided_weights, spatial_tiles

FLEET_FIELDS = ("cx", "cz", "heading_deg", "length", "width", "clearance")
OUTPUT_FIELDS = ("heights", "y", "pitch", "roll", "status", "branch", "flags", "feature", "rays")

#: Most threads in one launch (Warp thread ids are int32); larger sample passes are split.
MAX_LAUNCH_THREADS = 2**31 - 1

#: Vehicles per launch. Bounds device memory (about 80 bytes a vehicle in flight).
DEFAULT_CHUNK = {"cpu": 1 << 20, "cuda": 1 << 24}

#: On CUDA, passes 3-4 run before the flagged count is known, over sample rows allocated for
#: at least this many (or n / 16) flagged vehicles; more run in a second round.
MIN_SAMPLE_ROWS = 1024

#: Threads of a CUDA pass 3 or 4 launch whose size the host does not know (they stride).
STRIDING_THREADS = 1 << 19

#: Fewest vehicles worth a CPU worker thread of their own.
MIN_SHARD = 4096

#: Spatial tiles per CPU worker, in rounds of halving size (``tiles.guided_weights``): threads
#: take them as they come free, so the small last ones balance the load; 0 cuts by input
#: range instead (what benchmarks/cpu_scaling.py compares against). Four against six on two
#: 16-core hosts: 12.6x / 12.8x and 10.3x / 9.9x (the noise is ~3%); four makes fewer
#: launches and merges, each a few GIL hand-offs (benchmarks/RESULTS.md, fourth session).
TILES_PER_WORKER = 4


def check_table_options(
    samples: Any, tol: Any, hull_check: Any, hull_grid: Any
) -> tuple[int, float, bool, int]:
    """The one check of the table options, shared by :func:`evaluate`, :class:`Evaluator`,
    :func:`warp_terrain.sweep`, the Ray engine and the CLI.

    ``samples`` in [1, ``MAX_SAMPLES``] (4096), ``tol`` a finite number >= 0 m (a bool is not
    a number; numpy scalars are), ``hull_check`` a bool, ``hull_grid`` in [1, ``MAX_HULL_GRID``]
    (64). Raises TypeError (wrong type) or ValueError (out of range, naming the bound).

    Returns:
        ``(samples, tol, hull_check, hull_grid)`` as int, float, bool, int.
    """
    samples = int_option("samples", samples, 1, MAX_SAMPLES)
    if isinstance(tol, (bool, np.bool_)) or not isinstance(
        tol, (int, float, np.integer, np.floating)
    ):
        raise TypeError(f"tol must be a number of metres, got {tol!r}")
    if not (math.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be a finite number >= 0 m, got {tol!r}")
    hull_check = bool_option("hull_check", hull_check)
    hull_grid = int_option("hull_grid", hull_grid, 1, MAX_HULL_GRID)
    return samples, float(tol), hull_check, hull_grid


def check_scene(scene: Any) -> Scene:
    """``scene`` if it is a :class:`Scene`; a TypeError that says how to load one otherwise
    (a name or path is not loaded here: that would rebuild the scene and its BVH every call)."""
    if isinstance(scene, Scene):
        return scene
    hint = ""
    if isinstance(scene, (str, os.PathLike)):
        hint = f"; load it once with wt.Scene.load({str(scene)!r}) and pass the Scene"
    raise TypeError(f"scene must be a warp_terrain.Scene, got {type(scene).__name__}{hint}")


def table_options(samples: int, tol: float, hull_grid: int) -> TableOptions:
    """The kernels' :class:`TableOptions` struct (``hull_grid`` 0: hull check off)."""
    options = TableOptions()
    options.tol, options.samples, options.hull_grid = float(tol), int(samples), int(hull_grid)
    return options


def fleet_arrays(fleet: dict[str, wp.array]) -> FleetArrays:
    """The kernels' :class:`FleetArrays` struct of a dict of ``FLEET_FIELDS`` + ``max_pitch``,
    ``max_roll`` device arrays (no copies)."""
    arrays = FleetArrays()
    for k in (*FLEET_FIELDS, "max_pitch", "max_roll"):
        setattr(arrays, k, fleet[k])
    return arrays


@dataclass(repr=False)
class DeviceResult:
    """Device output arrays of one launch, each of length n (see :class:`Result`)."""

    #: dtype of each array: the kernels' ``Outputs``.
    DTYPES = {
        "heights": wp.vec4,
        **dict.fromkeys(("y", "pitch", "roll"), wp.float32),
        **dict.fromkeys(("status", "branch", "flags", "feature", "rays"), wp.int32),
    }

    heights: wp.array  # vec4
    y: wp.array
    pitch: wp.array
    roll: wp.array
    status: wp.array
    branch: wp.array
    flags: wp.array
    feature: wp.array
    rays: wp.array

    @classmethod
    def allocate(cls, n: int, device) -> DeviceResult:
        return cls(**{k: wp.empty(n, dtype=t, device=device) for k, t in cls.DTYPES.items()})

    def check(self, n: int, device) -> None:
        """Raise ``ValueError`` naming the first array that is not (n,) of its dtype on
        ``device`` (a longer one would be read and written past the fleet's end)."""
        for k, t in self.DTYPES.items():
            a = getattr(self, k)
            if not isinstance(a, wp.array) or a.shape != (n,) or a.dtype != t or a.device != device:
                got = (
                    f"shape {a.shape} {wp.types.type_repr(a.dtype)} on {a.device}"
                    if isinstance(a, wp.array)
                    else type(a).__name__
                )
                raise ValueError(
                    f"out.{k} must be a ({n},) {wp.types.type_repr(t)} array on {device} "
                    f"(the fleet's length and device), got {got}"
                )

    def __len__(self) -> int:
        return self.y.shape[0]

    def __repr__(self) -> str:
        return f"DeviceResult({len(self):,} vehicles on {self.y.device})"

    def view(self, start: int, stop: int) -> DeviceResult:
        return DeviceResult(**{k: getattr(self, k)[start:stop] for k in OUTPUT_FIELDS})

    def kernel_outputs(self) -> Outputs:
        """The same arrays as the kernels' ``Outputs`` struct."""
        outputs = Outputs()
        for k in OUTPUT_FIELDS:
            setattr(outputs, k, getattr(self, k))
        return outputs


@dataclass
class PassBuffers:
    """Working arrays of the multi-pass launch (kernels/pipeline.py) for ``capacity`` vehicles.

    Attributes:
        corner_heights: pass 1 corner rays, float32 (capacity, 4), row i = vehicle i.
        governing: pass 1 governing feature of vehicle i, int32 (capacity,).
        special: pass 2 flag of vehicle i, int32 (capacity,).
        flags, rows: the flags in processing order and their inclusive scan, int32 (capacity,).
        special_list: the flagged vehicles in processing order, int32 (capacity,).
        sample_heights: pass 3 output, float32 (>= S, 4 K); grows to the largest S seen.
        count_host: the flagged count S read back, int32 (1,) (pinned host memory on CUDA).
    """

    corner_heights: wp.array
    governing: wp.array
    special: wp.array
    flags: wp.array
    rows: wp.array
    special_list: wp.array
    sample_heights: wp.array
    count_host: wp.array | None = None
    _prefixes: dict = field(default_factory=dict, repr=False)

    @classmethod
    def allocate(cls, capacity: int, device) -> PassBuffers:
        ints = ("governing", "special", "flags", "rows", "special_list")
        return cls(
            corner_heights=wp.empty((capacity, 4), dtype=float, device=device),
            **{k: wp.empty(capacity, dtype=int, device=device) for k in ints},
            sample_heights=wp.empty((0, 0), dtype=float, device=device),
        )

    @property
    def capacity(self) -> int:
        return self.special.shape[0]

    def prefix(self, name: str, n: int, dtype=None) -> wp.array:
        """The first n rows of array ``name`` (as ``dtype`` rows if given), made once per n:
        a Warp array view costs ~15 µs of Python, and a launch takes several."""
        key = (name, n, dtype)
        if key not in self._prefixes:
            view = getattr(self, name)[:n]
            self._prefixes[key] = view if dtype is None else view.view(dtype)
        return self._prefixes[key]

    def view(self, start: int, stop: int) -> PassBuffers:
        """The per-vehicle arrays of vehicles [start, stop) (list arrays left empty)."""
        empty = self.special[:0]
        return PassBuffers(
            corner_heights=self.corner_heights[start:stop],
            governing=self.governing[start:stop],
            special=self.special[start:stop],
            flags=empty,
            rows=empty,
            special_list=empty,
            sample_heights=self.sample_heights,
        )

    def grow_samples(self, rows: int, samples: int) -> int:
        """Make ``sample_heights`` hold at least ``rows`` rows of 4 K; returns its rows."""
        shape = self.sample_heights.shape
        if shape[0] < rows or shape[1] != 4 * samples:
            rows = max(rows, shape[0] if shape[1] == 4 * samples else 0)
            self.sample_heights = wp.empty(
                (rows, 4 * samples), dtype=float, device=self.rows.device
            )
        return self.sample_heights.shape[0]

    def read_count(self, rows: wp.array, n: int) -> int:
        """The flagged count (the scan's last element); waits for the device."""
        if self.count_host is None:
            self.count_host = wp.empty(1, dtype=int, device="cpu", pinned=rows.device.is_cuda)
        wp.copy(self.count_host, rows, src_offset=n - 1, count=1)
        wp.synchronize_device(rows.device)
        return int(self.count_host.numpy()[0])


@dataclass
class Scratch:
    """Per-launch working arrays for up to ``capacity`` vehicles; reuse across launches.

    Attributes:
        keys, order: Morton sort buffers, int32 (2 * capacity,).
        passes: the multi-pass launch's arrays (allocated on first use).
    """

    keys: wp.array
    order: wp.array
    passes: PassBuffers | None = None

    @classmethod
    def allocate(cls, capacity: int, device) -> Scratch:
        return cls(
            keys=wp.empty(2 * capacity, dtype=int, device=device),
            order=wp.empty(2 * capacity, dtype=int, device=device),
        )

    @property
    def capacity(self) -> int:
        return self.keys.shape[0] // 2


class Evaluator:
    """Launches the tables for batches of vehicles on one device; buffers are reused.

    Args:
        scene: the terrain.
        device: Warp device; ``None`` = CUDA if present, else CPU.
        samples: K obstruction samples per corner pair (SPEC §3), 1..4096.
        tol: height tolerance [m] (SPEC §2).
        hull_check: SPEC §9 hull check on a ``hull_grid`` x ``hull_grid`` lattice (1..64).
        sort: process vehicles in Morton order of their centres (``None``: for large batches).
        bvh: terrain BVH constructor (see :func:`warp_terrain.device_scene.device_scene`).
        multipass: run the tables as the four passes of kernels/pipeline.py (corner rays four
            threads per vehicle in Morton order; the vehicles no feature governs in input
            order; obstruction samples of the others one thread per ray; then their tables)
            instead of one kernel. ``None``: on CUDA, where it is faster; one kernel on the
            CPU. Results never depend on it (on CUDA: up to float rounding, ~1e-5 m).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        device: str | None = None,
        samples: int = 16,
        tol: float = 1e-4,
        hull_check: bool = False,
        hull_grid: int = 4,
        sort: bool | None = None,
        bvh: str | None = None,
        multipass: bool | None = None,
    ) -> None:
        samples, tol, hull_check, hull_grid = check_table_options(
            samples, tol, hull_check, hull_grid
        )
        self.scene = check_scene(scene)
        self.device = resolve_device(device)
        self.samples = samples
        self.tol = tol
        self.hull_grid = hull_grid if hull_check else 0
        self.sort = bool_option("sort", sort, none_ok=True)
        multipass = bool_option("multipass", multipass, none_ok=True)
        self.multipass = self.device.is_cuda if multipass is None else multipass
        self.ds: DeviceScene = device_scene(scene, self.device, bvh)
        self.options = table_options(self.samples, self.tol, self.hull_grid)
        # Multi-pass: read the flagged count before passes 3-4 (CPU) or after (CUDA, no wait).
        self._count_first = self.device.is_cpu
        self._empty_vec4 = wp.empty(0, dtype=wp.vec4, device=self.device)
        self._empty_int = wp.empty(0, dtype=int, device=self.device)

    def provenance(self) -> dict[str, Any]:
        """Scene, options and device of this evaluator's results (``result.provenance``)."""
        options = dict(
            samples=self.samples,
            tol=self.tol,
            hull_check=self.hull_grid > 0,
            hull_grid=self.hull_grid,
            multipass=self.multipass,
        )
        return provenance(self.scene, self.device.alias, options)

    def launch(
        self,
        fleet: dict[str, wp.array],
        out: DeviceResult,
        previous: wp.array | None = None,
        scratch: Scratch | None = None,
        order: wp.array | None = None,
    ) -> DeviceResult:
        """Evaluate n vehicles already on the device; no host copies of the fleet or results.

        The multi-pass launch (the CUDA default) reads one int32 back at the end (how many
        vehicles a feature governs: whether the sample buffer was large enough), so it
        synchronises the device once.

        Args:
            fleet: ``FLEET_FIELDS`` plus ``max_pitch``/``max_roll`` [rad] as float32 arrays of
                length n or 1.
            out: output arrays of length n.
            previous: optional (n,) vec4 previous heights.
            scratch: working arrays for >= n vehicles (allocated here when not given); one per
                concurrent caller.
            order: optional (m,) int32 input indices: evaluate just these m vehicles, in this
                order (no sort here), writing their rows of ``out``. Concurrent callers may
                share ``fleet`` and ``out`` when their orders are disjoint.
        """
        subset = order is not None
        n = order.shape[0] if subset else out.y.shape[0]
        if n == 0:
            return out
        use_sort = (n >= SORT_MIN_COUNT) if self.sort is None else self.sort
        sort_here = not subset and use_sort and n > 1
        sort_here = sort_here and fleet["cx"].shape[0] == n and fleet["cz"].shape[0] == n
        if (scratch is None or scratch.capacity < n) and (sort_here or self.multipass):
            scratch = Scratch.allocate(n, self.device)
        if not subset:
            order = self._empty_int
            if sort_here:
                order = morton_order(
                    fleet["cx"], fleet["cz"], self.scene.local_bounds, (scratch.keys, scratch.order)
                )
        args = self._kernel_args(fleet, out, previous)
        if self.multipass:
            self._launch_passes(n, subset, scratch, *args, order)
        else:
            self._launch_one_kernel(n, args, order)
        return out

    def _launch_one_kernel(self, n: int, args: tuple, order: wp.array) -> None:
        """The one kernel over n vehicles (``order``, or all in input order); ``args`` from
        :meth:`_kernel_args`, made once for the many tiles of a CPU batch."""
        vehicles, prev, outputs = args
        wp.launch(
            evaluate_kernel,
            dim=n,
            inputs=[self.ds.terrain, self.options, vehicles, prev, order],
            outputs=outputs,
            device=self.device,
        )

    def _kernel_args(self, fleet: dict[str, wp.array], out: DeviceResult, previous):
        """The kernels' per-batch arguments: the fleet and output structs and the previous
        heights (empty when none)."""
        prev = self._empty_vec4 if previous is None else previous
        return fleet_arrays(fleet), prev, [out.kernel_outputs()]

    def _launch_passes(self, n, subset, scratch, vehicles, prev, outputs, order):
        """The passes of kernels/pipeline.py over the n vehicles of ``order`` (or all n).

        ``subset``: ``order`` lists only some of the vehicles, which pass 2 then visits in that
        order instead of all in input order. On CUDA the host waits for the device once, at the
        end (the flagged count), and launches a second round only if that count outgrew the
        sample buffer.
        """
        n_vehicles = outputs[0].y.shape[0]
        if scratch.passes is None or scratch.passes.capacity < n_vehicles:
            scratch.passes = PassBuffers.allocate(n_vehicles, self.device)
        buf = scratch.passes
        corner_heights = self._corner_pass(n, vehicles, order, buf, n_vehicles)  # 1
        visit = order if subset else self._empty_int
        self._ordinary_pass(n, vehicles, prev, visit, corner_heights, buf, outputs)  # 2
        self._listed_passes(n, vehicles, prev, order, corner_heights, buf, buf,
                            outputs)  # fmt: skip  # 2b-4

    def _corner_pass(self, n, vehicles, order, buf, n_vehicles) -> wp.array:
        """Pass 1 for the n vehicles of ``order`` into ``buf`` (corner heights and governing
        features); returns the (V,) vec4 view of the corner heights."""
        corner_rows = buf.prefix("corner_heights", n_vehicles)
        wp.launch(
            pipeline.corner_rays_kernel,
            dim=4 * n,
            inputs=[self.ds.terrain, self.options, vehicles, order],
            outputs=[corner_rows, buf.governing],
            device=self.device,
        )
        return buf.prefix("corner_heights", n_vehicles, wp.vec4)

    def _ordinary_pass(self, n, vehicles, prev, visit, corner_heights, buf, outputs):
        """Pass 2 for n vehicles (``visit``, or all in input order); ``buf`` holds their
        governing features (pass 1) and takes their flags."""
        wp.launch(
            pipeline.ordinary_kernel,
            dim=n,
            inputs=[
                *(self.ds.terrain, self.options, vehicles, prev, visit),
                *(corner_heights, buf.governing),
            ],
            outputs=[buf.special, *outputs],
            device=self.device,
        )

    def _listed_passes(self, n, vehicles, prev, order, corner_heights, vbuf, lbuf,
                       outputs):  # fmt: skip
        """Passes 2b-4 for the n vehicles of ``order``: list the flagged ones (per-vehicle
        arrays of ``vbuf``, list arrays of ``lbuf``), cast their samples, run their tables."""
        dev = self.device
        flags = lbuf.prefix("flags", n)
        if order.shape[0] > 0:
            wp.launch(
                pipeline.flags_in_order_kernel,
                dim=n,
                inputs=[vbuf.special, order],
                outputs=[flags],
                device=dev,
            )
        else:
            flags = vbuf.prefix("special", n)
        rows = lbuf.prefix("rows", n)
        wp.utils.array_scan(flags, rows, inclusive=True)
        wp.launch(
            pipeline.compact_kernel,
            dim=n,
            inputs=[flags, rows, order],
            outputs=[lbuf.special_list],
            device=dev,
        )
        special = (vehicles, prev, corner_heights, rows, n, outputs)
        if self._count_first:  # the CPU: reading the count costs nothing, launch exactly
            count = lbuf.read_count(rows, n)
            lbuf.grow_samples(count, self.samples)
            self._special_passes(*special, vbuf, lbuf, 0, count, exact=True)
            return
        # CUDA: no host wait in the middle. Passes 3-4 run over the sample rows there are
        # (the kernels read the count on the device and stop there); the count read at the end
        # says whether more rows were needed, which then run in a second round.
        capacity = lbuf.grow_samples(max(MIN_SAMPLE_ROWS, n // 16), self.samples)
        self._special_passes(*special, vbuf, lbuf, 0, capacity, exact=False)
        count = lbuf.read_count(rows, n)
        if count > capacity:
            lbuf.grow_samples(count, self.samples)
            self._special_passes(*special, vbuf, lbuf, capacity, count, exact=False)

    def _special_passes(
        self, vehicles, prev, corner_heights, rows, n, outputs, vbuf, lbuf, begin, end, exact,
    ):  # fmt: skip
        """Passes 3-4 for listed rows [begin, min(end, count)). ``exact``: ``end`` is the count,
        so launch one thread per ray and per row; else a fixed number that stride."""
        dev = self.device
        samples = self.samples
        per_vehicle = 4 * samples
        rows_per_launch = max(1, MAX_LAUNCH_THREADS // per_vehicle)
        for first in range(begin, end, rows_per_launch):
            last = min(first + rows_per_launch, end)
            threads = (last - first) * per_vehicle
            if not exact:
                threads = min(threads, STRIDING_THREADS)
            wp.launch(
                pipeline.sample_rays_kernel,
                dim=threads,
                inputs=[self.ds.terrain, self.options, vehicles, vbuf.governing,
                        lbuf.special_list, rows, n, first, last, threads],
                outputs=[lbuf.sample_heights],
                device=dev,
            )  # fmt: skip  # pass 3
        threads = end - begin if exact else min(end - begin, STRIDING_THREADS)
        if threads > 0:
            wp.launch(
                pipeline.special_kernel,
                dim=threads,
                inputs=[self.ds.terrain, self.options, vehicles, prev, corner_heights,
                        vbuf.governing, lbuf.special_list, rows, n, begin, end, threads,
                        lbuf.sample_heights],
                outputs=outputs,
                device=dev,
            )  # fmt: skip  # pass 4

    def evaluate(
        self,
        fleet: Fleet | dict | Any,
        *,
        previous: Result | np.ndarray | None = None,
        chunk_size: int | None = None,
        workers: int | None = None,
        progress: bool | Any = False,
    ) -> Result:
        """Host-array entry point: see :func:`evaluate`."""
        dev = self.device
        chunk = DEFAULT_CHUNK["cuda" if dev.is_cuda else "cpu"]
        if chunk_size is not None:
            chunk = int_option("chunk_size", chunk_size, 1, MAX_CHUNK_VEHICLES)
        fleet = Fleet.from_any(fleet, workers=_cpu_workers(workers))
        n = len(fleet)
        prev = _previous_heights(previous, n)
        if prev is not None:  # world -> local heights (#15)
            prev = self.scene.height_to_local(prev)
        result = Result.empty(n)
        result.provenance = self.provenance()
        bar, report = progress_reporter(progress, n, unit="vehicle", desc="evaluate")
        try:
            if dev.is_cuda:
                self._run_cuda(fleet, prev, result, chunk, report)
            else:
                n_workers = _cpu_workers(workers)
                if n_workers > 1 and self._tiles_pay(n, n_workers):
                    self._run_cpu_tiles(fleet, prev, result, chunk, n_workers, report)
                    return self._heights_to_world(result)
                # Shards: at most one per worker and chunk; every vehicle is computed on its
                # own, so the split never changes a result (bit for bit).
                bounds = shard_bounds(n, chunk, n_workers, min_shard=MIN_SHARD)

                def run(b: tuple[int, int]) -> None:
                    self._run_cpu(fleet, prev, result, *b)
                    report(b[1] - b[0])

                if n_workers > 1 and len(bounds) > 1:
                    self._warm_up()
                    list(worker_pool(n_workers).map(run, bounds))
                else:
                    for b in bounds:
                        run(b)
        finally:
            if bar is not None:
                bar.close()
        return self._heights_to_world(result)

    def _heights_to_world(self, result: Result) -> Result:
        """The kernels' local heights of ``result`` -> world, in place (#15)."""
        if self.scene.local_origin[1] != 0:
            result.heights[:] = self.scene.height_to_world(result.heights)
            result.y[:] = self.scene.height_to_world(result.y)
        return result

    # -- host <-> device -----------------------------------------------------------------------

    def _fleet_arrays(self, fleet: Fleet, start: int, stop: int, device) -> dict[str, wp.array]:
        """Arrays of vehicles [start, stop) on ``device``: on the CPU views of the fleet's
        float32 columns (no copies; cx, cz are the float64 world columns made local float32),
        elsewhere uploads; the pitch/roll limits in radians."""
        cols = {k: fleet.field(k, start, stop) for k in FLEET_FIELDS}
        # world -> the scene's local float32 frame (#15), in float64
        cols["cx"], cols["cz"] = self.scene.to_local(cols["cx"], cols["cz"])
        for k in LIMIT_FIELDS:  # the float32 product evaluate_device's kernel makes
            cols[k.removesuffix("_deg")] = fleet.field(k, start, stop) * DEG_TO_RAD
        return {k: wp.array(v, dtype=float, device=device, copy=False) for k, v in cols.items()}

    def _run_cpu(self, fleet: Fleet, prev, result: Result, start: int, stop: int) -> None:
        """CPU: kernels read the fleet and write the result's numpy memory directly (no copies)."""
        dev = self.device
        arrays = self._fleet_arrays(fleet, start, stop, dev)
        out = _wrap_result(result, start, stop, dev)
        p = None if prev is None else wp.array(prev[start:stop], dtype=wp.vec4, device=dev)
        self.launch(arrays, out, p)

    def _tiles_pay(self, n: int, n_workers: int) -> bool:
        """Cut a CPU batch by space (:mod:`warp_terrain.tiles`) rather than by input range?
        Only when vehicles are Morton-sorted at all and each worker gets a sizeable tile."""
        enough = n >= max(SORT_MIN_COUNT, 2 * MIN_SHARD * n_workers)
        return TILES_PER_WORKER > 0 and self.sort is not False and enough

    def _run_cpu_tiles(
        self, fleet: Fleet, prev, result: Result, chunk: int, n_workers: int, report
    ) -> None:
        """CPU threads on spatial tiles of each chunk: ``TILES_PER_WORKER`` tiles a worker of
        halving sizes, taken as threads come free (load balance), each launched over the whole
        chunk's zero-copy arrays with the tile's order. The cut never changes a result."""
        dev = self.device
        n = len(fleet)
        self._warm_up()
        pool = worker_pool(n_workers)
        for start in range(0, n, chunk):
            stop = min(start + chunk, n)
            arrays = self._fleet_arrays(fleet, start, stop, dev)
            out = _wrap_result(result, start, stop, dev)
            p = None if prev is None else wp.array(prev[start:stop], dtype=wp.vec4, device=dev)
            cut = spatial_tiles(
                arrays["cx"], arrays["cz"], self.scene.local_bounds,
                weights=guided_weights(n_workers, TILES_PER_WORKER), runs=n_workers,
                parallel_map=pool.map,
            )  # fmt: skip

            if self.multipass:
                self._staged_passes(pool, cut, arrays, out, p, n_workers, report)
                continue

            args = self._kernel_args(arrays, out, p)

            def run(tile: Tile, args=args) -> None:
                if len(tile):
                    self._launch_one_kernel(len(tile), args, tile.order(dev))
                    report(len(tile))

            list(pool.map(run, cut))

    def _staged_passes(self, pool, cut, arrays, out, prev, n_workers, report) -> None:
        """The multi-pass launch on CPU threads over one chunk: pass 1 by spatial tile (rays),
        pass 2 by input range (coalesced, like the GPU's), passes 2b-4 by tile again."""
        dev = self.device
        n = out.y.shape[0]
        shared = PassBuffers.allocate(n, dev)
        vehicles, prev, outputs = self._kernel_args(arrays, out, prev)
        orders = [tile.order(dev) for tile in cut if len(tile)]
        corner_heights = shared.corner_heights.view(wp.vec4)

        def corners(order: wp.array) -> None:
            self._corner_pass(order.shape[0], vehicles, order, shared, n)

        def ordinary(bounds: tuple[int, int]) -> None:
            a, b = bounds
            view = {k: v if v.shape[0] == 1 else v[a:b] for k, v in arrays.items()}
            part = shared.view(a, b)
            self._ordinary_pass(
                b - a, fleet_arrays(view), prev if prev.shape[0] == 0 else prev[a:b],
                self._empty_int, corner_heights[a:b], part, [out.view(a, b).kernel_outputs()],
            )  # fmt: skip

        def listed(order: wp.array) -> None:
            m = order.shape[0]
            self._listed_passes(m, vehicles, prev, order, corner_heights, shared,
                                PassBuffers.allocate(m, dev), outputs)  # fmt: skip
            report(m)

        list(pool.map(corners, orders))
        list(pool.map(ordinary, shard_bounds(n, n, n_workers * TILES_PER_WORKER)))
        list(pool.map(listed, orders))

    def _run_cuda(self, fleet: Fleet, prev, result: Result, chunk: int, report) -> None:
        n = len(fleet)
        dev = self.device
        size = min(chunk, n)
        buf = DeviceResult.allocate(size, dev)
        scratch = Scratch.allocate(size, dev)
        for start in range(0, n, chunk):
            stop = min(start + chunk, n)
            arrays = self._fleet_arrays(fleet, start, stop, dev)
            p = None if prev is None else wp.array(prev[start:stop], dtype=wp.vec4, device=dev)
            out = buf.view(0, stop - start)
            self.launch(arrays, out, p, scratch)
            host = _wrap_result(result, start, stop, "cpu")
            for k in OUTPUT_FIELDS:
                wp.copy(getattr(host, k), getattr(out, k))
            report(stop - start)
        wp.synchronize_device(dev)

    def _warm_up(self) -> None:
        """Load the kernel module once before threads launch it concurrently."""
        wp.load_module(evaluate_kernel.module, device=self.device)
        from .kernels import morton

        wp.load_module(morton, device=self.device)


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
            CUDA).
        workers: CPU threads, 1..1024 (default: all cores; 1 = one thread). Results never
            depend on it.
        bvh: terrain BVH constructor.
        progress: ``True`` for a progress bar over the chunks, or a callable given the number
            of vehicles done so far.
        multipass: the multi-pass launch (``None``: on CUDA); see :class:`Evaluator`.

    Returns:
        :class:`Result` with numpy arrays in the fleet's order.
    """
    check_scene(scene)
    samples, tol, hull_check, hull_grid = check_table_options(samples, tol, hull_check, hull_grid)
    if chunk_size is not None:
        int_option("chunk_size", chunk_size, 1, MAX_CHUNK_VEHICLES)
    n_workers = _cpu_workers(workers)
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
    ev = _cached_evaluator(scene, device, samples, tol, hull_check, hull_grid, sort, bvh, multipass)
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
) -> DeviceResult:
    """:func:`evaluate` on device arrays, without host copies of the fleet or the results
    (see :meth:`Evaluator.launch` for the one count the CUDA launch reads back).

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
        multipass: the multi-pass launch (``None``: on CUDA); see :class:`Evaluator`.

    Returns:
        :class:`DeviceResult` of ``wp.array`` on the fleet's device (``wp.to_torch`` /
        ``wp.to_jax`` or DLPack to hand them back).
    """
    arrays = _device_fleet(fleet)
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
    ev = _cached_evaluator(scene, dev, samples, tol, hull_check, hull_grid, sort, bvh, multipass)
    return ev.launch(arrays, out, prev)


#: Fields of a device fleet (:func:`evaluate_device`): those of :func:`evaluate`.
DEVICE_FLEET_FIELDS = (*FLEET_FIELDS, *LIMIT_FIELDS)


def _device_fleet(fleet: Mapping[str, Any]) -> dict[str, wp.array]:
    """The kernels' fleet arrays (``FLEET_FIELDS`` + ``max_pitch``/``max_roll`` [rad], float32,
    length V or 1, one device) of a :func:`evaluate_device` fleet."""
    if not isinstance(fleet, Mapping):
        raise TypeError(f"fleet must be a dict of device arrays, got {type(fleet).__name__}")
    unknown = [k for k in fleet if k not in DEVICE_FLEET_FIELDS]
    if unknown:
        raise ValueError(
            f"fleet has unknown field(s) {unknown}; allowed: {list(DEVICE_FLEET_FIELDS)} "
            "(the limits are in degrees, inf = off)"
        )
    missing = [k for k in FLEET_FIELDS if k not in fleet]
    if missing:
        raise ValueError(f"fleet is missing field(s) {missing}; required: {list(FLEET_FIELDS)}")
    given = {k: device_array(f"fleet field {k!r}", v) for k, v in fleet.items() if not is_scalar(v)}
    if not given:
        raise ValueError("fleet has no array field: the call runs on the device of its arrays")
    dev = next(iter(given.values())).device
    n = max(a.shape[0] for a in given.values())
    arrays = {}
    for k, a in given.items():
        if a.ndim != 1 or a.shape[0] not in (1, n) or a.device != dev:
            raise ValueError(
                f"fleet field {k!r} must be a 1-D array of length {n} or 1 on {dev}, "
                f"got shape {a.shape} on {a.device}"
            )
        scale = DEG_TO_RAD if k in LIMIT_FIELDS else 1.0
        arrays[k] = as_float32(f"fleet field {k!r}", a, scale)
    for k, v in fleet.items():
        if k not in given:  # a number: checked, then one float32 on the device
            a = numeric_field(k, v)
            check_rule(k, a)
            arrays[k] = wp.array(a * DEG_TO_RAD if k in LIMIT_FIELDS else a, device=dev)
    for k in LIMIT_FIELDS:
        arrays.setdefault(k, wp.array([np.inf], dtype=float, device=dev))
        arrays[k.removesuffix("_deg")] = arrays.pop(k)
    return arrays


#: Key of the per-scene LRU of cached evaluators in ``scene._device_cache``.
EVALUATOR_CACHE = "evaluators"
#: Evaluators kept per scene (one per distinct device and option set, e.g. each ``tol``): the
#: least recently used is dropped first. Each holds a few small device arrays.
MAX_CACHED_EVALUATORS = 8
_evaluators_lock = threading.Lock()


def _cached_evaluator(
    scene, device, samples, tol, hull_check, hull_grid, sort, bvh, multipass
) -> Evaluator:
    """The scene's :class:`Evaluator` for these options, from a bounded LRU
    (``MAX_CACHED_EVALUATORS`` a scene) kept in ``scene._device_cache``."""
    check_scene(scene)
    samples, tol, hull_check, hull_grid = check_table_options(samples, tol, hull_check, hull_grid)
    key = (
        resolve_device(device).alias,
        samples,
        tol,
        hull_check,
        hull_grid if hull_check else 0,
        sort,
        bvh,
        multipass,
    )
    with _evaluators_lock:
        cache = scene._device_cache.setdefault(EVALUATOR_CACHE, OrderedDict())
        ev = cache.get(key)
        if ev is not None:
            cache.move_to_end(key)
            return ev
    ev = Evaluator(
        scene,
        device=device,
        samples=samples,
        tol=tol,
        hull_check=hull_check,
        hull_grid=hull_grid,
        sort=sort,
        bvh=bvh,
        multipass=multipass,
    )
    with _evaluators_lock:
        ev = cache.setdefault(key, ev)  # a concurrent caller may have made one first
        cache.move_to_end(key)
        while len(cache) > MAX_CACHED_EVALUATORS:
            cache.popitem(last=False)
    return ev


def _wrap_result(result: Result, start: int, stop: int, device) -> DeviceResult:
    """Zero-copy CPU ``wp.array`` views of ``result``'s rows [start, stop)."""

    def wrap(a, dtype):
        return wp.array(a[start:stop], dtype=dtype, device=device, copy=False)

    return DeviceResult(
        heights=wrap(result.heights, wp.vec4),
        **{k: wrap(getattr(result, k), float) for k in ("y", "pitch", "roll")},
        **{
            k: wrap(getattr(result, k), int)
            for k in ("status", "branch", "flags", "feature", "rays")
        },
    )


def _previous_heights(previous, n: int) -> np.ndarray | None:
    if previous is None:
        return None
    h = previous.heights if isinstance(previous, Result) else np.asarray(previous)
    if not (np.issubdtype(h.dtype, np.floating) or np.issubdtype(h.dtype, np.integer)):
        raise TypeError(
            f"previous must be a Result or ({n}, 4) numeric heights [m], got dtype {h.dtype}"
        )
    if h.shape != (n, 4):
        raise ValueError(f"previous must be a Result or ({n}, 4) heights, got shape {h.shape}")
    return np.ascontiguousarray(h, np.float32)


def _cpu_workers(workers: int | None) -> int:
    """CPU threads: ``workers`` in [1, ``MAX_WORKERS``], or every core for ``None``."""
    if workers is None:
        return os.cpu_count() or 1
    return int_option("workers", workers, 1, MAX_WORKERS)
